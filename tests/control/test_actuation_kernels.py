"""The compiled actuation kernels against the NumPy code they replaced, and their composability.

The oracles below are the array implementations of ``actuate_acceleration`` and
``car_actuation_batch`` before they became kernels (kept here as the reference): the kernels
must give their results to rounding, NaN where they gave NaN, leave inactive platoons'
outputs untouched and be callable from another compiled function (the fused env step).
"""

import numpy as np
import pytest
from numba import njit

from platoon_env.control.actuators import (
    actuate_acceleration,
    actuate_acceleration_kernel,
    actuation_kernel_args,
    car_actuation,
    car_actuation_arrays,
    car_actuation_batch,
    car_actuation_kernel,
)
from platoon_env.dynamics import CarParams


def _actuate_oracle(demand, prev, lag_state, max_accel, max_decel, period, max_jerk, lag_s):
    u = np.clip(np.asarray(demand, dtype=float), -max_decel, max_accel)
    if max_jerk is not None:
        step = max_jerk * period
        prev = np.asarray(prev, dtype=float)
        u = np.clip(u, prev - step, prev + step)
    if lag_s <= 0.0:
        return u, u, u.copy()
    y0 = np.asarray(lag_state, dtype=float)
    decay = np.exp(-period / lag_s)
    return u, u + (y0 - u) * (lag_s / period) * (1.0 - decay), u + (y0 - u) * decay


def _blend_oracle(f, v, r, fmax, pmax, fbmax, rgmax, rgpmax):
    f = np.asarray(f, dtype=float)
    v = np.maximum(np.abs(np.asarray(v, dtype=float)), 1e-3)
    shape = np.broadcast_shapes(f.shape, v.shape, np.shape(r), np.shape(fmax))
    f, v = np.broadcast_to(f, shape), np.broadcast_to(v, shape)
    traction = np.minimum(np.minimum(f, fmax), pmax / v)
    need = -f
    rgmax = np.asarray(rgmax, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        regen_cap = np.where(rgmax > 0, np.minimum(rgmax, rgpmax / v), 0.0)
    regen = np.minimum(need, regen_cap)
    friction = np.minimum(need - regen, fbmax)
    pos = f >= 0.0
    traction = np.where(pos, traction, 0.0)
    regen = np.where(pos, 0.0, regen)
    friction = np.where(pos, 0.0, friction)
    return np.where(pos, traction * r, -regen * r), friction * r, traction, regen, friction


@pytest.mark.parametrize("lag_s", [0.0, 0.35])
@pytest.mark.parametrize("jerk", [None, 2.0])
@pytest.mark.parametrize("shape", [(1, 5), (64, 5), (7,)])
def test_actuate_acceleration_equals_the_numpy_implementation(shape, jerk, lag_s):
    rng = np.random.default_rng(3)
    demand = rng.uniform(-6.0, 4.0, shape)
    prev = rng.uniform(-3.0, 1.5, shape)
    state = rng.uniform(-3.0, 1.5, shape)
    # per-platoon limits as the envs give them during an emergency brake: (B, 1) broadcast
    decel = np.where(rng.random(shape[:1] + (1,) * (len(shape) - 1)) < 0.3, np.inf, 3.0)
    got = actuate_acceleration(
        demand, prev, state, max_accel_mps2=1.5, max_decel_mps2=decel, period_s=0.1, max_jerk_mps3=jerk, lag_s=lag_s
    )
    want = _actuate_oracle(demand, prev, state, 1.5, decel, 0.1, jerk, lag_s)
    for g, w in zip(got, want, strict=True):
        assert g.shape == w.shape
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-15)


def _kernel_outputs(b, n, fill=-7.0):
    return np.full((3, b, n), fill)


def test_actuation_kernel_emergency_masks_and_nonfinite_inputs_stay_in_their_platoon():
    b, n = 4, 3
    demand = np.array([[-9.0, 2.0, 0.5]] * b)
    demand[2, 1] = np.nan
    prev = np.zeros((b, n))
    state = np.zeros((b, n))
    limits = np.full(b, 1.5), np.full(b, 3.0), np.full(b, 2.0)
    emergency = np.array([False, True, False, False])
    active = np.array([True, True, True, False])
    out = _kernel_outputs(b, n)
    actuate_acceleration_kernel(demand, prev, state, *limits, emergency, active, 0.1, 0.0, out[0], out[1], out[2])
    # normal platoon: decel and jerk limits (0.2 m/s^2 per 0.1 s); emergency: the full demand, no jerk limit
    np.testing.assert_allclose(out[0, 0], [-0.2, 0.2, 0.2])
    np.testing.assert_allclose(out[0, 1], [-9.0, 1.5, 0.5])
    # a NaN demand stays NaN (the plant zeroes it and the kernel flags the platoon), its neighbours are unaffected
    assert np.isnan(out[0, 2, 1]) and np.isfinite(out[0, 2, [0, 2]]).all()
    np.testing.assert_array_equal(out[0, 2, [0, 2]], out[0, 0, [0, 2]])
    np.testing.assert_array_equal(out[:, 3], -7.0)  # inactive: untouched
    np.testing.assert_array_equal(out[1], out[0])  # no lag: the command is delivered


