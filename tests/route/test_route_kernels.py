"""The compiled route queries (platoon_env.route.kernels) against the NumPy implementation they
replaced, bit for bit, on random routes; masks, non-finite inputs and calls from other kernels."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from platoon_env.route import Route, default_metro_line, default_road
from platoon_env.route import kernels as rk


# ------------------------------------------------------ the NumPy implementation (the oracle)
def _segment_index(starts, x):
    return np.maximum(np.searchsorted(starts, x, side="right") - 1, 0)


def _range_query(table, lo, hi, op):
    lo, hi = np.asarray(lo), np.asarray(hi)
    span = np.maximum(hi - lo + 1, 1)
    j = np.minimum(np.frexp(span)[1] - 1, table.shape[0] - 1)
    return op(table[j, lo], table[j, hi - (1 << j) + 1])


def numpy_grade_at(route, x):
    t = route.kernel_tables()
    return np.interp(x, t.station_m, t.station_grade)


def numpy_speed_limit_at(route, x):
    return route.speed_limit_mps[_segment_index(route.speed_limit_start_m, np.asarray(x, dtype=float))]


def numpy_speed_limit_over(route, rear, front):
    t = route.kernel_tables()
    rear, front = np.asarray(rear, dtype=float), np.asarray(front, dtype=float)
    lo = _segment_index(t.limit_start_m, np.minimum(rear, front))
    hi = _segment_index(t.limit_start_m, np.maximum(rear, front))
    return _range_query(t.limit_min_table, lo, hi, np.minimum)


def numpy_max_grade_over(route, a, b):
    t = route.kernel_tables()
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    lo_x, hi_x = np.minimum(a, b), np.maximum(a, b)
    ends = np.maximum(numpy_grade_at(route, lo_x), numpy_grade_at(route, hi_x))
    d = t.station_m
    lo = np.searchsorted(d, lo_x, side="right")
    hi = np.searchsorted(d, hi_x, side="left") - 1
    inside = lo <= hi
    top = _range_query(t.grade_max_table, np.where(inside, lo, 0), np.where(inside, hi, 0), np.maximum)
    return np.where(inside, np.maximum(ends, top), ends)


def numpy_next_limit_change(route, x):
    x = np.asarray(x, dtype=float)
    starts, limits = route.speed_limit_start_m, route.speed_limit_mps
    nxt = np.searchsorted(starts, x, side="right")
    ahead = nxt < starts.size
    safe = np.minimum(nxt, starts.size - 1)
    current = limits[np.maximum(nxt - 1, 0)]
    return np.where(ahead, starts[safe], np.inf), np.where(ahead, limits[safe], current)


def numpy_curvature_at(route, x):
    return route.curvature_1pm[_segment_index(route.curvature_start_m, np.asarray(x, dtype=float))]


# ------------------------------------------------------------------------ random routes
def random_route(rng: np.random.Generator) -> Route:
    """Uneven stations (2 to 60), hills, 1 to 20 speed-limit segments, a few curves."""
    n_st = int(rng.integers(2, 61))
    distance = np.concatenate([[0.0], np.cumsum(rng.uniform(1.0, 400.0, n_st - 1))])
    length = distance[-1]
    elevation = np.cumsum(rng.normal(0.0, 3.0, n_st))
    n_seg = int(rng.integers(1, min(20, int(length)) + 1))
    starts = np.concatenate([[0.0], np.sort(rng.choice(np.arange(1, int(length)), n_seg - 1, replace=False))])
    limits = rng.choice(np.arange(5.0, 40.0, 2.5), n_seg)
    for i in range(1, n_seg):  # consecutive segments must differ
        if limits[i] == limits[i - 1]:
            limits[i] = limits[i - 1] + 1.25
    c_starts = np.array([0.0, 0.4 * length])
    return Route("random", distance, elevation, starts, limits, c_starts, rng.uniform(-0.01, 0.01, 2))


def queries(rng: np.random.Generator, route: Route, shape) -> np.ndarray:
    """Positions in and around the route, a quarter of them exactly on stations, segment starts
    or the route's ends (where a search's side matters)."""
    length = route.length_m
    x = rng.uniform(-0.1 * length, 1.1 * length, shape)
    special = np.concatenate([route.distance_m, route.speed_limit_start_m, [0.0, -0.0, length]])
    pick = rng.random(shape) < 0.25
    x[pick] = rng.choice(special, int(pick.sum()))
    return x


ROUTES = [random_route(np.random.default_rng(seed)) for seed in range(25)]


@pytest.mark.parametrize(
    "route", ROUTES[:12] + [Route.uniform(500.0, 20.0, grade=0.02), default_road(), default_metro_line()]
)
def test_point_queries_equal_the_numpy_implementation(route):
    rng = np.random.default_rng(7)
    x = queries(rng, route, (9, 31))
    np.testing.assert_array_equal(route.grade_at(x), numpy_grade_at(route, x))
    np.testing.assert_array_equal(route.speed_limit_at(x), numpy_speed_limit_at(route, x))
    np.testing.assert_array_equal(route.curvature_at(x), numpy_curvature_at(route, x))
    start, limit = route.next_limit_change(x)
    want_start, want_limit = numpy_next_limit_change(route, x)
    np.testing.assert_array_equal(start, want_start)
    np.testing.assert_array_equal(limit, want_limit)


@pytest.mark.parametrize("route", ROUTES + [default_road(), default_metro_line()])
def test_range_queries_equal_the_numpy_implementation(route):
    rng = np.random.default_rng(11)
    a = queries(rng, route, (6, 40))
    # short stretches (a vehicle), long ones (a platoon, the whole route) and reversed ones
    b = a + rng.choice([-30.0, 5.0, 60.0, 800.0, 1e5], a.shape) * rng.random(a.shape)
    b[:, :5] = queries(rng, route, (6, 5))  # ends exactly on stations or segment starts
    np.testing.assert_array_equal(route.speed_limit_over(a, b), numpy_speed_limit_over(route, a, b))
    np.testing.assert_array_equal(route.max_grade_over(a, b), numpy_max_grade_over(route, a, b))


@pytest.mark.parametrize("route", ROUTES[:6])
def test_scalar_queries_equal_the_numpy_implementation(route):
    # a float goes straight to the scalar compiled function, not through the (B, V) kernels
    rng = np.random.default_rng(17)
    xs = queries(rng, route, 60)
    ys = xs + rng.uniform(-100.0, 400.0, 60)
    for x, y in zip([*xs, np.nan, np.inf, -np.inf], [*ys, 1.0, 2.0, np.nan], strict=True):
        x, y = float(x), float(y)
        for got, want in (
            (route.grade_at(x), numpy_grade_at(route, x)),
            (route.speed_limit_at(x), numpy_speed_limit_at(route, x)),
            (route.curvature_at(x), numpy_curvature_at(route, x)),
            (route.speed_limit_over(x, y), numpy_speed_limit_over(route, x, y)),
            (route.max_grade_over(x, y), numpy_max_grade_over(route, x, y)),
            (route.next_limit_change(x)[0], numpy_next_limit_change(route, x)[0]),
            (route.next_limit_change(x)[1], numpy_next_limit_change(route, x)[1]),
        ):
            assert isinstance(got, float)
            np.testing.assert_array_equal(got, want)


def test_broadcasting_scalars_and_types_are_kept():
    route = ROUTES[3]
    rear = np.linspace(0.0, route.length_m, 7)
    front = rear[:, None] + np.array([0.0, 12.0, 300.0])  # (7, 3) against (7,)
    got = route.speed_limit_over(rear[:, None], front)
    assert got.shape == (7, 3)
    np.testing.assert_array_equal(got, numpy_speed_limit_over(route, rear[:, None], front))
    assert isinstance(route.speed_limit_over(10.0, 20.0), float)
    assert isinstance(route.max_grade_over(10.0, 20.0), float)
    assert isinstance(route.grade_at(np.float64(3.0)), float)
    assert route.grade_at([1.0, 2.0]).shape == (2,)
    assert route.speed_limit_at(np.array([], dtype=float)).shape == (0,)
    s, lim = route.next_limit_change(5.0)
    assert isinstance(s, float) and isinstance(lim, float)
    # integer and read-only inputs go through the same path
    frozen = np.arange(0, 300, 7)
    frozen.setflags(write=False)
    np.testing.assert_array_equal(route.grade_at(frozen), numpy_grade_at(route, frozen))


def test_non_finite_positions_answer_as_numpy_does_and_stay_in_their_element():
    route = ROUTES[5]
    x = np.array([[np.nan, 10.0, np.inf], [-np.inf, 20.0, 30.0]])
    y = x + 50.0
    np.testing.assert_array_equal(route.grade_at(x), numpy_grade_at(route, x))
    np.testing.assert_array_equal(route.speed_limit_at(x), numpy_speed_limit_at(route, x))
    np.testing.assert_array_equal(route.speed_limit_over(x, y), numpy_speed_limit_over(route, x, y))
    np.testing.assert_array_equal(route.max_grade_over(x, y), numpy_max_grade_over(route, x, y))
    for got, want in zip(route.next_limit_change(x), numpy_next_limit_change(route, x), strict=True):
        np.testing.assert_array_equal(got, want)
    assert np.isnan(route.grade_at(x)[0, 0]) and np.isfinite(route.grade_at(x)[:, 1]).all()


# ---------------------------------------------------------------------- the (B, V) kernels
def _kernel_outputs(route, x, y, active):
    """Every batched route kernel on (B, V) inputs, outputs prefilled with a sentinel."""
    tables = route.kernel_tables()
    outs = {k: np.full(x.shape, -7.0) for k in ("at", "over", "grade", "max_grade", "start", "next")}
    rk.speed_limit_at_kernel(*tables, x, active, outs["at"])
    rk.speed_limit_over_kernel(*tables, x, y, active, outs["over"])
    rk.grade_at_kernel(*tables, x, active, outs["grade"])
    rk.max_grade_over_kernel(*tables, x, y, active, outs["max_grade"])
    rk.next_limit_change_kernel(*tables, x, active, outs["start"], outs["next"])
    return outs


def test_kernels_leave_inactive_platoons_untouched_and_keep_a_nan_platoon_to_itself():
    route = ROUTES[8]
    rng = np.random.default_rng(3)
    x = queries(rng, route, (5, 6))
    y = x - 40.0
    x[1, 2] = np.nan  # platoon 1 blew up
    active = np.array([True, True, False, True, False])
    outs = _kernel_outputs(route, x, y, active)
    want = {
        "at": numpy_speed_limit_at(route, x),
        "over": numpy_speed_limit_over(route, x, y),
        "grade": numpy_grade_at(route, x),
        "max_grade": numpy_max_grade_over(route, x, y),
        "start": numpy_next_limit_change(route, x)[0],
        "next": numpy_next_limit_change(route, x)[1],
    }
    for key, out in outs.items():
        np.testing.assert_array_equal(out[~active], -7.0, err_msg=key)
        np.testing.assert_array_equal(out[active], want[key][active], err_msg=key)
    assert np.isnan(outs["grade"][1, 2]) and np.isnan(outs["max_grade"][1, 2])
    assert np.isfinite(outs["grade"][[0, 3]]).all() and np.isfinite(outs["max_grade"][[0, 3]]).all()


@njit
def _fused(tables, x, y, active, out_at, out_over, out_grade, out_max_grade, out_start, out_next):
    # a compiled caller, as the env's fused control step will be
    t0, t1, t2, t3, t4, t5 = tables
    rk.speed_limit_at_kernel(t0, t1, t2, t3, t4, t5, x, active, out_at)
    rk.speed_limit_over_kernel(t0, t1, t2, t3, t4, t5, x, y, active, out_over)
    rk.grade_at_kernel(t0, t1, t2, t3, t4, t5, x, active, out_grade)
    rk.max_grade_over_kernel(t0, t1, t2, t3, t4, t5, x, y, active, out_max_grade)
    rk.next_limit_change_kernel(t0, t1, t2, t3, t4, t5, x, active, out_start, out_next)
    return rk.limit_over(t0, t2, x[0, 0], y[0, 0])


def test_kernels_are_callable_from_another_compiled_function():
    route = ROUTES[2]
    rng = np.random.default_rng(5)
    x = queries(rng, route, (4, 3))
    y = x + 25.0
    active = np.array([True, False, True, True])
    outs = {k: np.full(x.shape, -7.0) for k in ("at", "over", "grade", "max_grade", "start", "next")}
    first = _fused(tuple(route.kernel_tables()), x, y, active, *outs.values())
    want = _kernel_outputs(route, x, y, active)
    for key in outs:
        np.testing.assert_array_equal(outs[key], want[key], err_msg=key)
    assert first == numpy_speed_limit_over(route, x[0, 0], y[0, 0])


def test_kernel_tables_are_the_routes_read_only_arrays():
    route = ROUTES[1]
    t = route.kernel_tables()
    np.testing.assert_array_equal(t.limit_start_m, route.speed_limit_start_m)
    np.testing.assert_array_equal(t.limit_mps, route.speed_limit_mps)
    np.testing.assert_array_equal(t.station_m, route.distance_m)
    np.testing.assert_array_equal(t.station_grade, route.station_grades())
    # the sparse tables: level j holds the extremum over 2**j consecutive entries
    for j in range(t.limit_min_table.shape[0]):
        w = 1 << j
        n = t.limit_mps.size - w + 1
        want = [t.limit_mps[i : i + w].min() for i in range(n)]
        np.testing.assert_array_equal(t.limit_min_table[j, :n], want)
    for j in range(t.grade_max_table.shape[0]):
        w = 1 << j
        n = t.station_grade.size - w + 1
        np.testing.assert_array_equal(t.grade_max_table[j, :n], [t.station_grade[i : i + w].max() for i in range(n)])
    assert all(not a.flags.writeable for a in t)


@njit
def _unpacked_copies(packed):
    a, b, c, d, e, f = rk.unpack_tables(packed)
    return a.copy(), b.copy(), c.copy(), d.copy(), e.copy(), f.copy()


@pytest.mark.parametrize("route", [*ROUTES[:6], default_road(), default_metro_line()], ids=lambda r: r.name)
def test_packed_tables_unpack_to_the_kernel_tables_bit_for_bit(route):
    packed = route.packed_kernel_tables()
    assert packed.dtype == np.float64 and not packed.flags.writeable
    for got, want in zip(_unpacked_copies(packed), route.kernel_tables(), strict=True):
        assert got.shape == want.shape
        np.testing.assert_array_equal(got, want)
