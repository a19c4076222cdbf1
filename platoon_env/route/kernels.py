"""Compiled route queries and the speed supervision built on them (numba).

The one implementation of the speed-limit and grade lookups of a :class:`~platoon_env.route.Route`
(:meth:`~platoon_env.route.Route.speed_limit_at`, ``speed_limit_over``, ``grade_at``,
``max_grade_over``, ``next_limit_change``), of the braking-curve permitted speed, the
supervision's acceleration cap and overspeed
(:mod:`platoon_env.control.supervision`) and of the leader's reference speed
(:func:`platoon_env.control.cruise.reference_speed_mps`). The public methods and functions
there accept scalars and broadcastable arrays and call these kernels; a compiled control step
calls the kernels directly.

Conventions, so that the kernels compose inside another ``@njit`` function:

- every batched kernel takes the route's arrays first, in the order of
  :meth:`Route.kernel_tables() <platoon_env.route.Route.kernel_tables>` (six arrays, read
  only), then its parameters, then its inputs, then ``active`` (B,) bool, then its outputs
  (:func:`segment_value_kernel`, for any piecewise-constant profile, takes that profile's two
  arrays instead of the tables);
- inputs and outputs are (B, V) float arrays (B platoons, V vehicles) or (B,) per platoon;
  results are written in place into the preallocated outputs, rows where ``active`` is False
  are left untouched, and nothing is allocated;
- the scalar functions (one position, stretch or vehicle) are the formulas; the kernels loop
  over them, and the public lookups call them directly for a scalar query.

The arithmetic is the one of the NumPy code these kernels replaced, operation for operation
(no ``fastmath``), so results are equal to the last bit. NaN positions follow NumPy's rules: a
NaN sorts after every finite value in a search (``np.searchsorted``), ``np.interp`` of a NaN is
NaN and a minimum or maximum with a NaN is NaN (``np.minimum``), so a blown-up platoon's NaNs
stay in its own rows.

numba re-compiles a cached kernel only when its own source file changes: a compiled caller in
another module (a fused control step) must be re-compiled when this file changes.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def broadcast_flat(*values) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """The public lookups' way in (NumPy, not compiled): broadcast ``values`` and flatten each to
    a C-ordered, writeable float64 (n,) array (copying only where needed), so that a kernel sees
    the elements as one row (``a.reshape(1, -1)``) or as platoons of one vehicle
    (``a.reshape(-1, 1)``) and every call has the same argument types. Returns the broadcast
    shape and the flat arrays."""
    arrays = [np.asarray(v, dtype=np.float64) for v in values]
    shape = arrays[0].shape
    if any(a.shape != shape for a in arrays[1:]):
        shape = np.broadcast(*arrays).shape
    flat = []
    for a in arrays:
        if a.shape != shape or not (a.flags.c_contiguous and a.flags.writeable):
            full = np.empty(shape)
            full[...] = a
            a = full
        flat.append(a.reshape(-1))
    return shape, flat


def shaped(out: np.ndarray, shape: tuple[int, ...]):
    """A kernel's output (n elements) back in the query's broadcast ``shape``; a Python float
    for a scalar query."""
    return float(out.flat[0]) if len(shape) == 0 else out.reshape(shape)


#: Limit changes ahead of a vehicle's front that the braking curves look at (the route
#: segments are longer than a vehicle's braking distance, so a few suffice).
BRAKING_CURVE_LOOKAHEAD = 6


# ---------------------------------------------------------------------- scalar building blocks
@njit(cache=True)
def minimum(a, b):
    """``np.minimum`` of two floats: NaN if either is NaN."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@njit(cache=True)
