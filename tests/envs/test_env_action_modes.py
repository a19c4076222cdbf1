"""Action modes: residual action 0 is the adaptive law in every env; a residual action adds
residual_scale_mps2 * action to the law's demand; the batched env equals single envs in residual
mode; bad values are named."""

import gymnasium as gym
import numpy as np
import pytest

import platoon_env  # noqa: F401  (registers the ids)
from platoon_env._validation import ParameterError
from platoon_env.envs import CarPlatoonConfig, TrainPlatoonConfig

KW = dict(n_followers=3, episode_length_s=2.0)


@pytest.mark.parametrize("env_id", ["platoon_env/CarPlatoon-v0", "platoon_env/CarPlatoonSingleFollower-v0"])
def test_residual_zero_equals_absolute_env_driven_by_its_baseline(env_id):
    res = gym.make(env_id, action_mode="residual", **KW)
    ab = gym.make(env_id, **KW)
    o_r, _ = res.reset(seed=3)
    o_a, _ = ab.reset(seed=3)
    done = False
    while not done:
        assert not res.unwrapped.baseline_action().any()  # the law needs no correction of itself
        o_a, r_a, te, tr, _ = ab.step(ab.unwrapped.baseline_action())
        o_r, r_r, *_ = res.step(np.zeros(res.action_space.shape, np.float32))
        np.testing.assert_allclose(o_r, o_a, atol=2e-6)  # prev_action: the float32 baseline action
        np.testing.assert_allclose(r_r, r_a, rtol=1e-4, atol=1e-6)
        done = te or tr


def test_residual_action_adds_its_scale_to_the_law_demand():
    kw = dict(KW, randomize=False, irregularity=None)
    res = gym.make("platoon_env/CarPlatoonSingleFollower-v0", action_mode="residual", residual_scale_mps2=0.7, **kw)
    ab = gym.make("platoon_env/CarPlatoonSingleFollower-v0", **kw)
    for a in (0.5, -1.0, 3.0):  # 3.0 is clipped to 1; each from the same start
        res.reset(seed=0)
        ab.reset(seed=0)
        _, _, _, _, i_a = ab.step(ab.unwrapped.baseline_action())
        _, _, _, _, i_r = res.step(np.array([a], np.float32))
        law = i_a["learner"]["accel_command_mps2"]
        assert i_r["learner"]["accel_command_mps2"] == pytest.approx(law + 0.7 * min(a, 1.0), abs=1e-9)


def test_batched_vector_env_in_residual_mode_equals_single_envs():
    vec = gym.make_vec("platoon_env/CarPlatoon-v0", num_envs=2, action_mode="residual", **KW)
    singles = [gym.make("platoon_env/CarPlatoon-v0", action_mode="residual", **KW) for _ in range(2)]
    obs, _ = vec.reset(seed=9)
    ref = [e.reset(seed=9 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array(ref))
    acts = np.random.default_rng(0).uniform(-1, 1, (8, 2, 3)).astype(np.float32)
    for a in acts:
        obs, r, *_ = vec.step(a)
        out = [e.step(a[i]) for i, e in enumerate(singles)]
        np.testing.assert_allclose(obs, np.array([o[0] for o in out]), atol=1e-6)
        np.testing.assert_allclose(r, [o[1] for o in out], rtol=1e-9)


def test_bad_action_mode_values_are_named():
    with pytest.raises(ParameterError, match="action_mode.*absolute.*residual"):
        CarPlatoonConfig(action_mode="delta")
    with pytest.raises(ParameterError, match=r"residual_scale_mps2 = 0 .*\(0, 10\]"):
        CarPlatoonConfig(residual_scale_mps2=0.0)
    assert TrainPlatoonConfig().residual_scale_mps2 == 0.3 and CarPlatoonConfig().residual_scale_mps2 == 1.0


def test_step_actions_equals_step_on_the_converted_demands_and_refuses_non_finite_actions():
    """PlatoonCore.step_actions (the parallel env's usual path: actions checked and converted in
    the compiled call) runs exactly what step(action_to_accel(a), actions=a) runs, emergency
    brake included; a non-finite action returns False and changes nothing."""
    from platoon_env.envs.core import PlatoonCore

    cfg = CarPlatoonConfig(n_followers=3, episode_length_s=3.0, leader_emergency_brake_s=1.0)
    fast, ref = PlatoonCore(cfg, 2), PlatoonCore(cfg, 2)
    for core in (fast, ref):
        for b in range(2):
            core.reset_platoon(b, np.random.default_rng(b))
    rng = np.random.default_rng(7)
    for _ in range(20):  # across the emergency brake at 1 s (action -1 is the full brake there)
        a = rng.uniform(-1.5, 1.5, (2, 3))  # beyond [-1, 1]: clipped by both
        assert fast.step_actions(a)
        ref.step(ref.action_to_accel(a), actions=a)
        np.testing.assert_array_equal(fast.obs, ref.obs)
        np.testing.assert_array_equal(fast.rewards, ref.rewards)
        np.testing.assert_array_equal(fast.plant.speeds(), ref.plant.speeds())
    assert fast.emergency.all()
    before = (fast.obs.copy(), fast.t.copy(), fast.plant.speeds().copy())
    for bad in (np.nan, np.inf):
        a = np.zeros((2, 3))
        a[1, 2] = bad
        assert not fast.step_actions(a)
    np.testing.assert_array_equal(fast.obs, before[0])
    np.testing.assert_array_equal(fast.t, before[1])
    np.testing.assert_array_equal(fast.plant.speeds(), before[2])
    with pytest.raises(ValueError, match="residual"):
        PlatoonCore(CarPlatoonConfig(n_followers=3, action_mode="residual"), 1).step_actions(np.zeros((1, 3)))
