"""Follower actuation: limits, jerk limit and the first-order powertrain/brake lag.

The lag is checked against the analytic step response of ``tau dy/dt = u - y`` (the function
alone) and on the multibody car (the delivered acceleration measured on the vehicle).
"""

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.control.actuators import actuate_acceleration


def _run(demands, lag_s, period_s=0.1, jerk=None, limits=(1.5, 3.0)):
    cmd = np.zeros(np.shape(demands[0]))
    state = np.zeros_like(cmd)
    means, ends, cmds = [], [], []
    for d in demands:
        cmd, mean, state = actuate_acceleration(
            d,
            cmd,
            state,
            max_accel_mps2=limits[0],
            max_decel_mps2=limits[1],
            period_s=period_s,
            max_jerk_mps3=jerk,
            lag_s=lag_s,
        )
        means.append(mean)
        ends.append(state)
        cmds.append(cmd)
    return np.array(cmds), np.array(means), np.array(ends)


@pytest.mark.parametrize("tau", [0.1, 0.5, 1.3])
def test_step_response_follows_the_analytic_first_order_lag(tau):
    T, u, n = 0.1, 1.2, 60
    _, means, ends = _run([np.array([u])] * n, tau, T)
    t_end = T * np.arange(1, n + 1)
    np.testing.assert_allclose(ends[:, 0], u * (1.0 - np.exp(-t_end / tau)), rtol=1e-12, atol=1e-14)
    # the delivered mean over each period integrates to the continuous response's speed:
    # v(t) = u (t - tau (1 - exp(-t / tau)))
    v = np.cumsum(means[:, 0]) * T
    np.testing.assert_allclose(v, u * (t_end - tau * (1.0 - np.exp(-t_end / tau))), rtol=1e-12, atol=1e-14)
    # the time constant: 63.2 % of the step is reached at t = tau
    k = int(np.argmax(ends[:, 0] >= u * (1.0 - np.exp(-1.0)) - 1e-12))
    assert t_end[k] - T < tau <= t_end[k] + 1e-12


def test_zero_lag_delivers_the_limited_command_and_the_jerk_limit_bounds_its_rate():
    d = [np.array([5.0, -9.0, 0.3])] + [np.array([-5.0, 9.0, 0.3])] * 3
    cmds, means, _ = _run(d, 0.0)
    np.testing.assert_array_equal(cmds[0], [1.5, -3.0, 0.3])  # clipped to the drive mode's limits
    np.testing.assert_array_equal(means, cmds)
    cmds, means, _ = _run(d, 0.0, jerk=2.0)
    assert np.all(np.abs(np.diff(np.vstack([np.zeros(3), cmds]), axis=0)) <= 2.0 * 0.1 + 1e-12)
    np.testing.assert_allclose(cmds[:, 0], [0.2, 0.0, -0.2, -0.4])
    # the lag acts on the jerk-limited command
    cmds_l, means_l, _ = _run(d, 0.4, jerk=2.0)
    np.testing.assert_array_equal(cmds_l, cmds)
    _, means_direct, _ = _run(list(cmds), 0.4)
    np.testing.assert_array_equal(means_l, means_direct)
    assert not np.allclose(means_l, cmds)


def test_bad_lag_is_a_parameter_error_naming_the_field():
    from platoon_env import car_platoon_v0
    from platoon_env.simulate import simulate_car_platoon

    with pytest.raises(ParameterError, match=r"actuator_lag_s = -0.1 s is outside the allowed range \[0, 5\]"):
        car_platoon_v0.parallel_env(actuator_lag_s=-0.1)
    with pytest.raises(ParameterError, match="simulate_car_platoon.actuator_lag_s"):
        simulate_car_platoon(None, actuator_lag_s=7.0, duration_s=0.1, progress=False)


@pytest.mark.parametrize("tau", [0.3, 0.8])
def test_car_in_the_env_accelerates_with_the_configured_time_constant(tau):
    """A follower commanded a constant acceleration from cruise: its centre of mass's measured
    period-mean acceleration is fitted with the first-order response; the fitted time constant
    must be the configured one (the tyres' own relaxation adds a little lag)."""
    from platoon_env import car_platoon_v0

    env = car_platoon_v0.parallel_env(
        n_followers=1, randomize=False, irregularity=None, episode_length_s=4.0, actuator_lag_s=tau
    )
    env.reset(seed=0)
    u = 0.5  # action: 0.5 x 1.5 m/s^2
    acc = []
    while env.agents:
        _, _, _, _, infos = env.step({"follower_1": np.array([u], dtype=np.float32)})
        acc.append(infos["follower_1"]["accel_mps2"])
    acc = np.array(acc)
    a_ss = u * env.core.max_accel
    T = env.config.control_period_s
    t0 = T * np.arange(acc.size)
    taus = np.linspace(0.05, 2.0, 391)
    # period-mean of a_ss (1 - exp(-t / tau)) over [t0, t0 + T]
    model = a_ss * (
        1.0 - (taus[:, None] / T) * np.exp(-t0[None, :] / taus[:, None]) * (1.0 - np.exp(-T / taus[:, None]))
    )
    best = taus[int(np.argmin(((model - acc[None, :]) ** 2).sum(axis=1)))]
    assert abs(best - tau) <= 0.1 * tau + 0.02, (best, tau)
    assert abs(acc[-5:].mean() - a_ss) < 0.05 * a_ss