def maximum(a, b):
    """``np.maximum`` of two floats: NaN if either is NaN."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@njit(cache=True)
def count_at_or_below(sorted_values, x):
    """``np.searchsorted(sorted_values, x, side="right")``: how many values are <= ``x`` (all of
    them for a NaN ``x``, which NumPy sorts last)."""
    n = sorted_values.size
    if x != x:
        return n
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) >> 1
        if sorted_values[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def count_below(sorted_values, x):
    """``np.searchsorted(sorted_values, x, side="left")``: how many values are < ``x`` (all of
    them for a NaN ``x``)."""
    n = sorted_values.size
    if x != x:
        return n
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) >> 1
        if sorted_values[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def segment_index(starts, x):
    """Index of the piecewise-constant segment that applies at ``x``: a segment applies from its
    start (inclusive); positions before the first start use the first segment."""
    return max(count_at_or_below(starts, x) - 1, 0)


@njit(cache=True)
def _table_level(table, lo, hi):
    # floor(log2(span)) of the inclusive index range, capped at the table's last level
    span = max(hi - lo + 1, 1)
    level = 0
    while (2 << level) <= span:
        level += 1
    return min(level, table.shape[0] - 1)


@njit(cache=True)
def range_min(table, lo, hi):
    """Minimum of ``values[lo..hi]`` (inclusive, ``lo <= hi``) from the sparse table of
    ``values`` (``table[j, i] = min(values[i : i + 2**j])``): two reads, O(1)."""
    j = _table_level(table, lo, hi)
    return minimum(table[j, lo], table[j, hi - (1 << j) + 1])


@njit(cache=True)
def range_max(table, lo, hi):
    """Maximum of ``values[lo..hi]`` from a sparse table of maxima, as :func:`range_min`."""
    j = _table_level(table, lo, hi)
    return maximum(table[j, lo], table[j, hi - (1 << j) + 1])


@njit(cache=True)
def interp(xp, fp, x):
    """``np.interp(x, xp, fp)`` for one ``x`` (``xp`` strictly increasing, at least 2 points):
    linear between the points, the end values outside, NaN for NaN; NumPy's arithmetic."""
    n = xp.size
    if x != x:
        return x
    if x > xp[n - 1]:
        return fp[n - 1]
    if x < xp[0]:
        return fp[0]
    j = count_at_or_below(xp, x) - 1
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    value = slope * (x - xp[j]) + fp[j]
    if value != value:  # NaN in one direction: try the other, as NumPy does
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if value != value and fp[j] == fp[j + 1]:
            value = fp[j]
    return value


# ------------------------------------------------------------------- scalar route queries
#: the header of :func:`pack_tables`' array: the sizes that locate the six tables in it
PACKED_HEADER = 4


def pack_tables(tables) -> np.ndarray:
    """A route's six kernel arrays (:class:`~platoon_env.route.RouteTables`) in one read-only
    float64 array, for a compiled step that takes them as one argument instead of six (each
    array argument costs its unboxing at every call): a header ``(n_limits, limit levels,
    n_stations, grade levels)``, then the arrays in order, flattened. :func:`unpack_tables`
    gives the six back as views, equal to the originals."""
    limit_start_m, limit_mps, limit_min_table, station_m, station_grade, grade_max_table = tables
    header = [limit_start_m.size, limit_min_table.shape[0], station_m.size, grade_max_table.shape[0]]
    parts = [np.asarray(header, dtype=np.float64)] + [np.ravel(a) for a in tables]
    packed = np.concatenate(parts).astype(np.float64, copy=False)
    packed.setflags(write=False)
    return packed


@njit(cache=True, inline="always")
def unpack_tables(packed):
    """The six arrays of :func:`pack_tables`' ``packed``, as (contiguous) views of it, in the
    order of :meth:`Route.kernel_tables <platoon_env.route.Route.kernel_tables>`."""
    n_limits, limit_levels = int(packed[0]), int(packed[1])
    n_stations, grade_levels = int(packed[2]), int(packed[3])
    o = PACKED_HEADER
    limit_start_m = packed[o : o + n_limits]
    o += n_limits
    limit_mps = packed[o : o + n_limits]
    o += n_limits
    limit_min_table = packed[o : o + limit_levels * n_limits].reshape((limit_levels, n_limits))
    o += limit_levels * n_limits
    station_m = packed[o : o + n_stations]
    o += n_stations
    station_grade = packed[o : o + n_stations]
    o += n_stations
    grade_max_table = packed[o : o + grade_levels * n_stations].reshape((grade_levels, n_stations))
    return limit_start_m, limit_mps, limit_min_table, station_m, station_grade, grade_max_table


