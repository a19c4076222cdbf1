"""Branch-free elementary functions for the inner loops of the compiled kernels.

The Magic Formula needs two ``atan``, one ``sin`` and one ``exp`` per tyre per substep, and
libm's versions (or any version with data-dependent branches) dominate the car kernel. These
replacements are short polynomials after a branch-free range reduction, so the compiler turns
them into straight-line (and SIMD) code. The polynomials are evaluated by Estrin's scheme, which
halves the dependency chain of Horner's rule: the kernels are bound by that latency.

================================  =====================  =================================
function                          domain                 accuracy (tested)
================================  =====================  =================================
:func:`fast_atan`                 all reals, +-inf       <= 3e-13 rad absolute
:func:`fast_atan_ratio`           ``atan(y/d)``          <= 3e-13 rad absolute
:func:`fast_sin`                  ``|x| <= 3 pi/2``      <= 1e-15 absolute
:func:`fast_exp_small`            ``|x| <= 2.5``         <= 1e-13 relative, ``exp(0) = 1``
:func:`small_angle_sin_cos`       ``|x| <= 0.35`` rad    <= 3e-13 absolute
================================  =====================  =================================

With these the tyre law stays within 2e-10 of the exact formula (``np.arctan``/``np.sin``,
relative to the peak force), far inside the 1e-6 the project allows. The ``*_np`` twins
evaluate the same polynomials on NumPy arrays for the reference implementation, so kernel and
reference agree to rounding. :func:`select_min` and :func:`select_max` are Python's ``min`` and
``max`` as plain selects, for the SIMD loops.

Domains: the Magic Formula argument ``C atan(.)`` stays within ``3 pi/2`` for ``C <= 3``;
``exp`` is called with ``pKx3 * dfz`` and ``dfz`` is clamped (see :mod:`.tyre`); carbody and
bogie pitch beyond 0.35 rad is flagged as a numerical failure by the kernels.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI_2 = 0.5 * math.pi


@njit(cache=True, inline="always")
def select_min(a: float, b: float) -> float:
    """``min(a, b)`` exactly as Python's (``a`` unless ``b < a``), as a bare compare-and-select.

    Numba compiles the builtin ``min``/``max`` into a call that LLVM's loop vectoriser rejects
    ("instruction cannot be vectorized"), so the SIMD loops use these instead.
    """
    return b if b < a else a


@njit(cache=True, inline="always")
def select_max(a: float, b: float) -> float:
    """``max(a, b)`` exactly as Python's (``a`` unless ``b > a``); see :func:`select_min`."""
    return b if b > a else a


#: atan(t) = t P(t^2) for |t| <= tan(pi/8): P of degree 7, lowest power first, fitted to
#: atan(t)/t in relative error (Lawson-weighted least squares; max error 3e-13 rad absolute,
#: 8e-13 relative, over the whole reduced range).
ATAN_REDUCED_COEFFS = (
    0.9999999999992911, -0.3333333327970349, 0.1999999331591743, -0.14285395771466974,
    0.11103610801586249, -0.08993870715398718, 0.0697979123451571, -0.03774836161487388,
)
_TAN_PI_8 = math.tan(math.pi / 8.0)
_TAN_3PI_8 = math.tan(3.0 * math.pi / 8.0)
#: sin(x) = x * S(x^2) on [-pi/2, pi/2]: Chebyshev interpolant of degree 7 in x^2, lowest power
#: first (max error 6e-16)
SIN_COEFFS = (
    0.9999999999999999, -0.16666666666666072, 0.008333333333282756, -0.00019841269824861897,
    2.7557316609073673e-06, -2.505188194671259e-08, 1.6048168318165643e-10, -7.374387503862757e-13,
)
_S0, _S1, _S2, _S3, _S4, _S5, _S6, _S7 = SIN_COEFFS
#: exp(x) = E(x)^4 on [-2.5, 2.5], E(x) ~ exp(x/4): 1 + x times the Chebyshev interpolant of degree
#: 10 of (exp(x/4) - 1)/x, lowest power first (exp(0) = 1 exactly; max relative error 6e-14)
EXP_COEFFS = (
    1.0, 0.25, 0.03125000000001282, 0.0026041666666669133, 0.00016276041662563657,
    8.138020832544903e-06, 3.390842381417188e-07, 1.2110150755868616e-08, 3.7842875547380067e-10,
    1.0512024862059247e-11, 2.64953856983638e-13, 6.014151657283829e-15,
)
_E0, _E1, _E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11 = EXP_COEFFS


@njit(cache=True, inline="always")
def _poly7(u, c0, c1, c2, c3, c4, c5, c6, c7):
    """``c0 + c1 u + ... + c7 u^7`` by Estrin's scheme: three dependent steps after ``u^4``
    instead of Horner's seven, so the latency of the chain is about halved."""
    u2 = u * u
    lo = (c0 + c1 * u) + (c2 + c3 * u) * u2
    hi = (c4 + c5 * u) + (c6 + c7 * u) * u2
    return lo + hi * (u2 * u2)


@njit(cache=True, inline="always")
def _poly11(u, c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11):
    """``c0 + c1 u + ... + c11 u^11`` by Estrin's scheme (see :func:`_poly7`)."""
    u2 = u * u
    u4 = u2 * u2
    lo = (c0 + c1 * u) + (c2 + c3 * u) * u2
    mid = (c4 + c5 * u) + (c6 + c7 * u) * u2
    hi = (c8 + c9 * u) + (c10 + c11 * u) * u2
    return (lo + mid * u4) + hi * (u4 * u4)


