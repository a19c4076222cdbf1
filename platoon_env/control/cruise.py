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
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Callable

from .._validation import check_nonnegative, check_positive, check_range
from ..route import Route
from .supervision import grade_force_n, sustainable_accel_mps2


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
    DEFAULT_TRACTION_RESERVE = 0.75

    def __init__(self, route: Route, mode: DriveMode, equivalent_mass_kg: float, vehicle_length_m: float,
                 resistance_n: Callable[[float], float], mass_kg: float | None = None,
                 gravity_mps2: float = 9.81, traction_force_n: Callable[[float], float] | None = None,
                 traction_reserve: float = DEFAULT_TRACTION_RESERVE) -> None:
        self.route, self.mode = route, mode
        self.equivalent_mass_kg = check_positive("LeaderCruiseControl", "equivalent_mass_kg", equivalent_mass_kg, "kg")
        self.mass_kg = equivalent_mass_kg if mass_kg is None else mass_kg
        self.length_m = check_nonnegative("LeaderCruiseControl", "vehicle_length_m", vehicle_length_m, "m")
        self.resistance_n = resistance_n
        self.gravity_mps2 = gravity_mps2
        self.traction_force_n = traction_force_n
        self.traction_reserve = check_range("LeaderCruiseControl", "traction_reserve", traction_reserve, 0.0, 1.0,
                                            lo_open=True)
        self._starts = [float(v) for v in route.speed_limit_start_m]
        self._limits = [float(v) for v in route.speed_limit_mps]
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.v_command: float | None = None
        self.accel = 0.0
        self.previous_error = 0.0

    def limit_over_vehicle(self, front_m: float, rear_m: float | None = None) -> float:
        """Lowest speed limit between ``rear_m`` (default: the leader's own rear) and the front [m/s]."""
        rear = front_m - self.length_m if rear_m is None else rear_m
        return float(self.route.speed_limit_over(rear, front_m))

    def reference_speed(self, front_m: float, v_mps: float, rear_m: float | None = None) -> float:
        """Speed the leader may run at now, with the braking curves to the lower limits ahead.

        ``rear_m``: the rear of the stretch whose limits bind the leader; a platoon-aware leader
        passes the rear of its last vehicle, so that it takes a higher limit only once the whole
        platoon has cleared the lower one (default: its own rear)."""
        m = self.mode
        k = max(bisect.bisect_right(self._starts, front_m) - 1, 0)
        v_ref = self.limit_over_vehicle(front_m, rear_m) - m.margin_mps
        decel = m.planning_fraction * m.max_decel_mps2
        x_view = front_m + max(v_mps, 0.0) * m.preview_s
        for j in range(k + 1, min(k + 6, len(self._starts))):
            dist = max(self._starts[j] - x_view, 0.0)
            v_ref = min(v_ref, (max(self._limits[j] - m.margin_mps, 0.0) ** 2 + 2.0 * decel * dist) ** 0.5)
        return max(v_ref, 0.0)

    def own_accel_ceiling_mps2(self, front_m: float, v_mps: float) -> float:
        """What ``traction_reserve`` of the leader's own envelope sustains on its own grade."""
        if self.traction_force_n is None:
            return self.mode.max_accel_mps2
        grade = float(self.route.grade_at(front_m - 0.5 * self.length_m))
        return float(sustainable_accel_mps2(self.traction_force_n(v_mps), self.resistance_n(v_mps),
                                            grade_force_n(self.mass_kg, self.gravity_mps2, grade),
                                            self.equivalent_mass_kg, self.traction_reserve))

    def force_demand(self, front_m: float, v_mps: float, dt_s: float, *, rear_m: float | None = None,
                     accel_ceiling_mps2: float | None = None) -> float:
        """T/B force request [N] (traction > 0, brake < 0) for one control period of ``dt_s``.

        Platoon-aware use: ``rear_m`` is the rear of the platoon's last vehicle (see
        :meth:`reference_speed`) and ``accel_ceiling_mps2`` the acceleration every vehicle of the
        platoon can follow with its traction reserve on the worst grade along the platoon
        (:func:`platoon_env.control.supervision.platoon_accel_ceiling_mps2`); by default both
        are the leader's own. A ceiling below zero (the platoon cannot hold its speed on a
        climb with the reserve) makes the leader slow down, at most at the mode's deceleration.
        """
        m = self.mode
        previous = v_mps if self.v_command is None else self.v_command
        v_ref = self.reference_speed(front_m, v_mps, rear_m)
        # rise along an S-curve whose acceleration fades at the jerk limit as the reference
        # nears, so the vehicle does not overshoot the limit while its acceleration winds down
        rise = min(0.8 * m.max_accel_mps2, (1.6 * m.max_jerk_mps3 * max(v_ref - previous, 0.0)) ** 0.5)
        command = min(v_ref, previous + rise * dt_s)
        self.v_command = command
        err = command - v_mps
        derivative = (err - self.previous_error) / dt_s
        self.previous_error = err
        accel_ff = (command - previous) / dt_s
        wanted = accel_ff + m.kp_per_s * err + m.ki_per_s2 * self.integral + m.kd * derivative
        grade = float(self.route.grade_at(front_m - 0.5 * self.length_m))
        gravity = float(grade_force_n(self.mass_kg, self.gravity_mps2, grade))
        resistance = self.resistance_n(v_mps)
        ceiling = self.own_accel_ceiling_mps2(front_m, v_mps) if accel_ceiling_mps2 is None else accel_ceiling_mps2
        if accel_ceiling_mps2 is None and self.traction_force_n is not None:
            ceiling = max(ceiling, 0.0)  # alone, a leader at its envelope holds its speed
        upper = min(m.max_accel_mps2, max(ceiling, -m.max_decel_mps2))
        limited = min(max(wanted, -m.max_decel_mps2), upper)
        step = m.max_jerk_mps3 * dt_s
        accel = min(max(limited, self.accel - step), self.accel + step)
        if accel == wanted:  # conditional integration: no wind-up while a limit is active
            bound = m.integral_term_limit_mps2 / max(m.ki_per_s2, 1e-9)
            self.integral = min(max(self.integral + err * dt_s, -bound), bound)
        self.accel = accel
        return self.equivalent_mass_kg * accel + resistance + gravity
