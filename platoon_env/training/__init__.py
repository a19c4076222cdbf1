"""Training: ``platoon train CONFIG.toml`` (Stable-Baselines3 PPO / SAC on the parameter-sharing
vector env; needs the ``train`` extra) or ``--backend rllib`` (Ray RLlib, multi-agent, locally or
on a Ray cluster; needs the ``rllib`` extra, see :mod:`.rllib_backend`). See :mod:`.trainer` for what a run writes and
:mod:`.config` for the configuration file."""

from __future__ import annotations


def train_from_file(path, resume=None, overrides: dict | None = None, quiet: bool = False) -> dict:
    """Read, resolve and run a training config file; returns the train log."""
    from . import config

    cfg = config.load(path, overrides)
    if cfg["backend"] == "rllib":
        from .rllib_backend import train
    else:
        from .trainer import train
    return train(cfg, resume=resume, quiet=quiet)


__all__ = ["train_from_file"]
