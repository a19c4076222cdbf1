"""``platoon_env.car_platoon_v0``: the car platoon environment, PettingZoo style.

``parallel_env(**kwargs)`` gives the ParallelEnv, ``env(**kwargs)`` its AEC version (through
``pettingzoo.utils.conversions.parallel_to_aec``), ``raw_env`` the class. See
:class:`platoon_env.envs.car_platoon.CarPlatoonParallelEnv` for the arguments.
"""
from __future__ import annotations

from .envs.car_platoon import CarPlatoonParallelEnv as raw_env
from .envs.config import CarPlatoonConfig


def parallel_env(**kwargs) -> raw_env:
    """The parallel environment (keyword arguments: the fields of CarPlatoonConfig, render_mode)."""
    return raw_env(**kwargs)


def env(**kwargs):
    """The AEC environment (agents act in turn; the platoon advances once all have acted)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(raw_env(**kwargs))


__all__ = ["CarPlatoonConfig", "env", "parallel_env", "raw_env"]
