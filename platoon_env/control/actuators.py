"""From a longitudinal force demand to what a vehicle's equipment applies (brake blending).

The paper's Fig. 3: a traction/brake (T/B) force request is split into traction, dynamic brake
(DB) and friction brake (FB); a brake request takes the DB first and the FB for the rest, and
every part is limited by its envelope at the current speed and load. For trains the split is
:func:`platoon_env.dynamics.rail_params.distribute_train_force`; for cars it is here.

The computations are numba kernels over (B, V) arrays that write into preallocated outputs and
honour an ``active`` (B,) mask (:func:`actuate_acceleration_kernel`, :func:`car_actuation_kernel`),
so that the environments' compiled control step can call them; the public functions broadcast
their arguments and call the same kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .._arrays import flat_float, flat_floats
from ..dynamics.car_params import CarParams, car_regen_brake_limit_at, car_traction_limit_at
from ..dynamics.fastmath import propagating_max, propagating_min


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
    drive, brake, traction, regen, friction = car_actuation_arrays(p, float(force_n), float(speed_mps))
    return CarActuation(float(drive), float(brake), float(traction), float(regen), float(friction))


@njit(cache=True, inline="always")
def _car_blend(
    force_n,
    speed_mps,
    wheel_radius_m,
    max_drive_force_n,
    max_drive_power_w,
    max_friction_brake_force_n,
    max_regen_brake_force_n,
    max_regen_brake_power_w,
):
    """The blending of one car: ``(drive_torque, brake_torque, traction, regen, friction)``."""
    if force_n >= 0.0:
        traction = propagating_min(force_n, car_traction_limit_at(speed_mps, max_drive_force_n, max_drive_power_w))
        return traction * wheel_radius_m, 0.0, traction, 0.0, 0.0
    # NaN demands take this branch too and stay NaN (the plant zeroes them and the kernel flags the platoon)
    need = -force_n
    regen = propagating_min(need, car_regen_brake_limit_at(speed_mps, max_regen_brake_force_n, max_regen_brake_power_w))
    friction = propagating_min(need - regen, max_friction_brake_force_n)
    return -regen * wheel_radius_m, friction * wheel_radius_m, 0.0, regen, friction


@njit(cache=True, error_model="numpy")
def car_actuation_kernel(
    force_n,
    speed_mps,
    active,
    wheel_radius_m,
    max_drive_force_n,
    max_drive_power_w,
    max_friction_brake_force_n,
    max_regen_brake_force_n,
    max_regen_brake_power_w,
    drive_torque_out,
    brake_torque_out,
    traction_out,
    regen_brake_out,
    friction_brake_out,
):
    """The brake blending of :func:`car_actuation` for (B, V) cars of one type, in place.

    Signature: ``force_n`` (B, V) T/B demands at the road [N], ``speed_mps`` (B, V), ``active``
    (B,) bool (other platoons' outputs are left untouched), ``wheel_radius_m`` and the five
    envelope scalars of :meth:`CarParams.envelope_kernel_args
    <platoon_env.dynamics.CarParams.envelope_kernel_args>` (``actuation_kernel_args(p)`` gives
    all six), then the (B, V) outputs: ``drive_torque_out`` (traction > 0 or regenerative brake
    < 0) and ``brake_torque_out`` (friction, >= 0) [N m], ``traction_out``,
    ``regen_brake_out``, ``friction_brake_out`` [N] (brakes as magnitudes).
    """
    n_platoons, n_cars = force_n.shape
    for b in range(n_platoons):
        if not active[b]:
            continue
        for i in range(n_cars):
            drive, brake, traction, regen, friction = _car_blend(
                force_n[b, i],
                speed_mps[b, i],
                wheel_radius_m,
                max_drive_force_n,
                max_drive_power_w,
                max_friction_brake_force_n,
                max_regen_brake_force_n,
                max_regen_brake_power_w,
            )
            drive_torque_out[b, i] = drive
            brake_torque_out[b, i] = brake
            traction_out[b, i] = traction
            regen_brake_out[b, i] = regen
            friction_brake_out[b, i] = friction


@njit(cache=True, error_model="numpy")
def _car_actuation_elementwise(force, speed, radius, drive_f, drive_p, friction_f, regen_f, regen_p, outs):
    # every argument a flat array of one length (car_actuation_batch broadcasts them)
    for k in range(force.size):
        drive, brake, traction, regen, friction = _car_blend(
            force[k], speed[k], radius[k], drive_f[k], drive_p[k], friction_f[k], regen_f[k], regen_p[k]
        )
        outs[0, k] = drive
        outs[1, k] = brake
        outs[2, k] = traction
        outs[3, k] = regen
        outs[4, k] = friction


def actuation_kernel_args(p: CarParams) -> tuple[float, ...]:
    """``(wheel_radius_m, *p.envelope_kernel_args())``: the parameters of
    :func:`car_actuation_kernel` for cars of type ``p``, in its argument order."""
    return (float(p.wheel_radius_m),) + p.envelope_kernel_args()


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
    shape, flat = flat_floats(
        force_n,
        speed_mps,
        wheel_radius_m,
        max_drive_force_n,
        max_drive_power_w,
        max_friction_brake_force_n,
        max_regen_brake_force_n,
        max_regen_brake_power_w,
    )
    outs = np.empty((5, flat[0].size))
    _car_actuation_elementwise(*flat, outs)
    return tuple(out.reshape(shape) for out in outs)


def car_actuation_arrays(p: CarParams, force_n, speed_mps):
    """:func:`car_actuation_batch` with the envelope of ``p``, for arrays of cars of that type
    (any shape; one :func:`car_actuation_kernel` call)."""
    shape, (f, v) = flat_floats(force_n, speed_mps)
    rows = (-1, shape[-1]) if len(shape) > 1 else (1, f.size)
    f2, v2 = f.reshape(rows), v.reshape(rows)
    outs = np.empty((5,) + f2.shape)
    car_actuation_kernel(f2, v2, np.ones(f2.shape[0], dtype=np.bool_), *actuation_kernel_args(p), *outs)
    return tuple(out.reshape(shape) for out in outs)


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


@njit(cache=True, error_model="numpy")
def actuate_acceleration_kernel(
    demand_mps2,
    prev_command_mps2,
    lag_state_mps2,
    max_accel_mps2,
    max_decel_mps2,
    max_jerk_mps3,
    emergency,
    active,
    period_s,
    lag_s,
    command_out,
    delivered_mean_out,
    lag_state_out,
):
    """One control period of the followers' actuation (:func:`actuate_acceleration`), in place.

    Signature: ``demand_mps2``, ``prev_command_mps2``, ``lag_state_mps2`` (B, N) [m/s^2];
    per platoon (B,): ``max_accel_mps2``, ``max_decel_mps2`` (magnitude), ``max_jerk_mps3``
    (``inf``: no jerk limit), ``emergency`` bool (an emergency brake: no deceleration limit
    but the brakes', no jerk limit), ``active`` bool (other platoons' outputs are left
    untouched); ``period_s`` [s], ``lag_s`` [s] (0: no lag); outputs (B, N): ``command_out``,
    ``delivered_mean_out``, ``lag_state_out``. The outputs may be the input arrays themselves
    (``command_out`` is ``prev_command_mps2``, ``lag_state_out`` is ``lag_state_mps2``: an
    update in place), each element is read before it is written.
    """
    n_platoons, n_followers = demand_mps2.shape
    lagged = lag_s > 0.0
    decay = math.exp(-period_s / lag_s) if lagged else 0.0
    lag_over_period = lag_s / period_s if lagged else 0.0
    for b in range(n_platoons):
        if not active[b]:
            continue
        upper = max_accel_mps2[b]
        lower = -math.inf if emergency[b] else -max_decel_mps2[b]
        jerk_step = max_jerk_mps3[b] * period_s
        jerk_limited = not emergency[b] and jerk_step < math.inf
        for i in range(n_followers):
            u = propagating_min(propagating_max(demand_mps2[b, i], lower), upper)
            if jerk_limited:
                prev = prev_command_mps2[b, i]
                u = propagating_min(propagating_max(u, prev - jerk_step), prev + jerk_step)
            if lagged:
                y0 = lag_state_mps2[b, i]
                delivered_mean_out[b, i] = u + (y0 - u) * lag_over_period * (1.0 - decay)
                lag_state_out[b, i] = u + (y0 - u) * decay
            else:
                delivered_mean_out[b, i] = u
                lag_state_out[b, i] = u
            command_out[b, i] = u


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
    (for the next jerk limit) and ``new_lag_state``. The limits broadcast like the arrays;
    the computation is :func:`actuate_acceleration_kernel` (one element per row here).
    """
    jerk = math.inf if max_jerk_mps3 is None else max_jerk_mps3
    states = [np.asarray(a, dtype=float) for a in (demand_mps2, prev_command_mps2, lag_state_mps2)]
    limits = [np.asarray(a, dtype=float) for a in (max_accel_mps2, max_decel_mps2, jerk)]
    shape = np.broadcast(*states, *limits).shape
    # rows of the kernel: the last axis (e.g. (B, N): platoons and followers) when the limits are
    # one per row (scalars or (B, 1), as the envs give them), else one element per row
    rows = shape[:-1] + (1,) if shape else (1,)
    if any(a.ndim and a.shape[-1] != 1 for a in limits) or np.broadcast(*limits, np.empty(rows)).shape != rows:
        rows = shape
    n_rows = math.prod(rows)
    demand, prev, state = (flat_float(a, shape).reshape(n_rows, -1) for a in states)
    accel, decel, jerk = (flat_float(a, rows) for a in limits)
    outs = np.empty((3,) + demand.shape)
    flags = np.zeros((2, n_rows), dtype=np.bool_)  # (no emergency, every row active)
    flags[1] = True
    actuate_acceleration_kernel(
        demand, prev, state, accel, decel, jerk, flags[0], flags[1], float(period_s), float(lag_s), *outs
    )
    return tuple(out.reshape(shape) for out in outs)