@njit(cache=True)
def segment_value(starts, values, x_m):
    """Value at ``x_m`` of a piecewise-constant profile (a route's speed limits or curvature):
    a new value applies from its segment start on."""
    return values[segment_index(starts, x_m)]


@njit(cache=True)
def limit_over(limit_start_m, limit_min_table, rear_m, front_m):
    """Most restrictive limit [m/s] over the stretch between ``rear_m`` and ``front_m`` (either
    order): the minimum over every segment the stretch touches."""
    lo_x = minimum(rear_m, front_m)
    hi_x = maximum(rear_m, front_m)
    return range_min(limit_min_table, segment_index(limit_start_m, lo_x), segment_index(limit_start_m, hi_x))


@njit(cache=True)
def grade_at(station_m, station_grade, x_m):
    """Grade dz/dx at ``x_m``: the station grades linearly interpolated, clamped outside."""
    return interp(station_m, station_grade, x_m)


@njit(cache=True)
def max_grade_over(station_m, station_grade, grade_max_table, rear_m, front_m):
    """Steepest grade over the stretch between ``rear_m`` and ``front_m``: the grade is linear
    between stations, so the maximum is at an end or at a station inside the stretch."""
    lo_x = minimum(rear_m, front_m)
    hi_x = maximum(rear_m, front_m)
    ends = maximum(grade_at(station_m, station_grade, lo_x), grade_at(station_m, station_grade, hi_x))
    lo = count_at_or_below(station_m, lo_x)
    hi = count_below(station_m, hi_x) - 1
    if lo <= hi:
        return maximum(ends, range_max(grade_max_table, lo, hi))
    return ends


@njit(cache=True)
def permitted_speed(limit_start_m, limit_mps, limit_min_table, rear_m, front_m, decel_mps2, scale, margin_mps, view_m):
    """Permitted speed [m/s] of one vehicle (or platoon) over ``[rear_m, front_m]``: the lowest
    limit over it, times ``scale``, minus ``margin_mps``, and the braking curves
    ``sqrt(v_next^2 + 2 decel d)`` to the next :data:`BRAKING_CURVE_LOOKAHEAD` limit changes
    ahead of the front, their distances ``d`` measured from ``front_m + view_m`` (0 once there);
    at least 0. The one braking-curve formula of the project."""
    n = limit_start_m.size
    v = limit_over(limit_start_m, limit_min_table, rear_m, front_m) * scale - margin_mps
    view = front_m + view_m
    nxt = count_at_or_below(limit_start_m, front_m)
    lowest = np.inf
    for k in range(BRAKING_CURVE_LOOKAHEAD):
        j = nxt + k
        # changes past the last segment are at an infinite distance (no curve)
        dist = maximum(limit_start_m[j] - view, 0.0) if j < n else np.inf
        target = maximum(limit_mps[min(j, n - 1)] * scale - margin_mps, 0.0)
        lowest = minimum(lowest, np.sqrt(target * target + 2.0 * decel_mps2 * dist))
    return maximum(minimum(v, lowest), 0.0)


@njit(cache=True)
def next_limit_change(limit_start_m, limit_mps, x_m):
    """Next speed-limit change strictly after ``x_m``: ``(start [m], limit [m/s])``, or
    ``(inf, current limit)`` when no change lies ahead."""
    n = limit_start_m.size
    nxt = count_at_or_below(limit_start_m, x_m)
    if nxt < n:
        return limit_start_m[nxt], limit_mps[nxt]
    return np.inf, limit_mps[max(nxt - 1, 0)]


