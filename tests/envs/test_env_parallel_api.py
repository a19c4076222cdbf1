"""PettingZoo API and seed tests on both parallel envs; the AEC conversion; spaces and state."""

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from platoon_env import car_platoon_v0, train_platoon_v0

MODULES = {"car": (car_platoon_v0, dict(episode_length_s=3.0)), "train": (train_platoon_v0, dict(episode_length_s=2.0))}


@pytest.mark.parametrize("kind", list(MODULES))
def test_parallel_api(kind):
    mod, kw = MODULES[kind]
    parallel_api_test(mod.parallel_env(**kw), num_cycles=40)


@pytest.mark.parametrize("kind", list(MODULES))
def test_parallel_seed(kind):
    mod, kw = MODULES[kind]
    parallel_seed_test(lambda: mod.parallel_env(**kw), num_cycles=25)


def test_aec_env_api():
    api_test(car_platoon_v0.env(n_followers=3, episode_length_s=1.0), num_cycles=15)


@pytest.mark.parametrize("kind", list(MODULES))
def test_spaces_state_and_agents(kind):
    mod, kw = MODULES[kind]
    env = mod.parallel_env(**kw)
    obs, infos = env.reset(seed=3)
    n = env.config.n_followers
    assert env.agents == [f"follower_{i}" for i in range(1, n + 1)] == env.possible_agents
    shapes = {env.observation_space(a).shape for a in env.agents}
    assert len(shapes) == 1 and shapes == {(len(env.observation_names),)}
    for a in env.agents:
        assert env.observation_space(a) is env.observation_space(a)
        assert env.action_space(a) is env.action_space(a)
        assert env.observation_space(a).contains(obs[a])
        assert {"spacing_error_m", "gap_m", "numerical_failure", "reward_terms"} <= set(infos[a])
    s = env.state()
    assert env.state_space.contains(s)


def test_topology_masks():
    env = car_platoon_v0.parallel_env(topology="BD", n_followers=4, episode_length_s=1.0)
    obs, _ = env.reset(seed=0)
    col = {k: i for i, k in enumerate(env.observation_names)}
    assert env.core.slot_offsets == (-1, 1)
    m = np.array(
        [
            [
                obs[a][col["leader_mask"]],
                obs[a][col["rank-1_mask"]],
                obs[a][col["rank+1_mask"]],
                obs[a][col["preview_mask"]],
            ]
            for a in env.agents
        ]
    )
    # BD: follower_1 pinned (its predecessor is the leader, in the leader slot); the last has nobody behind
    np.testing.assert_array_equal(m, [[1, 0, 1, 1], [0, 1, 1, 0], [0, 1, 1, 0], [0, 1, 0, 0]])
    assert all(obs[a][col["leader_position_error"]] == 0.0 for a in env.agents[1:])
    env = car_platoon_v0.parallel_env(topology="PLF", n_followers=3, episode_length_s=1.0)
    obs, _ = env.reset(seed=0)
    col = {k: i for i, k in enumerate(env.observation_names)}
    assert all(obs[a][col["leader_mask"]] == 1.0 and obs[a][col["preview_mask"]] == 1.0 for a in env.agents)


@pytest.mark.parametrize("module", [car_platoon_v0, train_platoon_v0])
def test_module_follows_pettingzoo_conventions(module):
    """``raw_env`` is the unwrapped AEC env, ``env`` the same inside the order-enforcing wrapper."""
    from pettingzoo import AECEnv
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    raw = module.raw_env(episode_length_s=1.0)
    assert isinstance(raw, parallel_to_aec_wrapper) and isinstance(raw, AECEnv)
    wrapped = module.env(episode_length_s=1.0)
    assert isinstance(wrapped, OrderEnforcingWrapper) and isinstance(wrapped.env, parallel_to_aec_wrapper)
    with pytest.raises(Exception, match="reset"):  # the wrapper refuses a step before reset
        wrapped.step(np.zeros(1, dtype=np.float32))
