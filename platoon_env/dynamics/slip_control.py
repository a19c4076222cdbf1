"""Wheel slip and slide protection: anti-lock brakes and traction control (cars), wheel-slide
protection and anti-slip control (trains), as they act in the vehicle: at every substep of the
compiled kernels, on each axle (car) or wheelset (train).

A brake or traction demand beyond adhesion makes a real wheel lock or spin up; the force then
falls to the sliding value (a locked car tyre on a wet road gives about 0.6 of its peak; wet
rail's friction falls with the slip velocity). Production systems instead modulate the demand
with a rule-based cycle on the measured wheel slip (Bosch, *Automotive Handbook*, chapter on
ABS/TCS: pressure dump, hold and reapply phases; EN 15595, *Railway applications - Braking -
Wheel slide protection*, for the rail equivalent). This module models that cycle with one
**modulation factor** ``lambda`` in [0, 1] per axle or wheelset, which multiplies the torques
demanded on it (brake pressure, motor torque):

- slip speed in the demand's direction: ``e = d (Omega r - v)``, ``d`` = +1 for a traction
  demand (excess = spinning up), -1 for a brake demand (excess = locking), 0 for none or a
  controller switched off;
- reference speed ``v_ref = max(|v|, v_floor)`` (below the floor the thresholds become fixed slip
  speeds, so that a wheel may stop with the vehicle at the end of a stop);
- **dump** when ``e > dump_slip v_ref``: ``lambda`` falls at ``dump_rate_per_s``; **reapply**
  when ``e < reapply_slip v_ref``: it rises at ``reapply_rate_per_s``; **hold** in between;
  ``lambda`` is clipped to [0, 1].

The wheel speed is the model's own and ``v`` is the axle's (wheelset's) translational speed: an
ideal vehicle reference speed, where a real controller estimates it from all wheels and an
accelerometer. A wheel that is not over-slipping keeps ``lambda = 1`` exactly (the demand is
passed through bit for bit), so normal braking and traction are unchanged. The rule is
branch-free (selects only), so the kernels' SIMD loops keep vectorising.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from .._validation import ParameterError, check_range
from .fastmath import select_max, select_min


@dataclass(frozen=True)
class SlipControlParams:
    """Thresholds and rates of the slip controller of one vehicle (see the module docstring).

    ``brakes``: anti-lock (cars) / wheel-slide protection (trains) on the brake demand;
    ``traction``: traction control / anti-slip control on the traction demand. The defaults are
    the car's (:meth:`car`); :meth:`train` gives the train's, :meth:`off` switches both off.
    """

    brakes: bool = True  #: modulate brake demands (ABS, WSP)
    traction: bool = True  #: modulate traction demands (TCS, anti-slip)
    #: dump above this slip (slip speed over the reference speed) [-]; beyond the tyre's peak
    #: (0.11-0.16 for the MF 5.2 tyre, dry to wet); typical ABS slip targets are 0.1-0.2
    dump_slip: float = 0.20
    #: reapply below this slip [-]; between the two the factor holds
    reapply_slip: float = 0.10
    #: the reference speed's floor [m/s]: below it the thresholds are slip speeds of
    #: ``dump_slip * floor`` and ``reapply_slip * floor`` (a wheel stops with a car below 0.4 m/s)
    speed_floor_mps: float = 2.0
    dump_rate_per_s: float = 25.0  #: fall of the factor while dumping [1/s] (full release in 40 ms)
    reapply_rate_per_s: float = 8.0  #: rise of the factor while reapplying [1/s]

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("brakes", "traction"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{o}.{name} = {getattr(self, name)!r} must be True or False")
        check_range(o, "reapply_slip", self.reapply_slip, 0.0, 1.0, lo_open=True)
        check_range(o, "dump_slip", self.dump_slip, self.reapply_slip, 2.0)
        check_range(o, "speed_floor_mps", self.speed_floor_mps, 0.05, 50.0, unit="m/s")
        check_range(o, "dump_rate_per_s", self.dump_rate_per_s, 0.1, 1000.0, unit="1/s")
        check_range(o, "reapply_rate_per_s", self.reapply_rate_per_s, 0.1, 1000.0, unit="1/s")

    @classmethod
    def car(cls) -> SlipControlParams:
        """Passenger-car ABS and traction control (the defaults)."""
        return cls()

    @classmethod
    def train(cls) -> SlipControlParams:
        """Metro wheel-slide protection and anti-slip control, per wheelset: dump beyond 10 %
        creepage, reapply below 5 %, with a 10 m/s floor (fixed slip speeds of 1.0 and 0.5 m/s,
        3.6 and 1.8 km/h, below 36 km/h): beyond the wet-rail adhesion peak (Polach: 7 % at
        20 m/s, 17 % at 3 m/s) and far above the creepage of normal braking (below 1 %)."""
        return cls(dump_slip=0.10, reapply_slip=0.05, speed_floor_mps=10.0, dump_rate_per_s=6.0, reapply_rate_per_s=2.0)

    @classmethod
    def off(cls) -> SlipControlParams:
        """No protection: demands beyond adhesion lock or spin the wheels."""
        return cls(brakes=False, traction=False)


@njit(cache=True, inline="always")
def slip_control_factor(
    factor, slip_speed, speed, direction, dump_slip, reapply_slip, speed_floor, dump_step, reapply_step
):
    """The modulation factor after one substep: dump, hold or reapply (branch-free).

    ``slip_speed = Omega r - v`` and ``speed = v`` of the wheel [m/s]; ``direction``: +1
    traction, -1 brake, 0 none (the factor then recovers to 1); ``dump_step`` and
    ``reapply_step``: the rates times the substep (zero for a frozen vehicle)."""
    excess = direction * slip_speed
    reference = select_max(abs(speed), speed_floor)
    change = (
        -dump_step if excess > dump_slip * reference else (reapply_step if excess < reapply_slip * reference else 0.0)
    )
    return select_min(select_max(factor + change, 0.0), 1.0)
