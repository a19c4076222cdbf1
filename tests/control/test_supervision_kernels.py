"""The compiled speed supervision and reference speed (platoon_env.route.kernels) against the
NumPy implementation they replaced, bit for bit; masks, non-finite rows, calls from other kernels."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from numba import njit

from platoon_env.control.cruise import CAR_DRIVE_MODES, TRAIN_DRIVE_MODES, LeaderCruiseBatch, reference_speed_mps
from platoon_env.control.supervision import SpeedSupervision, overspeed_mps, permitted_speed_mps
from platoon_env.route import Route, default_metro_line, default_road
from platoon_env.route import kernels as rk

LOOKAHEAD = 6


# ------------------------------------------------------ the NumPy implementation (the oracle)
def numpy_speed_limit_over(route, rear, front):
    t = route.kernel_tables()

    def index(x):
        return np.maximum(np.searchsorted(t.limit_start_m, x, side="right") - 1, 0)

    rear, front = np.asarray(rear, dtype=float), np.asarray(front, dtype=float)
    lo, hi = index(np.minimum(rear, front)), index(np.maximum(rear, front))
    j = np.minimum(np.frexp(np.maximum(hi - lo + 1, 1))[1] - 1, t.limit_min_table.shape[0] - 1)
    return np.minimum(t.limit_min_table[j, lo], t.limit_min_table[j, hi - (1 << j) + 1])


def numpy_permitted_speed(route, rear_m, front_m, decel_mps2, limit_scale=1.0, margin_mps=0.0, view_ahead_m=0.0):
    front = np.asarray(front_m, dtype=float)
    scale = np.asarray(limit_scale, dtype=float)
    margin = np.asarray(margin_mps, dtype=float)
    v = np.asarray(numpy_speed_limit_over(route, rear_m, front), dtype=float) * scale - margin
    front = np.broadcast_to(front, v.shape)
    view = front + view_ahead_m
    starts, limits = route.speed_limit_start_m, route.speed_limit_mps
    nxt = np.searchsorted(starts, front, side="right")
    j = nxt[..., None] + np.arange(LOOKAHEAD)
    ahead = j < starts.size
    jj = np.minimum(j, starts.size - 1)
    dist = np.where(ahead, np.maximum(starts[jj] - view[..., None], 0.0), np.inf)
    target = np.maximum(limits[jj] * scale[..., None] - margin[..., None], 0.0)
    curve = np.sqrt(target * target + 2.0 * np.asarray(decel_mps2, dtype=float)[..., None] * dist)
    return np.maximum(np.minimum(v, curve.min(axis=-1)), 0.0)


def numpy_accel_cap(sup, route, rear_m, front_m, v_mps, limit_scale=1.0):
    permitted = numpy_permitted_speed(route, rear_m, front_m, sup.decel_mps2, limit_scale)
    return sup.gain_per_s * (permitted + sup.allowance_mps - np.asarray(v_mps, dtype=float))


def numpy_overspeed(route, rear_m, front_m, v_mps, limit_scale=1.0):
    limit = numpy_speed_limit_over(route, rear_m, front_m) * np.asarray(limit_scale, dtype=float)
    return np.asarray(v_mps, dtype=float) - limit


def numpy_reference_speed(route, mode, front_m, v_mps, rear_m, limit_scale=1.0):
    return numpy_permitted_speed(
        route,
        rear_m,
        front_m,
        mode.planning_fraction * mode.max_decel_mps2,
        limit_scale,
        mode.margin_mps,
        np.maximum(v_mps, 0.0) * mode.preview_s,
    )


# ---------------------------------------------------------------------------- test cases
def random_route(rng: np.random.Generator) -> Route:
    """Up to 25 speed-limit segments, some shorter than a braking distance (so that several
    curves of the lookahead compete), on a 1-10 km route."""
    length = float(rng.uniform(1000.0, 10000.0))
    n_seg = int(rng.integers(1, 26))
    starts = np.concatenate([[0.0], np.sort(rng.uniform(1.0, length - 1.0, n_seg - 1))])
    limits = rng.choice(np.arange(4.0, 42.0, 2.0), n_seg)
    for i in range(1, n_seg):
        if limits[i] == limits[i - 1]:
            limits[i] = limits[i - 1] + 1.0
    return Route("random", [0.0, 0.5 * length, length], [0.0, 10.0, 0.0], starts, limits)


ROUTES = [random_route(np.random.default_rng(seed)) for seed in range(12)] + [default_road(), default_metro_line()]


def platoons(rng, route, b, v):
    """(B, V) vehicle extents along the route (some on segment starts, a few past the ends),
    speeds and per-platoon limit scales."""
    front = rng.uniform(-50.0, route.length_m + 50.0, (b, v))
    pick = rng.random((b, v)) < 0.2
    front[pick] = rng.choice(route.speed_limit_start_m, int(pick.sum()))
    rear = front - rng.choice([4.5, 20.0, 120.0], (b, v))
    speed = rng.uniform(-1.0, 45.0, (b, v))
    scale = rng.uniform(0.7, 1.2, (b, 1))
    return rear, front, speed, scale


@pytest.mark.parametrize("route", ROUTES)
def test_supervision_equals_the_numpy_implementation(route):
    rng = np.random.default_rng(2)
    rear, front, v, scale = platoons(rng, route, 16, 7)
    sup = SpeedSupervision(decel_mps2=float(rng.uniform(0.5, 3.0)), gain_per_s=1.5, allowance_mps=0.25)
    np.testing.assert_array_equal(
        sup.accel_cap_mps2(route, rear, front, v, scale), numpy_accel_cap(sup, route, rear, front, v, scale)
    )
    np.testing.assert_array_equal(
        sup.permitted_speed_mps(route, rear, front, scale),
        numpy_permitted_speed(route, rear, front, sup.decel_mps2, scale),
    )
    np.testing.assert_array_equal(
        overspeed_mps(route, rear, front, v, scale), numpy_overspeed(route, rear, front, v, scale)
    )
    # per-platoon deceleration, margin and view ahead (the leader's use) broadcast as (B, 1)
    decel, margin, view = rng.uniform(0.3, 2.0, (16, 1)), rng.uniform(0.0, 1.0, (16, 1)), rng.uniform(0, 80, (16, 1))
    np.testing.assert_array_equal(
        permitted_speed_mps(route, rear, front, decel, scale, margin_mps=margin, view_ahead_m=view),
        numpy_permitted_speed(route, rear, front, decel, scale, margin, view),
    )


@pytest.mark.parametrize("route", ROUTES)
def test_reference_speed_equals_the_numpy_implementation(route):
    rng = np.random.default_rng(4)
    b = 24
    modes = [*CAR_DRIVE_MODES.values(), *TRAIN_DRIVE_MODES.values()]
    batch = LeaderCruiseBatch(route, b, 5.0)
    for i in range(b):
        batch.reset_platoon(i, modes[i % len(modes)], equivalent_mass_kg=1.0, mass_kg=1.0, limit_scale=1.0)
    front = rng.uniform(-20.0, route.length_m + 20.0, b)
    v = rng.uniform(-0.5, 40.0, b)
    rear = front - rng.uniform(0.0, 150.0, b)
    scale = rng.uniform(0.7, 1.2, b)
    got = reference_speed_mps(route, batch.mode, front, v, rear, scale)
    np.testing.assert_array_equal(got, numpy_reference_speed(route, batch.mode, front, v, rear, scale))
    # one leader with a DriveMode of floats, as LeaderCruiseControl calls it
    mode = CAR_DRIVE_MODES["sport"]
    one = reference_speed_mps(route, mode, float(front[0]), float(v[0]), float(rear[0]))
    assert isinstance(one, float)
    assert one == numpy_reference_speed(route, mode, front[0], v[0], rear[0])


@pytest.mark.parametrize("route", ROUTES[:6])
def test_scalar_calls_equal_the_numpy_implementation_and_return_floats(route):
    # floats go straight to the scalar compiled functions, not through the (B, V) kernels
    rng = np.random.default_rng(8)
    rear, front, v, scale = platoons(rng, route, 40, 1)
    sup = SpeedSupervision(decel_mps2=1.3, gain_per_s=1.2, allowance_mps=0.3)
    mode = CAR_DRIVE_MODES["eco"]
    for r, f, s, k in zip(
        rear[:, 0].tolist(), front[:, 0].tolist(), v[:, 0].tolist(), scale[:, 0].tolist(), strict=True
    ):
        for got, want in (
            (sup.accel_cap_mps2(route, r, f, s, k), numpy_accel_cap(sup, route, r, f, s, k)),
            (sup.permitted_speed_mps(route, r, f, k), numpy_permitted_speed(route, r, f, sup.decel_mps2, k)),
            (overspeed_mps(route, r, f, s, k), numpy_overspeed(route, r, f, s, k)),
            (
                permitted_speed_mps(route, r, f, 0.8, k, margin_mps=0.4, view_ahead_m=30.0),
                numpy_permitted_speed(route, r, f, 0.8, k, 0.4, 30.0),
            ),
            (reference_speed_mps(route, mode, f, s, r, k), numpy_reference_speed(route, mode, f, s, r, k)),
        ):
            assert isinstance(got, float)
            assert got == want
    assert sup.accel_cap_mps2(route, [10.0], [15.0], [12.0]).shape == (1,)
    assert isinstance(sup.accel_cap_mps2(route, np.float64(10.0), 15, 12.0), float)  # 0-d: the array path


# ---------------------------------------------------------------------- the (B, V) kernels
def _run_kernels(route, sup, rear, front, v, scale, mode, active):
    """The supervision kernels on (B, V) inputs and the reference speed on the leaders (column 0),
    outputs prefilled with a sentinel."""
    tables = route.kernel_tables()
    cap, over, permitted = (np.full(rear.shape, -7.0) for _ in range(3))
    ref = np.full(rear.shape[0], -7.0)
    rk.accel_cap_kernel(*tables, *sup.kernel_args(), scale, rear, front, v, active, cap)
    rk.overspeed_kernel(*tables, scale, rear, front, v, active, over)
    b = rear.shape[0]
    decel, zero = np.full(b, sup.decel_mps2), np.zeros(b)
    rk.permitted_speed_kernel(*tables, decel, zero, zero, scale, rear, front, active, permitted)
    mode_args = (mode.planning_fraction, mode.max_decel_mps2, mode.margin_mps, mode.preview_s)
    leaders = (np.ascontiguousarray(a[:, 0]) for a in (front, v, rear))
    rk.reference_speed_kernel(*tables, *mode_args, scale, *leaders, active, ref)
    return cap, over, permitted, ref


def _modes(b):
    modes = [*CAR_DRIVE_MODES.values(), *TRAIN_DRIVE_MODES.values()]
    fields = ("planning_fraction", "max_decel_mps2", "margin_mps", "preview_s")
    return SimpleNamespace(**{f: np.array([getattr(modes[i % len(modes)], f) for i in range(b)]) for f in fields})


def test_kernels_leave_inactive_platoons_untouched_and_keep_a_nan_platoon_to_itself():
    route = ROUTES[6]
    rng = np.random.default_rng(9)
    b, nv = 6, 4
    rear, front, v, scale = platoons(rng, route, b, nv)
    scale = np.ascontiguousarray(scale[:, 0])
    front[2, :] = np.nan  # platoon 2 blew up: positions and speeds
    v[2, :] = np.nan
    v[3, 1] = np.inf
    front[5, 0], v[5, 0] = 10.0, np.nan  # a leader with a NaN speed before the limit changes
    active = np.array([True, False, True, True, False, True])
    sup = SpeedSupervision(decel_mps2=1.2)
    mode = _modes(b)
    cap, over, permitted, ref = _run_kernels(route, sup, rear, front, v, scale, mode, active)
    for out in (cap, over, permitted, ref):
        np.testing.assert_array_equal(out[~active], -7.0)
    s = scale[:, None]
    a = active
    np.testing.assert_array_equal(cap[a], numpy_accel_cap(sup, route, rear, front, v, s)[a])
    np.testing.assert_array_equal(over[a], numpy_overspeed(route, rear, front, v, s)[a])
    np.testing.assert_array_equal(permitted[a], numpy_permitted_speed(route, rear, front, sup.decel_mps2, s)[a])
    want_ref = numpy_reference_speed(route, mode, front[:, 0], v[:, 0], rear[:, 0], scale)
    np.testing.assert_array_equal(ref[a], want_ref[a])
    # a NaN front lies past every limit change (NumPy's sort order): the last limit binds, and
    # the NaN speed makes the cap NaN; the NaNs stay in platoon 2
    assert np.isnan(cap[2]).all() and np.isnan(over[2]).all()
    # a NaN speed puts the leader's preview point at NaN: its braking curves, hence its
    # reference speed, are NaN; the followers of its platoon and the other platoons are not
    assert np.isnan(ref[5]) and np.isfinite(cap[5, 1:]).all()
    assert np.isfinite(cap[0]).all() and np.isfinite(over[0]).all() and np.isfinite(ref[[0, 3]]).all()
    assert np.isfinite(cap[3, [0, 2, 3]]).all() and cap[3, 1] == -np.inf


@njit
def _fused_step(tables, sup_args, scale, rear, front, v, mode_args, active, cap, over, ref):
    # a compiled caller, as the env's fused control step will be
    t0, t1, t2, t3, t4, t5 = tables
    decel, gain, allowance = sup_args
    planning_fraction, max_decel, margin, preview = mode_args
    rk.accel_cap_kernel(t0, t1, t2, t3, t4, t5, decel, gain, allowance, scale, rear, front, v, active, cap)
    rk.overspeed_kernel(t0, t1, t2, t3, t4, t5, scale, rear, front, v, active, over)
    leader_front, leader_v, leader_rear = front[:, 0].copy(), v[:, 0].copy(), rear[:, -1].copy()
    rk.reference_speed_kernel(
        t0, t1, t2, t3, t4, t5, planning_fraction, max_decel, margin, preview, scale,
        leader_front, leader_v, leader_rear, active, ref,
    )  # fmt: skip


def test_kernels_are_callable_from_another_compiled_function():
    route = ROUTES[3]
    rng = np.random.default_rng(13)
    b = 5
    rear, front, v, scale = platoons(rng, route, b, 3)
    scale = np.ascontiguousarray(scale[:, 0])
    sup = SpeedSupervision(decel_mps2=0.9)
    mode = _modes(b)
    active = np.array([True, True, False, True, True])
    cap, over, ref = np.full(rear.shape, -7.0), np.full(rear.shape, -7.0), np.full(b, -7.0)
    mode_args = (mode.planning_fraction, mode.max_decel_mps2, mode.margin_mps, mode.preview_s)
    tables = tuple(route.kernel_tables())
    _fused_step(tables, sup.kernel_args(), scale, rear, front, v, mode_args, active, cap, over, ref)
    s = scale[:, None]
    np.testing.assert_array_equal(cap[active], numpy_accel_cap(sup, route, rear, front, v, s)[active])
    np.testing.assert_array_equal(over[active], numpy_overspeed(route, rear, front, v, s)[active])
    want = numpy_reference_speed(route, mode, front[:, 0], v[:, 0], rear[:, -1], scale)
    np.testing.assert_array_equal(ref[active], want[active])
    assert cap[2, 0] == -7.0 and ref[2] == -7.0


def test_kernel_args_are_the_supervision_parameters():
    sup = SpeedSupervision.for_mode(TRAIN_DRIVE_MODES["fast"])
    assert sup.kernel_args() == (0.75 * 1.0, 2.0, 0.2)
    assert all(isinstance(x, float) for x in sup.kernel_args())
