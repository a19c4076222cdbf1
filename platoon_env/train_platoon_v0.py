"""``platoon_env.train_platoon_v0``: the train platoon environment, PettingZoo style.

``parallel_env(**kwargs)`` gives the ParallelEnv, ``env(**kwargs)`` its AEC version (through
``pettingzoo.utils.conversions.parallel_to_aec``), ``raw_env`` the class. See
:class:`platoon_env.envs.train_platoon.TrainPlatoonParallelEnv` for the arguments.
"""
from __future__ import annotations

from .envs.config import TrainPlatoonConfig
from .envs.train_platoon import TrainPlatoonParallelEnv as raw_env


def parallel_env(**kwargs) -> raw_env:
    """The parallel environment (keyword arguments: the fields of TrainPlatoonConfig, render_mode)."""
    return raw_env(**kwargs)


def env(**kwargs):
    """The AEC environment (agents act in turn; the platoon advances once all have acted)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(raw_env(**kwargs))


__all__ = ["TrainPlatoonConfig", "env", "parallel_env", "raw_env"]
