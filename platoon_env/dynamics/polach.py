"""Longitudinal wheel-rail creep force after Polach, with its Hertz contact patch and Kalker c11.

Creep force law (O. Polach, "Creep forces in simulations of traction vehicles running on
adhesion limit", Wear 258 (2005) 992-1000; the saturation form is from O. Polach, "A fast
wheel-rail forces calculation computer code", Vehicle System Dynamics 33 suppl. (1999) 728-739)::

    mu(w) = mu0 ((1 - A) exp(-B |w|) + A)                  w = slip velocity [m/s]
    eps   = G pi a b c11 |s| / (4 Q mu)                    gradient of tangential stress [-]
    F     = (2 Q mu / pi) (kA eps / (1 + (kA eps)^2) + atan(kS eps)) sgn(s),   0 < kS <= kA <= 1

``s`` is the longitudinal creepage (wheel circumferential speed minus vehicle speed, over the
vehicle speed), ``Q`` the wheel load [N], ``a`` the contact semi-axis in the ROLLING direction and
``b`` the lateral one [m], ``G`` the combined shear modulus [Pa], ``c11`` Kalker's longitudinal
creepage coefficient [-]. Polach writes ``eps = (2/3) C pi a^2 b s / (Q mu)`` with the tangential
contact stiffness ``C``; the Kalker-consistent choice ``C = 3 G c11 / (8 a)`` gives the form above.
The first denominator is ``1 + (kA eps)^2`` as in Polach; one public implementation writes
``1 + kA eps^2`` instead, which is a different (wrong) curve for kA < 1.

Properties used by the tests and by the kernel (derivations in ``tests/dynamics/test_polach.py``):

- Initial slope: ``dF/ds (s = 0) = (kA + kS)/2 * G a b c11``. For kA = kS = 1 this is Kalker's
  linear creep coefficient ``f11 = G a b c11``; Polach's reduction factors scale it by (kA+kS)/2.
- Bound: ``|F| < mu(w) Q`` for every creepage (the bracket stays below pi/2 when kS <= kA).
  At zero slip velocity (mu = mu0) F/Q rises monotonically towards mu0 as |s| -> inf, so "mu0 Q"
  is a supremum, not a peak; the falling branch beyond the peak comes only from mu(w) decreasing
  with slip velocity. With kS = 0 the adhesion term alone peaks at (2/pi)(1/2) mu0 Q = mu0 Q / pi.
- Odd in s, exactly zero at s = 0, zero for Q <= 0 (wheel off the rail), finite at V = 0.

The hot functions are ``@njit(cache=True, inline="always")`` and take plain floats; inside
another njit function call them with the arguments spelled out (numba refuses ``f(*tuple)`` calls
to ``inline="always"`` functions; from Python ``*params.kernel_args()`` is fine).

Numerical cost per call: one ``exp`` and one ``atan`` (libm) and three divisions, about 30 ns for
the force and 40 ns for force and slope on the development machine. libm's ``atan`` is kept on
purpose: measured there, it took 12.7 ns against 15.3 ns for a scalar polynomial ``atan``. The kernels
use :func:`polach_creep_force_and_slope_fast` (or its two-wheel form
:func:`polach_creep_force_and_slope_pair`) instead: polynomial ``exp`` and ``atan``, two shared
divisions, no branch, about 11 ns per wheel in the rail kernel's SIMD loop.

Contact patch. :func:`hertz_semi_axes` solves the classical Hertz problem for a wheel (rolling
radius 0.42 m, flat or given transverse profile radius) on a rail (straight, crown radius 0.3 m):
the semi-axis ratio follows from the ratio of relative curvatures through the complete elliptic
integrals K(e), E(e), evaluated by the arithmetic-geometric mean and solved for the ratio by
bisection; see the function's docstring. :func:`hertz_coefficients_mn` gives the tabulated
Hertz coefficients m, n (Timoshenko and Goodier, Theory of Elasticity, section 140) from the
same solution. For the metro defaults at a 65 kN wheel load a = 5.9 mm, b = 4.7 mm (a/b = 1.25);
the documented constant alternative :data:`CONSTANT_SEMI_AXIS_M` (a = b = 6 mm) has the same a
but a 29 % larger area a b, hence a 29 % larger initial creep slope.

Kalker c11. :func:`kalker_c11` is the quadratic fit c11 = 0.32955 g^2 + 0.48538 g + 3.4992,
g = a/b, valid for 0.1 <= g <= 1.3: it reproduces Kalker's table for nu = 0.30 (to 0.4 % for
g <= 1, 2 % at g = 1.3) and diverges beyond. :func:`kalker_c11_table` interpolates Kalker's own
table (Kalker 1990, Three-dimensional elastic bodies in rolling contact, Table E3) at any
nu in [0, 0.5] and 0.1 <= g <= 10; it is the better-sourced choice and the default of
:func:`contact_patch` (at nu = 0.28 the fit is 1.8-3.6 % higher).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from .._validation import ParameterError, check_choice, check_positive, check_range
from .fastmath import _TAN_3PI_8, _TAN_PI_8, ATAN_REDUCED_COEFFS, select_max

#: Shear modulus of wheel and rail steel [Pa] (docs/models/rail.md#polach-creep).
STEEL_SHEAR_MODULUS_PA = 8.4e10
#: Poisson's ratio of wheel and rail steel [-].
STEEL_POISSON = 0.28
#: Documented constant contact semi-axis [m] (a typical value, docs/models/rail.md#polach-creep):
#: a = b = 6 mm, the order of the Hertz solution for a metro wheel (about 65 kN on a 0.42 m wheel
#: and a 0.3 m rail crown).
CONSTANT_SEMI_AXIS_M = 0.006
#: Metro wheel rolling radius [m] (docs/models/rail.md#parameters).
DEFAULT_WHEEL_RADIUS_M = 0.42
#: Rail head crown (transverse profile) radius [m]: 300 mm is the crown radius of the UIC 60 / 60E1
#: rail head, the one that governs a contact on the running band.
DEFAULT_RAIL_CROWN_RADIUS_M = 0.30


@dataclass(frozen=True)
class PolachParams:
    """Polach creep-force parameters of one rail condition (Polach 2005, Wear 258).

    ``k_a``, ``k_s``: reduction factors of Kalker's coefficient in the adhesion and slip areas of
    the contact, ``0 < k_s <= k_a <= 1`` [-]. ``mu0``: static (maximum) friction coefficient [-].
    ``a_ratio``: Polach's A, the ratio mu_inf / mu0 of friction at infinite slip velocity to static
    friction, in (0, 1] [-]. ``b_sm``: Polach's B, the exponential decay rate of friction with slip
    velocity [s/m]. ``shear_modulus_pa``, ``poisson``: elastic constants of steel (used for the
    creep coefficient and the Hertz patch).

    Use :data:`POLACH_DRY` / :data:`POLACH_WET` (or :meth:`dry` / :meth:`wet`), Polach's sets
    fitted to measurements on dry and wet rail.
    """

    k_a: float  #: reduction factor in the adhesion area, kA [-]
    k_s: float  #: reduction factor in the slip area, kS <= kA [-]
    mu0: float  #: static friction coefficient [-]
    a_ratio: float  #: Polach's A = mu_inf / mu0 [-]
    b_sm: float  #: Polach's B, friction decay with slip velocity [s/m]
    shear_modulus_pa: float = STEEL_SHEAR_MODULUS_PA  #: G [Pa]
    poisson: float = STEEL_POISSON  #: nu [-]

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_range(o, "k_a", self.k_a, 0.0, 1.0, lo_open=True)
        # kS <= kA is Polach's condition; it is also what keeps |F| below mu Q (see module doc).
        check_range(o, "k_s", self.k_s, 0.0, self.k_a, lo_open=True)
        check_range(o, "mu0", self.mu0, 0.0, 1.5, lo_open=True)
        check_range(o, "a_ratio", self.a_ratio, 0.0, 1.0, lo_open=True)
        check_range(o, "b_sm", self.b_sm, 0.0, 20.0, unit="s/m")
        check_range(o, "shear_modulus_pa", self.shear_modulus_pa, 1e9, 1e12, unit="Pa")
        check_range(o, "poisson", self.poisson, 0.0, 0.5, hi_open=True)

    @classmethod
    def dry(cls) -> PolachParams:
        """Dry rail: kA 1.00, kS 0.40, mu0 0.55, A 0.40, B 0.60 s/m (Polach 2005)."""
        return cls(k_a=1.00, k_s=0.40, mu0=0.55, a_ratio=0.40, b_sm=0.60)

    @classmethod
    def wet(cls) -> PolachParams:
        """Wet rail: kA 0.30, kS 0.10, mu0 0.30, A 0.40, B 0.20 s/m (Polach 2005)."""
        return cls(k_a=0.30, k_s=0.10, mu0=0.30, a_ratio=0.40, b_sm=0.20)

    def friction_coefficient(self, slip_velocity_mps: float) -> float:
        """mu(w) = mu0 ((1 - A) exp(-B |w|) + A) [-]."""
        return self.mu0 * ((1.0 - self.a_ratio) * math.exp(-self.b_sm * abs(slip_velocity_mps)) + self.a_ratio)

    def as_array(self) -> np.ndarray:
        """The law's coefficients in the kernel's argument order, :data:`POLACH_KERNEL_FIELDS`."""
        return np.array([getattr(self, name) for name in POLACH_KERNEL_FIELDS], dtype=np.float64)

    def kernel_args(self) -> tuple:
        """Same as :meth:`as_array` as a tuple of floats.

        Use: ``polach_creep_force(s, w, Q, a, b, c11, *p.kernel_args())``."""
        return tuple(float(getattr(self, name)) for name in POLACH_KERNEL_FIELDS)


#: Order of the law's coefficients after ``(creepage, speed, Q, a, b, c11)`` in the njit functions.
POLACH_KERNEL_FIELDS = ("k_a", "k_s", "mu0", "a_ratio", "b_sm", "shear_modulus_pa")
assert set(POLACH_KERNEL_FIELDS) <= {f.name for f in fields(PolachParams)}

#: Polach (2005) dry rail.
POLACH_DRY = PolachParams.dry()
#: Polach (2005) wet rail.
POLACH_WET = PolachParams.wet()


# ---------------------------------------------------------------------------------------------
# Creep force (hot path)
# ---------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def polach_creep_force(
    creepage, slip_velocity_mps, wheel_load_n, a_m, b_m, c11, k_a, k_s, mu0, a_ratio, b_sm, shear_modulus_pa
):
    """Longitudinal creep force [N] of one wheel, same sign as ``creepage``.

    Arguments: creepage s [-]; slip velocity w [m/s] (only |w| is used; w = s V); wheel load
    Q [N]; contact semi-axes a (rolling direction), b (lateral) [m]; Kalker c11 [-]; Polach's
    kA, kS [-], mu0 [-], A [-], B [s/m]; shear modulus G [Pa].

    Returns 0 for ``Q <= 0`` (no contact) and for ``s = 0``. The force acts on the wheel along
    the direction of creepage: with s = (omega r - V)/V > 0 (traction) it pushes the vehicle
    forward (F > 0), with s < 0 (braking) backward; the kernel applies -F to the wheel's spin.
    """
    if wheel_load_n <= 0.0:
        return 0.0
    u = abs(creepage)
    mu = mu0 * ((1.0 - a_ratio) * math.exp(-b_sm * abs(slip_velocity_mps)) + a_ratio)
    eps = shear_modulus_pa * math.pi * a_m * b_m * c11 * u / (4.0 * wheel_load_n * mu)
    ka_eps = k_a * eps
    bracket = ka_eps / (1.0 + ka_eps * ka_eps) + math.atan(k_s * eps)
    return math.copysign((2.0 / math.pi) * wheel_load_n * mu * bracket, creepage)


@njit(cache=True, inline="always")
def polach_creep_force_and_slope(
    creepage, vehicle_speed_mps, wheel_load_n, a_m, b_m, c11, k_a, k_s, mu0, a_ratio, b_sm, shear_modulus_pa
):
    """``(F, dF/ds)``: creep force [N] and its exact derivative by creepage [N] at fixed speed.

    Here the slip velocity is taken as ``w = |s| |V|`` with ``V`` = ``vehicle_speed_mps`` (the
    speed the creepage is referred to: s = (omega r - V)/V, hence omega r - V = s V). F equals
    ``polach_creep_force(s, s*V, ...)``. The derivative includes the decay of mu with slip
    velocity. With u = |s|, F = sgn(s) f(u) and dF/ds = f'(u) (even in s)::

        mu'  = dmu/du = -mu0 (1 - A) B |V| exp(-B |V| u)
        eps  = C u / mu,   C = G pi a b c11 / (4 Q),   deps/du = (C / mu)(1 - u mu' / mu)
        h    = kA eps / (1 + (kA eps)^2) + atan(kS eps)
        h'   = kA (1 - (kA eps)^2) / (1 + (kA eps)^2)^2 + kS / (1 + (kS eps)^2)
        f'   = (2 Q / pi) (mu' h + mu h' deps/du)

    At s = 0 this is (kA + kS)/2 G a b c11. Use it for a linearly implicit wheelset-spin update:
    dF/domega = (dF/ds)(r / V). Returns (0, 0) for Q <= 0.
    """
    if wheel_load_n <= 0.0:
        return 0.0, 0.0
    u = abs(creepage)
    speed = abs(vehicle_speed_mps)
    decay = math.exp(-b_sm * speed * u)
    mu = mu0 * ((1.0 - a_ratio) * decay + a_ratio)
    dmu_du = -mu0 * (1.0 - a_ratio) * b_sm * speed * decay
    stiffness = shear_modulus_pa * math.pi * a_m * b_m * c11 / (4.0 * wheel_load_n)  # C above
    eps = stiffness * u / mu
    deps_du = (stiffness / mu) * (1.0 - u * dmu_du / mu)
    ka_eps = k_a * eps
    ks_eps = k_s * eps
    den = 1.0 + ka_eps * ka_eps
    bracket = ka_eps / den + math.atan(ks_eps)
    dbracket = k_a * (1.0 - ka_eps * ka_eps) / (den * den) + k_s / (1.0 + ks_eps * ks_eps)
    scale = (2.0 / math.pi) * wheel_load_n
    force = math.copysign(scale * mu * bracket, creepage)
    slope = scale * (dmu_du * bracket + mu * dbracket * deps_du)
    return force, slope


#: exp(y) on [-0.625, 0]: polynomial of degree 9, lowest power first, constant term exactly 1,
#: fitted in relative error (Lawson-weighted least squares; max error 8e-15)
_EXP_REDUCED_COEFFS = (
    1.0,
    0.9999999999990269,
    0.4999999999400431,
    0.16666666538511965,
    0.04166665313913372,
    0.008333252018073545,
    0.0013885916424609022,
    0.00019773755652997642,
    2.3864904526472092e-05,
    2.0159423060417176e-06,
)


@njit(cache=True, inline="always")
def _exp_nonpositive(x):
    """``exp(x)`` for ``x <= 0`` without a libm call or a branch (relative error below 1e-12 for
    x >= -40, and ``exp(0) = 1`` exactly).

    ``exp(x) = exp(x/64)^64`` with :data:`_EXP_REDUCED_COEFFS` for ``exp(x/64)``, evaluated by
    Estrin's scheme (four dependent steps instead of Horner's nine); below -40 the result
    (< 4e-18) is returned as exp(-40), which is exact enough for Polach's friction decay (it
    multiplies (1 - A) next to A >= 0.4).
    """
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9 = _EXP_REDUCED_COEFFS
    y = select_max(x, -40.0) * (1.0 / 64.0)
    y2 = y * y
    y4 = y2 * y2
    lo = (c0 + c1 * y) + (c2 + c3 * y) * y2
    mid = (c4 + c5 * y) + (c6 + c7 * y) * y2
    p = (lo + mid * y4) + (c8 + c9 * y) * (y4 * y4)
    for _ in range(6):
        p = p * p
    return p


_ATAN_REDUCED_COEFFS = ATAN_REDUCED_COEFFS  # one fit for both kernels (fastmath)


@njit(cache=True, inline="always")
def _atan_nonnegative(y):
    """``atan(y)`` for ``y >= 0`` (including +inf) without a libm call or a branch.

    The classic three-range reduction: ``t = y``, ``(y - 1)/(y + 1)`` or ``-1/y`` (one division)
    puts t in [-tan(pi/8), tan(pi/8)], where :data:`_ATAN_REDUCED_COEFFS` needs only degree 7 in
    t^2 (Estrin's scheme: three dependent steps after t^4), plus 0, pi/4 or pi/2.
    """
    c0, c1, c2, c3, c4, c5, c6, c7 = _ATAN_REDUCED_COEFFS
    mid = y > _TAN_PI_8
    big = y > _TAN_3PI_8
    # the selects with a zero arm are bit masks, not blends
    one_if_mid = 1.0 if mid else 0.0
    num = -1.0 if big else y - one_if_mid
    den = y if big else 1.0 + one_if_mid * y
    offset = (0.25 * math.pi if mid else 0.0) + (0.25 * math.pi if big else 0.0)
    t = num / den
    u = t * t
    u2 = u * u
    lo = (c0 + c1 * u) + (c2 + c3 * u) * u2
    hi = (c4 + c5 * u) + (c6 + c7 * u) * u2
    return offset + t * (lo + hi * (u2 * u2))


# The fast variant in steps, so that the kernels can advance two wheels' chains side by side.


@njit(cache=True, inline="always")
def _fast_friction(u, speed, mu_decaying, mu_inf, b_sm):
    """``mu = mu_decaying exp(-B |V| u) + mu_inf`` (``mu_decaying = mu0 (1 - A)``, ``mu_inf = mu0 A``)
    and ``dmu/du``."""
    b_speed = b_sm * speed
    decaying = mu_decaying * _exp_nonpositive(-b_speed * u)
    return decaying + mu_inf, -b_speed * decaying


@njit(cache=True, inline="always")
def _fast_gradient(u, mu, dmu_du, load, stiffness_load, k_a, k_s):
    """``kA eps``, ``kS eps``, ``deps/du`` and the bracket's two denominators; ``stiffness_load`` is
    ``G pi a b c11 / 4`` (the stiffness C times the load). ``1/Q`` and ``1/mu`` share a division."""
    inv_load_mu = 1.0 / (load * mu)
    stiffness_over_mu = stiffness_load * inv_load_mu
    eps = stiffness_over_mu * u
    deps_du = stiffness_over_mu - eps * (dmu_du * (load * inv_load_mu))
    ka_eps = k_a * eps
    ks_eps = k_s * eps
    return ka_eps, ks_eps, deps_du, 1.0 + ka_eps * ka_eps, 1.0 + ks_eps * ks_eps


@njit(cache=True, inline="always")
def _fast_bracket(ka_eps, ks_eps, den_a, den_s, k_a, k_s):
    """Polach's bracket and its derivative by eps (the two denominators share a division)."""
    inv_dens = 1.0 / (den_a * den_s)
    inv_den_a = den_s * inv_dens
    bracket = ka_eps * inv_den_a + _atan_nonnegative(ks_eps)
    dbracket = k_a * (1.0 - ka_eps * ka_eps) * inv_den_a * inv_den_a + k_s * (den_a * inv_dens)
    return bracket, dbracket


@njit(cache=True, inline="always")
def _fast_result(creepage, contact, load, mu, dmu_du, bracket, dbracket, deps_du):
    scale = (2.0 / math.pi) * load
    force = scale * mu * bracket
    slope = scale * (dmu_du * bracket + mu * dbracket * deps_du)
    return math.copysign(force, creepage) if contact else 0.0, slope if contact else 0.0


@njit(cache=True, inline="always")
def polach_creep_force_and_slope_fast(
    creepage, vehicle_speed_mps, wheel_load_n, a_m, b_m, c11, k_a, k_s, mu0, a_ratio, b_sm, shear_modulus_pa
):
    """:func:`polach_creep_force_and_slope` with polynomial ``atan``/``exp`` for the kernels.

    No libm call (a call inside the kernel's inner loop forces every live floating-point
    register to the stack) and no branch (the kernel evaluates it in SIMD code; a wheel off the
    rail is evaluated at a unit load and masked to zero). Agrees with the exact version to about
    1e-13 of mu0 Q in the force and 1e-10 relative in the slope (``tests/dynamics/test_polach.py``
    allows 1e-10 and 1e-9). :func:`polach_creep_force_and_slope_pair` is the same for two wheels.
    """
    contact = wheel_load_n > 0.0
    load = wheel_load_n if contact else 1.0
    u = abs(creepage)
    mu, dmu_du = _fast_friction(u, abs(vehicle_speed_mps), mu0 * (1.0 - a_ratio), mu0 * a_ratio, b_sm)
    ka_eps, ks_eps, deps_du, den_a, den_s = _fast_gradient(
        u, mu, dmu_du, load, (0.25 * math.pi) * shear_modulus_pa * a_m * b_m * c11, k_a, k_s
    )
    bracket, dbracket = _fast_bracket(ka_eps, ks_eps, den_a, den_s, k_a, k_s)
    return _fast_result(creepage, contact, load, mu, dmu_du, bracket, dbracket, deps_du)


@njit(cache=True, inline="always")
def polach_creep_force_and_slope_pair(
    creepage_a, speed_a, load_a, creepage_b, speed_b, load_b, stiffness_load, k_a, k_s, mu_decaying, mu_inf, b_sm
):
    """:func:`polach_creep_force_and_slope_fast` of two wheels a and b with the same law, in the same
    steps: ``(F_a, dF_a/ds, F_b, dF_b/ds)``.

    The law is one long chain of dependent steps; here the two wheels' chains advance step by
    step side by side, so that both are inside the processor's reordering window and it overlaps
    them (two calls in a row would run one chain after the other). The law's constants enter
    combined: ``stiffness_load = G pi a b c11 / 4``, ``mu_decaying = mu0 (1 - A)``, ``mu_inf = mu0 A``.
    """
    contact_a = load_a > 0.0
    contact_b = load_b > 0.0
    q_a = load_a if contact_a else 1.0
    q_b = load_b if contact_b else 1.0
    u_a = abs(creepage_a)
    u_b = abs(creepage_b)
    mu_a, dmu_a = _fast_friction(u_a, abs(speed_a), mu_decaying, mu_inf, b_sm)
    mu_b, dmu_b = _fast_friction(u_b, abs(speed_b), mu_decaying, mu_inf, b_sm)
    ka_a, ks_a, deps_a, den_aa, den_sa = _fast_gradient(u_a, mu_a, dmu_a, q_a, stiffness_load, k_a, k_s)
    ka_b, ks_b, deps_b, den_ab, den_sb = _fast_gradient(u_b, mu_b, dmu_b, q_b, stiffness_load, k_a, k_s)
    br_a, dbr_a = _fast_bracket(ka_a, ks_a, den_aa, den_sa, k_a, k_s)
    br_b, dbr_b = _fast_bracket(ka_b, ks_b, den_ab, den_sb, k_a, k_s)
    f_a, slope_a = _fast_result(creepage_a, contact_a, q_a, mu_a, dmu_a, br_a, dbr_a, deps_a)
    f_b, slope_b = _fast_result(creepage_b, contact_b, q_b, mu_b, dmu_b, br_b, dbr_b, deps_b)
    return f_a, slope_a, f_b, slope_b


@njit(cache=True, inline="always")
def polach_creep_slope(
    creepage, vehicle_speed_mps, wheel_load_n, a_m, b_m, c11, k_a, k_s, mu0, a_ratio, b_sm, shear_modulus_pa
):
    """dF/ds [N] at fixed vehicle speed (slip velocity |s| |V|); see :func:`polach_creep_force_and_slope`."""
    return polach_creep_force_and_slope(
        creepage, vehicle_speed_mps, wheel_load_n, a_m, b_m, c11, k_a, k_s, mu0, a_ratio, b_sm, shear_modulus_pa
    )[1]


def polach_initial_slope_n(a_m: float, b_m: float, c11: float, params: PolachParams) -> float:
    """dF/ds at s = 0 [N per unit creepage]: (kA + kS)/2 * G a b c11."""
    return 0.5 * (params.k_a + params.k_s) * params.shear_modulus_pa * a_m * b_m * c11


def polach_creep_force_reference(
    creepage, slip_velocity_mps, wheel_load_n, a_m, b_m, c11, k_a, k_s, mu0, a_ratio, b_sm, shear_modulus_pa
):
    """Plain NumPy Polach force, broadcast over array arguments (for tests and plots).

    Written from Polach's own notation rather than the kernel's: tangential contact stiffness
    ``C = 3 G c11 / (8 a)`` and ``eps = (2/3) C pi a^2 b |s| / (Q mu)``; ``np.arctan``.
    """
    s = np.asarray(creepage, dtype=float)
    w = np.asarray(slip_velocity_mps, dtype=float)
    q = np.asarray(wheel_load_n, dtype=float)
    in_contact = q > 0.0
    q_safe = np.where(in_contact, q, 1.0)
    friction = mu0 * (a_ratio + (1.0 - a_ratio) * np.exp(-b_sm * np.abs(w)))
    contact_stiffness = 3.0 * shear_modulus_pa * c11 / (8.0 * a_m)  # Polach's C [N/m^3]
    gradient = (2.0 / 3.0) * contact_stiffness * np.pi * a_m**2 * b_m * np.abs(s) / (q_safe * friction)
    adhesion = k_a * gradient / (1.0 + (k_a * gradient) ** 2)
    slip = np.arctan(k_s * gradient)
    force = np.sign(s) * (2.0 * q_safe * friction / np.pi) * (adhesion + slip)
    return np.where(in_contact, force, 0.0)


# ---------------------------------------------------------------------------------------------
# Contact patch: Hertz semi-axes
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _elliptic_agm(axis_ratio):
    """Complete elliptic integrals for the contact ellipse of semi-axis ratio ``kp = b/a`` in (0, 1].

    The modulus is the eccentricity e = sqrt(1 - kp^2), kp its complement. Returns
    ``(K(e), S/e^2)`` with ``E(e) = K(e) (1 - S)`` and ``S = sum_n 2^(n-1) c_n^2`` from the
    arithmetic-geometric mean (a_0 = 1, b_0 = kp, c_0 = e; K = pi / (2 a_inf); Abramowitz and
    Stegun 17.6). S is carried divided by e^2 through c_{n+1} = c_n^2 / (4 a_{n+1}), so that
    ``K - E = K S`` has no cancellation as the ellipse becomes a circle (S/e^2 -> 1/2 at e = 0).
    """
    e = math.sqrt((1.0 - axis_ratio) * (1.0 + axis_ratio))
    a_n = 1.0
    b_n = axis_ratio
    q_n = 1.0  # c_n / e
    s_over_e2 = 0.5  # n = 0 term: 2^-1 (c_0/e)^2
    weight = 0.5
    for _ in range(40):
        a_next = 0.5 * (a_n + b_n)
        b_n = math.sqrt(a_n * b_n)
        q_n = e * q_n * q_n / (4.0 * a_next)
        a_n = a_next
        weight *= 2.0
        term = weight * q_n * q_n
        s_over_e2 += term
        if term <= 1e-17 * s_over_e2:
            break
    return 0.5 * math.pi / a_n, s_over_e2


@njit(cache=True)
def _hertz_curvature_ratio(axis_ratio):
    """Ratio of relative curvatures (larger / smaller) of the Hertz contact with minor/major axis ``kp``.

    Hertz (Johnson, Contact Mechanics, section 4.2): with a >= b, e^2 = 1 - b^2/a^2,
    A = (p0 b / (E* a^2 e^2)) (K - E) and B = (p0 b / (E* a^2 e^2)) ((a/b)^2 E - K), so
    B/A = ((a/b)^2 E - K) / (K - E) = (1 - S/e^2) / (kp^2 S/e^2). Decreasing in kp, 1 at kp = 1.
    """
    k, s2 = _elliptic_agm(axis_ratio)
    return (1.0 - s2) / (axis_ratio * axis_ratio * s2)


@njit(cache=True)
def _hertz_axis_ratio(curvature_ratio):
    """Minor/major semi-axis ratio kp in (0, 1] for a curvature ratio B/A >= 1 (bisection, 60 steps)."""
    if curvature_ratio <= 1.0:
        return 1.0
    lo = 0.0  # ratio -> inf
    hi = 1.0  # ratio = 1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _hertz_curvature_ratio(mid) > curvature_ratio:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def hertz_coefficients_mn(cos_theta):
    """Hertz coefficients ``(m, n)`` of the tables of Timoshenko and Goodier, section 140.

    The auxiliary angle theta is defined by ``cos(theta) = |B - A| / (A + B)`` with A, B the relative
    curvatures (half the sums of the principal curvatures of both bodies); the semi-axes are
    ``major = m c``, ``minor = n c`` with ``c = (3 Q / (4 E* (A + B)))^(1/3)``, E* = E / (2(1 - nu^2))
    for identical materials. From the solution above: with kp = n/m and B/A = (1 + cos)/(1 - cos),
    ``m^3 = 2 K S/e^2 (1 + B/A) / pi``. m = n = 1 for a circle (theta = 90 deg).
    """
    c = abs(cos_theta)
    if c >= 1.0:
        return math.inf, 0.0
    kp = _hertz_axis_ratio((1.0 + c) / (1.0 - c))
    k, s2 = _elliptic_agm(kp)
    m = (2.0 * k * s2 * (1.0 + (1.0 + c) / (1.0 - c)) / math.pi) ** (1.0 / 3.0)
    return m, kp * m


@njit(cache=True)
def hertz_semi_axes(
    wheel_load_n,
    wheel_radius_m=DEFAULT_WHEEL_RADIUS_M,
    rail_crown_radius_m=DEFAULT_RAIL_CROWN_RADIUS_M,
    wheel_transverse_radius_m=math.inf,
    shear_modulus_pa=STEEL_SHEAR_MODULUS_PA,
    poisson=STEEL_POISSON,
):
    """Hertz contact semi-axes ``(a, b)`` [m]: a along the rolling direction, b lateral.

    Geometry: wheel with longitudinal radius = rolling radius ``wheel_radius_m`` and transverse
    profile radius ``wheel_transverse_radius_m`` (inf = conical/flat tread; positive = convex,
    negative = concave worn tread); rail straight along the track (longitudinal radius inf) with
    transverse crown radius ``rail_crown_radius_m``. Relative curvatures (gap h = A x^2 + B y^2)::

        A = (1/2)(1/R_wheel),   B = (1/2)(1/R_crown + 1/R_wheel_transverse)      [1/m]

    Same steel in both bodies: E = 2 G (1 + nu), E* = E / (2 (1 - nu^2)). The semi-axis ratio
    follows from B/A via the elliptic integrals (:func:`_hertz_curvature_ratio`, bisection to
    1e-18), the major axis lies along the direction of smaller curvature, and
    ``major^3 = 3 Q K S/e^2 / (2 pi E* min(A, B))``. For the defaults (A = 1.19, B = 1.67 1/m,
    theta = 80.4 deg) a/b = 1.25 and a = 5.91 mm, b = 4.72 mm at Q = 65 kN (a, b ~ Q^(1/3)).
    K and E agree with scipy.special to 1e-15 and m, n with Timoshenko's table to its 3 digits.

    ``Q <= 0`` gives (0, 0). Non-positive curvature sums (no Hertz contact) raise ValueError.
    Cost: about 60 AGM evaluations, microseconds; meant for set-up or per control step, not substeps.
    """
    if wheel_load_n <= 0.0:
        return 0.0, 0.0
    curv_x = 0.5 / wheel_radius_m
    curv_y = 0.5 * (1.0 / rail_crown_radius_m + 1.0 / wheel_transverse_radius_m)
    if not (curv_x > 0.0 and curv_y > 0.0):
        raise ValueError(
            "hertz_semi_axes: relative curvatures A = 1/(2 R_wheel) and "
            "B = (1/R_crown + 1/R_wheel_transverse)/2 must both be positive"
        )
    young = 2.0 * shear_modulus_pa * (1.0 + poisson)
    e_star = young / (2.0 * (1.0 - poisson * poisson))
    small = min(curv_x, curv_y)
    kp = _hertz_axis_ratio(max(curv_x, curv_y) / small)
    k, s2 = _elliptic_agm(kp)
    major = (3.0 * wheel_load_n * k * s2 / (2.0 * math.pi * e_star * small)) ** (1.0 / 3.0)
    minor = kp * major
    if curv_x <= curv_y:
        return major, minor  # longer along the rolling direction (the usual tread contact)
    return minor, major


def contact_semi_axes(
    wheel_load_n: float,
    model: str = "hertz",
    wheel_radius_m: float = DEFAULT_WHEEL_RADIUS_M,
    rail_crown_radius_m: float = DEFAULT_RAIL_CROWN_RADIUS_M,
    wheel_transverse_radius_m: float = math.inf,
    shear_modulus_pa: float = STEEL_SHEAR_MODULUS_PA,
    poisson: float = STEEL_POISSON,
) -> tuple[float, float]:
    """``(a, b)`` [m] by ``model``: "hertz" (:func:`hertz_semi_axes`) or "constant" (6 mm, 6 mm).

    The constant patch ignores the load: then eps grows as 1/Q and the initial slope
    (kA + kS)/2 G a b c11 does not depend on Q, a simplification kept for comparisons only.
    """
    check_choice("contact_semi_axes", "model", model, ("hertz", "constant"))
    check_range("contact_semi_axes", "wheel_load_n", wheel_load_n, 0.0, None, unit="N")
    if model == "constant":
        return CONSTANT_SEMI_AXIS_M, CONSTANT_SEMI_AXIS_M
    check_positive("contact_semi_axes", "wheel_radius_m", wheel_radius_m, "m")
    check_positive("contact_semi_axes", "rail_crown_radius_m", rail_crown_radius_m, "m")
    # A concave (worn) tread is allowed as long as it is flatter than the rail crown.
    if wheel_transverse_radius_m == 0.0 or not (1.0 / rail_crown_radius_m + 1.0 / wheel_transverse_radius_m > 0.0):
        raise ParameterError(
            f"contact_semi_axes.wheel_transverse_radius_m = {wheel_transverse_radius_m:.6g} m is outside the "
            f"allowed range (-inf, -{rail_crown_radius_m:.6g}) or (0, inf] m (a concave tread must be "
            f"flatter than the rail crown)"
        )
    a, b = hertz_semi_axes(
        float(wheel_load_n),
        float(wheel_radius_m),
        float(rail_crown_radius_m),
        float(wheel_transverse_radius_m),
        float(shear_modulus_pa),
        float(poisson),
    )
    return float(a), float(b)


# ---------------------------------------------------------------------------------------------
# Kalker's longitudinal creepage coefficient c11
# ---------------------------------------------------------------------------------------------

#: Validity range of the quadratic fit :func:`kalker_c11` in a/b.
KALKER_C11_FIT_RANGE = (0.1, 1.3)


@njit(cache=True)
def kalker_c11_fit(a_over_b):
    """The quadratic fit c11 = 0.32955 g^2 + 0.48538 g + 3.4992, g = a/b, unchecked (njit)."""
    return (0.32955 * a_over_b + 0.48538) * a_over_b + 3.4992


def kalker_c11(a_over_b: float) -> float:
    """Kalker's c11 [-] from the quadratic fit 0.32955 (a/b)^2 + 0.48538 (a/b) + 3.4992.

    a = semi-axis in the rolling direction, b lateral. Range checked here: 0.1 <= a/b <= 1.3
    (:data:`KALKER_C11_FIT_RANGE`), else :class:`ParameterError`.

    What the fit is (measured against Kalker's Table E3, :func:`kalker_c11_table`, asserted in
    ``tests/dynamics/test_polach.py``): it reproduces the nu = 0.30 column of Kalker's table to
    0.4 % for 0.1 <= a/b <= 1 and to 2 % up to a/b = 1.3; against nu = 0.28 (this project's steel)
    it is 1.8-3.6 % high, against nu = 0.25 5-7 % high. So it is a fit for nu ~ 0.3 and
    0.1 <= a/b <= 1 (Kalker's left half-table), usable to 1.3. Beyond that it grows far too fast
    (quadratic against Kalker's gentler rise: +10 % at a/b = 2, x3.5 at a/b = 10), hence the range
    check. The metro default Hertz patch has a/b = 1.25, inside the range.
    """
    lo, hi = KALKER_C11_FIT_RANGE
    check_range("kalker_c11", "a_over_b", a_over_b, lo, hi)
    return float(kalker_c11_fit(float(a_over_b)))


#: Kalker's table of c11 (J.J. Kalker, Three-dimensional elastic bodies in rolling contact,
#: Kluwer 1990, Table E3), rows nu = 0, 0.25, 0.5; columns a/b = 0.1 ... 1.0 then b/a = 0.9 ... 0.1.
KALKER_POISSON_NODES = (0.0, 0.25, 0.5)
KALKER_AXIS_RATIO_NODES = tuple([0.1 * i for i in range(1, 11)] + [1.0 / (0.1 * i) for i in range(9, 0, -1)])
KALKER_C11_TABLE = (
    (2.51, 2.59, 2.68, 2.78, 2.88, 2.98, 3.09, 3.19, 3.29, 3.40, 3.51, 3.65, 3.82, 4.06, 4.37, 4.84, 5.57, 6.96, 10.7),
    (3.31, 3.37, 3.44, 3.53, 3.62, 3.72, 3.81, 3.91, 4.01, 4.12, 4.22, 4.36, 4.54, 4.78, 5.10, 5.57, 6.34, 7.78, 11.7),
    (4.85, 4.81, 4.80, 4.82, 4.83, 4.91, 4.97, 5.05, 5.12, 5.20, 5.30, 5.42, 5.58, 5.80, 6.11, 6.57, 7.34, 8.82, 12.9),
)


def kalker_c11_table(a_over_b: float, poisson: float = STEEL_POISSON) -> float:
    """Kalker's c11 [-] interpolated from Table E3 for 0.1 <= a/b <= 10, 0 <= nu <= 0.5.

    Interpolation: linear in a/b for a/b <= 1 and linear in b/a for a/b >= 1 (the table's own
    uniform abscissae), then the quadratic through the three tabulated Poisson ratios (better than
    linear in nu: at a/b -> 0, where c11 = pi^2 / (4 (1 - nu)) exactly, it is 0.5 % off at
    nu = 0.28 against 1.8 % for linear interpolation between 0.25 and 0.5).
    """
    check_range("kalker_c11_table", "a_over_b", a_over_b, 0.1, 10.0)
    check_range("kalker_c11_table", "poisson", poisson, 0.0, 0.5)
    g = float(a_over_b)
    # Abscissa that makes the nodes uniform: a/b on the left half, 2 - b/a on the right half.
    x = g if g <= 1.0 else 2.0 - 1.0 / g
    xs = np.array([n if n <= 1.0 + 1e-12 else 2.0 - 1.0 / n for n in KALKER_AXIS_RATIO_NODES])
    rows = [float(np.interp(x, xs, np.array(row))) for row in KALKER_C11_TABLE]
    n0, n1, n2 = KALKER_POISSON_NODES
    nu = float(poisson)
    w0 = (nu - n1) * (nu - n2) / ((n0 - n1) * (n0 - n2))
    w1 = (nu - n0) * (nu - n2) / ((n1 - n0) * (n1 - n2))
    w2 = (nu - n0) * (nu - n1) / ((n2 - n0) * (n2 - n1))
    return w0 * rows[0] + w1 * rows[1] + w2 * rows[2]


def contact_patch(
    wheel_load_n: float, params: PolachParams, model: str = "hertz", c11_source: str = "table", **geometry
) -> tuple[float, float, float]:
    """``(a, b, c11)`` for one wheel: semi-axes by ``model`` and c11 by ``c11_source``.

    ``c11_source``: "table" (default: :func:`kalker_c11_table` at ``params.poisson``, Kalker's
    own values) or "fit" (:func:`kalker_c11`, the quadratic fit of docs/models/rail.md#polach-creep,
    which stands for nu ~ 0.3). ``geometry``: the radius keywords of
    :func:`contact_semi_axes`. For Q <= 0 the semi-axes are (0, 0) and c11 is that of a circle.
    """
    check_choice("contact_patch", "c11_source", c11_source, ("fit", "table"))
    a, b = contact_semi_axes(
        wheel_load_n, model, shear_modulus_pa=params.shear_modulus_pa, poisson=params.poisson, **geometry
    )
    ratio = a / b if b > 0.0 else 1.0
    if c11_source == "fit":
        c11 = kalker_c11(ratio)
    else:
        c11 = kalker_c11_table(ratio, params.poisson)
    return a, b, c11


__all__ = [
    "PolachParams",
    "POLACH_DRY",
    "POLACH_WET",
    "POLACH_KERNEL_FIELDS",
    "STEEL_SHEAR_MODULUS_PA",
    "STEEL_POISSON",
    "CONSTANT_SEMI_AXIS_M",
    "DEFAULT_WHEEL_RADIUS_M",
    "DEFAULT_RAIL_CROWN_RADIUS_M",
    "polach_creep_force",
    "polach_creep_force_and_slope",
    "polach_creep_force_and_slope_fast",
    "polach_creep_force_and_slope_pair",
    "polach_creep_slope",
    "polach_initial_slope_n",
    "polach_creep_force_reference",
    "hertz_semi_axes",
    "hertz_coefficients_mn",
    "contact_semi_axes",
    "contact_patch",
    "kalker_c11",
    "kalker_c11_fit",
    "kalker_c11_table",
    "KALKER_C11_FIT_RANGE",
    "KALKER_C11_TABLE",
    "KALKER_POISSON_NODES",
    "KALKER_AXIS_RATIO_NODES",
    "ParameterError",
]
