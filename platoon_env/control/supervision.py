"""Speed supervision of every vehicle of a platoon, and the platoon-wide traction reserve.

A speed limit binds each vehicle where it is, not only the leader: a lower limit holds from
where a vehicle's front reaches it until its rear has cleared it, and a vehicle must already be
down to it when its front gets there. Train protection (ETCS, CBTC) supervises a train this way:
it computes a *permitted speed* from the limits over the train and the braking curves to the
lower limits ahead, and intervenes before the train exceeds it. :class:`SpeedSupervision` does
the same for every vehicle (leader and followers, cars and trains), once per control period and
over arrays of vehicles: it caps each vehicle's acceleration demand at
``gain_per_s * (permitted + allowance_mps - v)``, so a follower that is behind its slot closes
the gap at its limit instead of above it, and the followers' spacing laws keep working
everywhere else (the cap binds only within ``a / gain`` of the intervention speed).

:func:`sustainable_accel_mps2` is the one formula for what acceleration a vehicle can hold while
keeping a reserve of its traction: the leader's cruise control uses it for itself and, platoon-
aware, as the minimum over every vehicle at the worst grade along the platoon
(:func:`platoon_accel_ceiling_mps2`), so that no follower is asked for more than its reserve
allows on the steepest part of the platoon's stretch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, vectorize

from .._validation import check_nonnegative, check_positive, check_range
from ..dynamics.fastmath import propagating_min
from ..route import Route
from ..route.kernels import (
    BRAKING_CURVE_LOOKAHEAD,
    accel_cap,
    accel_cap_kernel,
    broadcast_flat,
    overspeed,
    overspeed_kernel,
    permitted_speed,
    permitted_speed_kernel,
    shaped,
)


@dataclass(frozen=True)
class SpeedSupervision:
    """Permitted speed and acceleration cap of every vehicle (SI units).

    Attributes:
        decel_mps2: deceleration of the braking curves towards lower limits ahead [m/s^2]:
            the permitted speed at distance d before a limit change to ``v_next`` is
            ``sqrt(v_next^2 + 2 decel d)``.
        gain_per_s: acceleration cap per m/s below the intervention speed [1/s].
        allowance_mps: the intervention speed lies this far above the permitted speed [m/s]
            (train protection's margin between the permitted and the intervention curve): a
            vehicle at the leader's cruising speed, 0.3 m/s below the limit, keeps
            ``gain * 0.5`` m/s^2 of authority for its spacing law, so supervision does not
            disturb a platoon that runs within its limits.
        tolerance_mps: the documented bound [m/s]: no supervised vehicle exceeds the limit at
            its position by more than this (asserted by the tests on hard routes; measured
            figures in the README).
    """

    decel_mps2: float
    gain_per_s: float = 2.0
    allowance_mps: float = 0.2
    tolerance_mps: float = 0.5

    def __post_init__(self) -> None:
        check_positive("SpeedSupervision", "decel_mps2", self.decel_mps2, "m/s^2")
        check_positive("SpeedSupervision", "gain_per_s", self.gain_per_s, "1/s")
        check_nonnegative("SpeedSupervision", "allowance_mps", self.allowance_mps, "m/s")
        check_range("SpeedSupervision", "tolerance_mps", self.tolerance_mps, self.allowance_mps, None, unit="m/s")

    @classmethod
    def for_mode(cls, mode) -> SpeedSupervision:
        """The supervision of a drive mode (:class:`~platoon_env.control.cruise.DriveMode`): braking
        curves at the deceleration the leader plans with (``planning_fraction`` of the mode's),
        gain 1 1/s."""
        return cls(decel_mps2=mode.planning_fraction * mode.max_decel_mps2)

    def permitted_speed_mps(self, route: Route, rear_m, front_m, limit_scale=1.0):
        """Permitted speed [m/s] of vehicles occupying ``[rear_m, front_m]`` (arrays broadcast):
        the lowest limit over each vehicle and the braking curves to the next lower limits
        ahead of its front; ``limit_scale`` (broadcastable) scales the route's limits."""
        return permitted_speed_mps(route, rear_m, front_m, self.decel_mps2, limit_scale)

    def accel_cap_mps2(self, route: Route, rear_m, front_m, v_mps, limit_scale=1.0):
        """Largest acceleration demand [m/s^2] each vehicle may make now:
        ``gain_per_s * (permitted + allowance_mps - v_mps)`` (arrays broadcast)."""
        if all(isinstance(x, float) for x in (rear_m, front_m, v_mps, limit_scale)):
            t = route.kernel_tables()
            args = (*self.kernel_args(), limit_scale, rear_m, front_m, v_mps)
            return accel_cap(t.limit_start_m, t.limit_mps, t.limit_min_table, *args)
        shape, (rear, front, v, scale) = broadcast_flat(rear_m, front_m, v_mps, limit_scale)
        out = np.empty((rear.size, 1))
        active = np.ones(rear.size, dtype=np.bool_)
        accel_cap_kernel(
            *route.kernel_tables(),
            *self.kernel_args(),
            scale,
            rear.reshape(-1, 1),
            front.reshape(-1, 1),
            v.reshape(-1, 1),
            active,
            out,
        )
        return shaped(out, shape)

    def kernel_args(self) -> tuple[float, float, float]:
        """``(decel_mps2, gain_per_s, allowance_mps)``: the parameters of
        :func:`~platoon_env.route.kernels.accel_cap_kernel`, in its argument order (after the
        route's tables)."""
        return float(self.decel_mps2), float(self.gain_per_s), float(self.allowance_mps)


def permitted_speed_mps(
    route: Route, rear_m, front_m, decel_mps2, limit_scale=1.0, *, margin_mps=0.0, view_ahead_m=0.0
):
    """Lowest limit over ``[rear_m, front_m]`` and braking curves at ``decel_mps2`` to the next
    :data:`BRAKING_CURVE_LOOKAHEAD` limit changes ahead of ``front_m`` (vectorised). The
    route's limits times ``limit_scale`` (broadcastable, e.g. one factor per platoon as (B, 1)):
    many platoons on one route with scaled limits in one call.

    The one braking-curve formula of the project: the leader's cruise control uses it too, with
    its ``margin_mps`` below every limit (the result is then at least 0) and the curves'
    distances measured from a preview point ``view_ahead_m`` ahead of the front (broadcastable,
    like ``decel_mps2``)."""
    if all(isinstance(x, float) for x in (rear_m, front_m, decel_mps2, limit_scale, margin_mps, view_ahead_m)):
        t = route.kernel_tables()
        args = (rear_m, front_m, decel_mps2, limit_scale, margin_mps, view_ahead_m)
        return permitted_speed(t.limit_start_m, t.limit_mps, t.limit_min_table, *args)
    shape, (rear, front, decel, scale, margin, view) = broadcast_flat(
        rear_m, front_m, decel_mps2, limit_scale, margin_mps, view_ahead_m
    )
    out = np.empty((rear.size, 1))
    active = np.ones(rear.size, dtype=np.bool_)
    permitted_speed_kernel(
        *route.kernel_tables(), decel, margin, view, scale, rear.reshape(-1, 1), front.reshape(-1, 1), active, out
    )
    return shaped(out, shape)


def overspeed_mps(route: Route, rear_m, front_m, v_mps, limit_scale=1.0):
    """How far each vehicle is above the lowest limit over its extent [m/s] (negative below);
    ``limit_scale`` as in :func:`permitted_speed_mps`."""
    if all(isinstance(x, float) for x in (rear_m, front_m, v_mps, limit_scale)):
        t = route.kernel_tables()
        return overspeed(t.limit_start_m, t.limit_min_table, limit_scale, rear_m, front_m, v_mps)
    shape, (rear, front, v, scale) = broadcast_flat(rear_m, front_m, v_mps, limit_scale)
    out = np.empty((rear.size, 1))
    active = np.ones(rear.size, dtype=np.bool_)
    overspeed_kernel(
        *route.kernel_tables(), scale, rear.reshape(-1, 1), front.reshape(-1, 1), v.reshape(-1, 1), active, out
    )
    return shaped(out, shape)


def violation_stats(overspeed: np.ndarray, sample_period_s: float) -> dict:
    """Per-vehicle speed-limit figures of a run from ``overspeed`` (vehicles, samples) [m/s]:
    time above the limit [s], number of excursions above it, worst overspeed [m/s] (0 when the
    vehicle never exceeded its limit). NaN samples (a vehicle outside the run) are ignored."""
    over = np.nan_to_num(np.asarray(overspeed, dtype=float), nan=-np.inf)
    above = over > 0.0
    starts = np.count_nonzero(np.diff(above.astype(np.int8), axis=1) == 1, axis=1) + above[:, 0]
    worst = np.where(above.any(axis=1), np.max(np.where(above, over, 0.0), axis=1), 0.0)
    return {
        "speed_violation_time_s": (above.sum(axis=1) * sample_period_s).tolist(),
        "speed_violation_count": starts.astype(int).tolist(),
        "max_overspeed_mps": worst.tolist(),
    }


@vectorize(["float64(float64, float64, float64, float64, float64)"], cache=True)
def sustainable_accel_mps2(traction_n, resistance_n, gravity_n, equivalent_mass_kg, reserve):
    """Acceleration [m/s^2] a vehicle can hold with ``reserve`` of its traction ``traction_n``
    against ``resistance_n`` and the grade force ``gravity_n`` (negative where even the reserve
    cannot hold the speed). A compiled NumPy ufunc: vectorised (arguments broadcast), and
    callable on floats from the control kernels."""
    return (reserve * traction_n - resistance_n - gravity_n) / equivalent_mass_kg


@vectorize(["float64(float64, float64, float64)"], cache=True)
def grade_force_n(mass_kg, gravity_mps2, grade):
    """Gravity along the route [N] (positive uphill) of ``mass_kg`` on ``grade`` (dz/dx). A
    compiled NumPy ufunc: vectorised, and callable on floats from the control kernels."""
    return mass_kg * gravity_mps2 * grade / math.sqrt(1.0 + grade * grade)


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def feedforward_force_n(equivalent_mass_kg, accel_mps2, resistance_n, gravity_n):
    """T/B force [N] that gives a vehicle the acceleration ``accel_mps2`` against its running
    resistance and the grade force: ``m_eq a + resistance + gravity``. A compiled NumPy ufunc
    (the plant's feed-forward, the leader's cruise control and the envs' compiled step)."""
    return equivalent_mass_kg * accel_mps2 + resistance_n + gravity_n


@njit(cache=True, error_model="numpy")
def platoon_accel_ceiling_kernel(
    traction_n, resistance_n, mass_kg, equivalent_mass_kg, gravity_mps2, grade, reserve, members, active, ceiling_out
):
    """The platoon-aware leaders' acceleration ceilings (:func:`platoon_accel_ceiling_mps2` for
    B platoons at once), in place: the minimum over each platoon's members of
    :func:`sustainable_accel_mps2` on the platoon's worst grade.

    Signature: ``traction_n``, ``resistance_n``, ``mass_kg``, ``equivalent_mass_kg`` (B, V)
    (each vehicle's traction envelope and running resistance at its speed [N], its masses
    [kg]), ``gravity_mps2`` (a float), ``grade`` (B,) (the steepest grade along each platoon
    and its look-ahead [-]), ``reserve`` (B,) (the fraction of traction the leader may plan
    with), ``members`` (B, V) bool (vehicles that count), ``active`` (B,) bool (other
    platoons' outputs are left untouched); output ``ceiling_out`` (B,) [m/s^2] (``inf`` for a
    platoon without members, NaN when a member's inputs are NaN).
    """
    n_platoons, n_vehicles = traction_n.shape
    for b in range(n_platoons):
        if not active[b]:
            continue
        ceiling = math.inf
        for i in range(n_vehicles):
            if members[b, i]:
                gravity = grade_force_n(mass_kg[b, i], gravity_mps2, grade[b])
                each = sustainable_accel_mps2(
                    traction_n[b, i], resistance_n[b, i], gravity, equivalent_mass_kg[b, i], reserve[b]
                )
                ceiling = propagating_min(ceiling, each)
        ceiling_out[b] = ceiling


def platoon_accel_ceiling_mps2(
    route: Route,
    platoon_rear_m: float,
    leader_front_m: float,
    lookahead_m: float,
    traction_n,
    resistance_n,
    mass_kg,
    equivalent_mass_kg,
    gravity_mps2: float,
    reserve: float,
) -> float:
    """The acceleration the whole platoon can follow with ``reserve`` of every vehicle's traction
    on the steepest grade between its rear and ``lookahead_m`` ahead of the leader's front: the
    minimum over the vehicles (arrays ``traction_n``, ``resistance_n``, ``mass_kg``,
    ``equivalent_mass_kg``, one entry per vehicle at its current speed)."""
    grade = route.max_grade_over(platoon_rear_m, leader_front_m + lookahead_m)
    gravity = grade_force_n(mass_kg, gravity_mps2, grade)
    return float(np.min(sustainable_accel_mps2(traction_n, resistance_n, gravity, equivalent_mass_kg, reserve)))


__all__ = [
    "BRAKING_CURVE_LOOKAHEAD",
    "SpeedSupervision",
    "grade_force_n",
    "overspeed_mps",
    "permitted_speed_mps",
    "platoon_accel_ceiling_kernel",
    "platoon_accel_ceiling_mps2",
    "sustainable_accel_mps2",
    "violation_stats",
]
