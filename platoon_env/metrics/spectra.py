"""Spectral analysis of simulation outputs: Welch PSD, mean square amplitude spectrum, peaks.

Numpy only. Every function takes signals sampled at a fixed rate ``fs_hz``; a signal is a 1-D
array ``(n_samples,)`` or a 2-D array ``(n_signals, n_samples)`` analysed row by row (the
spectrum is taken along the last axis).

Conventions (identical to ``scipy.signal.welch`` with ``detrend="constant"``,
``return_onesided=True``, ``average="mean"``, against which the tests check to 1e-10):

- The record is cut into segments of ``nperseg = round(segment_s * fs_hz)`` samples that
  overlap by ``noverlap = floor(overlap * nperseg)`` samples; a trailing part shorter than a
  segment is dropped. If the record is shorter than one segment, the whole record is one
  segment (as scipy does).
- Each segment has its mean removed, is multiplied by the window ``w`` (periodic, "DFT-even"
  form, as ``scipy.signal.get_window``), and transformed with the FFT ``X_k``.
- One-sided: every bin except DC and (for even ``nperseg``) Nyquist is doubled, so that the
  spectrum integrates / sums over ``0 <= f <= fs/2`` to the mean square.
- The segment spectra are averaged (arithmetic mean).

The two scalings differ only in the normalisation of ``|X_k|^2``:

- **PSD (density)**, unit^2/Hz: ``P_k = 2 |X_k|^2 / (fs * sum(w^2))``. White noise of
  variance ``s^2`` gives ``P = s^2 / (fs/2)`` at every bin; ``sum(P) * df`` is the mean square
  for any window.
- **Mean square amplitude (spectrum)**, unit^2: ``M_k = 2 |X_k|^2 / (sum(w))^2``. A sine of
  amplitude ``A`` centred on a bin gives ``M = A^2 / 2`` (its mean square) at that bin, for any
  window. With the rectangular window ``M_k = P_k * df`` exactly, so ``sum(M)`` is the mean
  square (Parseval); with a taper, ``sum(M)`` overstates broadband mean square by the window's
  equivalent noise bandwidth in bins (1.5 for Hann).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._validation import ParameterError, check_choice, check_nonnegative, check_positive, check_range

#: Windows accepted by :func:`psd_welch` and :func:`mean_square_amplitude_spectrum`.
WINDOWS = ("hann", "hamming", "boxcar")


# --------------------------------------------------------------------------------------------
# Shared input checks for the metrics package (private; used by comfort.py and platoon.py too)
# --------------------------------------------------------------------------------------------
def _as_signals(owner: str, field: str, x: Any, *, min_samples: int = 1, allow_2d: bool = True) -> np.ndarray:
    """Return ``x`` as a finite float array of shape (n,) or (m, n), else raise ParameterError.

    The error names ``owner.field``, the shape received and the shape expected, so that a
    caller who passes (n_samples, n_followers) instead of (n_followers, n_samples), or a
    signal with a NaN from a diverged simulation, knows at once what is wrong.
    """
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{field} must be an array of real numbers, got {type(x).__name__}") from None
    expected = "(n_samples,) or (n_signals, n_samples)" if allow_2d else "(n_samples,)"
    if arr.ndim not in ((1, 2) if allow_2d else (1,)):
        raise ParameterError(f"{owner}.{field} must have shape {expected}; got shape {arr.shape}")
    if arr.ndim == 2 and arr.shape[0] < 1:
        raise ParameterError(f"{owner}.{field} has no rows (shape {arr.shape}); expected {expected}")
    if arr.shape[-1] < min_samples:
        raise ParameterError(
            f"{owner}.{field} needs at least {min_samples} sample(s) along its last axis; got shape {arr.shape}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ParameterError(
            f"{owner}.{field} must be finite; found {int(bad.sum())} NaN/inf value(s), first at index {first}"
        )
    return arr


def _same_shape(owner: str, field_a: str, a: np.ndarray, field_b: str, b: np.ndarray) -> None:
    if a.shape != b.shape:
        raise ParameterError(
            f"{owner}.{field_b} must have the same shape as {owner}.{field_a}; got {b.shape} and {a.shape}"
        )


def _per_signal(values: np.ndarray) -> float | np.ndarray:
    """A reduction over the last axis: a float for one 1-D signal, an array for 2-D input."""
    values = np.asarray(values, dtype=float)
    return float(values) if values.ndim == 0 else values


def _detrend_linear(x: np.ndarray) -> np.ndarray:
    """Remove the least-squares straight line along the last axis."""
    n = x.shape[-1]
    if n < 2:
        return x - x.mean(axis=-1, keepdims=True)
    t = np.arange(n, dtype=float) - 0.5 * (n - 1)  # centred, so mean and slope decouple
    mean = x.mean(axis=-1, keepdims=True)
    slope = (x @ t)[..., None] / float(t @ t)
    return x - mean - slope * t


# --------------------------------------------------------------------------------------------
# Welch machinery
# --------------------------------------------------------------------------------------------
def _window(name: str, n: int) -> np.ndarray:
    """Periodic (DFT-even) window of ``n`` samples, as ``scipy.signal.get_window(name, n)``."""
    k = np.arange(n, dtype=float)
    if name == "hann":
        return 0.5 - 0.5 * np.cos(2.0 * np.pi * k / n)
    if name == "hamming":
        return 0.54 - 0.46 * np.cos(2.0 * np.pi * k / n)
    return np.ones(n)


def _welch(
    owner: str, x: Any, fs_hz: float, segment_s: float | None, overlap: float, window: str, scaling: str
) -> tuple[np.ndarray, np.ndarray]:
    fs = check_positive(owner, "fs_hz", fs_hz, unit="Hz")
    sig = _as_signals(owner, "x", x, min_samples=2)
    overlap = check_range(owner, "overlap", overlap, 0.0, 1.0, hi_open=True)
    check_choice(owner, "window", window, WINDOWS)
    n = sig.shape[-1]
    if segment_s is None:
        nperseg = n
    else:
        check_positive(owner, "segment_s", segment_s, unit="s")
        nperseg = int(round(float(segment_s) * fs))
        if nperseg < 2:
            raise ParameterError(
                f"{owner}.segment_s = {float(segment_s):.6g} s gives {nperseg} sample(s) per segment at "
                f"fs_hz = {fs:.6g} Hz; it must give at least 2 (segment_s >= {2.0 / fs:.6g} s)"
            )
        # A record shorter than one segment is analysed as a single segment (scipy does the
        # same): an episode that ends early still gets a spectrum, only a coarser one.
        nperseg = min(nperseg, n)
    noverlap = int(math.floor(overlap * nperseg))
    step = nperseg - noverlap
    n_segments = (n - noverlap) // step

    w = _window(window, nperseg)
    segments = np.lib.stride_tricks.sliding_window_view(sig, nperseg, axis=-1)[..., ::step, :][..., :n_segments, :]
    segments = segments - segments.mean(axis=-1, keepdims=True)
    power = np.abs(np.fft.rfft(segments * w, axis=-1)) ** 2
    if scaling == "density":
        power /= fs * float(np.sum(w * w))
    else:
        power /= float(np.sum(w)) ** 2
    # One-sided: fold the negative frequencies onto the positive ones. DC and (even nperseg)
    # the Nyquist bin have no mirror image and are not doubled.
    if nperseg % 2 == 0:
        power[..., 1:-1] *= 2.0
    else:
        power[..., 1:] *= 2.0
    f = np.fft.rfftfreq(nperseg, d=1.0 / fs)
    return f, power.mean(axis=-2)


def psd_welch(
    x: Any,
    fs_hz: float,
    segment_s: float | None = 10.0,
    overlap: float = 0.5,
    window: str = "hann",
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density by Welch's method (numpy; equals ``scipy.signal.welch``).

    Args:
        x: signal, (n_samples,) or (n_signals, n_samples), any unit ``u``.
        fs_hz: sampling rate, Hz (> 0).
        segment_s: segment length, s; ``nperseg = round(segment_s * fs_hz)`` samples, at least 2.
            The frequency resolution is ``df = fs_hz / nperseg`` (0.1 Hz for the 10 s default,
            fine enough to resolve the paper's 1 Hz and 3 Hz peaks). ``None``: the whole record
            as one segment (a modified periodogram).
        overlap: fraction of a segment shared by successive segments, in [0, 1);
            ``noverlap = floor(overlap * nperseg)``.
        window: ``"hann"`` (default), ``"hamming"`` or ``"boxcar"`` (periodic forms).

    Returns:
        ``(f_hz, Pxx)``: frequencies ``0, df, ..., <= fs/2`` and the PSD in ``u^2/Hz``
        (shape (n_freq,) or (n_signals, n_freq)); ``sum(Pxx) * df`` is the mean square of the
        (segment-mean-removed) signal. See the module docstring for the exact formula.
    """
    return _welch("psd_welch", x, fs_hz, segment_s, overlap, window, "density")


