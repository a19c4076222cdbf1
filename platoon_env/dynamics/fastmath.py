"""Branch-free elementary functions for the inner loops of the compiled kernels.

The Magic Formula needs two ``atan``, one ``sin`` and one ``exp`` per tyre per substep, and
libm's versions (or any version with data-dependent branches) dominate the car kernel. These
replacements are short polynomials after a branch-free range reduction, so the compiler turns
them into straight-line (and SIMD) code. The polynomials are evaluated by Estrin's scheme, which
halves the dependency chain of Horner's rule: the kernels are bound by that latency.

=================================  =====================  ================================
function                           domain                 accuracy (tested)
=================================  =====================  ================================
:func:`atan_ratio_nonnegative`     ``atan(y/d)``,          <= 3.6e-9 rad absolute
                                   ``y >= 0, d > 0``
:func:`sin_nonnegative`            ``0 <= x <= 3 pi/2``   <= 3.4e-9 absolute
:func:`fast_exp_small`             ``|x| <= 2.5``         <= 2.1e-8 relative, ``exp(0) = 1``
:func:`small_angle_sin_cos`        ``|x| <= 0.35`` rad    <= 3e-13 absolute
=================================  =====================  ================================

Their accuracy is chosen for the tyre law, which the project allows 1e-6 of the exact formula
(relative to the peak force): with these it stays within 2e-8 (``tests/dynamics/test_tyre.py``),
and each shorter polynomial is a few steps fewer on every tyre's chain, every substep (degree 4
instead of 7 for ``atan`` and ``sin``, 7 instead of 11 for ``exp``: the 6-car kernel went from
58.5 to 54.5 ns per car-substep). One degree less would cost ``atan`` 5e-7 and ``exp`` 5e-7, too
close to the allowance. The ``*_np`` twins evaluate the same polynomials on NumPy arrays for the
reference implementation, so kernel and reference agree to rounding; the reference can also
run with NumPy's exact functions, which changes a 1,000-substep trajectory by 3e-7 (tested).
Polach's creep law keeps its own degree-7 ``atan`` (:data:`ATAN_REDUCED_COEFFS`, 3e-13).
:func:`select_min` and :func:`select_max` are Python's ``min`` and ``max`` as plain selects,
for the SIMD loops; :func:`propagating_min` and :func:`propagating_max` are NumPy's
``minimum`` and ``maximum`` (NaN in, NaN out) for the control kernels.

Domains: the Magic Formula argument ``C atan(.)`` stays within ``3 pi/2`` for ``C <= 3``;
``exp`` is called with ``pKx3 * dfz`` and ``dfz`` is clamped (see :mod:`.tyre`); carbody and
bogie pitch beyond 0.35 rad is flagged as a numerical failure by the kernels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI_2 = 0.5 * math.pi
#: :func:`fast_exp_small` is accurate for ``|x| <=`` this
EXP_SMALL_DOMAIN = 2.5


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


@njit(cache=True, inline="always")
def propagating_min(a: float, b: float) -> float:
    """``np.minimum(a, b)`` on two floats: the smaller, or NaN when either is NaN.

    The control kernels (actuation, cruise law, brake blending) replace NumPy array code and
    must give its results, NaN included, so that a platoon whose state blew up is flagged as
    before instead of being clipped back into range."""
    return a if (a < b or a != a) else b


@njit(cache=True, inline="always")
def propagating_max(a: float, b: float) -> float:
    """``np.maximum(a, b)`` on two floats: the larger, or NaN when either is NaN."""
    return a if (a > b or a != a) else b


#: atan(t) = t P(t^2) for |t| <= tan(pi/8): P of degree 7, lowest power first, fitted to
#: atan(t)/t in relative error (Lawson-weighted least squares; max error 3e-13 rad absolute,
#: 8e-13 relative, over the whole reduced range). Polach's creep law (:mod:`.polach`) uses it.
ATAN_REDUCED_COEFFS = (
    0.9999999999992911,
    -0.3333333327970349,
    0.1999999331591743,
    -0.14285395771466974,
    0.11103610801586249,
    -0.08993870715398718,
    0.0697979123451571,
    -0.03774836161487388,
)
#: The tyre law's fits (see the module docstring for why they are shorter). Each is a
#: Lawson-weighted least-squares (near-minimax) fit, lowest power first:
#: atan(t) = t P(t^2) on |t| <= tan(pi/8), P of degree 4, max error 3.6e-9 rad absolute;
ATAN_REDUCED_DEG4_COEFFS = (
    0.9999999056572791,
    -0.33332204731981885,
    0.19961980687149616,
    -0.13754940789494713,
    0.07734923492065482,
)
#: sin(x) = x S(x^2) on |x| <= pi/2, S of degree 4, max error 3.4e-9 absolute;
SIN_DEG4_COEFFS = (
    0.9999999766078373,
    -0.1666664764582353,
    0.00833290000730997,
    -0.00019800908791248184,
    2.5905102720436e-06,
)
#: exp(x) = E(x)^4 on |x| <= 2.5, E(x) ~ exp(x/4) = 1 + x Q(x) of degree 7 (E(0) = 1 exactly),
#: max relative error of E 5.2e-9, of exp 2.1e-8.
EXP_DEG7_COEFFS = (
    1.0,
    0.25000000571296055,
    0.03125001576247263,
    0.002604158718834005,
    0.00016274453489081918,
    8.140424507153618e-06,
    3.435720314325097e-07,
    1.1965948069209142e-08,
)
_TAN_PI_8 = math.tan(math.pi / 8.0)
_TAN_3PI_8 = math.tan(3.0 * math.pi / 8.0)


@njit(cache=True, inline="always")
def _poly7(u, c0, c1, c2, c3, c4, c5, c6, c7):
    """``c0 + c1 u + ... + c7 u^7`` by Estrin's scheme: three dependent steps after ``u^4``
    instead of Horner's seven, so the latency of the chain is about halved."""
    u2 = u * u
    lo = (c0 + c1 * u) + (c2 + c3 * u) * u2
    hi = (c4 + c5 * u) + (c6 + c7 * u) * u2
    return lo + hi * (u2 * u2)