@njit(cache=True, inline="always")
def fast_atan_ratio(y: float, d: float) -> float:
    """``atan(y / d)`` without forming ``y / d``, by the classic three-range reduction: with
    ``a = |y|``, ``b = |d|``, ``t = a/b``, ``(a - b)/(a + b)`` or ``-b/a`` (one division in all)
    lies in ``[-tan(pi/8), tan(pi/8)]``, where :data:`ATAN_REDUCED_COEFFS` needs only degree 7
    in ``t^2``, plus 0, pi/4 or pi/2.

    The range tests and the sign need only the inputs, so they run beside the division; the
    sign and the offset enter as ``offset + (+-t) P(t^2)``, prepared while the polynomial runs,
    so that a single multiply-add follows it on the dependency chain.
    """
    c0, c1, c2, c3, c4, c5, c6, c7 = ATAN_REDUCED_COEFFS
    a = abs(y)
    b = abs(d)
    negative = (y < 0.0) != (d < 0.0)
    mid = a > _TAN_PI_8 * b
    big = a > _TAN_3PI_8 * b
    num = -b if big else (a - b if mid else a)
    den = a if big else (a + b if mid else b)
    # one select chain on the two tests (big implies mid); a sum of two selects compiles to
    # shuffles of the compare masks between vector widths
    offset = 0.5 * math.pi if big else (0.25 * math.pi if mid else 0.0)
    t = num / den
    u = t * t
    u2 = u * u
    lo = (c0 + c1 * u) + (c2 + c3 * u) * u2
    hi = (c4 + c5 * u) + (c6 + c7 * u) * u2
    signed_t = -t if negative else t
    return (-offset if negative else offset) + signed_t * (lo + hi * (u2 * u2))


@njit(cache=True, inline="always")
def fast_atan(x: float) -> float:
    """``atan(x)``: :func:`fast_atan_ratio` of ``x / 1``, one division."""
    return fast_atan_ratio(x, 1.0)


@njit(cache=True, inline="always")
def fast_sin(x: float) -> float:
    """``sin(x)`` for ``|x| <= 3 pi/2``: folds into [-pi/2, pi/2] by ``sin(x) = sin(+-pi - x)``
    (both tests on the argument itself, so they run side by side), then :data:`SIN_COEFFS`."""
    x = math.pi - x if x > _PI_2 else (-math.pi - x if x < -_PI_2 else x)
    return x * _poly7(x * x, _S0, _S1, _S2, _S3, _S4, _S5, _S6, _S7)


@njit(cache=True, inline="always")
def fast_exp_small(x: float) -> float:
    """``exp(x)`` for ``|x| <= 2.5``: ``E(x)^4`` with ``E`` of :data:`EXP_COEFFS` (the argument
    scaling ``x/4`` is folded into the coefficients, two squarings).

    A libm call inside the inner loop would also force every live floating-point register to
    the stack (they are all caller-saved).
    """
    p = _poly11(x, _E0, _E1, _E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11)
    p = p * p
    return p * p


_SIN_TAYLOR = (1.0, -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0)
_COS_TAYLOR = (1.0, -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0)


@njit(cache=True, inline="always")
def small_angle_sin_cos(x: float):
    """``(sin x, cos x)`` for pitch angles ``|x| <= 0.35`` rad: Taylor to ``x^9`` and ``x^10``
    (truncation ``0.35^11/11! = 2e-13``), as polynomials in ``u = x^2`` by Estrin's scheme:
    the pitch opens each substep's chain (kinematics, tyre loads, Magic Formula), so its
    latency counts."""
    s0, s1, s2, s3, s4 = _SIN_TAYLOR
    c0, c1, c2, c3, c4, c5 = _COS_TAYLOR
    u = x * x
    u2 = u * u
    s = x * (((s0 + s1 * u) + (s2 + s3 * u) * u2) + s4 * (u2 * u2))
    c = ((c0 + c1 * u) + (c2 + c3 * u) * u2) + (c4 + c5 * u) * (u2 * u2)
    return s, c


# ---- NumPy twins for the reference implementation (same polynomials, array arguments) ----

_ATAN_REDUCED_HIGH_FIRST = ATAN_REDUCED_COEFFS[::-1]


def fast_atan_np(x):
    x = np.asarray(x, dtype=float)
    a = np.abs(x)
    mid = a > _TAN_PI_8
    big = a > _TAN_3PI_8
    t = np.where(big, -1.0, np.where(mid, a - 1.0, a)) / np.where(big, a, np.where(mid, a + 1.0, 1.0))
    r = np.where(mid, 0.25 * math.pi, 0.0) + np.where(big, 0.25 * math.pi, 0.0) + t * np.polyval(
        _ATAN_REDUCED_HIGH_FIRST, t * t)
    return np.where(x < 0.0, -r, r)


_SIN_COEFFS_HIGH_FIRST = SIN_COEFFS[::-1]
_EXP_COEFFS_HIGH_FIRST = EXP_COEFFS[::-1]


def fast_sin_np(x):
    x = np.asarray(x, dtype=float)
    x = np.where(x > _PI_2, math.pi - x, np.where(x < -_PI_2, -math.pi - x, x))
    return x * np.polyval(_SIN_COEFFS_HIGH_FIRST, x * x)


def fast_exp_small_np(x):
    p = np.polyval(_EXP_COEFFS_HIGH_FIRST, np.asarray(x, dtype=float))
    return (p * p) ** 2
