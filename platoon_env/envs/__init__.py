"""RL environments: PettingZoo parallel platoons (each follower an agent), Gymnasium
environments and batched vector environments, all on one batched core (:mod:`.core`).

Names are imported lazily (the compiled kernels load on first use).
"""

from __future__ import annotations

import importlib

_NAMES = {
    "CarPlatoonConfig": "config",
    "TrainPlatoonConfig": "config",
    "PlatoonEnvConfig": "config",
    "PlatoonCore": "core",
    "CarPlatoonParallelEnv": "car_platoon",
    "TrainPlatoonParallelEnv": "train_platoon",
    "CarPlatoonEnv": "gym_envs",
    "TrainPlatoonEnv": "gym_envs",
    "PlatoonVectorEnv": "vector",
    "CarPlatoonVectorEnv": "vector",
    "TrainPlatoonVectorEnv": "vector",
    "PlatoonRenderer": "rendering",
    "FollowerVecEnv": "follower_vec",
    "CarFollowerVecEnv": "follower_vec",
    "TrainFollowerVecEnv": "follower_vec",
    "FollowerGymVectorEnv": "follower_vec",
    "CarFollowerGymVectorEnv": "follower_vec",
    "TrainFollowerGymVectorEnv": "follower_vec",
}

__all__ = [  # noqa: RUF022  (the names of _NAMES)
    "CarFollowerGymVectorEnv",
    "CarFollowerVecEnv",
    "FollowerGymVectorEnv",
    "FollowerVecEnv",
    "TrainFollowerGymVectorEnv",
    "TrainFollowerVecEnv",
    "CarPlatoonConfig",
    "CarPlatoonEnv",
    "CarPlatoonParallelEnv",
    "CarPlatoonVectorEnv",
    "PlatoonCore",
    "PlatoonEnvConfig",
    "PlatoonRenderer",
    "PlatoonVectorEnv",
    "TrainPlatoonConfig",
    "TrainPlatoonEnv",
    "TrainPlatoonParallelEnv",
    "TrainPlatoonVectorEnv",
]
assert sorted(__all__) == sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
