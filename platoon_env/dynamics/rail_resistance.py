"""Running resistance of rail vehicles: Davis formula and Roeckl's curving resistance.

Units. Speeds enter in m/s (the kernel's unit) and are converted to km/h INSIDE the Davis
formula, whose coefficients are quoted per km/h: v_kmh = 3.6 v_mps. Forces are in N. Masses in
kg, weights with standard gravity g = 9.80665 m/s^2, radii in m, curvature in 1/m.

Sign. :func:`davis_resistance_n` and both Roeckl functions return MAGNITUDES (>= 0). The kernel
applies them against the motion like Coulomb friction: a moving vehicle gets -R sgn(v); a
stopped one gets at most what holds it (the resistance can brake a vehicle to rest but never
push it backwards). For a kernel that prefers a smooth signed force there is
:func:`davis_resistance_force_n`, which ramps the constant term A linearly over a small speed band
|v| < ``static_band_mps`` (default 1 cm/s): it is zero at v = 0, always opposes v, and so cannot
push a stopped train backwards either; inside the band a train on a grade with released brakes
creeps at a few mm/s instead of being held by A.

Davis: R = A + B v + C v^2 (v in km/h). Metro defaults for a 53.3 t 4-axle carriage
(docs/models/rail.md#running-resistance): A = 514 N, B = 1.63 N/(km/h), C = 0.120 N/(km/h)^2,
1.41 kN at 80 km/h; the lead car's aerodynamic term is 2.5 C. These are the modified Davis
formula (AREA; Hay, Railroad Engineering, 2nd ed., Wiley 1982), R [lbf/short ton] = 0.6 + 20/w + 0.01 V + K V^2 / (w n),
w short tons per axle, n axles, V mph, K = 0.07 (conventional equipment), converted to SI for
W = 58.75 short tons, n = 4: A = 512.7 N, B = 1.624 N/(km/h), C = 0.1202 N/(km/h)^2
(:meth:`DavisParams.modified_davis` reproduces them for any mass and axle count).

Roeckl (standard gauge; e.g. D. Wende, Fahrdynamik des Schienenverkehrs, Teubner 2003):
specific curving resistance r = 650 / (R - 55) N/kN for R >= 300 m and 500 / (R - 30) N/kN for
R < 300 m, per kN of vehicle weight. The two branches do not meet at 300 m (2.65 vs 1.85 N/kN):
the formula is empirical and the jump (about 0.4 kN for a 53.3 t car) is kept as published.
Radii below :data:`ROECKL_MIN_RADIUS_M` = 50 m (far below any metro main-line curve; depot
curves start near 60-100 m) are clamped there, so that the 1/(R - 30) pole is never reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from .._validation import ParameterError, check_nonnegative, check_positive, check_range

#: Standard gravity [m/s^2].
STANDARD_GRAVITY_MPS2 = 9.80665
#: km/h per m/s.
KMH_PER_MPS = 3.6
#: Smallest radius Roeckl's formula is evaluated at [m]; tighter curves are clamped to it.
ROECKL_MIN_RADIUS_M = 50.0
#: Radius at which Roeckl's formula switches branch [m].
ROECKL_BRANCH_RADIUS_M = 300.0

_LBF_N = 4.4482216152605  # pound-force in N
_SHORT_TON_KG = 907.18474
_MPH_KMH = 1.609344


@njit(cache=True, inline="always")
def davis_resistance_n(speed_mps, a_n, b_n_per_kmh, c_n_per_kmh2):
    """Davis running resistance magnitude R = A + B v + C v^2 [N], v = 3.6 |speed_mps| in km/h.

    ``a_n`` [N], ``b_n_per_kmh`` [N/(km/h)], ``c_n_per_kmh2`` [N/(km/h)^2]. Returns A at
    standstill (the breakaway value); apply against the motion (see the module docstring).
    """
    v_kmh = KMH_PER_MPS * abs(speed_mps)
    return a_n + v_kmh * (b_n_per_kmh + c_n_per_kmh2 * v_kmh)


@njit(cache=True, inline="always")
def davis_resistance_force_n(velocity_mps, a_n, b_n_per_kmh, c_n_per_kmh2, static_band_mps):
    """Signed Davis resistance along +x [N]: -(A sat(v / band) + B v_kmh + C v_kmh |v_kmh|).

    Opposes ``velocity_mps`` [m/s] everywhere, is 0 at v = 0 and continuous; the constant term A
    is ramped linearly over |v| < ``static_band_mps`` (band <= 0: a plain sign, still 0 at v = 0).
    The B and C terms are odd and continuous by themselves and are not regularised.
    """
    v_kmh = KMH_PER_MPS * velocity_mps
    if static_band_mps > 0.0:
        ramp = velocity_mps / static_band_mps
        if ramp > 1.0:
            ramp = 1.0
        elif ramp < -1.0:
            ramp = -1.0
    else:
        ramp = 1.0 if velocity_mps > 0.0 else (-1.0 if velocity_mps < 0.0 else 0.0)
    return -(a_n * ramp + v_kmh * (b_n_per_kmh + c_n_per_kmh2 * abs(v_kmh)))


@njit(cache=True, inline="always")
def roeckl_specific_resistance_n_per_kn(radius_m):
    """Roeckl's specific curving resistance [N per kN of weight] at curve radius |radius_m| [m].

    650/(R - 55) for R >= 300 m, 500/(R - 30) for R < 300 m; R = inf (straight) gives 0;
    R < 50 m is clamped to 50 m (R = 0 therefore gives the 50 m value: straight track is inf).
    """
    r = abs(radius_m)
    if r == math.inf:
        return 0.0
    if r < ROECKL_MIN_RADIUS_M:
        r = ROECKL_MIN_RADIUS_M
    if r >= ROECKL_BRANCH_RADIUS_M:
        return 650.0 / (r - 55.0)
    return 500.0 / (r - 30.0)


@njit(cache=True, inline="always")
def roeckl_curving_resistance_n(mass_kg, radius_m):
    """Roeckl curving resistance magnitude [N] of a vehicle of ``mass_kg`` in a curve of radius [m].

    F = r(R) [N/kN] * m g / 1000 [kN]. Straight track: radius = inf -> 0. Prefer
    :func:`roeckl_curving_resistance_n_from_curvature` where the route stores curvature.
    """
    return roeckl_specific_resistance_n_per_kn(radius_m) * mass_kg * STANDARD_GRAVITY_MPS2 * 1e-3


@njit(cache=True, inline="always")
def roeckl_curving_resistance_n_from_curvature(mass_kg, curvature_1pm):
    """Roeckl curving resistance magnitude [N] from the track curvature kappa = 1/R [1/m] (either sign).

    Same law written in curvature so that straight track is kappa = 0 (no infinity):
    r = 650 k / (1 - 55 k) for k <= 1/300, 500 k / (1 - 30 k) above, k clamped to 1/50 m^-1.
    """
    k = abs(curvature_1pm)
    if k == 0.0:
        return 0.0
    if k > 1.0 / ROECKL_MIN_RADIUS_M:
        k = 1.0 / ROECKL_MIN_RADIUS_M
    if k <= 1.0 / ROECKL_BRANCH_RADIUS_M:
        specific = 650.0 * k / (1.0 - 55.0 * k)
    else:
        specific = 500.0 * k / (1.0 - 30.0 * k)
    return specific * mass_kg * STANDARD_GRAVITY_MPS2 * 1e-3


@dataclass(frozen=True)
class DavisParams:
    """Davis coefficients of one rail vehicle, R = A + B v + C v^2 with v in km/h.

    Defaults: metro carriage of 53.3 t on 4 axles (see the module docstring for their
    modified-Davis origin). ``lead_car_c_multiplier`` scales C for the leading car of a train
    (nose pressure; 2-3x is usual, docs/models/rail.md#running-resistance), validated in [1, 5].
    ``static_band_mps`` is the band of
    :func:`davis_resistance_force_n`, [0, 0.5] m/s.
    """

    a_n: float = 514.0  #: A [N]
    b_n_per_kmh: float = 1.63  #: B [N/(km/h)]
    c_n_per_kmh2: float = 0.120  #: C [N/(km/h)^2] (trailing car)
    lead_car_c_multiplier: float = 2.5  #: C of the leading car / C [-]
    static_band_mps: float = 0.01  #: regularisation band of the signed form [m/s]

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_nonnegative(o, "a_n", self.a_n, "N")
        check_nonnegative(o, "b_n_per_kmh", self.b_n_per_kmh, "N/(km/h)")
        check_nonnegative(o, "c_n_per_kmh2", self.c_n_per_kmh2, "N/(km/h)^2")
        check_range(o, "lead_car_c_multiplier", self.lead_car_c_multiplier, 1.0, 5.0)
        check_range(o, "static_band_mps", self.static_band_mps, 0.0, 0.5, unit="m/s")

    @classmethod
    def modified_davis(cls, mass_kg: float, axles: int = 4, drag_k: float = 0.07, **kwargs) -> DavisParams:
        """Coefficients from the modified Davis formula for a vehicle of ``mass_kg`` on ``axles`` axles.

        R [lbf] = W (0.6 + 20 / w) + 0.01 W V + K V^2, W short tons, w = W / n, V mph, K [lbf/mph^2]
        (0.07 conventional equipment); converted to N and km/h. 53.3 t, 4 axles:
        A = 512.7 N, B = 1.624 N/(km/h), C = 0.1202 N/(km/h)^2.
        """
        check_positive(cls.__name__, "mass_kg", mass_kg, "kg")
        check_range(cls.__name__, "axles", axles, 1, 64)
        if int(axles) != axles:
            raise ParameterError(f"{cls.__name__}.axles = {axles!r} must be a whole number of axles in [1, 64]")
        check_positive(cls.__name__, "drag_k", drag_k, "lbf/mph^2")
        tons = mass_kg / _SHORT_TON_KG
        per_axle = tons / axles
        a = tons * (0.6 + 20.0 / per_axle) * _LBF_N
        b = 0.01 * tons * _LBF_N / _MPH_KMH
        c = drag_k * _LBF_N / _MPH_KMH**2
        return cls(a_n=a, b_n_per_kmh=b, c_n_per_kmh2=c, **kwargs)

    def coefficients(self, lead_car: bool = False) -> tuple[float, float, float]:
        """``(A, B, C)`` for :func:`davis_resistance_n`; C times the multiplier for the lead car."""
        c = self.c_n_per_kmh2 * (self.lead_car_c_multiplier if lead_car else 1.0)
        return float(self.a_n), float(self.b_n_per_kmh), float(c)

    def resistance_n(self, speed_mps: float, lead_car: bool = False) -> float:
        """Magnitude R [N] at ``speed_mps`` (Python convenience around the njit function)."""
        return float(davis_resistance_n(float(speed_mps), *self.coefficients(lead_car)))


__all__ = [
    "DavisParams",
    "davis_resistance_n",
    "davis_resistance_force_n",
    "roeckl_specific_resistance_n_per_kn",
    "roeckl_curving_resistance_n",
    "roeckl_curving_resistance_n_from_curvature",
    "STANDARD_GRAVITY_MPS2",
    "KMH_PER_MPS",
    "ROECKL_MIN_RADIUS_M",
    "ROECKL_BRANCH_RADIUS_M",
]
