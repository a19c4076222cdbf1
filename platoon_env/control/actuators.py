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


def car_actuation_batch(force_n, speed_mps, *, wheel_radius_m, max_drive_force_n, max_drive_power_w,
                        max_friction_brake_force_n, max_regen_brake_force_n=0.0, max_regen_brake_power_w=0.0):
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
    return car_actuation_batch(force_n, speed_mps, wheel_radius_m=p.wheel_radius_m,
                               max_drive_force_n=p.max_drive_force_n, max_drive_power_w=p.max_drive_power_w,
                               max_friction_brake_force_n=p.max_friction_brake_force_n,
                               max_regen_brake_force_n=p.max_regen_brake_force_n,
                               max_regen_brake_power_w=p.max_regen_brake_power_w)
