"""Gymnasium registration; the Gymnasium and Stable-Baselines3 env checkers on every registered id."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import platoon_env

IDS = list(platoon_env.GYM_ENV_IDS)
SHORT = dict(episode_length_s=2.0)


def test_ids_registered_with_vector_entry_points():
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point.startswith("platoon_env.envs.gym_envs:")
        assert spec.vector_entry_point.startswith("platoon_env.envs.vector:")
    assert set(IDS) >= {
        "platoon_env/CarPlatoon-v0",
        "platoon_env/TrainPlatoon-v0",
        "platoon_env/CarPlatoonSingleFollower-v0",
        "platoon_env/TrainPlatoonSingleFollower-v0",
    }


def test_import_is_light_and_registration_idempotent():
    code = (
        "import sys, importlib, platoon_env; importlib.reload(platoon_env); import gymnasium as gym; "
        "assert 'platoon_env/CarPlatoon-v0' in gym.registry; "
        "print('numba' in sys.modules, 'platoon_env.dynamics' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "already registered" not in out.stderr.lower() and "overriding" not in out.stderr.lower()
    assert out.stdout.split() == ["False", "False"]


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, **SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(reward)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_checker(env_id):
    from stable_baselines3.common import (
        env_checker as sb3_checker,  # a dev dependency: never skipped
    )

    env = gym.make(env_id, **SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # SB3's advice (spaces, normalisation) counts as a failure
        sb3_checker.check_env(env.unwrapped, warn=True)
    env.close()


def test_make_with_config_object_and_kwargs_conflict():
    from platoon_env._validation import ParameterError
    from platoon_env.envs import CarPlatoonConfig

    env = gym.make("platoon_env/CarPlatoon-v0", config=CarPlatoonConfig(n_followers=2, episode_length_s=1.0))
    assert env.action_space.shape == (2,)
    with pytest.raises(ParameterError, match="either config or keyword"):
        gym.make("platoon_env/CarPlatoon-v0", config=CarPlatoonConfig(), n_followers=2)