@njit(cache=True)
def accel_cap(
    limit_start_m, limit_mps, limit_min_table, decel_mps2, gain_per_s, allowance_mps, scale, rear_m, front_m, v_mps
):
    """Speed supervision's acceleration cap [m/s^2] of one vehicle:
    ``gain_per_s * (permitted + allowance_mps - v_mps)`` with the :func:`permitted_speed` over
    ``[rear_m, front_m]`` (braking curves at ``decel_mps2``, limits times ``scale``)."""
    permitted = permitted_speed(limit_start_m, limit_mps, limit_min_table, rear_m, front_m, decel_mps2, scale, 0.0, 0.0)
    return gain_per_s * (permitted + allowance_mps - v_mps)


@njit(cache=True)
def overspeed(limit_start_m, limit_min_table, scale, rear_m, front_m, v_mps):
    """How far a vehicle is above the lowest limit (times ``scale``) over its extent [m/s]."""
    return v_mps - limit_over(limit_start_m, limit_min_table, rear_m, front_m) * scale


@njit(cache=True)
def reference_speed(
    limit_start_m,
    limit_mps,
    limit_min_table,
    planning_fraction,
    max_decel_mps2,
    margin_mps,
    preview_s,
    scale,
    front_m,
    v_mps,
    rear_m,
):
    """A leader's reference speed [m/s]: :func:`permitted_speed` over ``[rear_m, front_m]`` with
    its drive mode's margin below the (scaled) limits and braking curves at
    ``planning_fraction * max_decel_mps2``, referred to the preview point
    ``max(v_mps, 0) * preview_s`` ahead of the front."""
    return permitted_speed(
        limit_start_m,
        limit_mps,
        limit_min_table,
        rear_m,
        front_m,
        planning_fraction * max_decel_mps2,
        scale,
        margin_mps,
        maximum(v_mps, 0.0) * preview_s,
    )


# ------------------------------------------------------------------ batched route kernels
@njit(cache=True)
def speed_limit_at_kernel(
    limit_start_m, limit_mps, limit_min_table, station_m, station_grade, grade_max_table, x_m, active, out
):
    """``out[b, i] = speed limit at x_m[b, i]`` [m/s] where ``active[b]``.

    Signature: ``(*route.kernel_tables(), x_m (B, V), active (B,) bool, out (B, V))``."""
    for b in range(x_m.shape[0]):
        if active[b]:
            for i in range(x_m.shape[1]):
                out[b, i] = segment_value(limit_start_m, limit_mps, x_m[b, i])


@njit(cache=True)
def speed_limit_over_kernel(
    limit_start_m, limit_mps, limit_min_table, station_m, station_grade, grade_max_table, rear_m, front_m, active, out
):
    """``out[b, i] = lowest limit over [rear_m[b, i], front_m[b, i]]`` [m/s] where ``active[b]``.

    Signature: ``(*route.kernel_tables(), rear_m (B, V), front_m (B, V), active (B,) bool,
    out (B, V))``."""
    for b in range(rear_m.shape[0]):
        if active[b]:
            for i in range(rear_m.shape[1]):
                out[b, i] = limit_over(limit_start_m, limit_min_table, rear_m[b, i], front_m[b, i])


@njit(cache=True)
def grade_at_kernel(
    limit_start_m, limit_mps, limit_min_table, station_m, station_grade, grade_max_table, x_m, active, out
):
    """``out[b, i] = grade dz/dx at x_m[b, i]`` where ``active[b]``.

    Signature: ``(*route.kernel_tables(), x_m (B, V), active (B,) bool, out (B, V))``."""
    for b in range(x_m.shape[0]):
        if active[b]:
            for i in range(x_m.shape[1]):
                out[b, i] = grade_at(station_m, station_grade, x_m[b, i])