def mean_square_amplitude_spectrum(
    x: Any,
    fs_hz: float,
    segment_s: float | None = None,
    overlap: float = 0.5,
    window: str = "boxcar",
) -> tuple[np.ndarray, np.ndarray]:
    """Mean square amplitude (MSA) spectrum: the mean square of the signal carried by each bin.

    The paper (Figs 7 and 10) "presents the PSD as Mean Square Amplitude". We read this as the
    *power spectrum* (not the density): bin ``k`` holds the mean square value of the signal's
    component at ``f_k``, in ``u^2`` (e.g. (m/s^2)^2, N^2), so that

    - a sine ``A sin(2 pi f_k t)`` appears as ``A^2 / 2`` at ``f_k``, independent of the record
      length (a density would grow with it);
    - with the default rectangular window over the whole record, ``MSA_k = PSD_k * df`` and
      ``sum(MSA)`` equals the variance of the signal exactly (Parseval).

    Formula: ``MSA_k = c_k |X_k|^2 / (sum(w))^2`` with ``X_k`` the FFT of the mean-removed,
    windowed segment, ``c_k = 2`` except 1 at DC and Nyquist, averaged over segments (identical
    to ``scipy.signal.welch(..., scaling="spectrum")``).

    Args:
        x: signal, (n_samples,) or (n_signals, n_samples), unit ``u``.
        fs_hz: sampling rate, Hz (> 0).
        segment_s: ``None`` (default) for one segment spanning the record (finest resolution
            ``fs/n``); a length in s to average Welch segments (smoother, coarser).
        overlap: segment overlap fraction in [0, 1) (used only with ``segment_s``).
        window: ``"boxcar"`` (default; exact Parseval), ``"hann"`` or ``"hamming"`` (a tone keeps
            its ``A^2/2`` peak but broadband power is overstated by the window's noise bandwidth,
            1.5 bins for Hann).

    Returns:
        ``(f_hz, msa)`` with ``msa`` in ``u^2``.
    """
    return _welch("mean_square_amplitude_spectrum", x, fs_hz, segment_s, overlap, window, "spectrum")


