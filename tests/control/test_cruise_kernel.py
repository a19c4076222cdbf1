"""The compiled cruise law against the NumPy code it replaced, and its composability.

``_law_oracle`` is the array implementation of ``cruise_law_step`` before it became a kernel
(kept here as the reference); the kernel must follow it to rounding over a whole run of
periods (state and demands), honour ``active``, keep a NaN in its platoon, and be callable
from another compiled function.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from numba import njit

from platoon_env.control.cruise import (
    CAR_DRIVE_MODES,
    TRAIN_DRIVE_MODES,
    LeaderCruiseBatch,
    LeaderCruiseControl,
    cruise_law_kernel,
    cruise_law_step,
    leader_cruise_kernel,
    reference_speed_mps,
)
from platoon_env.control.supervision import grade_force_n, sustainable_accel_mps2
from platoon_env.route import Route


def _law_oracle(state, m, v_ref, v, dt, ceiling, active=None):
    previous = np.where(np.isnan(state["v_command"]), v, state["v_command"])
    rise = np.minimum(0.8 * m.max_accel_mps2, np.sqrt(1.6 * m.max_jerk_mps3 * np.maximum(v_ref - previous, 0.0)))
    command = np.minimum(v_ref, previous + rise * dt)
    err = command - v
    derivative = (err - state["previous_error"]) / dt
    accel_ff = (command - previous) / dt
    wanted = accel_ff + m.kp_per_s * err + m.ki_per_s2 * state["integral"] + m.kd * derivative
    upper = np.minimum(m.max_accel_mps2, np.maximum(ceiling, -m.max_decel_mps2))
    limited = np.minimum(np.maximum(wanted, -m.max_decel_mps2), upper)
    step = m.max_jerk_mps3 * dt
    accel = np.minimum(np.maximum(limited, state["accel"] - step), state["accel"] + step)
    bound = m.integral_term_limit_mps2 / np.maximum(m.ki_per_s2, 1e-9)
    integral = np.where(accel == wanted, np.clip(state["integral"] + err * dt, -bound, bound), state["integral"])
    for key, value in (("v_command", command), ("previous_error", err), ("integral", integral), ("accel", accel)):
        np.copyto(state[key], value, where=True if active is None else active)
    return accel


def _state(b):
    return {
        "integral": np.zeros(b),
        "v_command": np.full(b, np.nan),
        "accel": np.zeros(b),
        "previous_error": np.zeros(b),
    }


def _modes(b, rng):
    picks = [list(CAR_DRIVE_MODES.values())[k % 3] for k in range(b)]
    picks[::4] = [TRAIN_DRIVE_MODES["fast"]] * len(picks[::4])
    rng.shuffle(picks)
    fields = picks[0].__dataclass_fields__
    return SimpleNamespace(**{f: np.array([getattr(m, f) for m in picks]) for f in fields if f != "name"})


@pytest.mark.parametrize("b", [1, 64])
def test_cruise_law_follows_the_numpy_implementation_over_a_run(b):
    rng = np.random.default_rng(b)
    mode = _modes(b, rng)
    got, want = _state(b), _state(b)
    v = rng.uniform(0.0, 15.0, b)
    integrated = limited = 0
    for k in range(400):
        if k % 50 == 0:
            v_ref = rng.uniform(5.0, 30.0, b)
        ceiling = rng.uniform(-0.5, 2.0, b)
        active = rng.random(b) > 0.1
        before = want["integral"].copy()
        a = cruise_law_step(got, mode, v_ref, v, 0.1, ceiling, active)
        a_ref = _law_oracle(want, mode, v_ref, v, 0.1, ceiling, active)
        np.testing.assert_allclose(a, a_ref, rtol=1e-12, atol=1e-12)
        integrated += np.count_nonzero(want["integral"] != before)
        limited += np.count_nonzero(np.abs(a_ref) >= 0.5)
        v = v + 0.1 * a_ref + rng.normal(0.0, 0.01, b)
    for key in want:
        np.testing.assert_allclose(got[key], want[key], rtol=1e-12, atol=1e-12, err_msg=key)
    # the run exercised the conditional integration and the limits (both branches)
    assert 0 < integrated < 400 * b and limited > 0


def test_scalar_leader_uses_the_kernel_through_its_state():
    c = LeaderCruiseControl(
        Route.uniform(3000.0, 20.0, grade=0.02), CAR_DRIVE_MODES["sport"], 2300.0, 5.0, lambda v: 200.0
    )
    want = _state(())
    for k in range(60):
        f = c.force_demand(100.0 + k, 10.0, 0.1, accel_ceiling_mps2=1.2)
        v_ref = c.reference_speed(100.0 + k, 10.0)
        a = _law_oracle(want, c.mode, v_ref, 10.0, 0.1, 1.2)
        assert c.accel == pytest.approx(float(a), rel=1e-12, abs=1e-12)
        assert f == pytest.approx(2300.0 * float(a) + 200.0 + float(grade_force_n(2300.0, 9.81, 0.02)), rel=1e-12)
    assert c.integral == pytest.approx(float(want["integral"]), rel=1e-12, abs=1e-14)


def test_inactive_leaders_keep_their_state_and_nan_stays_in_its_platoon():
    b = 4
    mode = _modes(b, np.random.default_rng(0))
    st = _state(b)
    v = np.array([5.0, np.nan, 5.0, 5.0])
    active = np.array([True, True, True, False])
    out = np.empty(b)
    args = [st[k] for k in ("integral", "v_command", "accel", "previous_error")]
    fields = (
        "max_accel_mps2",
        "max_decel_mps2",
        "max_jerk_mps3",
        "kp_per_s",
        "ki_per_s2",
        "kd",
        "integral_term_limit_mps2",
    )
    params = [getattr(mode, f) for f in fields]
    for _ in range(3):
        cruise_law_kernel(*args, *params, np.full(b, 20.0), v, 0.1, np.full(b, 1.0), active, out)
    assert np.isnan(st["v_command"][1]) and np.isnan(out[1])
    assert np.isfinite(out[[0, 2, 3]]).all() and np.isfinite(st["accel"][[0, 2]]).all()
    # the inactive leader's state is the reset one; its demand is still computed from it
    assert np.isnan(st["v_command"][3]) and st["accel"][3] == 0.0 and st["integral"][3] == 0.0
    assert out[3] > 0.0


ROUTE = Route(
    name="r",
    distance_m=[0, 1000, 3000],
    elevation_m=[0, 20, 0],
    speed_limit_start_m=[0, 1000, 1500],
    speed_limit_mps=[25.0, 10.0, 20.0],
)


def _batch(b):
    batch = LeaderCruiseBatch(ROUTE, b, 5.0)
    rng = np.random.default_rng(7)
    for k in range(b):
        mode = list(CAR_DRIVE_MODES.values())[k % 3]
        batch.reset_platoon(
            k, mode, equivalent_mass_kg=2300.0 + k, mass_kg=2200.0 + k, limit_scale=float(rng.uniform(0.8, 1.2))
        )
    return batch


def test_batch_force_demand_equals_the_numpy_feed_forward():
    b = 16
    batch = _batch(b)
    want = _state(b)
    rng = np.random.default_rng(1)
    front, v = rng.uniform(0.0, 2500.0, b), rng.uniform(0.0, 25.0, b)
    for _ in range(30):
        ceiling, resistance = rng.uniform(0.0, 2.0, b), rng.uniform(100.0, 400.0, b)
        active = rng.random(b) > 0.2
        f = batch.force_demand(
            front, v, 0.1, rear_m=front - 30.0, accel_ceiling_mps2=ceiling, resistance_n=resistance, active=active
        )
        v_ref = reference_speed_mps(ROUTE, batch.mode, front, v, front - 30.0, batch.limit_scale)
        a = _law_oracle(want, batch.mode, v_ref, v, 0.1, ceiling, active)
        grade = np.asarray(ROUTE.grade_at(front - 2.5))
        gravity = batch.mass_kg * 9.81 * grade / np.sqrt(1.0 + grade * grade)
        np.testing.assert_allclose(f, batch.equivalent_mass_kg * a + resistance + gravity, rtol=1e-12, atol=1e-9)
        front, v = front + 0.1 * v, np.maximum(v + 0.1 * a, 0.0)
    for key in want:
        np.testing.assert_allclose(batch.state[key], want[key], rtol=1e-12, atol=1e-12)
    f[:] = 0.0  # the returned forces are the caller's: the batch's own output is not aliased
    assert np.any(batch.kernel_outputs()[1] != 0.0)


def test_tiny_formulas_are_compiled_ufuncs_equal_to_their_definition():
    grade = np.linspace(-0.08, 0.08, 17)
    mass = np.linspace(1000.0, 60e3, 17)
    np.testing.assert_array_equal(grade_force_n(mass, 9.81, grade), mass * 9.81 * grade / np.sqrt(1.0 + grade * grade))
    assert grade_force_n(2200.0, 9.81, 0.0) == 0.0
    got = sustainable_accel_mps2(np.full(17, 7000.0), 300.0, grade_force_n(2200.0, 9.81, grade), 2300.0, 0.75)
    np.testing.assert_array_equal(got, (0.75 * 7000.0 - 300.0 - 2200.0 * 9.81 * grade / np.sqrt(1 + grade**2)) / 2300.0)


@njit(cache=False)
def _fused(args, v_ref, v, ceiling, active, grade, resistance, accel_out, force_out):
    leader_cruise_kernel(
        args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10], args[11],
        args[12], args[13], v_ref, v, 0.1, ceiling, active, grade, resistance, accel_out, force_out,
    )  # fmt: skip
    # the supervision's formulas inline too
    return sustainable_accel_mps2(
        7000.0, resistance[0], grade_force_n(args[12][0], args[13], grade[0]), args[11][0], 0.75
    )


def test_leader_cruise_kernel_composes_inside_another_compiled_function():
    b = 3
    batch = _batch(b)
    v, v_ref = np.array([5.0, 10.0, 0.0]), np.array([20.0, 8.0, 12.0])
    grade, resistance, ceiling = np.array([0.01, 0.0, -0.02]), np.full(b, 250.0), np.full(b, 1.0)
    active = np.ones(b, dtype=bool)
    accel, force = np.empty(b), np.empty(b)
    hold = _fused(batch.kernel_args(), v_ref, v, ceiling, active, grade, resistance, accel, force)
    want = _law_oracle(_state(b), batch.mode, v_ref, v, 0.1, ceiling)
    np.testing.assert_allclose(accel, want, rtol=1e-12)
    np.testing.assert_allclose(
        force, batch.equivalent_mass_kg * want + resistance + grade_force_n(batch.mass_kg, 9.81, grade)
    )
    eco = CAR_DRIVE_MODES["eco"]  # platoon 0's: the S-curve's rise is capped at 0.8 of its acceleration
    rise = min(0.8 * eco.max_accel_mps2, (1.6 * eco.max_jerk_mps3 * 15.0) ** 0.5)
    assert batch.state["v_command"][0] == pytest.approx(5.0 + 0.1 * rise, rel=1e-14)
    assert hold == pytest.approx((0.75 * 7000.0 - 250.0 - float(grade_force_n(2200.0, 9.81, 0.01))) / 2300.0)
