"""``platoon_env.car_platoon_v0``: the car platoon environment, PettingZoo style.

The environment is parallel-native (every follower acts at every control step); PettingZoo's
conventions for such a module:

* ``parallel_env(**kwargs)``: the ParallelEnv (:class:`platoon_env.envs.car_platoon.CarPlatoonParallelEnv`,
  whose docstring lists the arguments: the fields of :class:`CarPlatoonConfig` and ``render_mode``);
* ``raw_env(**kwargs)``: the AEC environment, unwrapped (PettingZoo's ``parallel_to_aec_wrapper``:
  agents act in turn, the platoon advances once all have acted);
* ``env(**kwargs)``: ``raw_env`` inside PettingZoo's ``OrderEnforcingWrapper`` (the AEC
  environment to use: it refuses a step before reset and similar misuse).
"""

from __future__ import annotations

from .envs.car_platoon import CarPlatoonParallelEnv
from .envs.config import CarPlatoonConfig


def parallel_env(**kwargs) -> CarPlatoonParallelEnv:
    """The parallel environment (keyword arguments: the fields of CarPlatoonConfig, render_mode)."""
    return CarPlatoonParallelEnv(**kwargs)


def raw_env(**kwargs):
    """The AEC environment without PettingZoo's order-enforcing wrapper."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper

    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC environment (agents act in turn; the platoon advances once all have acted),
    wrapped in PettingZoo's ``OrderEnforcingWrapper``."""
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    return OrderEnforcingWrapper(raw_env(**kwargs))


__all__ = ["CarPlatoonConfig", "CarPlatoonParallelEnv", "env", "parallel_env", "raw_env"]
