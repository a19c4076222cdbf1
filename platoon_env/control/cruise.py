"""Leader cruise control (the paper's Fig. 3) for a car or a train.

A drive mode sets the acceleration and jerk limits and the PID gains. Each control period:

1. the reference speed is the speed limit over the whole vehicle (front to rear: a train keeps
   a lower limit until its rear has cleared it), lowered ahead of a lower limit along a braking
   curve at the mode's planning deceleration, taken from a preview point so that the PID's
   lag is covered: the leader is already down to a lower limit where it begins;
2. the commanded speed rises towards a higher reference along an S-curve within the mode's
   acceleration and jerk (so the PID never sees a step) and follows it down;
3. PID on the speed error, with conditional integration (no wind-up while limited), gives an
   acceleration demand, limited in value and in rate (jerk), and, when the vehicle's traction
   envelope is given, to what ``traction_reserve`` of that envelope can sustain after resistance
   and grade: a leader that drives on its envelope leaves its followers, which have the same
   envelope, no authority to close a gap (a metro platoon's second follower then falls 1 m
   behind during every acceleration above the base speed), so it keeps a reserve;
4. the demand becomes a T/B force ``m_eq a + resistance + grade``, which the vehicle's blending
   (:func:`platoon_env.control.actuators.car_actuation` or
   :func:`platoon_env.dynamics.rail_params.distribute_train_force`) splits into traction,
   dynamic brake and friction brake within their envelopes.

Steps 2-4 are the numba kernels :func:`cruise_law_kernel` and :func:`leader_cruise_kernel`
over B leaders (state and drive modes as arrays: :meth:`LeaderCruiseBatch.kernel_args`), which
:func:`cruise_law_step`, :class:`LeaderCruiseControl` and :class:`LeaderCruiseBatch` call.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from numba import njit

from .._arrays import flat_float
from .._validation import check_nonnegative, check_positive, check_range
from ..dynamics.fastmath import propagating_max, propagating_min
from ..route import Route
from ..route.kernels import broadcast_flat, reference_speed, reference_speed_kernel, shaped
from .supervision import feedforward_force_n, grade_force_n, sustainable_accel_mps2


@dataclass(frozen=True)
class DriveMode:
    """Limits and gains of one drive mode (SI units)."""

    name: str
    max_accel_mps2: float
    max_decel_mps2: float
    max_jerk_mps3: float
    kp_per_s: float = 0.8  #: acceleration per speed error [1/s]
    ki_per_s2: float = 0.08  #: [1/s^2]
    kd: float = 0.0  #: [-] (on the speed-error rate)
    margin_mps: float = 0.3  #: aim this far below the limit [m/s]
    preview_s: float = 1.5  #: the braking curve is referred to the position this far ahead [s]
    planning_fraction: float = 0.6  #: braking curves use this fraction of max_decel_mps2
    integral_term_limit_mps2: float = 1.0  #: anti-windup: |ki * integral| stays below this [m/s^2]

    def __post_init__(self) -> None:
        o = f"DriveMode({self.name!r})"
        for name in ("max_accel_mps2", "max_decel_mps2", "max_jerk_mps3", "kp_per_s", "preview_s"):
            check_positive(o, name, getattr(self, name))
        for name in ("ki_per_s2", "kd", "margin_mps", "integral_term_limit_mps2"):
            check_nonnegative(o, name, getattr(self, name))
        check_range(o, "planning_fraction", self.planning_fraction, 0.0, 1.0, lo_open=True)


#: Car drive modes within ISO 15622 (acceleration <= 2, deceleration <= 3.5 m/s^2, jerk <= 2.5 m/s^3).
CAR_DRIVE_MODES = {
    "eco": DriveMode("eco", 1.0, 2.0, 1.0, kp_per_s=0.6, ki_per_s2=0.05),
    "normal": DriveMode("normal", 1.5, 3.0, 2.0),
    "sport": DriveMode("sport", 2.0, 3.5, 2.5, kp_per_s=1.0, ki_per_s2=0.1),
}
#: Metro drive modes (about 1.0 m/s^2, jerk <= 0.75 m/s^3; docs/models/control.md#leader-cruise-control).
TRAIN_DRIVE_MODES = {
    "normal": DriveMode("normal", 0.8, 0.8, 0.5, kp_per_s=0.5, ki_per_s2=0.04, preview_s=3.0, planning_fraction=0.7),
    "fast": DriveMode("fast", 1.0, 1.0, 0.75, kp_per_s=0.6, ki_per_s2=0.05, preview_s=2.5, planning_fraction=0.75),
}


#: The followers keep a quarter of their traction to close gaps (see ``LeaderCruiseControl``).
DEFAULT_TRACTION_RESERVE = 0.75

#: DriveMode fields that the cruise law reads, as per-platoon arrays in :class:`LeaderCruiseBatch`.
_MODE_FIELDS = (
    "max_accel_mps2",
    "max_decel_mps2",
    "max_jerk_mps3",
    "kp_per_s",
    "ki_per_s2",
    "kd",
    "margin_mps",
    "preview_s",
    "planning_fraction",
    "integral_term_limit_mps2",
)


def reference_speed_mps(route: Route, mode, front_m, v_mps, rear_m, limit_scale=1.0):
    """Speed the leader may run at now [m/s] (vectorised over platoons): the lowest limit over
    ``[rear_m, front_m]`` minus the mode's margin, with the braking curves at its planning
    deceleration to the lower limits ahead, referred to the preview point ``v preview_s`` ahead
    of the front. ``mode``: a :class:`DriveMode` or an object with the same fields as arrays.
    Compiled: :func:`platoon_env.route.kernels.reference_speed_kernel` (the braking curves of
    :func:`~platoon_env.control.supervision.permitted_speed_mps`)."""
    values = [mode.planning_fraction, mode.max_decel_mps2, mode.margin_mps, mode.preview_s, limit_scale]
    if all(isinstance(x, float) for x in (*values, front_m, v_mps, rear_m)):  # one leader
        t = route.kernel_tables()
        return reference_speed(t.limit_start_m, t.limit_mps, t.limit_min_table, *values, front_m, v_mps, rear_m)
    shape, columns = broadcast_flat(*values, front_m, v_mps, rear_m)
    out = np.empty(columns[0].size)
    reference_speed_kernel(*route.kernel_tables(), *columns, np.ones(out.size, dtype=np.bool_), out)
    return shaped(out, shape)


#: DriveMode fields that the cruise law's kernel takes, in :func:`cruise_law_kernel`'s order.
_LAW_MODE_FIELDS = (
    "max_accel_mps2",
    "max_decel_mps2",
    "max_jerk_mps3",
    "kp_per_s",
    "ki_per_s2",
    "kd",
    "integral_term_limit_mps2",
)
#: the cruise law's state arrays, in :func:`cruise_law_kernel`'s order
_STATE_KEYS = ("integral", "v_command", "accel", "previous_error")


@njit(cache=True, error_model="numpy", inline="always")
def cruise_law_kernel(
    integral,
    v_command,
    accel,
    previous_error,
    max_accel_mps2,
    max_decel_mps2,
    max_jerk_mps3,
    kp_per_s,
    ki_per_s2,
    kd,
    integral_term_limit_mps2,
    v_ref_mps,
    v_mps,
    dt_s,
    ceiling_mps2,
    active,
    accel_out,
):
    """One control period of the cruise law (:func:`cruise_law_step`) for B leaders, in place.

    Signature, every array (B,): the state ``integral`` [m], ``v_command`` [m/s] (NaN before
    the first period), ``accel`` [m/s^2] (the last demand), ``previous_error`` [m/s]; each
    leader's drive mode (:class:`DriveMode` fields) ``max_accel_mps2``, ``max_decel_mps2``,
    ``max_jerk_mps3``, ``kp_per_s``, ``ki_per_s2``, ``kd``, ``integral_term_limit_mps2``; the
    inputs ``v_ref_mps`` (the reference speed, :func:`reference_speed_mps`), ``v_mps``, the
    period ``dt_s`` [s] (a float), ``ceiling_mps2`` (the traction ceiling), ``active`` bool
    (the state advances there only); output ``accel_out`` [m/s^2], the acceleration demand of
    every leader (inactive ones too: the state they would have advanced from).
    """
    for b in range(v_mps.size):
        v = v_mps[b]
        previous = v if math.isnan(v_command[b]) else v_command[b]
        # rise along an S-curve whose acceleration fades at the jerk limit as the reference
        # nears, so the vehicle does not overshoot the limit while its acceleration winds down
        rise = propagating_min(
            0.8 * max_accel_mps2[b], math.sqrt(1.6 * max_jerk_mps3[b] * propagating_max(v_ref_mps[b] - previous, 0.0))
        )
        command = propagating_min(v_ref_mps[b], previous + rise * dt_s)
        err = command - v
        derivative = (err - previous_error[b]) / dt_s
        accel_ff = (command - previous) / dt_s
        wanted = accel_ff + kp_per_s[b] * err + ki_per_s2[b] * integral[b] + kd[b] * derivative
        upper = propagating_min(max_accel_mps2[b], propagating_max(ceiling_mps2[b], -max_decel_mps2[b]))
        limited = propagating_min(propagating_max(wanted, -max_decel_mps2[b]), upper)
        step = max_jerk_mps3[b] * dt_s
        a = propagating_min(propagating_max(limited, accel[b] - step), accel[b] + step)
        accel_out[b] = a
        if not active[b]:
            continue
        # conditional integration: no wind-up while a limit is active
        if a == wanted:
            bound = integral_term_limit_mps2[b] / propagating_max(ki_per_s2[b], 1e-9)
            integral[b] = propagating_min(propagating_max(integral[b] + err * dt_s, -bound), bound)
        v_command[b] = command
        previous_error[b] = err
        accel[b] = a


@njit(cache=True, error_model="numpy")
def leader_cruise_kernel(
    integral,
    v_command,
    accel,
    previous_error,
    max_accel_mps2,
    max_decel_mps2,
    max_jerk_mps3,
    kp_per_s,
    ki_per_s2,
    kd,
    integral_term_limit_mps2,
    equivalent_mass_kg,
    mass_kg,
    gravity_mps2,
    v_ref_mps,
    v_mps,
    dt_s,
    ceiling_mps2,
    active,
    grade,
    resistance_n,
    accel_out,
    force_out,
):
    """The leaders' T/B force requests (:meth:`LeaderCruiseBatch.force_demand` after the
    reference speed), in place: :func:`cruise_law_kernel` then the feed-forward
    ``m_eq a + resistance + m g sin(grade)``.

    Signature: the first eleven arguments and ``v_ref_mps`` ... ``active`` as
    :func:`cruise_law_kernel`; ``equivalent_mass_kg``, ``mass_kg`` (B,) [kg] and
    ``gravity_mps2`` (a float) between them (:meth:`LeaderCruiseBatch.kernel_args` gives the
    fourteen leading arguments); then ``grade`` (B,) at each leader's centre [-] and its
    running resistance ``resistance_n`` (B,) [N]; outputs ``accel_out`` (B,) [m/s^2] and
    ``force_out`` (B,) [N] (every leader, inactive ones too; :meth:`LeaderCruiseBatch.kernel_outputs`).
    """
    cruise_law_kernel(
        integral,
        v_command,
        accel,
        previous_error,
        max_accel_mps2,
        max_decel_mps2,
        max_jerk_mps3,
        kp_per_s,
        ki_per_s2,
        kd,
        integral_term_limit_mps2,
        v_ref_mps,
        v_mps,
        dt_s,
        ceiling_mps2,
        active,
        accel_out,
    )
    for b in range(v_mps.size):
        force_out[b] = feedforward_force_n(
            equivalent_mass_kg[b], accel_out[b], resistance_n[b], grade_force_n(mass_kg[b], gravity_mps2, grade[b])
        )


#: rows of :attr:`LeaderCruiseBatch.block`, the batch's per-platoon arrays in one (rows, B)
#: block: the law's state, the drive-mode fields, the masses [kg] and the kernel's outputs. One
#: array for a compiled caller instead of nineteen (each array argument costs its unboxing).
BATCH_ROWS = (*_STATE_KEYS, *_MODE_FIELDS, "equivalent_mass_kg", "mass_kg", "accel_out", "force_out")
_ROW = {name: k for k, name in enumerate(BATCH_ROWS)}
ROW_INTEGRAL, ROW_V_COMMAND, ROW_ACCEL, ROW_PREVIOUS_ERROR = (_ROW[k] for k in _STATE_KEYS)
ROW_MAX_ACCEL, ROW_MAX_DECEL, ROW_MAX_JERK = _ROW["max_accel_mps2"], _ROW["max_decel_mps2"], _ROW["max_jerk_mps3"]
ROW_KP, ROW_KI, ROW_KD = _ROW["kp_per_s"], _ROW["ki_per_s2"], _ROW["kd"]
ROW_INTEGRAL_LIMIT = _ROW["integral_term_limit_mps2"]
ROW_MARGIN, ROW_PREVIEW, ROW_PLANNING = _ROW["margin_mps"], _ROW["preview_s"], _ROW["planning_fraction"]
ROW_EQUIVALENT_MASS, ROW_MASS = _ROW["equivalent_mass_kg"], _ROW["mass_kg"]
ROW_ACCEL_OUT, ROW_FORCE_OUT = _ROW["accel_out"], _ROW["force_out"]


@njit(cache=True, error_model="numpy")
def leader_cruise_block_kernel(block, gravity_mps2, v_ref_mps, v_mps, dt_s, ceiling_mps2, active, grade, resistance_n):
    """:func:`leader_cruise_kernel` on a :attr:`LeaderCruiseBatch.block` (rows
    :data:`BATCH_ROWS`): the state, drive-mode and mass rows as its leading arguments, the
    outputs into the ``accel_out`` and ``force_out`` rows."""
    leader_cruise_kernel(
        block[ROW_INTEGRAL],
        block[ROW_V_COMMAND],
        block[ROW_ACCEL],
        block[ROW_PREVIOUS_ERROR],
        block[ROW_MAX_ACCEL],
        block[ROW_MAX_DECEL],
        block[ROW_MAX_JERK],
        block[ROW_KP],
        block[ROW_KI],
        block[ROW_KD],
        block[ROW_INTEGRAL_LIMIT],
        block[ROW_EQUIVALENT_MASS],
        block[ROW_MASS],
        gravity_mps2,
        v_ref_mps,
        v_mps,
        dt_s,
        ceiling_mps2,
        active,
        grade,
        resistance_n,
        block[ROW_ACCEL_OUT],
        block[ROW_FORCE_OUT],
    )


def cruise_law_step(state: dict, mode, v_ref, v_mps, dt_s: float, ceiling_mps2, active=None) -> np.ndarray:
    """One control period of the cruise law for arrays of leaders: S-curve command, PID with
    conditional integration, value, traction-ceiling and jerk limits. ``state``: arrays
    ``integral``, ``v_command`` (NaN before the first period), ``accel``, ``previous_error``,
    updated in place where ``active`` (default: everywhere). Returns the acceleration demand
    [m/s^2]. The one implementation: :class:`LeaderCruiseControl` (one vehicle) and
    :class:`LeaderCruiseBatch` (B platoons) both call it (it calls :func:`cruise_law_kernel`)."""
    shape = np.shape(state["integral"])
    flat_state = [flat_float(state[k], shape) for k in _STATE_KEYS]
    params = [flat_float(getattr(mode, f), shape) for f in _LAW_MODE_FIELDS]
    n = flat_state[0].size
    every = np.ones(n, dtype=np.bool_) if active is None else np.array(np.broadcast_to(active, shape), dtype=np.bool_)
    accel = np.empty(n)
    cruise_law_kernel(
        *flat_state,
        *params,
        flat_float(v_ref, shape),
        flat_float(v_mps, shape),
        float(dt_s),
        flat_float(ceiling_mps2, shape),
        every.reshape(-1),
        accel,
    )
    for key, flat in zip(_STATE_KEYS, flat_state, strict=True):
        if not np.shares_memory(flat, state[key]):  # a state array that is no float view: write back
            state[key][...] = flat.reshape(shape)
    return accel.reshape(shape)


def _cruise_state(shape) -> dict:
    return {
        "integral": np.zeros(shape),
        "v_command": np.full(shape, np.nan),
        "accel": np.zeros(shape),
        "previous_error": np.zeros(shape),
    }


class LeaderCruiseControl:
    """Cruise control of a platoon leader on a route.

    Args:
        route: the route whose speed limits the leader obeys.
        mode: the drive mode.
        equivalent_mass_kg: mass plus rotating inertia of the whole vehicle (car or train).
        vehicle_length_m: front-to-rear length used for the limits over the vehicle.
        resistance_n: ``f(speed) -> running resistance [N]`` (magnitude), fed forward.
        gravity_mps2: for the grade feed-forward.
        traction_force_n: ``f(speed) -> largest traction force of the whole vehicle [N]``
            (None: the mode's acceleration limit only).
        traction_reserve: fraction of ``traction_force_n`` the leader may use, in (0, 1]
            (default 0.75: the followers keep a quarter of their traction to close gaps; on the
            metro case 0.85 leaves the second follower 0.14 m behind after an acceleration at
            the power limit, 0.75 0.03 m).
    """

    #: The followers keep a quarter of their traction to close gaps (see ``traction_reserve``).
    DEFAULT_TRACTION_RESERVE = DEFAULT_TRACTION_RESERVE

    def __init__(
        self,
        route: Route,
        mode: DriveMode,
        equivalent_mass_kg: float,
        vehicle_length_m: float,
        resistance_n: Callable[[float], float],
        mass_kg: float | None = None,
        gravity_mps2: float = 9.81,
        traction_force_n: Callable[[float], float] | None = None,
        traction_reserve: float = DEFAULT_TRACTION_RESERVE,
    ) -> None:
        self.route, self.mode = route, mode
        self.equivalent_mass_kg = check_positive("LeaderCruiseControl", "equivalent_mass_kg", equivalent_mass_kg, "kg")
        self.mass_kg = equivalent_mass_kg if mass_kg is None else mass_kg
        self.length_m = check_nonnegative("LeaderCruiseControl", "vehicle_length_m", vehicle_length_m, "m")
        self.resistance_n = resistance_n
        self.gravity_mps2 = gravity_mps2
        self.traction_force_n = traction_force_n
        self.traction_reserve = check_range(
            "LeaderCruiseControl", "traction_reserve", traction_reserve, 0.0, 1.0, lo_open=True
        )
        self.reset()

    def reset(self) -> None:
        self._state = _cruise_state(())

    @property
    def integral(self) -> float:
        return float(self._state["integral"])

    @property
    def v_command(self) -> float | None:
        v = float(self._state["v_command"])
        return None if math.isnan(v) else v

    @property
    def accel(self) -> float:
        return float(self._state["accel"])

    def limit_over_vehicle(self, front_m: float, rear_m: float | None = None) -> float:
        """Lowest speed limit between ``rear_m`` (default: the leader's own rear) and the front [m/s]."""
        rear = front_m - self.length_m if rear_m is None else rear_m
        return float(self.route.speed_limit_over(rear, front_m))

    def reference_speed(self, front_m: float, v_mps: float, rear_m: float | None = None) -> float:
        """Speed the leader may run at now, with the braking curves to the lower limits ahead
        (:func:`reference_speed_mps`).

        ``rear_m``: the rear of the stretch whose limits bind the leader; a platoon-aware leader
        passes the rear of its last vehicle, so that it takes a higher limit only once the whole
        platoon has cleared the lower one (default: its own rear)."""
        rear = front_m - self.length_m if rear_m is None else rear_m
        return float(reference_speed_mps(self.route, self.mode, front_m, v_mps, rear))

    def own_accel_ceiling_mps2(self, front_m: float, v_mps: float) -> float:
        """What ``traction_reserve`` of the leader's own envelope sustains on its own grade."""
        if self.traction_force_n is None:
            return self.mode.max_accel_mps2
        grade = float(self.route.grade_at(front_m - 0.5 * self.length_m))
        return float(
            sustainable_accel_mps2(
                self.traction_force_n(v_mps),
                self.resistance_n(v_mps),
                grade_force_n(self.mass_kg, self.gravity_mps2, grade),
                self.equivalent_mass_kg,
                self.traction_reserve,
            )
        )

    def force_demand(
        self,
        front_m: float,
        v_mps: float,
        dt_s: float,
        *,
        rear_m: float | None = None,
        accel_ceiling_mps2: float | None = None,
    ) -> float:
        """T/B force request [N] (traction > 0, brake < 0) for one control period of ``dt_s``.

        Platoon-aware use: ``rear_m`` is the rear of the platoon's last vehicle (see
        :meth:`reference_speed`) and ``accel_ceiling_mps2`` the acceleration every vehicle of the
        platoon can follow with its traction reserve on the worst grade along the platoon
        (:func:`platoon_env.control.supervision.platoon_accel_ceiling_mps2`); by default both
        are the leader's own. A ceiling below zero (the platoon cannot hold its speed on a
        climb with the reserve) makes the leader slow down, at most at the mode's deceleration.
        """
        v_ref = self.reference_speed(front_m, v_mps, rear_m)
        ceiling = self.own_accel_ceiling_mps2(front_m, v_mps) if accel_ceiling_mps2 is None else accel_ceiling_mps2
        if accel_ceiling_mps2 is None and self.traction_force_n is not None:
            ceiling = max(ceiling, 0.0)  # alone, a leader at its envelope holds its speed
        accel = float(cruise_law_step(self._state, self.mode, v_ref, v_mps, dt_s, ceiling))
        grade = float(self.route.grade_at(front_m - 0.5 * self.length_m))
        gravity = float(grade_force_n(self.mass_kg, self.gravity_mps2, grade))
        return self.equivalent_mass_kg * accel + self.resistance_n(v_mps) + gravity


class LeaderCruiseBatch:
    """The cruise control of B platoon leaders on one route, one array operation per period.

    Each platoon has its own drive mode, speed-limit scaling (its episode's limits: the route's
    times ``limit_scale``), masses and state; the law is :func:`cruise_law_step`, the reference
    speed :func:`reference_speed_mps`, as in :class:`LeaderCruiseControl`. Platoon-aware only:
    the caller gives the rear of each platoon's last vehicle and the acceleration ceiling.

    Args:
        route: the route (unscaled limits).
        n_platoons: B.
        vehicle_length_m: the leader's length (front to rear) [m].
        gravity_mps2: for the grade feed-forward.
    """

    def __init__(
        self,
        route: Route,
        n_platoons: int,
        vehicle_length_m: float,
        gravity_mps2: float = 9.81,
        traction_reserve: float = DEFAULT_TRACTION_RESERVE,
    ) -> None:
        self.route = route
        self.n_platoons = int(n_platoons)
        self.length_m = check_nonnegative("LeaderCruiseBatch", "vehicle_length_m", vehicle_length_m, "m")
        self.gravity_mps2 = gravity_mps2
        self.traction_reserve = check_range(
            "LeaderCruiseBatch", "traction_reserve", traction_reserve, 0.0, 1.0, lo_open=True
        )
        b = self.n_platoons
        # every per-platoon array a row of one block (:data:`BATCH_ROWS`); the named arrays are
        # views of it made on access (a view kept as an attribute would come back from a pickle
        # as a copy, apart from the block)
        self.block = np.zeros((len(BATCH_ROWS), b))
        self.block[ROW_V_COMMAND] = np.nan  # no command before the first period
        self.block[[ROW_EQUIVALENT_MASS, ROW_MASS]] = 1.0
        self.modes: list[DriveMode | None] = [None] * b
        self.limit_scale = np.ones(b)

    @property
    def mode(self) -> SimpleNamespace:
        """The drive-mode fields as (B,) arrays (views of :attr:`block`)."""
        return SimpleNamespace(**{f: self.block[_ROW[f]] for f in _MODE_FIELDS})

    @property
    def state(self) -> dict[str, np.ndarray]:
        """The law's state ``integral``, ``v_command``, ``accel``, ``previous_error`` (B,) (views)."""
        return {k: self.block[_ROW[k]] for k in _STATE_KEYS}

    @property
    def equivalent_mass_kg(self) -> np.ndarray:
        return self.block[ROW_EQUIVALENT_MASS]

    @property
    def mass_kg(self) -> np.ndarray:
        return self.block[ROW_MASS]

    def reset_platoon(
        self, b: int, mode: DriveMode, *, equivalent_mass_kg: float, mass_kg: float, limit_scale: float = 1.0
    ) -> None:
        """Platoon ``b`` starts an episode: its leader's drive mode, masses and limit scaling."""
        self.modes[b] = mode
        block = self.block
        for f in _MODE_FIELDS:
            block[_ROW[f], b] = getattr(mode, f)
        self.limit_scale[b] = limit_scale
        block[ROW_EQUIVALENT_MASS, b] = equivalent_mass_kg
        block[ROW_MASS, b] = mass_kg
        for k in _STATE_KEYS:
            block[_ROW[k], b] = 0.0
        block[ROW_V_COMMAND, b] = np.nan

    def preview_m(self, v_mps) -> np.ndarray:
        """(B,) distance ahead of each leader that its braking curves are referred to [m]."""
        return np.maximum(v_mps, 0.0) * self.block[ROW_PREVIEW]

    def kernel_args(self) -> tuple:
        """The fourteen leading arguments of :func:`leader_cruise_kernel` (the first eleven are
        those of :func:`cruise_law_kernel`): the state arrays ``integral``, ``v_command``,
        ``accel``, ``previous_error``, the per-platoon drive-mode arrays ``max_accel_mps2``,
        ``max_decel_mps2``, ``max_jerk_mps3``, ``kp_per_s``, ``ki_per_s2``, ``kd``,
        ``integral_term_limit_mps2``, then ``equivalent_mass_kg``, ``mass_kg`` (B,) and
        ``gravity_mps2``. The arrays are this batch's own (updated in place by the kernel and
        by :meth:`reset_platoon`)."""
        block = self.block
        return (
            *(block[_ROW[k]] for k in _STATE_KEYS),
            *(block[_ROW[f]] for f in _LAW_MODE_FIELDS),
            block[ROW_EQUIVALENT_MASS],
            block[ROW_MASS],
            float(self.gravity_mps2),
        )

    def kernel_outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """The output arrays ``(accel_out, force_out)`` (B,) of :func:`leader_cruise_kernel`,
        owned by this batch (overwritten by every :meth:`force_demand`)."""
        return self.block[ROW_ACCEL_OUT], self.block[ROW_FORCE_OUT]

    def force_demand(
        self, front_m, v_mps, dt_s: float, *, rear_m, accel_ceiling_mps2, resistance_n, active=None
    ) -> np.ndarray:
        """(B,) T/B force requests [N] of the leaders at ``front_m``, ``v_mps`` (B,), with the
        rears of the platoons ``rear_m``, their acceleration ceilings and the leaders' running
        resistances ``resistance_n`` (B,); the state advances where ``active`` (B,) bool."""
        b = (self.n_platoons,)
        v_ref = reference_speed_mps(self.route, self.mode, front_m, v_mps, rear_m, self.limit_scale)
        grade = self.route.grade_at(np.asarray(front_m) - 0.5 * self.length_m)
        leader_cruise_kernel(
            *self.kernel_args(),
            flat_float(v_ref, b),
            flat_float(v_mps, b),
            float(dt_s),
            flat_float(accel_ceiling_mps2, b),
            np.ones(b, dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_),
            flat_float(grade, b),
            flat_float(resistance_n, b),
            *self.kernel_outputs(),
        )
        return self.block[ROW_FORCE_OUT].copy()
