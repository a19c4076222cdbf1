"""From a longitudinal force demand to what a vehicle's equipment applies (brake blending).

The paper's Fig. 3: a traction/brake (T/B) force request is split into traction, dynamic brake
(DB) and friction brake (FB); a brake request takes the DB first and the FB for the rest, and
every part is limited by its envelope at the current speed and load. For trains the split is
:func:`platoon_env.dynamics.rail_params.distribute_train_force`; for cars it is here.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..dynamics.car_params import CarParams


@dataclass(frozen=True)
class CarActuation:
    """Wheel torques of one car [N m] and the forces they stand for at the road [N]."""

    drive_torque_nm: float  #: traction (> 0) or regenerative brake (< 0)
    brake_torque_nm: float  #: friction brake (>= 0)
    traction_n: float
    regen_brake_n: float
    friction_brake_n: float

    @property
    def achieved_n(self) -> float:
        return self.traction_n - self.regen_brake_n - self.friction_brake_n


def car_actuation(p: CarParams, force_n: float, speed_mps: float) -> CarActuation:
    """Blend a force demand at the road [N] for one car.

    Traction within ``min(max_drive_force_n, max_drive_power_w / v)``; a brake demand takes the
    regenerative (dynamic) brake first, within ``min(max_regen_brake_force_n,
    max_regen_brake_power_w / v)`` (zero for a car without one), and the friction brake, within
    ``max_friction_brake_force_n``, for the rest.
    """
    v = max(abs(speed_mps), 1e-3)
    r = p.wheel_radius_m
    if force_n >= 0.0:
        traction = min(force_n, p.max_drive_force_n, p.max_drive_power_w / v)
        return CarActuation(traction * r, 0.0, traction, 0.0, 0.0)
    need = -force_n
    regen_cap = min(p.max_regen_brake_force_n, p.max_regen_brake_power_w / v) if p.max_regen_brake_force_n > 0 else 0.0
    regen = min(need, regen_cap)
    friction = min(need - regen, p.max_friction_brake_force_n)
    return CarActuation(-regen * r, friction * r, 0.0, regen, friction)


def car_actuation_batch(
    force_n,
    speed_mps,
    *,
    wheel_radius_m,
    max_drive_force_n,
    max_drive_power_w,
    max_friction_brake_force_n,
    max_regen_brake_force_n=0.0,
    max_regen_brake_power_w=0.0,
):
    """Vectorised :func:`car_actuation` over arrays of cars (every argument broadcastable).

    The same blending, element by element and with the same floating-point operations (so the
    results equal the scalar function's bit for bit). Returns ``(drive_torque_nm,
    brake_torque_nm, traction_n, regen_brake_n, friction_brake_n)`` as float arrays.
    """
    import numpy as np

    f = np.asarray(force_n, dtype=float)
    v = np.maximum(np.abs(np.asarray(speed_mps, dtype=float)), 1e-3)
    r = np.asarray(wheel_radius_m, dtype=float)
    shape = np.broadcast_shapes(f.shape, v.shape, r.shape, np.shape(max_drive_force_n))
    f, v = np.broadcast_to(f, shape), np.broadcast_to(v, shape)
    traction = np.minimum(np.minimum(f, max_drive_force_n), max_drive_power_w / v)
    need = -f
    regen_max = np.asarray(max_regen_brake_force_n, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        regen_cap = np.where(regen_max > 0, np.minimum(regen_max, max_regen_brake_power_w / v), 0.0)
    regen = np.minimum(need, regen_cap)
    friction = np.minimum(need - regen, max_friction_brake_force_n)
    drive_pos = f >= 0.0
    traction = np.where(drive_pos, traction, 0.0)
    regen = np.where(drive_pos, 0.0, regen)
    friction = np.where(drive_pos, 0.0, friction)
    drive_torque = np.where(drive_pos, traction * r, -regen * r)
    brake_torque = friction * r
    return drive_torque, brake_torque + 0.0, traction, regen, friction


def car_actuation_arrays(p: CarParams, force_n, speed_mps):
    """:func:`car_actuation_batch` with the envelope of ``p``, for arrays of cars of that type."""
    return car_actuation_batch(
        force_n,
        speed_mps,
        wheel_radius_m=p.wheel_radius_m,
        max_drive_force_n=p.max_drive_force_n,
        max_drive_power_w=p.max_drive_power_w,
        max_friction_brake_force_n=p.max_friction_brake_force_n,
        max_regen_brake_force_n=p.max_regen_brake_force_n,
        max_regen_brake_power_w=p.max_regen_brake_power_w,
    )


# ---------------------------------------------------------------------------------------------
# Acceleration command -> what the powertrain and brakes deliver (limits, jerk, first-order lag)
# ---------------------------------------------------------------------------------------------

#: First-order lag from the demanded to the delivered acceleration of a car [s]. Ploeg et al.,
#: "Design and experimental evaluation of cooperative adaptive cruise control", ITSC 2011, and
#: Ploeg, van de Wouw, Nijmeijer, IEEE TCST 22(2), 2014, identify about 0.1 s on their test
#: cars; CACC design studies use 0.1-0.5 s (Rajamani, *Vehicle Dynamics and Control*, ch. 5-7).
CAR_ACTUATOR_LAG_S = 0.1

#: The same for a metro train [s]: traction and electro-pneumatic brake build-up is slower than a
#: car's, of the order of 0.5-1.5 s for the friction brake; 0.7 s is a value inside that range
#: (no single published figure: use your own fleet's when you have it).
TRAIN_ACTUATOR_LAG_S = 0.7


def check_actuator_lag(owner: str, lag_s: float) -> float:
    """A first-order lag time constant [s] in [0, 5] (0: the command is delivered at once)."""
    from .._validation import check_range

    return check_range(owner, "actuator_lag_s", lag_s, 0.0, 5.0, unit="s")


def actuate_acceleration(
    demand_mps2,
    prev_command_mps2,
    lag_state_mps2,
    *,
    max_accel_mps2: float,
    max_decel_mps2: float,
    period_s: float,
    max_jerk_mps3: float | None = None,
    lag_s: float = 0.0,
):
    """One control period of the followers' actuation, over arrays of any shape (e.g. (B, N)).

    1. the demand is clipped to ``[-max_decel_mps2, max_accel_mps2]``;
    2. with ``max_jerk_mps3`` (None: off) its change from ``prev_command_mps2`` is limited to
       ``max_jerk_mps3 * period_s`` (the drive mode's jerk limit, a rate limit on the command);
    3. with ``lag_s > 0`` the delivered acceleration ``y`` follows the command ``u`` (held over
       the period) as ``tau dy/dt = u - y``, from ``lag_state_mps2`` (``y`` at the period's
       start). The vehicle gets the exact mean of ``y`` over the period,
       ``u + (y0 - u) (tau / T) (1 - exp(-T / tau))``, so that a point mass driven by it has,
       at every control instant, the speed of the continuous lag's response (the dynamics take
       one constant force per period); ``y`` at the end, ``u + (y0 - u) exp(-T / tau)``, is
       the new state. ``lag_s = 0`` delivers the command itself, unchanged.

    Returns ``(command, delivered_mean, new_lag_state)`` [m/s^2]; the caller keeps ``command``
    (for the next jerk limit) and ``new_lag_state``.
    """
    import numpy as np

    u = np.clip(np.asarray(demand_mps2, dtype=float), -max_decel_mps2, max_accel_mps2)
    if max_jerk_mps3 is not None:
        step = max_jerk_mps3 * period_s
        prev = np.asarray(prev_command_mps2, dtype=float)
        u = np.clip(u, prev - step, prev + step)
    if lag_s <= 0.0:
        return u, u, u.copy()
    y0 = np.asarray(lag_state_mps2, dtype=float)
    decay = np.exp(-period_s / lag_s)
    mean = u + (y0 - u) * (lag_s / period_s) * (1.0 - decay)
    end = u + (y0 - u) * decay
    return u, mean, end
