"""Platoon performance metrics: spacing error, string stability, jerk, energy, safety gaps.

After the metrics reviewed by Feng, Zhang, Li, Zheng and Li, "String stability for vehicular
platoon control: Definitions and analysis methods", *Annual Reviews in Control* 47 (2019)
81-97 (string stability as non-amplification of the spacing error along the string, in the
L2 and Linf signal norms), plus the comfort, energy and safety measures of
``docs/models/metrics.md``.

Array conventions (all SI units, samples at a fixed rate ``fs_hz``, time along the last axis):

- a per-vehicle signal is 1-D ``(n_samples,)`` for one vehicle or 2-D
  ``(n_followers, n_samples)``; row ``i`` is follower ``i + 1``, row 0 the follower right
  behind the leader;
- a reduction over time returns a float for 1-D input and an array ``(n_followers,)`` for
  2-D input;
- every input must be finite; a wrong shape, a NaN or a non-positive ``fs_hz`` raises
  :class:`~platoon_env._validation.ParameterError` naming the argument.

The metrics do not depend on the sign convention of the spacing error (actual minus desired
or the reverse) except where stated.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._validation import ParameterError, check_choice, check_positive, check_range
from .spectra import _as_signals, _per_signal, _same_shape

NORMS = ("l2", "linf")


# --------------------------------------------------------------------------------------------
# Spacing error and string stability
# --------------------------------------------------------------------------------------------
def spacing_error_stats(err_m: Any, sample_mask: Any = None) -> dict[str, float | np.ndarray]:
    """Maximum absolute and RMS spacing error per follower.

    ``max_abs_m = max_t |e_i(t)|``, ``rms_m = sqrt(mean_t e_i(t)^2)``.

    Args:
        err_m: spacing error, m, (n_samples,) or (n_followers, n_samples).
        sample_mask: optional boolean (n_samples,), True for the samples to include, e.g.
            :func:`steady_speed_mask` of the leader's speed: ``max_abs_m`` is then the
            half-width of the "steady-speed band" of the spacing error (the paper's +-0.05 m).
            If it selects no sample, both statistics are NaN.

    Returns:
        ``{"max_abs_m": ..., "rms_m": ...}`` (float per 1-D input, array per follower otherwise).
    """
    owner = "spacing_error_stats"
    err = _as_signals(owner, "err_m", err_m)
    if sample_mask is not None:
        mask = _boolean_mask(owner, "sample_mask", sample_mask, err.shape[-1])
        err = err[..., mask]
        if err.shape[-1] == 0:
            nan = np.full(err.shape[:-1], np.nan)
            return {"max_abs_m": _per_signal(nan), "rms_m": _per_signal(nan.copy())}
    return {
        "max_abs_m": _per_signal(np.max(np.abs(err), axis=-1)),
        "rms_m": _per_signal(np.sqrt(np.mean(err * err, axis=-1))),
    }


def _signal_norms(owner: str, err_m: Any, norm: str) -> np.ndarray:
    check_choice(owner, "norm", norm, NORMS)
    err = _as_signals(owner, "err_m", err_m)
    if err.ndim != 2 or err.shape[0] < 2:
        raise ParameterError(
            f"{owner}.err_m must have shape (n_followers, n_samples) with n_followers >= 2 "
            f"(string stability compares successive followers); got shape {err.shape}"
        )
    # The discrete L2 norm sqrt(sum e^2 dt): dt is common to every follower and cancels in the
    # ratios, so it is left out.
    if norm == "l2":
        return np.sqrt(np.sum(err * err, axis=-1))
    return np.max(np.abs(err), axis=-1)


def _ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    # x/0 = inf (amplification of a zero error), 0/0 = NaN (undefined): made explicit here
    # instead of leaving numpy to warn.
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(numerator, dtype=float) / np.asarray(denominator, dtype=float)


def string_stability_ratios(err_m: Any, norm: str = "l2") -> np.ndarray:
    """Error amplification between successive followers, ``||e_i|| / ||e_{i-1}||``.

    Feng et al. (2019): a platoon is string stable (in that norm) when every ratio is <= 1,
    i.e. a spacing error is not amplified as it travels down the string.

    Args:
        err_m: spacing error, m, (n_followers, n_samples), n_followers >= 2.
        norm: ``"l2"`` (energy of the error signal, ``sqrt(sum e^2)``) or ``"linf"``
            (``max |e|``).

    Returns:
        Array (n_followers - 1,): entry ``j`` is ``||e_{j+2}|| / ||e_{j+1}||`` (followers
        numbered from 1). A zero predecessor norm gives ``inf`` (or NaN if both are zero).
    """
    norms = _signal_norms("string_stability_ratios", err_m, norm)
    return _ratio(norms[1:], norms[:-1])


def head_to_tail_ratio(err_m: Any, norm: str = "l2") -> float:
    """Head-to-tail amplification ``||e_N|| / ||e_1||`` (last follower over the first).

    Args and norm conventions as :func:`string_stability_ratios`. A value <= 1 is necessary,
    but not sufficient, for string stability (it equals the product of the successive ratios).
    """
    norms = _signal_norms("head_to_tail_ratio", err_m, norm)
    return float(_ratio(norms[-1], norms[0]))


# --------------------------------------------------------------------------------------------
# Jerk
# --------------------------------------------------------------------------------------------
def jerk_stats(accel_mps2: Any, fs_hz: float, lowpass_hz: float | None = None) -> dict[str, float | np.ndarray]:
    """RMS and peak jerk from a sampled acceleration.

    ``jerk = d a / d t`` by central differences ``(a[k+1] - a[k-1]) / (2 dt)`` inside the
    record and one-sided differences at its two ends (``numpy.gradient``);
    ``rms_mps3 = sqrt(mean jerk^2)``, ``peak_mps3 = max |jerk|``.

    Differentiation amplifies high-frequency content (vibration, numerical noise) by
    ``2 pi f``, so a carbody acceleration with suspension vibration gives a jerk dominated by
    the vibration. ``lowpass_hz`` optionally smooths the acceleration first; the default
    ``None`` applies no filter (jerk of the signal as given). The filter is zero-phase with
    the gain of a 2nd-order Butterworth, ``|H| = 1/sqrt(1 + (f/fc)^4)`` (-3 dB at ``fc``),
    applied in the frequency domain to the record extended at both ends by its point-symmetric
    reflection (as ``scipy.signal.filtfilt``'s "odd" padding), which keeps the ends free of a
    wrap-around step.

    Args:
        accel_mps2: acceleration, m/s^2, (n_samples,) or (n_vehicles, n_samples), >= 2 samples.
        fs_hz: sampling rate, Hz (> 0).
        lowpass_hz: cut-off of the optional low-pass, Hz, in (0, fs/2); ``None`` for none.

    Returns:
        ``{"rms_mps3": ..., "peak_mps3": ...}`` in m/s^3.
    """
    owner = "jerk_stats"
    fs = check_positive(owner, "fs_hz", fs_hz, unit="Hz")
    accel = _as_signals(owner, "accel_mps2", accel_mps2, min_samples=2)
    if lowpass_hz is not None:
        fc = check_range(owner, "lowpass_hz", lowpass_hz, 0.0, fs / 2.0, lo_open=True, hi_open=True, unit="Hz")
        accel = _zero_phase_butterworth2_lowpass(accel, fs, fc)
    jerk = np.gradient(accel, 1.0 / fs, axis=-1)
    return {
        "rms_mps3": _per_signal(np.sqrt(np.mean(jerk * jerk, axis=-1))),
        "peak_mps3": _per_signal(np.max(np.abs(jerk), axis=-1)),
    }


def _zero_phase_butterworth2_lowpass(x: np.ndarray, fs: float, fc: float) -> np.ndarray:
    n = x.shape[-1]
    # Reflect about the end points over ~3 periods of the cut-off: the filter's memory, so the
    # wrap-around of the periodic FFT falls outside the kept samples.
    pad = min(n - 1, int(math.ceil(3.0 * fs / fc)))
    left = 2.0 * x[..., :1] - x[..., pad:0:-1]
    right = 2.0 * x[..., -1:] - x[..., -2 : -pad - 2 : -1]
    extended = np.concatenate([left, x, right], axis=-1)
    m = extended.shape[-1]
    f = np.fft.rfftfreq(m, d=1.0 / fs)
    gain = 1.0 / np.sqrt(1.0 + (f / fc) ** 4)
    filtered = np.fft.irfft(np.fft.rfft(extended, axis=-1) * gain, n=m, axis=-1)
    return filtered[..., pad : pad + n]


# --------------------------------------------------------------------------------------------
# Energy
# --------------------------------------------------------------------------------------------
def traction_and_regenerated_energy(
    force_n: Any,
    speed_mps: Any,
    fs_hz: float,
    dynamic_brake_force_n: Any = None,
    regen_efficiency: float = 1.0,
) -> dict[str, float | np.ndarray]:
    """Traction energy spent and dynamic-brake energy regenerated over a record, J.

    ::

        traction_j    = integral max(F(t) v(t), 0) dt
        regenerated_j = regen_efficiency * integral |F_db(t) v(t)| dt

    Integrals by the trapezoidal rule over the sampled record (duration ``(n - 1)/fs``), applied
    to the clipped / absolute power. Only positive tractive power counts as traction: negative
    values of ``force_n`` (a combined traction/brake signal while braking) are not traction
    energy. Regenerated energy comes from the dynamic brake force only (friction brakes
    regenerate nothing); its sign convention does not matter. ``dynamic_brake_force_n=None``
    (a vehicle without dynamic brake, or no data) gives ``regenerated_j = 0``.

    Args:
        force_n: tractive force at the wheel, N, (n_samples,) or (n_vehicles, n_samples).
        speed_mps: vehicle speed, m/s, same shape.
        fs_hz: sampling rate, Hz (> 0).
        dynamic_brake_force_n: dynamic (electric) brake force, N, same shape, or ``None``.
        regen_efficiency: fraction of the dynamic-brake power at the wheel that is recovered,
            in [0, 1] (default 1.0: the mechanical energy absorbed by the dynamic brake).

    Returns:
        ``{"traction_j": ..., "regenerated_j": ...}``.
    """
    owner = "traction_and_regenerated_energy"
    fs = check_positive(owner, "fs_hz", fs_hz, unit="Hz")
    force = _as_signals(owner, "force_n", force_n, min_samples=2)
    speed = _as_signals(owner, "speed_mps", speed_mps, min_samples=2)
    _same_shape(owner, "force_n", force, "speed_mps", speed)
    efficiency = check_range(owner, "regen_efficiency", regen_efficiency, 0.0, 1.0)
    dt = 1.0 / fs
    traction = _trapezoid(np.maximum(force * speed, 0.0), dt)
    if dynamic_brake_force_n is None:
        regenerated = np.zeros_like(traction)
    else:
        db_force = _as_signals(owner, "dynamic_brake_force_n", dynamic_brake_force_n, min_samples=2)
        _same_shape(owner, "force_n", force, "dynamic_brake_force_n", db_force)
        regenerated = efficiency * _trapezoid(np.abs(db_force * speed), dt)
    return {"traction_j": _per_signal(traction), "regenerated_j": _per_signal(regenerated)}


def _trapezoid(y: np.ndarray, dt: float) -> np.ndarray:
    return dt * (np.sum(y, axis=-1) - 0.5 * (y[..., 0] + y[..., -1]))


# --------------------------------------------------------------------------------------------
# Safety: gap, time to collision, time headway
# --------------------------------------------------------------------------------------------
def min_gap_m(gap_m: Any) -> float | np.ndarray:
    """Minimum bumper-to-bumper (or buffer-to-buffer) gap over the record, m.

    Args:
        gap_m: gap to the predecessor, m, (n_samples,) or (n_followers, n_samples).

    Returns:
        ``min_t gap``: float for 1-D input, array per follower otherwise (<= 0 means contact).
    """
    gap = _as_signals("min_gap_m", "gap_m", gap_m)
    return _per_signal(np.min(gap, axis=-1))


def time_to_collision_s(gap_m: Any, closing_speed_mps: Any) -> tuple[np.ndarray, float | np.ndarray]:
    """Time to collision at constant speeds, per sample, and its minimum, s.

    ``TTC = gap / closing_speed`` where the follower is closing (``closing_speed > 0``),
    ``inf`` where it is not (``closing_speed <= 0``: the gap is constant or opening), and
    ``0`` where ``gap <= 0`` (already in contact).

    Args:
        gap_m: gap to the predecessor, m, (n_samples,) or (n_followers, n_samples).
        closing_speed_mps: ``v_follower - v_predecessor``, m/s, same shape (positive when the
            gap shrinks).

    Returns:
        ``(ttc_s, min_ttc_s)``: the per-sample array (shape of ``gap_m``) and its minimum over
        time (float for 1-D input, array per follower otherwise; ``inf`` if never closing).
    """
    owner = "time_to_collision_s"
    gap = _as_signals(owner, "gap_m", gap_m)
    closing = _as_signals(owner, "closing_speed_mps", closing_speed_mps)
    _same_shape(owner, "gap_m", gap, "closing_speed_mps", closing)
    ttc = np.full(gap.shape, np.inf)
    is_closing = closing > 0.0
    ttc[is_closing] = gap[is_closing] / closing[is_closing]
    ttc[gap <= 0.0] = 0.0
    return ttc, _per_signal(np.min(ttc, axis=-1))


def time_headway_s(gap_m: Any, speed_mps: Any) -> np.ndarray:
    """Time headway per sample, ``gap / v_follower``, s (``inf`` where ``v_follower <= 0``).

    The time the follower needs, at its current speed, to cover the gap to its predecessor.
    A gap <= 0 gives a headway <= 0 when moving.

    Args:
        gap_m: gap to the predecessor, m, (n_samples,) or (n_followers, n_samples).
        speed_mps: the follower's own speed, m/s, same shape.

    Returns:
        Array of the shape of ``gap_m``.
    """
    owner = "time_headway_s"
    gap = _as_signals(owner, "gap_m", gap_m)
    speed = _as_signals(owner, "speed_mps", speed_mps)
    _same_shape(owner, "gap_m", gap, "speed_mps", speed)
    headway = np.full(gap.shape, np.inf)
    moving = speed > 0.0
    headway[moving] = gap[moving] / speed[moving]
    return headway


# --------------------------------------------------------------------------------------------
# Steady speed
# --------------------------------------------------------------------------------------------
def steady_speed_mask(
    speed_mps: Any,
    fs_hz: float,
    window_s: float = 10.0,
    accel_tol_mps2: float = 0.05,
) -> np.ndarray:
    """Samples at which the (leader's) speed is steady.

    Definition (quoted in the README): sample ``k`` is at steady speed when the mean of the
    absolute acceleration over a centred window of ``window_s`` seconds is strictly below
    ``accel_tol_mps2``::

        a[k]      = numpy.gradient(v, 1/fs)[k]       (central differences, one-sided at the ends)
        h         = round(window_s * fs / 2)          (half-width, samples; window 2h + 1 samples)
        m[k]      = mean(|a[j]|, max(0, k-h) <= j <= min(n-1, k+h))
        steady[k] = m[k] < accel_tol_mps2

    The window is truncated (not padded) at the two ends of the record. Averaging ``|a|``
    rather than ``a`` means an acceleration followed by a deceleration inside one window is
    not mistaken for steady running. Because the window reaches ``window_s/2`` ahead and
    behind, samples within about that distance of a speed change are excluded too, which is
    what a "steady-speed" statistic should leave out (the follower's transient lags the
    leader's). Vibration or noise on the speed signal enters ``|a|``; pass the leader's
    (rigid-body) speed, not a vibrating carbody velocity.

    Args:
        speed_mps: the leader's speed, m/s, (n_samples,), >= 2 samples.
        fs_hz: sampling rate, Hz (> 0).
        window_s: averaging window, s (> 0).
        accel_tol_mps2: tolerance on the window-mean ``|a|``, m/s^2 (> 0; default 0.05, 1/20
            of a typical service acceleration of 1 m/s^2).

    Returns:
        Boolean array (n_samples,).
    """
    owner = "steady_speed_mask"
    fs = check_positive(owner, "fs_hz", fs_hz, unit="Hz")
    speed = _as_signals(owner, "speed_mps", speed_mps, min_samples=2, allow_2d=False)
    window = check_positive(owner, "window_s", window_s, unit="s")
    tol = check_positive(owner, "accel_tol_mps2", accel_tol_mps2, unit="m/s^2")
    n = speed.size
    abs_accel = np.abs(np.gradient(speed, 1.0 / fs))
    half = int(round(window * fs / 2.0))
    # Running mean by cumulative sums: O(n) for any window length.
    cumulative = np.concatenate([[0.0], np.cumsum(abs_accel)])
    k = np.arange(n)
    lo = np.maximum(k - half, 0)
    hi = np.minimum(k + half + 1, n)
    window_mean = (cumulative[hi] - cumulative[lo]) / (hi - lo)
    return window_mean < tol


def _boolean_mask(owner: str, field: str, mask: Any, n_samples: int) -> np.ndarray:
    arr = np.asarray(mask)
    if arr.dtype != bool:
        raise ParameterError(f"{owner}.{field} must be a boolean array, got dtype {arr.dtype}")
    if arr.shape != (n_samples,):
        raise ParameterError(f"{owner}.{field} must have shape ({n_samples},) (one flag per sample); got {arr.shape}")
    return arr