@njit(cache=True)
def max_grade_over_kernel(
    limit_start_m, limit_mps, limit_min_table, station_m, station_grade, grade_max_table, rear_m, front_m, active, out
):
    """``out[b, i] = steepest grade over [rear_m[b, i], front_m[b, i]]`` where ``active[b]``.

    Signature: ``(*route.kernel_tables(), rear_m (B, V), front_m (B, V), active (B,) bool,
    out (B, V))``."""
    for b in range(rear_m.shape[0]):
        if active[b]:
            for i in range(rear_m.shape[1]):
                out[b, i] = max_grade_over(station_m, station_grade, grade_max_table, rear_m[b, i], front_m[b, i])


@njit(cache=True)
def next_limit_change_kernel(
    limit_start_m,
    limit_mps,
    limit_min_table,
    station_m,
    station_grade,
    grade_max_table,
    x_m,
    active,
    start_out,
    limit_out,
):
    """Next speed-limit change strictly after ``x_m[b, i]`` where ``active[b]``: its start [m]
    into ``start_out[b, i]`` and its limit [m/s] into ``limit_out[b, i]``; ``(inf, current
    limit)`` when no change lies ahead.

    Signature: ``(*route.kernel_tables(), x_m (B, V), active (B,) bool, start_out (B, V),
    limit_out (B, V))``."""
    for b in range(x_m.shape[0]):
        if active[b]:
            for i in range(x_m.shape[1]):
                start_out[b, i], limit_out[b, i] = next_limit_change(limit_start_m, limit_mps, x_m[b, i])


# --------------------------------------------------------------------- supervision kernels
@njit(cache=True)
def permitted_speed_kernel(
    limit_start_m,
    limit_mps,
    limit_min_table,
    station_m,
    station_grade,
    grade_max_table,
    decel_mps2,
    margin_mps,
    view_ahead_m,
    limit_scale,
    rear_m,
    front_m,
    active,
    out,
):
    """``out[b, i]`` = :func:`permitted_speed` of the vehicle ``[rear_m[b, i], front_m[b, i]]``
    with platoon ``b``'s braking deceleration, margin, view ahead and limit scaling, where
    ``active[b]``.

    Signature: ``(*route.kernel_tables(), decel_mps2 (B,), margin_mps (B,), view_ahead_m (B,),
    limit_scale (B,), rear_m (B, V), front_m (B, V), active (B,) bool, out (B, V))``."""
    for b in range(rear_m.shape[0]):
        if active[b]:
            for i in range(rear_m.shape[1]):
                out[b, i] = permitted_speed(
                    limit_start_m,
                    limit_mps,
                    limit_min_table,
                    rear_m[b, i],
                    front_m[b, i],
                    decel_mps2[b],
                    limit_scale[b],
                    margin_mps[b],
                    view_ahead_m[b],
                )


@njit(cache=True)
def accel_cap_kernel(
    limit_start_m,
    limit_mps,
    limit_min_table,
    station_m,
    station_grade,
    grade_max_table,
    decel_mps2,
    gain_per_s,
    allowance_mps,
    limit_scale,
    rear_m,
    front_m,
    v_mps,
    active,
    out,
):
    """Speed supervision's acceleration cap [m/s^2] of every vehicle where ``active[b]``:
    ``out[b, i] = gain_per_s * (permitted + allowance_mps - v_mps[b, i])``, the permitted speed
    over ``[rear_m[b, i], front_m[b, i]]`` with braking curves at ``decel_mps2`` and platoon
    ``b``'s limits scaled by ``limit_scale[b]``.

    Signature: ``(*route.kernel_tables(), *supervision.kernel_args(), limit_scale (B,),
    rear_m (B, V), front_m (B, V), v_mps (B, V), active (B,) bool, out (B, V))``, where
    ``supervision.kernel_args()`` is ``(decel_mps2, gain_per_s, allowance_mps)`` (floats) of a
    :class:`~platoon_env.control.supervision.SpeedSupervision`."""
    for b in range(rear_m.shape[0]):
        if active[b]:
            for i in range(rear_m.shape[1]):
                out[b, i] = accel_cap(
                    limit_start_m,
                    limit_mps,
                    limit_min_table,
                    decel_mps2,
                    gain_per_s,
                    allowance_mps,
                    limit_scale[b],
                    rear_m[b, i],
                    front_m[b, i],
                    v_mps[b, i],
                )