@njit(cache=True, inline="always")
def atan_ratio_nonnegative(a: float, b: float) -> float:
    """``atan(a / b)`` for ``a >= 0`` (``+inf`` included) and ``b > 0``, without forming
    ``a / b``, by the classic three-range reduction: ``t = a/b``, ``(a - b)/(a + b)`` or
    ``-b/a`` (one division in all) lies in ``[-tan(pi/8), tan(pi/8)]``, where
    :data:`ATAN_REDUCED_DEG4_COEFFS` needs only degree 4 in ``t^2``, plus 0, pi/4 or pi/2.

    The range tests need only the inputs, so they run beside the division. Callers whose
    argument has a sign (the Magic Formula) carry its magnitude through the chain and apply the
    sign once at the end, off the chain of dependent steps. A slightly negative ``a`` (rounding)
    gives a slightly negative result, continuously.
    """
    c0, c1, c2, c3, c4 = ATAN_REDUCED_DEG4_COEFFS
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
    return offset + t * (((c0 + c1 * u) + (c2 + c3 * u) * u2) + c4 * (u2 * u2))


@njit(cache=True, inline="always")
def _sin_folded(x):
    """``sin(x)`` for ``|x| <= pi/2``: :data:`SIN_DEG4_COEFFS` by Estrin's scheme."""
    s0, s1, s2, s3, s4 = SIN_DEG4_COEFFS
    u = x * x
    u2 = u * u
    return x * (((s0 + s1 * u) + (s2 + s3 * u) * u2) + s4 * (u2 * u2))


@njit(cache=True, inline="always")
def sin_nonnegative(x: float) -> float:
    """``sin(x)`` for ``0 <= x <= 3 pi/2``: folds into [-pi/2, pi/2] by ``sin(x) = sin(pi - x)``,
    one test (a slightly negative ``x`` from rounding is served too)."""
    return _sin_folded(math.pi - x if x > _PI_2 else x)


@njit(cache=True, inline="always")
def fast_exp_small(x: float) -> float:
    """``exp(x)`` for ``|x| <= 2.5``: ``E(x)^4`` with ``E`` of :data:`EXP_DEG7_COEFFS` (the
    argument scaling ``x/4`` is folded into the coefficients, two squarings).

    A libm call inside the inner loop would also force every live floating-point register to
    the stack (they are all caller-saved).
    """
    e0, e1, e2, e3, e4, e5, e6, e7 = EXP_DEG7_COEFFS
    p = _poly7(x, e0, e1, e2, e3, e4, e5, e6, e7)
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


# ---- NumPy twins for the reference implementation (same polynomials, array arguments, any
# sign: the reference evaluates the Magic Formula as written) ----

_ATAN_REDUCED_HIGH_FIRST = ATAN_REDUCED_DEG4_COEFFS[::-1]


def fast_atan_np(x):
    x = np.asarray(x, dtype=float)
    a = np.abs(x)
    mid = a > _TAN_PI_8
    big = a > _TAN_3PI_8
    t = np.where(big, -1.0, np.where(mid, a - 1.0, a)) / np.where(big, a, np.where(mid, a + 1.0, 1.0))
    r = (
        np.where(mid, 0.25 * math.pi, 0.0)
        + np.where(big, 0.25 * math.pi, 0.0)
        + t * np.polyval(_ATAN_REDUCED_HIGH_FIRST, t * t)
    )
    return np.where(x < 0.0, -r, r)


_SIN_COEFFS_HIGH_FIRST = SIN_DEG4_COEFFS[::-1]
_EXP_COEFFS_HIGH_FIRST = EXP_DEG7_COEFFS[::-1]


def fast_sin_np(x):
    x = np.asarray(x, dtype=float)
    x = np.where(x > _PI_2, math.pi - x, np.where(x < -_PI_2, -math.pi - x, x))
    return x * np.polyval(_SIN_COEFFS_HIGH_FIRST, x * x)


def fast_exp_small_np(x):
    p = np.polyval(_EXP_COEFFS_HIGH_FIRST, np.asarray(x, dtype=float))
    return (p * p) ** 2
