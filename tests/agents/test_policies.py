"""Baseline policies: one interface, valid actions, decoding of the observations."""

import numpy as np
import pytest

from agents import ACCPolicy, AdaptiveLawPolicy, PathCACCPolicy, PloegCACCPolicy, Policy, RandomPolicy
from platoon_env import car_platoon_v0, train_platoon_v0

POLICIES = [AdaptiveLawPolicy, ACCPolicy, PathCACCPolicy, PloegCACCPolicy, RandomPolicy]


def _episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    steps, collided, errs = 0, False, []
    while env.agents:
        actions = policy.act(obs)
        assert set(actions) == set(env.agents)
        for a, act in actions.items():
            assert env.action_space(a).contains(act)
        obs, _, term, _, infos = env.step(actions)
        collided |= any(i["collision"] for i in infos.values())
        errs.append([i["spacing_error_m"] for i in infos.values()])
        steps += 1
    return steps, collided, np.array(errs)


@pytest.mark.parametrize("cls", POLICIES)
def test_every_policy_drives_an_episode(cls):
    # ACC and Ploeg are time-headway laws: they run on a CTH env (and use its policy)
    cth = cls in (ACCPolicy, PloegCACCPolicy)
    env = car_platoon_v0.parallel_env(
        n_followers=3, topology="PLF", episode_length_s=8.0, spacing_policy="cth" if cth else "constant"
    )
    policy = cls(env)
    assert isinstance(policy, Policy)
    steps, collided, errs = _episode(env, policy, seed=2)
    assert steps == 80
    if cls is not RandomPolicy:
        assert not collided
        assert np.abs(errs).max() < 4.0


def test_adaptive_policy_matches_the_envs_internal_law():
    """The policy's law, fed from the observations only, equals the env's law fed the true data
    (PLF with a 60 ms V2V delay: leader slot, neighbour slots and ages are all decoded)."""
    env = car_platoon_v0.parallel_env(
        n_followers=4, topology="TPLF", delay_s=0.06, randomize_delay=False, episode_length_s=4.0
    )
    policy = AdaptiveLawPolicy(env)
    obs, _ = env.reset(seed=9)
    policy.reset(9)
    for _ in range(40):
        a_policy = policy.accel(obs)
        a_env = env.core.law_accel([0])[0]
        np.testing.assert_allclose(a_policy, a_env, rtol=1e-4, atol=1e-4)
        obs, *_ = env.step(policy._actions(a_policy, obs))
        if not env.agents:
            break
    c, beta = policy.gains
    assert c.shape == (4,) and (c >= policy.params.c_initial).all()


def test_random_policy_is_seeded():
    env = car_platoon_v0.parallel_env(n_followers=2, episode_length_s=1.0)
    obs, _ = env.reset(seed=0)
    p = RandomPolicy(env)
    p.reset(5)
    a1 = p.act(obs)
    p.reset(5)
    a2 = p.act(obs)
    assert all(np.array_equal(a1[k], a2[k]) for k in a1)


def test_path_cacc_needs_leader_links_and_policy_needs_an_env():
    env = car_platoon_v0.parallel_env(n_followers=2, topology="PF", episode_length_s=1.0)
    with pytest.raises(ValueError, match="leader"):
        PathCACCPolicy(env)
    with pytest.raises(TypeError, match="parallel env"):
        AdaptiveLawPolicy(object())


def test_adaptive_policy_on_trains():
    env = train_platoon_v0.parallel_env(n_followers=2, episode_length_s=6.0, randomize_speed_profile=False)
    steps, collided, errs = _episode(env, AdaptiveLawPolicy(env), seed=4)
    assert steps == 60 and not collided
    assert np.abs(errs).max() < 2.0
