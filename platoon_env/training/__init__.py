"""Training: ``platoon train CONFIG.toml`` (Stable-Baselines3 PPO / SAC on the parameter-sharing
vector env). Needs the ``train`` extra. See :mod:`.trainer` for what a run writes and
:mod:`.config` for the configuration file."""
from __future__ import annotations


def train_from_file(path, resume=None, overrides: dict | None = None, quiet: bool = False) -> dict:
    """Read, resolve and run a training config file; returns the train log."""
    from . import config
    from .trainer import train

    return train(config.load(path, overrides), resume=resume, quiet=quiet)


__all__ = ["train_from_file"]
