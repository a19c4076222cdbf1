"""Ride comfort: ISO 2631-1:1997 frequency weightings and weighted RMS; Sperling's index.

ISO 2631-1:1997, *Mechanical vibration and shock -- Evaluation of human exposure to
whole-body vibration -- Part 1: General requirements*, Annex A, defines each frequency
weighting as a product of analogue transfer functions of ``p = j 2 pi f`` (``w_i = 2 pi f_i``)::

    band-limiting high-pass   H_h(p) = 1 / (1 + sqrt(2) w1/p + (w1/p)^2)
    band-limiting low-pass    H_l(p) = 1 / (1 + sqrt(2) p/w2 + (p/w2)^2)     (2nd-order Butterworth)
    a-v transition            H_t(p) = (1 + p/w3) / (1 + p/(Q4 w4) + (p/w4)^2)
    upward step               H_s(p) = (1 + p/(Q5 w5) + (p/w5)^2) / (1 + p/(Q6 w6) + (p/w6)^2) * (w5/w6)^2
    weighting                 W(p)   = H_h H_l H_t H_s

with the parameters of Table A.1 (Hz):

    ====  ====  ===  =====  =====  ====  ====  ====  ====  ====
          f1    f2   f3     f4     Q4    f5    Q5    f6    Q6
    ====  ====  ===  =====  =====  ====  ====  ====  ====  ====
    Wk    0.4   100  12.5   12.5   0.63  2.37  0.91  3.35  0.91
    Wd    0.4   100  2.0    2.0    0.63  --    --    --    --
    ====  ====  ===  =====  =====  ====  ====  ====  ====  ====

``Wk`` is the principal weighting for vertical (z) seat vibration, ``Wd`` for horizontal
(x, y). The step term has DC gain ``(f5/f6)^2 = 0.50`` and unit gain at high frequency; with
it this form reproduces the standard's Table 3 (``|Wk|`` = 0.482 at 1 Hz, 0.967 at 4 Hz,
1.039 at 5 Hz, 1.054 at 6.3 Hz) to its three printed digits.

The comfort categories are those of ISO 2631-1 Annex C.2.3 (public transport, weighted RMS
``a_w`` in m/s^2); see :func:`comfort_category_iso2631` for how the overlapping ranges are
resolved.

Sperling's ride index (Sperling and Betzhold 1956; in the form of Garg and Dukkipati,
*Dynamics of Railway Vehicle Systems*, 1984) is evaluated with the smooth vertical weighting
``B(f)`` and ``Wz = 4.42 a_w^0.3``; see :func:`sperling_index` for the unit convention.

Both weighted RMS values are computed in the frequency domain (see
:func:`iso2631_weighted_rms`), which applies the weighting's exact magnitude at every FFT bin
instead of a discretised filter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import ParameterError, check_choice, check_nonnegative, check_positive
from .spectra import _as_signals, _detrend_linear, _per_signal


@dataclass(frozen=True)
class Iso2631WeightingParams:
    """Parameters of one ISO 2631-1:1997 weighting (Table A.1); frequencies in Hz.

    ``f5 is None`` means the weighting has no upward-step stage (``Wd``).
    """

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float | None = None
    q5: float | None = None
    f6: float | None = None
    q6: float | None = None


#: ISO 2631-1:1997 Table A.1.
ISO2631_WEIGHTINGS: dict[str, Iso2631WeightingParams] = {
    "Wk": Iso2631WeightingParams(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91),
    "Wd": Iso2631WeightingParams(f1=0.4, f2=100.0, f3=2.0, f4=2.0, q4=0.63),
}

#: ISO 2631-1:1997 Annex C.2.3 comfort ranges, (lower, upper) bound of a_w in m/s^2.
#: The published ranges overlap; see :func:`comfort_category_iso2631`.
ISO2631_COMFORT_RANGES: tuple[tuple[str, float, float], ...] = (
    ("not uncomfortable", 0.0, 0.315),
    ("a little uncomfortable", 0.315, 0.63),
    ("fairly uncomfortable", 0.5, 1.0),
    ("uncomfortable", 0.8, 1.6),
    ("very uncomfortable", 1.25, 2.5),
    ("extremely uncomfortable", 2.0, float("inf")),
)

#: Sperling's constant: ``4.42 ~= (100 sqrt(2))^0.3`` converts his peak amplitude in cm/s^2
#: to an RMS in m/s^2 (see :func:`sperling_index`).
SPERLING_CONSTANT = 4.42
SPERLING_EXPONENT = 0.3


def iso2631_weighting_response(f_hz: Any, weighting: str = "Wk") -> np.ndarray:
    """Complex frequency response ``W(j 2 pi f)`` of an ISO 2631-1:1997 weighting.

    Args:
        f_hz: frequencies, Hz (any shape, finite). ``f = 0`` gives 0 (the high-pass blocks DC);
            negative frequencies give the complex conjugate (real filter).
        weighting: ``"Wk"`` (vertical) or ``"Wd"`` (horizontal).

    Returns:
        Complex array of the shape of ``f_hz``; ``abs()`` of it is the weighting factor of
        ISO 2631-1 Table 3 (e.g. ``|Wk(1 Hz)| = 0.4825``, ``|Wk(4 Hz)| = 0.9672``).
    """
    owner = "iso2631_weighting_response"
    check_choice(owner, "weighting", weighting, tuple(ISO2631_WEIGHTINGS))
    f = _finite_frequencies(owner, f_hz)
    prm = ISO2631_WEIGHTINGS[weighting]
    s = 2j * np.pi * f
    # Written as ratios of polynomials in s (multiply the Annex A forms through by p^2 etc.) so
    # that f = 0 needs no special case: H_h(0) = 0 exactly instead of 1/(inf).
    w1, w2, w3, w4 = (2.0 * np.pi * f_i for f_i in (prm.f1, prm.f2, prm.f3, prm.f4))  # rad/s
    high_pass = s**2 / (s**2 + np.sqrt(2.0) * w1 * s + w1**2)
    low_pass = w2**2 / (s**2 + np.sqrt(2.0) * w2 * s + w2**2)
    transition = (1.0 + s / w3) / (1.0 + s / (prm.q4 * w4) + (s / w4) ** 2)
    response = high_pass * low_pass * transition
    if prm.f5 is not None:
        w5, w6 = 2.0 * np.pi * prm.f5, 2.0 * np.pi * prm.f6
        # (1 + p/(Q5 w5) + p^2/w5^2) / (1 + p/(Q6 w6) + p^2/w6^2) * (w5/w6)^2, multiplied out.
        step = (s**2 + w5 * s / prm.q5 + w5**2) / (s**2 + w6 * s / prm.q6 + w6**2)
        response = response * step
    return response


def sperling_weighting(f_hz: Any) -> np.ndarray:
    """Sperling's vertical frequency weighting ``B(f)`` (dimensionless, real, >= 0).

    ``B(f) = 0.588 sqrt((1.911 f^2 + (0.25 f^2)^2) / ((1 - 0.2777 f^2)^2 + (1.563 f - 0.0368 f^3)^2))``

    a smooth fit to Sperling's piecewise correction factor ``F(f)`` for vertical vibration
    (``B^3 ~= 0.896^10 F(f)/f`` within a few per cent); e.g. ``B(1 Hz) = 0.489``, maximum
    0.812 near 5.2 Hz.
    Evaluated at ``|f|``.
    """
    f = np.abs(_finite_frequencies("sperling_weighting", f_hz))
    f2 = f * f
    numerator = 1.911 * f2 + (0.25 * f2) ** 2
    denominator = (1.0 - 0.2777 * f2) ** 2 + (1.563 * f - 0.0368 * f2 * f) ** 2
    return 0.588 * np.sqrt(numerator / denominator)


def iso2631_weighted_rms(accel_mps2: Any, fs_hz: float, weighting: str = "Wk") -> float | np.ndarray:
    """Frequency-weighted RMS acceleration ``a_w`` of ISO 2631-1:1997 (Eq. 1), m/s^2.

    Computed in the frequency domain, by Parseval's theorem::

        x      = accel - least-squares line           (linear detrend)
        X_k    = FFT(x),  f_k = k fs / N,  k = 0 .. N/2
        a_w^2  = (1/N^2) sum_k c_k |W(f_k)|^2 |X_k|^2     (c_k = 2, or 1 at DC and Nyquist)

    i.e. the RMS of the signal after an ideal zero-phase filter of gain ``|W(f)|``: for a sine
    of amplitude ``A`` on an FFT bin, ``a_w = A/sqrt(2) |W(f)|`` exactly. Why this way: the
    weighting is applied with its exact analogue magnitude at every bin (no bilinear frequency
    warping, no filter start-up transient), and the phase of ``W``, which ISO's RMS does not
    depend on, is irrelevant. The linear detrend removes a gravity offset or sensor bias and a
    slow drift, whose step at the record's wrap-around would otherwise leak broadband power
    into the weighted band through the rectangular (no) window. The price is small: the line
    fit also takes a little of a slow oscillation, e.g. the result for a 1 Hz tone of N whole
    periods is low by about 0.6/N^2 (6.5e-4 at N = 30, 4e-5 at N = 120). Leakage of a tone
    that is not on a bin only moves its power to neighbouring bins, a negligible error for
    records of many periods.

    Args:
        accel_mps2: acceleration, m/s^2, (n_samples,) or (n_signals, n_samples), >= 2 samples.
        fs_hz: sampling rate, Hz (> 0). Content above ``fs/2`` is, of course, not seen; at the
            paper's 100 Hz output rate, Wk's band (0.5-80 Hz) is covered up to 50 Hz.
        weighting: ``"Wk"`` (vertical) or ``"Wd"`` (horizontal).

    Returns:
        ``a_w`` in m/s^2: a float for a 1-D signal, an array (n_signals,) otherwise. The axis
        multiplying factors ``k`` of ISO 2631-1 (e.g. 1.4 for horizontal seat vibration in the
        health assessment) are NOT applied; for comfort ``k = 1`` on the seat axes.
    """
    owner = "iso2631_weighted_rms"
    check_choice(owner, "weighting", weighting, tuple(ISO2631_WEIGHTINGS))
    return _weighted_rms(owner, accel_mps2, fs_hz, lambda f: np.abs(iso2631_weighting_response(f, weighting)))


def sperling_index(accel_mps2: Any, fs_hz: float) -> float | np.ndarray:
    """Sperling's ride index ``Wz = 4.42 a_w^0.3`` (vertical), dimensionless.

    Definition used here: ``a_w`` is the RMS, in m/s^2, of the acceleration weighted by
    Sperling's ``B(f)`` (:func:`sperling_weighting`), computed in the frequency domain exactly
    as :func:`iso2631_weighted_rms` (linear detrend, FFT, Parseval).

    Units and constant: Sperling's original index for one harmonic is
    ``Wz = (a^3 B^3)^0.1 = (a B)^0.3`` with ``a`` the *peak* acceleration in *cm/s^2*
    (equivalently ``0.896 (a^3 F(f)/f)^0.1``; Garg and Dukkipati 1984). Writing
    ``a[cm/s^2, peak] = 100 sqrt(2) a_rms[m/s^2]`` gives ``(100 sqrt 2)^0.3 = 4.417``, so
    ``Wz = 4.42 (B a_rms)^0.3`` with the RMS in m/s^2 is the same index. For one tone the two
    forms agree (to the rounding of 4.42, 0.07 %). For a broadband signal, taking one weighted
    RMS is the usual practical approximation; Sperling's own rule combines indices of
    separate frequency bands as ``(sum Wz_i^10)^0.1``, which gives a somewhat larger value.

    Scales: Sperling's ride quality 1 very good, 2 good, 3 satisfactory, 4 acceptable for
    running, 4.5 not acceptable, 5 dangerous; a common passenger-car criterion (e.g.
    GB 5599) is < 2.5 excellent, 2.5-2.75 good, 2.75-3.0 acceptable.

    Args:
        accel_mps2: vertical acceleration, m/s^2, (n_samples,) or (n_signals, n_samples).
        fs_hz: sampling rate, Hz (> 0).

    Returns:
        ``Wz``: a float for a 1-D signal, an array (n_signals,) otherwise.
    """
    a_w = _weighted_rms("sperling_index", accel_mps2, fs_hz, sperling_weighting)
    return _per_signal(SPERLING_CONSTANT * np.asarray(a_w) ** SPERLING_EXPONENT)


def comfort_category_iso2631(a_w: float, overlap_rule: str = "most_severe") -> str:
    """Verbal comfort category of ISO 2631-1:1997 Annex C.2.3 for a weighted RMS ``a_w``.

    The standard's ranges (m/s^2) are: < 0.315 not uncomfortable; 0.315-0.63 a little
    uncomfortable; 0.5-1 fairly uncomfortable; 0.8-1.6 uncomfortable; 1.25-2.5 very
    uncomfortable; > 2 extremely uncomfortable. They overlap on purpose (reactions depend on
    expectations, activity, duration), so a single answer needs a rule:

    - ``"most_severe"`` (default): the most severe category whose range contains ``a_w``,
      i.e. thresholds at the lower bounds 0.315, 0.5, 0.8, 1.25, 2.0 (``a_w`` at a threshold
      belongs to the category above). Chosen as the conservative reading for assessing a
      controller, and it agrees with "> 2 extremely uncomfortable".
    - ``"least_severe"``: the mildest category whose range contains ``a_w``, i.e. thresholds
      at the upper bounds 0.315, 0.63, 1.0, 1.6, 2.5.

    Args:
        a_w: frequency-weighted RMS acceleration, m/s^2 (finite, >= 0).
        overlap_rule: ``"most_severe"`` or ``"least_severe"``.

    Returns:
        One of ``"not uncomfortable"``, ``"a little uncomfortable"``, ``"fairly uncomfortable"``,
        ``"uncomfortable"``, ``"very uncomfortable"``, ``"extremely uncomfortable"``.
    """
    owner = "comfort_category_iso2631"
    value = check_nonnegative(owner, "a_w", a_w, unit="m/s^2")
    check_choice(owner, "overlap_rule", overlap_rule, ("most_severe", "least_severe"))
    if overlap_rule == "most_severe":
        for name, lower, _upper in reversed(ISO2631_COMFORT_RANGES):
            if value >= lower:
                return name
    else:
        for name, _lower, upper in ISO2631_COMFORT_RANGES:
            if value < upper:
                return name
    raise AssertionError("unreachable: the ranges cover [0, inf)")  # pragma: no cover


# --------------------------------------------------------------------------------------------
def _finite_frequencies(owner: str, f_hz: Any) -> np.ndarray:
    try:
        f = np.asarray(f_hz, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.f_hz must be an array of real frequencies in Hz") from None
    if not np.all(np.isfinite(f)):
        raise ParameterError(f"{owner}.f_hz must be finite; found {int((~np.isfinite(f)).sum())} NaN/inf value(s)")
    return f


def _weighted_rms(owner: str, accel: Any, fs_hz: float, gain: Callable[[np.ndarray], np.ndarray]) -> float | np.ndarray:
    """RMS of ``accel`` after a zero-phase filter of magnitude ``gain(f)`` (Parseval)."""
    fs = check_positive(owner, "fs_hz", fs_hz, unit="Hz")
    x = _as_signals(owner, "accel_mps2", accel, min_samples=2)
    n = x.shape[-1]
    spectrum = np.fft.rfft(_detrend_linear(x), axis=-1)
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    # One-sided Parseval weights: every bin stands for itself and its negative-frequency
    # mirror, except DC and (even n) Nyquist.
    fold = np.full(f.size, 2.0)
    fold[0] = 1.0
    if n % 2 == 0:
        fold[-1] = 1.0
    mean_square = np.sum(fold * gain(f) ** 2 * np.abs(spectrum) ** 2, axis=-1) / n**2
    return _per_signal(np.sqrt(mean_square))
