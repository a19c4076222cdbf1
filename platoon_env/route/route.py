"""Route: elevation, speed limits, curvature, friction and irregularity along a road or track.

All quantities are SI: distances and elevations in m, speeds in m/s, curvature in 1/m,
grades dimensionless (dz/dx). Positions along the route are measured from its start.

Out-of-range positions are clamped: every lookup at ``x < 0`` answers as at ``x = 0``, and
every lookup at ``x > length_m`` answers as at the end of the route (elevation and grade of
the last station, last speed-limit and curvature segment). A vehicle that runs past the end
therefore sees a route that continues with the end values rather than an error.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from platoon_env._validation import ParameterError, check_choice, check_range
from platoon_env.route import kernels
from platoon_env.route.irregularity import (
    IrregularitySpec,
    IrregularityTable,
    _check_strictly_increasing,
    _frozen_float_array,
    sample_grid,
)

ROUTE_KINDS = ("road", "track")
ROAD_FRICTION = ("dry", "wet", "snow", "ice")
# Snow and ice conditions are a road notion; the rail adhesion model knows dry and wet rail.
TRACK_FRICTION = ("dry", "wet")
# Speed limits above this (540 km/h) are certainly a unit mistake.
MAX_SPEED_LIMIT_MPS = 150.0
# Curvature bound |kappa| <= 0.1 1/m (radius >= 10 m): a sanity bound that catches a radius
# typed where a curvature was expected; tighter limits belong to the resistance models.
MAX_ABS_CURVATURE_1PM = 0.1

Irregularity = IrregularitySpec | IrregularityTable | None


def _zero_segment() -> np.ndarray:
    return np.zeros(1)


def _sparse_table(values: np.ndarray, op) -> np.ndarray:
    """Levels ``t[j, i] = op(values[i : i + 2**j])`` for O(1) range queries (op idempotent),
    stacked into one ``(levels, n)`` array (a level's tail, which no query reads, repeats its
    last entry) so that a query of any span is two fancy-indexed reads, whatever the levels."""
    values = np.asarray(values, dtype=float)
    levels = [values]
    while 2 * levels[-1].size > values.size and levels[-1].size > 1:
        prev, half = levels[-1], 1 << (len(levels) - 1)
        levels.append(op(prev[:-half], prev[half:]))
    table = np.empty((len(levels), values.size))
    for j, level in enumerate(levels):
        table[j, : level.size] = level
        if level.size:
            table[j, level.size :] = level[-1]
    table.setflags(write=False)
    return table


class RouteTables(NamedTuple):
    """A route's arrays as the compiled queries take them (:mod:`platoon_env.route.kernels`),
    in the kernels' argument order; every array is read-only.

    Attributes:
        limit_start_m: (n,) start of each speed-limit segment [m] (``Route.speed_limit_start_m``).
        limit_mps: (n,) limit of each segment [m/s] (``Route.speed_limit_mps``).
        limit_min_table: (levels, n) sparse table of range minima of the limits:
            ``limit_min_table[j, i] = min(limit_mps[i : i + 2**j])``.
        station_m: (m,) elevation stations [m] (``Route.distance_m``).
        station_grade: (m,) grade dz/dx at each station (``Route.station_grades()``).
        grade_max_table: (levels, m) sparse table of range maxima of the station grades.
    """

    limit_start_m: np.ndarray
    limit_mps: np.ndarray
    limit_min_table: np.ndarray
    station_m: np.ndarray
    station_grade: np.ndarray
    grade_max_table: np.ndarray


# The one active row of the (1, n) layout the public lookups hand to the kernels.
_ONE_ROW = np.ones(1, dtype=np.bool_)


def _rows(*values) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """``values`` broadcast and laid out as (1, n) rows for a kernel, with their shape."""
    shape, flat = kernels.broadcast_flat(*values)
    return shape, [a.reshape(1, -1) for a in flat]


def _scalar_if_0d(value):
    """Return a Python float for 0-d input so scalar lookups give plain numbers."""
    return float(value) if np.ndim(value) == 0 else value


@dataclass(frozen=True, eq=False)
class RouteSamples:
    """A route sampled on the uniform grid ``x_i = i dx_m`` (read-only arrays).

    The grid starts at 0 and its last point ``x_m[-1] = ceil(length_m / dx_m) dx_m`` is at or
    just beyond the route end, so the grid covers the full route. Beyond ``x_m[-1]`` the
    simulation clamps to the last sample (see :meth:`index_at`).

    Attributes:
        dx_m: grid step (m).
        length_m: length of the route (m); ``x_m[-1] >= length_m``.
        x_m: grid positions (m).
        grade: dz/dx (dimensionless), as :meth:`Route.grade_at`.
        sin_grade, cos_grade: sine and cosine of the slope angle ``atan(grade)``.
        curvature_1pm: curvature (1/m), as :meth:`Route.curvature_at`.
        irregularity_m: vertical irregularity (m); zeros for a smooth route.
        elevation_m: elevation (m), as :meth:`Route.elevation_at` (for plotting).
    """

    dx_m: float
    length_m: float
    x_m: np.ndarray
    grade: np.ndarray
    sin_grade: np.ndarray
    cos_grade: np.ndarray
    curvature_1pm: np.ndarray
    irregularity_m: np.ndarray
    elevation_m: np.ndarray

    def index_at(self, x_m):
        """Index of the grid sample at or below ``x_m``, clamped to ``[0, len(x_m) - 1]``."""
        idx = np.floor(np.asarray(x_m, dtype=float) / self.dx_m).astype(np.int64)
        idx = np.clip(idx, 0, self.x_m.size - 1)
        return int(idx) if idx.ndim == 0 else idx


@dataclass(frozen=True, eq=False, repr=False)
class Route:
    """A road or track: elevation profile, speed limits, curvature, friction, irregularity.

    Attributes:
        name: human-readable name.
        distance_m: elevation stations (m): starts at 0, strictly increasing, >= 2 points.
            The last station is the end of the route (``length_m``).
        elevation_m: elevation (m) at each station.
        speed_limit_start_m: start (m) of each piecewise-constant speed-limit segment:
            starts at 0, strictly increasing, every start before the route end. A segment runs
            to the next start (the last one to the end of the route).
        speed_limit_mps: limit (m/s) of each segment, in (0, 150]; two consecutive segments
            may not have the same limit (merge them), so every segment start is a change.
        curvature_start_m: start (m) of each piecewise-constant curvature segment (same rules
            as the speed-limit starts). Default: one straight segment.
        curvature_1pm: curvature 1/radius (1/m) of each segment, 0 for straight track;
            signed (positive: left-hand curve in the direction of travel), ``|k| <= 0.1``.
            Used for rail curving resistance.
        friction: surface condition, "dry", "wet", "snow" or "ice" ("dry"/"wet" for tracks).
        irregularity: ``None`` (smooth), an :class:`IrregularitySpec` (synthetic; kind
            "iso8608" for roads, "track" for tracks) or an :class:`IrregularityTable`
            (measured, must cover ``[0, length_m]``).
        kind: "road" or "track".

    Arrays are stored as read-only copies, so a Route is immutable. Equality compares values
    (arrays element by element) and the hash follows the values, so equal routes hash alike.
    """

    name: str
    distance_m: np.ndarray
    elevation_m: np.ndarray
    speed_limit_start_m: np.ndarray
    speed_limit_mps: np.ndarray
    curvature_start_m: np.ndarray = field(default_factory=_zero_segment)
    curvature_1pm: np.ndarray = field(default_factory=_zero_segment)
    friction: str = "dry"
    irregularity: Irregularity = None
    kind: str = "road"
    # Grade at each elevation station, computed once from the stations.
    _station_grade: np.ndarray = field(init=False, repr=False)
    # Range-extremum tables of the speed limits (minimum) and station grades (maximum), so
    # that the limit or the worst grade over a stretch costs O(1) for arrays of stretches.
    _limit_table: np.ndarray = field(init=False, repr=False)
    _grade_table: np.ndarray = field(init=False, repr=False)
    _tables: RouteTables = field(init=False, repr=False)
    _packed: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        owner = "Route"
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"{owner}.name = {self.name!r} must be a non-empty string")
        check_choice(owner, "kind", self.kind, ROUTE_KINDS)
        check_choice(owner, "friction", self.friction, ROAD_FRICTION if self.kind == "road" else TRACK_FRICTION)

        distance = _frozen_float_array(owner, "distance_m", self.distance_m)
        elevation = _frozen_float_array(owner, "elevation_m", self.elevation_m)
        if distance.size < 2:
            raise ParameterError(f"{owner}.distance_m has {distance.size} point(s); at least 2 stations are required")
        if distance[0] != 0.0:
            raise ParameterError(f"{owner}.distance_m[0] = {distance[0]:.6g} m; the first station must be at 0 m")
        _check_strictly_increasing(owner, "distance_m", distance)
        if elevation.size != distance.size:
            raise ParameterError(
                f"{owner}.elevation_m has {elevation.size} points; it must match distance_m ({distance.size} points)"
            )
        length = float(distance[-1])

        starts, limits = self._segments(owner, "speed_limit_start_m", "speed_limit_mps", length)
        for i, v in enumerate(limits):
            check_range(owner, f"speed_limit_mps[{i}]", v, 0.0, MAX_SPEED_LIMIT_MPS, lo_open=True, unit="m/s")
        same = np.flatnonzero(np.diff(limits) == 0.0)
        if same.size:
            i = int(same[0]) + 1
            raise ParameterError(
                f"{owner}.speed_limit_mps[{i}] = {limits[i]:.6g} m/s equals the previous segment's limit; "
                f"merge the two segments (every segment start must be a speed change)"
            )
        c_starts, curvature = self._segments(owner, "curvature_start_m", "curvature_1pm", length)
        for i, k in enumerate(curvature):
            check_range(owner, f"curvature_1pm[{i}]", k, -MAX_ABS_CURVATURE_1PM, MAX_ABS_CURVATURE_1PM, unit="1/m")

        self._check_irregularity(owner, length)

        # Grade at the stations by central differences (second-order, also on uneven
        # spacing; one-sided at the two ends), then linearly interpolated between stations.
        # This makes the grade continuous, unlike the slope of the piecewise-linear
        # elevation, so the gradient force has no jumps at stations.
        grade = np.gradient(elevation, distance)
        grade.setflags(write=False)

        for name, value in (
            ("distance_m", distance),
            ("elevation_m", elevation),
            ("speed_limit_start_m", starts),
            ("speed_limit_mps", limits),
            ("curvature_start_m", c_starts),
            ("curvature_1pm", curvature),
            ("_station_grade", grade),
        ):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_limit_table", _sparse_table(limits, np.minimum))
        object.__setattr__(self, "_grade_table", _sparse_table(grade, np.maximum))
        object.__setattr__(
            self,
            "_tables",
            RouteTables(starts, limits, self._limit_table, distance, grade, self._grade_table),
        )
        object.__setattr__(self, "_packed", kernels.pack_tables(self._tables))

    def _segments(self, owner: str, start_name: str, value_name: str, length: float):
        starts = _frozen_float_array(owner, start_name, getattr(self, start_name))
        values = _frozen_float_array(owner, value_name, getattr(self, value_name))
        if starts.size < 1:
            raise ParameterError(f"{owner}.{start_name} is empty; at least one segment (starting at 0 m) is required")
        if starts[0] != 0.0:
            raise ParameterError(f"{owner}.{start_name}[0] = {starts[0]:.6g} m; the first segment must start at 0 m")
        _check_strictly_increasing(owner, start_name, starts)
        if starts[-1] >= length:
            raise ParameterError(
                f"{owner}.{start_name}[{starts.size - 1}] = {starts[-1]:.6g} m is outside the allowed range "
                f"[0, {length:.6g}) m (segments must start before the route end)"
            )
        if values.size != starts.size:
            raise ParameterError(
                f"{owner}.{value_name} has {values.size} values; it must match {start_name} ({starts.size} segments)"
            )
        return starts, values

    def _check_irregularity(self, owner: str, length: float) -> None:
        irr = self.irregularity
        if irr is None:
            return
        if isinstance(irr, IrregularitySpec):
            expected = "iso8608" if self.kind == "road" else "track"
            if irr.kind != expected:
                raise ParameterError(
                    f"{owner}.irregularity.kind = {irr.kind!r} does not suit a {self.kind} route; "
                    f"allowed value ('{expected}',)"
                )
        elif isinstance(irr, IrregularityTable):
            if irr.distance_m[0] > 0.0 or irr.distance_m[-1] < length:
                raise ParameterError(
                    f"{owner}.irregularity table covers [{irr.distance_m[0]:.6g}, {irr.distance_m[-1]:.6g}] m; "
                    f"it must cover the whole route [0, {length:.6g}] m"
                )
        else:
            raise ParameterError(
                f"{owner}.irregularity = {irr!r:.80} must be None, an IrregularitySpec or an IrregularityTable"
            )

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def uniform(
        cls,
        length_m: float,
        speed_limit_mps: float,
        *,
        grade: float = 0.0,
        name: str = "uniform",
        kind: str = "road",
        friction: str = "dry",
        irregularity: Irregularity = None,
    ) -> Route:
        """A route of constant ``grade`` (dz/dx) and one speed limit (m/s), straight."""
        length_m = check_range("Route.uniform", "length_m", length_m, 0.0, None, lo_open=True, unit="m")
        return cls(
            name=name,
            distance_m=[0.0, length_m],
            elevation_m=[0.0, grade * length_m],
            speed_limit_start_m=[0.0],
            speed_limit_mps=[speed_limit_mps],
            friction=friction,
            irregularity=irregularity,
            kind=kind,
        )

    def with_irregularity(self, irregularity: Irregularity) -> Route:
        """A copy with another irregularity (``None`` for a smooth surface)."""
        return dataclasses.replace(self, irregularity=irregularity)

    def with_friction(self, friction: str) -> Route:
        """A copy with another surface condition."""
        return dataclasses.replace(self, friction=friction)

    # ------------------------------------------------------------------------------ lookups
    @property
    def length_m(self) -> float:
        """Length of the route (m): the last elevation station."""
        return float(self.distance_m[-1])

    @property
    def speed_change_count(self) -> int:
        """Number of speed-limit changes along the route (segments - 1)."""
        return int(self.speed_limit_start_m.size - 1)

    def elevation_at(self, x_m):
        """Elevation (m) at ``x_m`` (m), linear between stations, clamped outside the route."""
        return _scalar_if_0d(np.interp(x_m, self.distance_m, self.elevation_m))

    def kernel_tables(self) -> RouteTables:
        """The route's arrays in the argument order of the compiled queries of
        :mod:`platoon_env.route.kernels` (every kernel there takes them first:
        ``kernel(*route.kernel_tables(), ...)``), read-only."""
        return self._tables

    def packed_kernel_tables(self) -> np.ndarray:
        """:meth:`kernel_tables` in one read-only array (:func:`~platoon_env.route.kernels.pack_tables`;
        a compiled caller gets the six back with :func:`~platoon_env.route.kernels.unpack_tables`)."""
        return self._packed

    def grade_at(self, x_m):
        """Grade dz/dx (dimensionless) at ``x_m`` (m): station central differences, linearly
        interpolated (continuous), clamped outside the route."""
        if isinstance(x_m, float):
            return kernels.grade_at(self.distance_m, self._station_grade, x_m)
        shape, (x,) = _rows(x_m)
        out = np.empty_like(x)
        kernels.grade_at_kernel(*self._tables, x, _ONE_ROW, out)
        return kernels.shaped(out, shape)

    def speed_limit_at(self, x_m):
        """Speed limit (m/s) at ``x_m`` (m); a new limit applies from its segment start on."""
        if isinstance(x_m, float):
            return kernels.segment_value(self.speed_limit_start_m, self.speed_limit_mps, x_m)
        shape, (x,) = _rows(x_m)
        out = np.empty_like(x)
        kernels.speed_limit_at_kernel(*self._tables, x, _ONE_ROW, out)
        return kernels.shaped(out, shape)

    def speed_limit_over(self, rear_m, front_m):
        """Most restrictive speed limit (m/s) over the stretch ``[rear_m, front_m]``.

        A vehicle (or a whole platoon) is bound by every limit it occupies: a lower limit holds
        from where its front reaches it until its rear has cleared it. Vectorised over
        broadcastable arrays of stretches (O(1) each); ``front_m < rear_m`` is read as the
        stretch between the two.
        """
        if isinstance(rear_m, float) and isinstance(front_m, float):
            return kernels.limit_over(self.speed_limit_start_m, self._limit_table, rear_m, front_m)
        shape, (rear, front) = _rows(rear_m, front_m)
        out = np.empty_like(rear)
        kernels.speed_limit_over_kernel(*self._tables, rear, front, _ONE_ROW, out)
        return kernels.shaped(out, shape)

    def max_grade_over(self, rear_m, front_m):
        """Steepest uphill grade dz/dx over ``[rear_m, front_m]`` (the grade is linear between
        stations, so the maximum is at an end of the stretch or at a station inside it).
        Vectorised like :meth:`speed_limit_over`; a downhill stretch gives its least negative
        grade."""
        if isinstance(rear_m, float) and isinstance(front_m, float):
            return kernels.max_grade_over(self.distance_m, self._station_grade, self._grade_table, rear_m, front_m)
        shape, (rear, front) = _rows(rear_m, front_m)
        out = np.empty_like(rear)
        kernels.max_grade_over_kernel(*self._tables, rear, front, _ONE_ROW, out)
        return kernels.shaped(out, shape)

    def station_grades(self) -> np.ndarray:
        """Grade dz/dx at each elevation station (read-only; ``grade_at`` interpolates it)."""
        return self._station_grade

    def curvature_at(self, x_m):
        """Curvature (1/m, signed) at ``x_m`` (m)."""
        if isinstance(x_m, float):
            return kernels.segment_value(self.curvature_start_m, self.curvature_1pm, x_m)
        shape, (x,) = _rows(x_m)
        out = np.empty_like(x)
        kernels.segment_value_kernel(self.curvature_start_m, self.curvature_1pm, x, _ONE_ROW, out)
        return kernels.shaped(out, shape)

    def next_limit_change(self, x_m):
        """Next speed-limit change strictly after ``x_m``: ``(start_m, limit_mps)``.

        Returns ``(inf, current limit)`` when no change lies ahead. Vectorised: for an array
        ``x_m`` both results are arrays of the same shape; for a scalar, two floats.
        """
        if isinstance(x_m, float):
            return kernels.next_limit_change(self.speed_limit_start_m, self.speed_limit_mps, x_m)
        shape, (x,) = _rows(x_m)
        start, limit = np.empty_like(x), np.empty_like(x)
        kernels.next_limit_change_kernel(*self._tables, x, _ONE_ROW, start, limit)
        return kernels.shaped(start, shape), kernels.shaped(limit, shape)

    def sample(self, dx_m: float = 0.05, seed: int | None = None) -> RouteSamples:
        """Sample the route on the grid ``x_i = i dx_m`` covering ``[0, length_m]``.

        Args:
            dx_m: grid step (m), in (0, length_m]. For a synthetic irregularity keep it below
                half the shortest wavelength of the band (0.177 m for ISO 8608, 0.25 m for
                the track spectrum), otherwise the shortest waves are dropped.
            seed: overrides the seed of an :class:`IrregularitySpec` (e.g. a new profile per
                episode); ignored for a smooth route or a measured table.

        A synthetic irregularity is generated on this grid (zero mean, periodic with period
        ``len(x_m) * dx_m``); a measured table is linearly interpolated.
        """
        dx_m = check_range("Route.sample", "dx_m", dx_m, 0.0, self.length_m, lo_open=True, unit="m")
        x = sample_grid(self.length_m, dx_m)
        grade = np.asarray(self.grade_at(x))
        cos_grade = 1.0 / np.sqrt(1.0 + grade * grade)
        sin_grade = grade * cos_grade
        irr = self.irregularity
        if irr is None:
            z = np.zeros_like(x)
        elif isinstance(irr, IrregularitySpec):
            z = irr.generate(self.length_m, dx_m, seed=seed)
        else:
            z = irr.z_at(x)
        arrays = dict(
            x_m=x,
            grade=grade,
            sin_grade=sin_grade,
            cos_grade=cos_grade,
            curvature_1pm=np.asarray(self.curvature_at(x)),
            irregularity_m=z,
            elevation_m=np.asarray(self.elevation_at(x)),
        )
        for arr in arrays.values():
            arr.setflags(write=False)
        return RouteSamples(dx_m=dx_m, length_m=self.length_m, **arrays)

    # ------------------------------------------------------------------- equality and repr
    _ARRAY_FIELDS = (
        "distance_m",
        "elevation_m",
        "speed_limit_start_m",
        "speed_limit_mps",
        "curvature_start_m",
        "curvature_1pm",
    )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Route):
            return NotImplemented
        return (self.name, self.kind, self.friction, self.irregularity) == (
            other.name,
            other.kind,
            other.friction,
            other.irregularity,
        ) and all(np.array_equal(getattr(self, f), getattr(other, f)) for f in self._ARRAY_FIELDS)

    def __hash__(self) -> int:
        return hash(
            (self.name, self.kind, self.friction, self.irregularity)
            + tuple(getattr(self, f).tobytes() for f in self._ARRAY_FIELDS)
        )

    def __repr__(self) -> str:
        limits_kmh = ", ".join(f"{v * 3.6:g}" for v in self.speed_limit_mps)
        return (
            f"Route(name={self.name!r}, kind={self.kind!r}, length_m={self.length_m:g}, "
            f"stations={self.distance_m.size}, speed_limits_kmh=[{limits_kmh}], "
            f"curve_segments={self.curvature_1pm.size}, friction={self.friction!r}, "
            f"irregularity={self.irregularity!r})"
        )
