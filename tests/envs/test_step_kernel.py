"""The compiled observe/reward step (``platoon_env.envs.step_kernel``) on cases with known answers."""

import numpy as np
import pytest

from platoon_env.dynamics import car_kernel as ck
from platoon_env.envs.config import CarPlatoonConfig
from platoon_env.envs.core import PlatoonCore


def _core(n_platoons=3, **kw):
    core = PlatoonCore(CarPlatoonConfig(n_followers=3, topology="BDL", **kw), n_platoons)
    for b in range(n_platoons):
        core.reset_platoon(b, np.random.default_rng(b))
    return core


def test_reward_terms_follow_their_formulas():
    core = _core(1, randomize=False)
    cfg = core.cfg
    core.step(np.full((1, 3), 0.5))
    err, gap, rel, jerk = core.spacing_error[0], core.bumper_gap[0], core.gap_rate[0], core.jerk[0]
    power = core.plant.traction_power[0, 1:]
    over = np.maximum(core.overspeed[0, 1:], 0.0)
    expected = {
        "spacing": cfg.w_spacing * np.minimum((err / cfg.position_scale_m) ** 2, 100.0),
        "relative_speed": cfg.w_relative_speed * np.minimum((rel / cfg.relative_speed_scale_mps) ** 2, 100.0),
        "jerk": cfg.w_jerk * np.minimum((jerk / cfg.jerk_scale_mps3) ** 2, 100.0),
        "energy": cfg.w_energy * np.minimum(power / cfg.power_scale_w, 100.0),
        "safety": cfg.w_safety * np.clip((cfg.safety_gap_m - gap) / cfg.safety_gap_m, 0.0, 1.0) ** 2,
        "overspeed": cfg.w_overspeed * np.minimum((over / cfg.overspeed_scale_mps) ** 2, 100.0),
    }
    for name, value in expected.items():
        np.testing.assert_allclose(core.terms[name][0], value, rtol=1e-12, atol=1e-15, err_msg=name)
    np.testing.assert_allclose(core.rewards[0], -sum(expected.values()), rtol=1e-12)
    # the jerk is the change of the period-mean acceleration over the period
    np.testing.assert_allclose(jerk, core.plant.accel[0, 1:] / core.dt, rtol=1e-12)
    # the observation: own speed and spacing error over their scales
    names = core.observation_names()
    np.testing.assert_allclose(
        core.obs[0, :, names.index("speed")], core.plant.speeds()[0, 1:] / cfg.speed_scale_mps, rtol=1e-6
    )
    np.testing.assert_allclose(core.obs[0, :, names.index("spacing_error")], err / cfg.position_scale_m, rtol=1e-5)


def test_skipped_platoons_keep_every_output():
    core = _core(3)
    core.step(np.zeros((3, 3)))
    before = {k: getattr(core, k)[1].copy() for k in ("obs", "rewards", "spacing_error", "jerk", "collided")}
    core.step(np.ones((3, 3)), skip=np.array([False, True, False]))
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(core, k)[1], v, err_msg=k)
    assert not np.array_equal(core.obs[0], core.obs[1])


def test_collision_terminates_with_the_penalty_of_the_remaining_steps():
    core = _core(1, randomize=False)
    cfg = core.cfg
    for _ in range(3):
        core.step(np.zeros((1, 3)))
    # move follower 2 into the car ahead of it, then score the platoon again
    state = core.plant.sim.state
    shift = float(core.bumper_gap[0, 1]) - 0.5 * cfg.min_gap_m
    for s in (ck.S_X, ck.S_XWF, ck.S_XWR):  # the carbody and both axles: the whole car moves
        state[s, 0, 2] += shift
    core.step(np.zeros((1, 3)))
    assert core.collided[0, 1] and core.terminated[0] and not core.truncated[0]
    remaining = core.max_steps - core.steps[0]
    cost = sum(core.terms[k][0, 1] for k in core.terms)
    assert core.rewards[0, 1] == pytest.approx(-cost - cfg.collision_penalty - remaining * cfg.max_step_cost)
    assert not core.collided[0, 0]


def test_failed_platoon_reads_zero_and_truncates_without_collision():
    core = _core(2)
    core.step(np.zeros((2, 3)))
    core.plant.sim.state[:, 1, :] = np.nan  # platoon 1's state blows up
    core.step(np.zeros((2, 3)))
    assert core.plant.status[1] != 0
    assert core.truncated[1] and not core.terminated[1]
    assert np.all(core.rewards[1] == 0.0) and not core.collided[1].any()
    assert np.isfinite(core.obs[1]).all() and np.abs(core.obs[1]).max() <= core.cfg.obs_clip
    assert np.isfinite(core.rewards[0]).all() and core.plant.status[0] == 0


def test_collision_cost_penalty_charges_the_penalty_alone():
    """``collision_cost="penalty"``: the colliding follower gets its step's terms plus
    ``collision_penalty`` and nothing for the remaining steps; the episode still terminates."""
    core = _core(1, randomize=False, collision_cost="penalty", collision_penalty=250.0)
    cfg = core.cfg
    assert cfg.collision_step_cost == 0.0 and CarPlatoonConfig().collision_step_cost == cfg.max_step_cost
    for _ in range(3):
        core.step(np.zeros((1, 3)))
    state = core.plant.sim.state
    shift = float(core.bumper_gap[0, 1]) - 0.5 * cfg.min_gap_m
    for s in (ck.S_X, ck.S_XWF, ck.S_XWR):
        state[s, 0, 2] += shift
    core.step(np.zeros((1, 3)))
    assert core.collided[0, 1] and core.terminated[0] and not core.truncated[0]
    assert core.max_steps - core.steps[0] > 0  # steps were left, and none of them is charged
    cost = sum(core.terms[k][0, 1] for k in core.terms)
    assert core.rewards[0, 1] == pytest.approx(-cost - 250.0, rel=1e-12)
    assert core.rewards[0, 0] == pytest.approx(-sum(core.terms[k][0, 0] for k in core.terms), rel=1e-12)


def test_collision_cost_is_validated():
    from platoon_env._validation import ParameterError

    with pytest.raises(ParameterError, match=r"collision_cost = 'bounded'.*\('remaining', 'penalty'\)"):
        CarPlatoonConfig(collision_cost="bounded")