@njit(cache=True)
def overspeed_kernel(
    limit_start_m,
    limit_mps,
    limit_min_table,
    station_m,
    station_grade,
    grade_max_table,
    limit_scale,
    rear_m,
    front_m,
    v_mps,
    active,
    out,
):
    """How far each vehicle is above the lowest limit over its extent [m/s] (negative below),
    where ``active[b]``: ``out[b, i] = v_mps[b, i] - limit over [rear_m, front_m] * limit_scale[b]``.

    Signature: ``(*route.kernel_tables(), limit_scale (B,), rear_m (B, V), front_m (B, V),
    v_mps (B, V), active (B,) bool, out (B, V))``."""
    for b in range(rear_m.shape[0]):
        if active[b]:
            for i in range(rear_m.shape[1]):
                out[b, i] = overspeed(
                    limit_start_m, limit_min_table, limit_scale[b], rear_m[b, i], front_m[b, i], v_mps[b, i]
                )


@njit(cache=True)
def reference_speed_kernel(
    limit_start_m,
    limit_mps,
    limit_min_table,
    station_m,
    station_grade,
    grade_max_table,
    planning_fraction,
    max_decel_mps2,
    margin_mps,
    preview_s,
    limit_scale,
    front_m,
    v_mps,
    rear_m,
    active,
    out,
):
    """The leaders' reference speeds [m/s] where ``active[b]``: the lowest limit over
    ``[rear_m[b], front_m[b]]`` times ``limit_scale[b]`` minus the mode's margin, with braking
    curves at ``planning_fraction * max_decel_mps2`` to the lower limits ahead, referred to the
    preview point ``max(v_mps, 0) * preview_s`` ahead of the front (:func:`permitted_speed`).

    Signature: ``(*route.kernel_tables(), planning_fraction (B,), max_decel_mps2 (B,),
    margin_mps (B,), preview_s (B,), limit_scale (B,), front_m (B,), v_mps (B,), rear_m (B,),
    active (B,) bool, out (B,))``; the four mode arrays are the drive modes' fields of the same
    names (``LeaderCruiseBatch.mode``)."""
    for b in range(front_m.shape[0]):
        if active[b]:
            out[b] = reference_speed(
                limit_start_m,
                limit_mps,
                limit_min_table,
                planning_fraction[b],
                max_decel_mps2[b],
                margin_mps[b],
                preview_s[b],
                limit_scale[b],
                front_m[b],
                v_mps[b],
                rear_m[b],
            )


@njit(cache=True)
def segment_value_kernel(starts, values, x_m, active, out):
    """``out[b, i]`` = the value of the piecewise-constant segment (``starts``, ``values``) at
    ``x_m[b, i]`` where ``active[b]`` (a route's curvature; its speed limits: :func:`speed_limit_at_kernel`).

    Signature: ``(starts (n,), values (n,), x_m (B, V), active (B,) bool, out (B, V))``."""
    for b in range(x_m.shape[0]):
        if active[b]:
            for i in range(x_m.shape[1]):
                out[b, i] = segment_value(starts, values, x_m[b, i])


__all__ = [
    "BRAKING_CURVE_LOOKAHEAD",
    "accel_cap",
    "accel_cap_kernel",
    "broadcast_flat",
    "count_at_or_below",
    "count_below",
    "grade_at",
    "grade_at_kernel",
    "interp",
    "limit_over",
    "max_grade_over",
    "max_grade_over_kernel",
    "maximum",
    "minimum",
    "next_limit_change",
    "next_limit_change_kernel",
    "overspeed",
    "overspeed_kernel",
    "permitted_speed",
    "permitted_speed_kernel",
    "range_max",
    "range_min",
    "reference_speed",
    "reference_speed_kernel",
    "segment_index",
    "segment_value",
    "segment_value_kernel",
    "shaped",
    "speed_limit_at_kernel",
    "speed_limit_over_kernel",
]
