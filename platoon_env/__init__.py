"""platoon_env: reinforcement-learning environments for car and train platoons on 2D
multibody vehicle dynamics (Magic Formula tyres, Polach wheel-rail creep, suspensions,
draft-gear couplers), with a compiled core fast enough to train on.

Importing the package registers the Gymnasium environments (``platoon_env/CarPlatoon-v0``,
``platoon_env/TrainPlatoon-v0``, ``platoon_env/CarPlatoonSingleFollower-v0``,
``platoon_env/TrainPlatoonSingleFollower-v0``) without importing the compiled kernels; the
PettingZoo environments are ``platoon_env.car_platoon_v0`` and ``platoon_env.train_platoon_v0``.
"""

__version__ = "0.1.0"

from ._kernel_cache import refresh_kernel_cache
from ._validation import ParameterError  # the error every bad input raises

# numba's on-disk cache misses edits of inlined helpers in other files: clear what is stale
# before any subpackage loads a kernel
refresh_kernel_cache()

#: registered Gymnasium ids -> (entry point class, vector entry point class in platoon_env.envs,
#: keyword arguments): the single-follower variants are the same classes with one argument set
GYM_ENV_IDS = {
    "platoon_env/CarPlatoon-v0": ("gym_envs:CarPlatoonEnv", "vector:CarPlatoonVectorEnv", {}),
    "platoon_env/TrainPlatoon-v0": ("gym_envs:TrainPlatoonEnv", "vector:TrainPlatoonVectorEnv", {}),
    "platoon_env/CarPlatoonSingleFollower-v0": (
        "gym_envs:CarPlatoonEnv",
        "vector:CarPlatoonVectorEnv",
        {"learning_follower": 1},
    ),
    "platoon_env/TrainPlatoonSingleFollower-v0": (
        "gym_envs:TrainPlatoonEnv",
        "vector:TrainPlatoonVectorEnv",
        {"learning_follower": 1},
    ),
}


def _register_envs() -> None:
    """Register the Gymnasium ids once (importing twice, or reloading, does not re-register)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # gymnasium is a dependency; tolerate its absence for the physics alone
        return
    for env_id, (entry, vector_entry, kwargs) in GYM_ENV_IDS.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point=f"platoon_env.envs.{entry}",
            vector_entry_point=f"platoon_env.envs.{vector_entry}",
            kwargs=dict(kwargs),
        )


_register_envs()

__all__ = ["GYM_ENV_IDS", "ParameterError", "__version__"]
