"""Coupler with a polymer draft gear: slack, hardening loading curve, velocity-switched unloading.

Model after the draft-gear work of Cole, Spiryagin and Wu (C. Cole, "Longitudinal train
dynamics", in Handbook of Railway Vehicle Dynamics, CRC 2006; Wu, Spiryagin, Cole, "Advanced
dynamic modelling for friction draft gears", VSD 53 (2015); Spiryagin et al., Design and
Simulation of Rail Vehicles, CRC 2014, ch. 5), reduced to a smooth, memoryless form
(docs/models/rail.md#couplers) so that a compiled kernel can evaluate it at every substep.

Sign convention (quote this one)
--------------------------------
``rel_disp_m`` x = (x_front_car - x_rear_car) - nominal coupled distance, i.e. positive =
EXTENSION (draft), negative = compression (buff). ``rel_vel_mps`` = dx/dt = v_front - v_rear.
The returned F is positive in TENSION. The coupler pulls the cars together in tension:
**force on the REAR car = +F (along +x), force on the FRONT car = -F.** In buff (x < 0) F < 0
pushes the rear car back and the front car forward.

Force law
---------
With half slack h = s/2, effective deflection x_e = sgn(x) max(|x| - h, 0), effective travel
x_t = travel - h (the gear is solid once |x| reaches ``travel_m``) and d = |x_e|::

    gear deflection   g = min(d, x_t)
    loading curve     f_L(g) = k0 g + k3 g^3,   k3 = (F_t - k0 x_t) / x_t^3   (f_L(x_t) = F_t)
    unloading curve   f_U(g) = eta f_L(g)
    loading weight    z = sgn(x) v / v_t   (z > 0: |x_e| increasing = loading)
                      w = 0 for z <= -1,  1 for z >= 1,  1/2 + z (3 - z^2)/4 between
    elastic           F_el = sgn(x) [ (eta + (1 - eta) w) f_L(g) + k_lock max(d - x_t, 0) ]
    damping           F_d  = c v min(d / delta, 1)
    F = F_el + F_d

Choices and why:

- **Loading curve.** The cubic hardening polynomial is parametrised by its value at the end of
  travel ``force_at_travel_n`` (default 0.8 MN, inside the 0.6-1 MN capacity of a metro polymer
  gear) and the initial stiffness k0 (default 5 MN/m, typical 2-10 MN/m). Defaults:
  x_t = 59.5 mm, k3 = 2.386e9 N/m^3, f_L(x_t) = 0.800 MN, tangent at the end of travel
  3 F_t / x_t - 2 k0 = 30.3 MN/m, below the lock-up stiffness 80 MN/m. A polynomial needs no
  transcendental function in the kernel's inner loop; ``force_at_travel_n >= k0 x_t`` is enforced
  so that the curve hardens (never softens).
- **Switch.** The C1 cubic smoothstep over the band |v| <= v_t replaces tanh: it is a polynomial
  (no ``tanh`` per substep), and it is exactly the pure loading or unloading curve outside the band,
  as in the Cole-type models; force is continuous in v and its v-derivative is continuous too.
  At sgn(x) flips (x = 0) w jumps, but only where the elastic force is zero (inside the slack,
  or at x = 0 when s = 0), so F stays continuous.
- **Memoryless hysteresis.** Loading/unloading is decided by the velocity, not by a stored
  state, so the full loop area 2 (1 - eta) int f_L appears only for motions faster than v_t.
  Inside the band w ~ 1/2 + (3/4) z, and the force carries a viscous-like part
  (3/4)(1 - eta) f_L v / v_t: a very slow cycle rides the mean curve (1 + eta)/2 f_L and
  dissipates in proportion to its speed, closing the loop as the frequency goes to 0. Polymer
  gears' hysteresis is rate dependent too; quasi-static creep below v_t is not modelled.
- **Damping engagement.** The damper acts only when the gear is in contact; switching it on at
  the slack boundary would make F jump by c v. It is ramped in linearly over the first
  ``damping_engagement_m`` (delta, default 0.2 mm) of effective deflection, which keeps F
  continuous; the ramp adds c |v| / delta to the tangent stiffness (1.5 MN/m at 1 cm/s).
- **Lock-up.** Beyond the travel the gear is solid: the gear force stays at its end-of-travel
  value (still blended by w) and a linear lock-up spring k_lock (|x_e| - x_t) is added, continuous
  at the travel.

Properties (asserted in ``tests/dynamics/test_coupler.py``): F(-x, -v) = -F(x, v); F = 0 within
the slack; F continuous in x and v; dF/dx = k_lock beyond the travel; energy dissipated per cycle
~ 2 (1 - eta) int_0^X_e f_L plus the damper's c int v^2 dt.

:func:`draft_gear_force` is ``@njit(cache=True, inline="always")`` (about 8 ns per call, no
transcendental function); inside njit code call it with the arguments spelled out (numba refuses
``*tuple`` calls to inline functions).

Step-size bounds for the kernel: :func:`coupler_stiffness_bound` (max dF/dx) and
:func:`coupler_damping_bound` (max dF/dv; the switch makes this large, c + 0.75 (1 - eta)
F_t / v_t = 3.2e7 N s/m with the defaults).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .._validation import ParameterError, check_nonnegative, check_positive, check_range


@dataclass(frozen=True)
class DraftGearParams:
    """Polymer draft gear of one coupler (SI units; defaults: metro tight-lock coupler).

    Ranges validated (and typical values, docs/models/rail.md#couplers):

    - ``slack_m`` total free play s, [0, 0.05] m (tight-lock 0-2 mm; the wide upper limit admits
      freight auto-couplers, about 25 mm). Default 1 mm.
    - ``travel_m`` |x| at which the gear goes solid (slack included), [0.01, 0.2] m and > s/2
      (typical 40-75 mm). Default 60 mm.
    - ``initial_stiffness_npm`` k0, slope of the loading curve at zero deflection, > 0 (typical
      2-10 MN/m). Default 5 MN/m.
    - ``force_at_travel_n`` F_t = f_L at the end of travel, >= k0 (travel - s/2) so the curve
      hardens. Default 0.8 MN.
    - ``unloading_ratio`` eta = f_U / f_L, (0, 1] (typical 0.5-0.7). Default 0.6.
    - ``switch_velocity_mps`` v_t, half-width of the loading/unloading switch band, (0, 1] m/s
      (typical 5-10 mm/s). Default 7.5 mm/s.
    - ``damping_nspm`` c, >= 0 (typical 10-50 kN s/m). Default 30 kN s/m.
    - ``damping_engagement_m`` delta, deflection over which the damper engages, (0, 0.01] m.
      Default 0.2 mm.
    - ``lockup_stiffness_npm`` k_lock beyond the travel, > 0 (typical 50-100 MN/m). Default 80 MN/m.
    - ``capacity_n`` rated capacity, > 0 (0.6-1 MN); used only for reporting and warnings by
      the caller (never changes the force). Default 1 MN.
    """

    slack_m: float = 0.001
    travel_m: float = 0.060
    initial_stiffness_npm: float = 5.0e6
    force_at_travel_n: float = 0.8e6
    unloading_ratio: float = 0.6
    switch_velocity_mps: float = 0.0075
    damping_nspm: float = 3.0e4
    damping_engagement_m: float = 2.0e-4
    lockup_stiffness_npm: float = 8.0e7
    capacity_n: float = 1.0e6

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_range(o, "slack_m", self.slack_m, 0.0, 0.05, unit="m")
        check_range(o, "travel_m", self.travel_m, 0.01, 0.2, unit="m")
        if not self.travel_m > 0.5 * self.slack_m:
            raise ParameterError(
                f"{o}.travel_m = {self.travel_m:.6g} m is outside the allowed range "
                f"(slack_m/2, 0.2] = ({0.5 * self.slack_m:.6g}, 0.2] m: the travel must exceed half the slack"
            )
        check_positive(o, "initial_stiffness_npm", self.initial_stiffness_npm, "N/m")
        min_force = self.initial_stiffness_npm * self.effective_travel_m
        try:
            check_range(o, "force_at_travel_n", self.force_at_travel_n, min_force, None, unit="N")
        except ParameterError as err:
            raise ParameterError(
                f"{err} (the loading curve must harden: force_at_travel_n >= initial_stiffness_npm * "
                f"(travel_m - slack_m/2) = {min_force:.6g} N)"
            ) from None
        check_range(o, "unloading_ratio", self.unloading_ratio, 0.0, 1.0, lo_open=True)
        check_range(o, "switch_velocity_mps", self.switch_velocity_mps, 0.0, 1.0, lo_open=True, unit="m/s")
        check_nonnegative(o, "damping_nspm", self.damping_nspm, "N s/m")
        check_range(o, "damping_engagement_m", self.damping_engagement_m, 0.0, 0.01, lo_open=True, unit="m")
        check_positive(o, "lockup_stiffness_npm", self.lockup_stiffness_npm, "N/m")
        check_positive(o, "capacity_n", self.capacity_n, "N")

    @property
    def effective_travel_m(self) -> float:
        """x_t = travel - slack/2: gear deflection at which it goes solid [m]."""
        return self.travel_m - 0.5 * self.slack_m

    @property
    def hardening_npm3(self) -> float:
        """k3 = (F_t - k0 x_t) / x_t^3 of the loading curve f_L = k0 g + k3 g^3 [N/m^3]."""
        x_t = self.effective_travel_m
        return (self.force_at_travel_n - self.initial_stiffness_npm * x_t) / x_t**3

    def loading_force_n(self, gear_deflection_m):
        """f_L(g) = k0 g + k3 g^3 for 0 <= g <= x_t [N] (NumPy-broadcast)."""
        g = np.asarray(gear_deflection_m, dtype=float)
        return g * (self.initial_stiffness_npm + self.hardening_npm3 * g * g)

    def as_array(self) -> np.ndarray:
        """Kernel arguments after (rel_disp, rel_vel), in :data:`DRAFT_GEAR_KERNEL_FIELDS` order."""
        return np.array(self.kernel_args(), dtype=np.float64)

    def kernel_args(self) -> tuple:
        """``draft_gear_force(x, v, *params.kernel_args())``."""
        return (
            float(self.slack_m),
            float(self.travel_m),
            float(self.initial_stiffness_npm),
            float(self.hardening_npm3),
            float(self.unloading_ratio),
            float(self.switch_velocity_mps),
            float(self.damping_nspm),
            float(self.lockup_stiffness_npm),
            float(self.damping_engagement_m),
        )


#: Names of :meth:`DraftGearParams.kernel_args`, in order (``hardening_npm3`` is derived).
DRAFT_GEAR_KERNEL_FIELDS = (
    "slack_m",
    "travel_m",
    "initial_stiffness_npm",
    "hardening_npm3",
    "unloading_ratio",
    "switch_velocity_mps",
    "damping_nspm",
    "lockup_stiffness_npm",
    "damping_engagement_m",
)


@njit(cache=True, inline="always")
def draft_gear_force(
    rel_disp_m,
    rel_vel_mps,
    slack_m,
    travel_m,
    initial_stiffness_npm,
    hardening_npm3,
    unloading_ratio,
    switch_velocity_mps,
    damping_nspm,
    lockup_stiffness_npm,
    damping_engagement_m,
):
    """Coupler force F [N], positive in tension; +F on the REAR car, -F on the FRONT car.

    ``rel_disp_m`` = extension x [m] (positive = draft), ``rel_vel_mps`` = dx/dt [m/s]; then the
    parameters in :data:`DRAFT_GEAR_KERNEL_FIELDS` order (``DraftGearParams.kernel_args()``).
    See the module docstring for the law. No allocation, no transcendental function.
    """
    half_slack = 0.5 * slack_m
    deflection = abs(rel_disp_m) - half_slack  # |x_e| where positive
    direction = 1.0 if rel_disp_m > 0.0 else -1.0
    effective_travel = travel_m - half_slack
    # selects rather than branches (the kernel evaluates a row of couplers whose regimes change
    # from one substep to the next): every term is evaluated and finite
    gear = deflection if deflection < effective_travel else effective_travel
    loading = gear * (initial_stiffness_npm + hardening_npm3 * gear * gear)
    z = direction * rel_vel_mps / switch_velocity_mps  # > 0 while |x_e| grows (loading)
    weight = 1.0 if z >= 1.0 else (0.0 if z <= -1.0 else 0.5 + z * (0.75 - 0.25 * z * z))
    elastic = loading * (unloading_ratio + (1.0 - unloading_ratio) * weight)
    lockup = lockup_stiffness_npm * (deflection - effective_travel)
    elastic = elastic + lockup if deflection > effective_travel else elastic
    engagement = deflection / damping_engagement_m
    engagement = 1.0 if engagement > 1.0 else engagement
    force = direction * elastic + damping_nspm * engagement * rel_vel_mps
    return force if deflection > 0.0 else 0.0  # inside the slack: no contact, no force (and no damping)


def draft_gear_force_scalar(rel_disp_m: float, rel_vel_mps: float, params: DraftGearParams) -> float:
    """Python-callable wrapper of :func:`draft_gear_force` (tests, plots)."""
    return float(draft_gear_force(float(rel_disp_m), float(rel_vel_mps), *params.kernel_args()))


def coupler_stiffness_bound(params: DraftGearParams, rel_speed_mps: float = 0.0) -> float:
    """Maximum tangent stiffness max_x |dF/dx| [N/m] at relative speeds up to ``rel_speed_mps``.

    The elastic part peaks either at the end of travel on the loading curve,
    f_L'(x_t) = k0 + 3 k3 x_t^2 = 3 F_t / x_t - 2 k0, or beyond it, k_lock. The damper's
    engagement ramp adds c |v| / delta. Defaults: max(30.3e6, 80e6) = 8.0e7 N/m at v = 0.
    For an explicit integrator: omega_max = sqrt(bound / m_reduced), keep omega_max dt well below 2.
    """
    elastic = max(
        params.initial_stiffness_npm + 3.0 * params.hardening_npm3 * params.effective_travel_m**2,
        params.lockup_stiffness_npm,
    )
    return elastic + params.damping_nspm * abs(rel_speed_mps) / params.damping_engagement_m


def coupler_damping_bound(params: DraftGearParams) -> float:
    """Maximum max_v |dF/dv| [N s/m]: c + (1 - eta) F_t max|dw/dv| = c + 0.75 (1 - eta) F_t / v_t.

    The loading/unloading switch acts like a strong damper inside its band (defaults: 3.2e7 N s/m);
    an explicit step must satisfy dt * bound / m_reduced < 2 (1.25 ms for 20 t at the defaults).
    """
    switch = 0.75 * (1.0 - params.unloading_ratio) * params.force_at_travel_n / params.switch_velocity_mps
    return params.damping_nspm + switch


def hysteresis_energy_per_cycle_j(params: DraftGearParams, amplitude_m: float) -> float:
    """Area between loading and unloading curves for a full cycle x = +-amplitude [J].

    2 (1 - eta) int_0^{X_e} f_L(g) dg = 2 (1 - eta)(k0 X_e^2 / 2 + k3 X_e^4 / 4), X_e = min(|X| - s/2, x_t)
    (the lock-up spring is elastic and adds no area). Valid for cycles much faster than v_t.
    """
    x_e = min(max(abs(amplitude_m) - 0.5 * params.slack_m, 0.0), params.effective_travel_m)
    work = 0.5 * params.initial_stiffness_npm * x_e**2 + 0.25 * params.hardening_npm3 * x_e**4
    return 2.0 * (1.0 - params.unloading_ratio) * work


__all__ = [
    "DraftGearParams",
    "DRAFT_GEAR_KERNEL_FIELDS",
    "draft_gear_force",
    "draft_gear_force_scalar",
    "coupler_stiffness_bound",
    "coupler_damping_bound",
    "hysteresis_energy_per_cycle_j",
]