def psd_peaks(
    f_hz: Any,
    pxx: Any,
    n: int = 3,
    f_min: float = 0.2,
    f_max: float | None = None,
    min_separation_hz: float = 0.5,
) -> np.ndarray:
    """Frequencies of the ``n`` largest local maxima of a spectrum, largest first.

    A local maximum is an interior bin ``k`` with ``P[k-1] < P[k] >= P[k+1]`` (a flat top
    counts once, at its first bin); the two end bins of the array are never peaks. Only maxima
    with ``f_min <= f <= f_max`` are kept. They are taken in decreasing order of ``P``, skipping
    any closer than ``min_separation_hz`` to one already taken, so that noise ripple on the
    flank of a resonance is not reported as a second peak.

    Args:
        f_hz: frequencies, 1-D, strictly increasing, Hz.
        pxx: spectrum values, same shape (any unit: PSD or MSA).
        n: how many peaks (>= 1).
        f_min: lowest frequency considered, Hz (>= 0; default 0.2 Hz leaves out the DC region,
            where drift and the mean dominate).
        f_max: highest frequency considered, Hz (``None``: up to the last bin).
        min_separation_hz: minimum distance between reported peaks, Hz (>= 0).

    Returns:
        Up to ``n`` peak frequencies (Hz), ordered by decreasing spectrum value; fewer if the
        band holds fewer local maxima.
    """
    owner = "psd_peaks"
    f = _as_signals(owner, "f_hz", f_hz, min_samples=3, allow_2d=False)
    p = _as_signals(owner, "pxx", pxx, min_samples=3, allow_2d=False)
    _same_shape(owner, "f_hz", f, "pxx", p)
    if np.any(np.diff(f) <= 0.0):
        raise ParameterError(f"{owner}.f_hz must be strictly increasing")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"{owner}.n = {n!r} must be an integer in [1, inf)")
    f_min = check_nonnegative(owner, "f_min", f_min, unit="Hz")
    f_max_v = math.inf if f_max is None else check_range(owner, "f_max", f_max, f_min, None, lo_open=True, unit="Hz")
    sep = check_nonnegative(owner, "min_separation_hz", min_separation_hz, unit="Hz")

    interior = np.arange(1, f.size - 1)
    is_peak = (p[interior] > p[interior - 1]) & (p[interior] >= p[interior + 1])
    candidates = interior[is_peak]
    candidates = candidates[(f[candidates] >= f_min) & (f[candidates] <= f_max_v)]
    # Stable sort on -P: equal heights keep frequency order, so the result is deterministic.
    candidates = candidates[np.argsort(-p[candidates], kind="stable")]
    chosen: list[float] = []
    for k in candidates:
        if all(abs(f[k] - fc) >= sep for fc in chosen):
            chosen.append(float(f[k]))
            if len(chosen) == n:
                break
    return np.asarray(chosen, dtype=float)