def test_actuation_kernel_updates_in_place_like_the_returned_arrays():
    rng = np.random.default_rng(5)
    b, n = 8, 4
    demand = rng.uniform(-4, 3, (b, n))
    cmd0, lag0 = rng.uniform(-1, 1, (b, n)), rng.uniform(-1, 1, (b, n))
    flags = np.zeros(b, dtype=bool), np.ones(b, dtype=bool)
    limits = np.full(b, 1.5), np.full(b, 3.0), np.full(b, 2.0)
    mean = np.empty((b, n))
    cmd, lag = cmd0.copy(), lag0.copy()
    actuate_acceleration_kernel(demand, cmd, lag, *limits, *flags, 0.1, 0.4, cmd, mean, lag)
    want = _actuate_oracle(demand, cmd0, lag0, 1.5, 3.0, 0.1, 2.0, 0.4)
    for g, w in zip((cmd, mean, lag), want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-15)


def _ev():
    return CarParams(max_regen_brake_force_n=6000.0, max_regen_brake_power_w=60e3)


@pytest.mark.parametrize("params", [CarParams(), _ev()], ids=["friction only", "with regen"])
@pytest.mark.parametrize("shape", [(1, 6), (64, 6), (5,)])
def test_car_actuation_equals_the_numpy_implementation(params, shape):
    rng = np.random.default_rng(11)
    force = rng.uniform(-30e3, 12e3, shape)
    speed = rng.uniform(-1.0, 45.0, shape)
    speed.flat[0] = 0.0  # the power limits' speed floor
    force.flat[-1] = 0.0
    got = car_actuation_arrays(params, force, speed)
    want = _blend_oracle(force, speed, *actuation_kernel_args(params))
    for g, w in zip(got, want, strict=True):
        assert g.shape == shape
        np.testing.assert_allclose(g, w, rtol=1e-14, atol=0.0)
    # the broadcasting front end with per-car envelopes (every argument an array)
    fmax = rng.uniform(5e3, 9e3, shape)
    got = car_actuation_batch(
        force,
        speed,
        wheel_radius_m=0.3,
        max_drive_force_n=fmax,
        max_drive_power_w=100e3,
        max_friction_brake_force_n=18e3,
        max_regen_brake_force_n=params.max_regen_brake_force_n,
        max_regen_brake_power_w=params.max_regen_brake_power_w,
    )
    want = _blend_oracle(
        force, speed, 0.3, fmax, 100e3, 18e3, params.max_regen_brake_force_n, params.max_regen_brake_power_w
    )
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-14, atol=0.0)


def test_car_actuation_kernel_masks_and_keeps_nan_in_its_platoon():
    p = _ev()
    force = np.array([[5e3, -8e3], [np.nan, -8e3], [5e3, -8e3]])
    speed = np.array([[10.0, 10.0], [10.0, 10.0], [10.0, 10.0]])
    out = np.full((5, 3, 2), -1.0)
    car_actuation_kernel(force, speed, np.array([True, True, False]), *actuation_kernel_args(p), *out)
    assert np.isnan(out[:, 1, 0]).any() and np.isfinite(out[:, 1, 1]).all()
    np.testing.assert_array_equal(out[:, 1, 1], out[:, 0, 1])
    np.testing.assert_array_equal(out[:, 2], -1.0)
    scalar = car_actuation(p, -8e3, 10.0)
    assert (scalar.regen_brake_n, scalar.friction_brake_n) == (out[3, 0, 1], out[4, 0, 1]) == (6000.0, 2000.0)


@njit(cache=False)
def _fused_step(demand, cmd, lag, limits_a, limits_d, limits_j, emergency, active, speed, car, outs, blend):
    # what the env's fused step does: actuation, then the feed-forward force (here: m a), then blending
    actuate_acceleration_kernel(
        demand, cmd, lag, limits_a, limits_d, limits_j, emergency, active, 0.1, 0.2, cmd, outs[0], lag
    )
    force = 1500.0 * outs[0]
    car_actuation_kernel(
        force,
        speed,
        active,
        car[0],
        car[1],
        car[2],
        car[3],
        car[4],
        car[5],
        blend[0],
        blend[1],
        blend[2],
        blend[3],
        blend[4],
    )


def test_kernels_compose_inside_another_compiled_function():
    b, n = 3, 4
    rng = np.random.default_rng(2)
    demand, speed = rng.uniform(-5, 3, (b, n)), rng.uniform(0, 30, (b, n))
    cmd, lag = np.zeros((b, n)), np.zeros((b, n))
    outs, blend = np.zeros((1, b, n)), np.zeros((5, b, n))
    limits = np.full(b, 1.5), np.full(b, 3.0), np.full(b, 2.0)
    flags = np.zeros(b, dtype=bool), np.ones(b, dtype=bool)
    car = np.array(actuation_kernel_args(_ev()))
    _fused_step(demand, cmd, lag, *limits, *flags, speed, car, outs, blend)
    c, mean, state = _actuate_oracle(demand, 0.0, 0.0, 1.5, 3.0, 0.1, 2.0, 0.2)
    np.testing.assert_allclose(outs[0], mean, rtol=1e-13)
    np.testing.assert_allclose(cmd, c, rtol=1e-13)
    np.testing.assert_allclose(lag, state, rtol=1e-13)
    for g, w in zip(blend, _blend_oracle(1500.0 * mean, speed, *car), strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-14)
