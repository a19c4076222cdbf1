"""Vertical road and track irregularity: spectra, profile synthesis and PSD estimation.

Two spectra are provided (background: docs/models/route.md#road-irregularity-iso-8608 and
docs/models/route.md#track-irregularity):

* **ISO 8608 road profile** (displacement PSD in spatial frequency ``n``, cycle/m):
  ``Gd(n) = Gd(n0) * (n / n0) ** -w`` with ``n0 = 0.1`` cycle/m, waviness ``w = 2`` and the
  class geometric means ``Gd(n0)`` A 16, B 64, C 256, D 1024, E 4096 (x 1e-6 m^3).
* **German track spectrum**, vertical profile (angular spatial frequency ``Omega``, rad/m):
  ``S_v(Omega) = A_v Omega_c^2 / ((Omega^2 + Omega_r^2) (Omega^2 + Omega_c^2))`` with
  ``Omega_c = 0.8246`` rad/m, ``Omega_r = 0.0206`` rad/m and ``A_v`` = 4.032e-7 (low
  disturbance) or 1.08e-6 (high disturbance) m^2 rad/m.

PSD convention (used everywhere in this module, and tested):
    every PSD here is **one-sided**: the variance of the profile is the integral of the PSD
    over positive frequencies only. For ISO 8608 ``var(z) = int Gd(n) dn`` over
    ``[n_min, n_max]`` (cycle/m). For the German spectrum ``var(z) = int S_v(Omega) dOmega``
    over ``[2 pi / wavelength_max, 2 pi / wavelength_min]`` (rad/m); in cycle/m the same
    spectrum reads ``G(n) = 2 pi S_v(2 pi n)``.

Synthesis (sum of cosines, evaluated by an inverse real FFT):
    ``z(x) = sum_k sqrt(2 G(n_k) dn) cos(2 pi n_k x + phi_k)``, ``phi_k`` uniform on
    ``[0, 2 pi)`` drawn from ``numpy.random.default_rng(seed)``. The frequencies are the FFT
    grid ``n_k = k / P`` of a period ``P = M dx``, where ``M`` is the smallest FFT-friendly
    length (``2^a 3^b 5^c``) not below the ``N`` points of the output grid, so
    ``numpy.fft.irfft`` evaluates the sum exactly (200 000 points in about 10 ms) and the
    first ``N`` samples are returned. Every cosine has variance ``G(n_k) dn``; over the full
    period they are orthogonal, so the variance is the Riemann sum of the PSD over the band
    (the route window is at most a few per cent shorter than the period, which changes it
    negligibly). The DC bin is not used and the small residual mean of the window is
    removed, so the mean is zero. Consequences worth knowing:

    * the profile is one period (``M dx``, at least the route length) of a periodic signal;
    * content below ``1 / (M dx)`` (wavelengths longer than the profile) is not represented;
    * content at or above the grid Nyquist frequency ``1 / (2 dx)`` is dropped, so ``dx`` must
      be below ``1 / (2 n_max)`` (0.177 m for the ISO default band, 0.25 m for the track
      default band) to keep the whole band.

Output grid (shared with :meth:`platoon_env.route.Route.sample`): ``x_i = i * dx`` for
``i = 0 .. ceil(length / dx)``, so the last point is at or just beyond ``length``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from platoon_env._validation import ParameterError, check_choice, check_range

# ISO 8608 class geometric means of Gd(n0) at n0 = 0.1 cycle/m, in m^3 (= m^2 / (cycle/m)).
ISO8608_N0_CPM = 0.1
ISO8608_GD0_M3: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
}
ISO8608_CLASSES = tuple(ISO8608_GD0_M3)

# German track spectrum (vertical profile), Omega in rad/m, A_v in m^2 rad/m.
GERMAN_OMEGA_C_RADPM = 0.8246
GERMAN_OMEGA_R_RADPM = 0.0206
GERMAN_AV_M2RADPM: dict[str, float] = {"low": 4.032e-7, "high": 1.08e-6}
GERMAN_LEVELS = tuple(GERMAN_AV_M2RADPM)

# Default bands. ISO: 0.011 - 2.83 cycle/m (the ISO 8608 classification band, wavelengths
# 0.35 - 91 m). Track: wavelengths 0.5 - 80 m, the validity range usually quoted for the
# German spectrum.
ISO8608_N_MIN_CPM = 0.011
ISO8608_N_MAX_CPM = 2.83
TRACK_WAVELENGTH_MIN_M = 0.5
TRACK_WAVELENGTH_MAX_M = 80.0

# Smallest tolerance used when counting grid intervals, so that length = k * dx exactly
# (up to rounding) gives k intervals and not k + 1.
_GRID_RTOL = 1e-9


def grid_point_count(length_m: float, dx_m: float) -> int:
    """Number of points of the grid ``x_i = i dx`` that reaches ``length_m`` (inclusive)."""
    ratio = length_m / dx_m
    return int(math.ceil(ratio - _GRID_RTOL * max(1.0, ratio))) + 1


def sample_grid(length_m: float, dx_m: float) -> np.ndarray:
    """Uniform grid ``x_i = i dx`` (m), from 0 to the first point at or beyond ``length_m``."""
    return np.arange(grid_point_count(length_m, dx_m), dtype=float) * dx_m


# ---------------------------------------------------------------------------------------
# Spectra
# ---------------------------------------------------------------------------------------
def iso8608_psd(n_cpm, road_class: str, waviness: float = 2.0) -> np.ndarray:
    """One-sided ISO 8608 displacement PSD ``Gd(n)`` in m^3 at spatial frequency ``n`` (cycle/m)."""
    check_choice("iso8608", "road_class", road_class, ISO8608_CLASSES)
    n = np.asarray(n_cpm, dtype=float)
    return ISO8608_GD0_M3[road_class] * (n / ISO8608_N0_CPM) ** (-waviness)


def german_track_psd(omega_radpm, level: str) -> np.ndarray:
    """One-sided German vertical-profile PSD ``S_v(Omega)`` in m^2/(rad/m), ``Omega`` in rad/m."""
    check_choice("german_track", "level", level, GERMAN_LEVELS)
    om2 = np.asarray(omega_radpm, dtype=float) ** 2
    a_v = GERMAN_AV_M2RADPM[level]
    wc2 = GERMAN_OMEGA_C_RADPM**2
    return a_v * wc2 / ((om2 + GERMAN_OMEGA_R_RADPM**2) * (om2 + wc2))


# ---------------------------------------------------------------------------------------
# Synthesis
# ---------------------------------------------------------------------------------------
def _check_seed(owner: str, seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"{owner}.seed = {seed!r} must be a non-negative integer")
    return int(seed)


def _check_grid(owner: str, length_m: float, dx_m: float) -> tuple[float, float]:
    length_m = check_range(owner, "length_m", length_m, 0.0, None, lo_open=True, unit="m")
    dx_m = check_range(owner, "dx_m", dx_m, 0.0, length_m, lo_open=True, unit="m")
    return length_m, dx_m


def _fast_fft_length(n: int) -> int:
    """Smallest ``2^a 3^b 5^c >= n``: FFT lengths with only small factors are fast, while a
    length with a large prime factor can be several times slower."""
    best = 1 << max(0, (n - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            # smallest power of two that lifts p35 to at least n
            p2 = 1 << max(0, math.ceil(math.log2(n / p35)))
            while p35 * p2 < n:  # guard against rounding in log2
                p2 <<= 1
            best = min(best, p35 * p2)
            p35 *= 3
        p5 *= 5
    return best


def _synthesise(
    length_m: float,
    dx_m: float,
    psd_cpm: Callable[[np.ndarray], np.ndarray],
    n_min_cpm: float,
    n_max_cpm: float,
    seed: int,
) -> np.ndarray:
    """Sum of cosines with one-sided PSD ``psd_cpm(n)`` (m^3) over ``[n_min, n_max]``."""
    n_points = grid_point_count(length_m, dx_m)
    n_fft = _fast_fft_length(n_points)
    period_m = n_fft * dx_m
    dn = 1.0 / period_m
    n_bins = n_fft // 2 + 1
    k = np.arange(n_bins)
    n_k = k * dn
    # Bin 0 (DC) is never used (zero mean). The Nyquist bin of an even-length FFT is
    # excluded too: a cosine at Nyquist is sampled only at its extrema, so its variance
    # would depend on its phase instead of being G dn.
    in_band = (n_k >= n_min_cpm) & (n_k <= n_max_cpm) & (k > 0) & (2 * k < n_fft)
    # Draw a phase for every bin, in band or not, so that the phase of a given bin does not
    # depend on the band limits.
    phases = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, size=n_bins)
    amplitude = np.zeros(n_bins)
    amplitude[in_band] = np.sqrt(2.0 * psd_cpm(n_k[in_band]) * dn)
    # irfft(X, N)_j = (1/N) [X_0 + 2 sum_k Re(X_k exp(2 pi i k j / N))] for 0 < k < N/2, so
    # X_k = (N / 2) a_k exp(i phi_k) gives z_j = sum_k a_k cos(2 pi k j / N + phi_k).
    spectrum = 0.5 * n_fft * amplitude * np.exp(1j * phases)
    z = np.fft.irfft(spectrum, n=n_fft)[:n_points]
    # The full FFT period has exactly zero mean; the route grid is a slightly shorter window
    # of it (at most a few per cent), so remove the small residual mean.
    return z - z.mean()


def iso8608_profile(
    length_m: float,
    dx_m: float,
    road_class: str,
    seed: int,
    n_min_cpm: float = ISO8608_N_MIN_CPM,
    n_max_cpm: float = ISO8608_N_MAX_CPM,
    waviness: float = 2.0,
) -> np.ndarray:
    """Road profile (m) on the grid ``x_i = i dx``, ``i = 0 .. ceil(length / dx)``, per ISO 8608.

    Args:
        length_m: length to cover (m); the last grid point is at or just beyond it.
        dx_m: grid step (m); keep it below ``1 / (2 n_max)`` to keep the whole band.
        road_class: ISO 8608 class "A" .. "E" (geometric mean of the class).
        seed: seed of ``numpy.random.default_rng`` for the phases (same seed, same profile).
        n_min_cpm, n_max_cpm: band of spatial frequency (cycle/m), default 0.011 - 2.83.
        waviness: exponent ``w`` of ``Gd(n) = Gd(n0) (n / n0) ** -w`` (ISO: 2).

    The variance equals ``int Gd(n) dn`` over the band (one-sided PSD); the mean is zero.
    """
    owner = "iso8608_profile"
    length_m, dx_m = _check_grid(owner, length_m, dx_m)
    check_choice(owner, "road_class", road_class, ISO8608_CLASSES)
    seed = _check_seed(owner, seed)
    n_min_cpm, n_max_cpm, waviness = _check_iso_band(owner, n_min_cpm, n_max_cpm, waviness)
    return _synthesise(length_m, dx_m, lambda n: iso8608_psd(n, road_class, waviness), n_min_cpm, n_max_cpm, seed)


def german_track_profile(
    length_m: float,
    dx_m: float,
    level: str,
    seed: int,
    wavelength_min_m: float = TRACK_WAVELENGTH_MIN_M,
    wavelength_max_m: float = TRACK_WAVELENGTH_MAX_M,
) -> np.ndarray:
    """Vertical track profile (m) on the grid ``x_i = i dx`` from the German spectrum.

    Args:
        length_m: length to cover (m); the last grid point is at or just beyond it.
        dx_m: grid step (m); keep it below ``wavelength_min / 2`` to keep the whole band.
        level: "low" (A_v = 4.032e-7) or "high" (A_v = 1.08e-6 m^2 rad/m) disturbance.
        seed: seed of ``numpy.random.default_rng`` for the phases (same seed, same profile).
        wavelength_min_m, wavelength_max_m: band in wavelength (m), default 0.5 - 80 m.

    ``S_v(Omega)`` is taken as a one-sided PSD in rad/m: the variance of the profile equals
    ``int S_v(Omega) dOmega`` over ``[2 pi / wavelength_max, 2 pi / wavelength_min]``.
    """
    owner = "german_track_profile"
    length_m, dx_m = _check_grid(owner, length_m, dx_m)
    check_choice(owner, "level", level, GERMAN_LEVELS)
    seed = _check_seed(owner, seed)
    wl_min = check_range(owner, "wavelength_min_m", wavelength_min_m, 0.0, None, lo_open=True, unit="m")
    wl_max = check_range(owner, "wavelength_max_m", wavelength_max_m, wl_min, None, lo_open=True, unit="m")
    # Change of variable Omega = 2 pi n: G(n) dn = S_v(Omega) dOmega  =>  G(n) = 2 pi S_v(2 pi n).
    return _synthesise(
        length_m,
        dx_m,
        lambda n: 2.0 * np.pi * german_track_psd(2.0 * np.pi * n, level),
        1.0 / wl_max,
        1.0 / wl_min,
        seed,
    )


def _check_iso_band(owner: str, n_min_cpm, n_max_cpm, waviness) -> tuple[float, float, float]:
    n_min = check_range(owner, "n_min_cpm", n_min_cpm, 0.0, None, lo_open=True, unit="cycle/m")
    n_max = check_range(owner, "n_max_cpm", n_max_cpm, n_min, None, lo_open=True, unit="cycle/m")
    # ISO 8608 uses w = 2; measured roads lie roughly between 1.5 and 3.5.
    w = check_range(owner, "waviness", waviness, 1.0, 4.0)
    return n_min, n_max, w


# ---------------------------------------------------------------------------------------
# PSD estimation (numpy only, so the package does not depend on scipy)
# ---------------------------------------------------------------------------------------
def estimate_psd(
    z, dx_m: float, segment_points: int | None = None, overlap: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD estimate of a profile sampled every ``dx_m`` metres.

    Hann-windowed segments of ``segment_points`` samples (default: the largest power of two
    not above ``len(z) / 8``, at least 16, at most ``len(z)``), ``overlap`` fraction
    overlapping, each with its mean removed; periodograms averaged.

    Returns:
        ``(n_cpm, psd)``: spatial frequency (cycle/m) from 0 to Nyquist, and the one-sided
        PSD in (unit of z)^2 per (cycle/m), so that ``sum(psd) * dn`` approximates ``var(z)``.
    """
    owner = "estimate_psd"
    z = np.asarray(z, dtype=float)
    if z.ndim != 1 or z.size < 16:
        raise ParameterError(f"{owner}.z must be a 1-D array of at least 16 samples, got shape {z.shape}")
    dx_m = check_range(owner, "dx_m", dx_m, 0.0, None, lo_open=True, unit="m")
    if segment_points is None:
        segment_points = max(16, 1 << int(math.floor(math.log2(max(z.size // 8, 1)))))
        segment_points = min(segment_points, z.size)
    seg = int(check_range(owner, "segment_points", segment_points, 16, z.size))
    overlap = check_range(owner, "overlap", overlap, 0.0, 1.0, hi_open=True)
    step = max(1, int(round(seg * (1.0 - overlap))))
    starts = np.arange(0, z.size - seg + 1, step)
    window = np.hanning(seg)
    # Build all segments at once: (n_segments, seg) view, then detrend (mean) and window.
    segments = z[starts[:, None] + np.arange(seg)[None, :]]
    segments = segments - segments.mean(axis=1, keepdims=True)
    spectra = np.fft.rfft(segments * window, axis=1)
    # Density scaling: |X|^2 dx / sum(w^2) is the two-sided density; double every bin except
    # DC and (for even seg) Nyquist to make it one-sided.
    psd = (np.abs(spectra) ** 2).mean(axis=0) * dx_m / np.sum(window**2)
    psd[1 : (seg + 1) // 2] *= 2.0
    n_cpm = np.fft.rfftfreq(seg, d=dx_m)
    return n_cpm, psd


# ---------------------------------------------------------------------------------------
# Route-level descriptions: a stochastic spec or a measured table
# ---------------------------------------------------------------------------------------
IRREGULARITY_KINDS = ("iso8608", "track")


@dataclass(frozen=True)
class IrregularitySpec:
    """Recipe for a synthetic vertical irregularity profile (immutable, hashable).

    Attributes:
        kind: "iso8608" (road, needs ``road_class``) or "track" (German spectrum, needs
            ``level``).
        road_class: ISO 8608 class "A" .. "E" (kind "iso8608" only).
        level: "low" or "high" disturbance (kind "track" only).
        seed: seed of the random phases; the same seed gives a bit-identical profile.
        n_min_cpm, n_max_cpm: band of spatial frequency (cycle/m). ``None`` takes the kind's
            default: 0.011 - 2.83 cycle/m for "iso8608", 1/80 - 1/0.5 cycle/m (wavelengths
            0.5 - 80 m) for "track". Resolved to numbers at construction.
        waviness: ISO 8608 exponent ``w`` (kind "iso8608" only; default 2).
    """

    kind: str
    road_class: str | None = None
    level: str | None = None
    seed: int = 0
    n_min_cpm: float | None = None
    n_max_cpm: float | None = None
    waviness: float = 2.0

    def __post_init__(self) -> None:
        owner = "IrregularitySpec"
        check_choice(owner, "kind", self.kind, IRREGULARITY_KINDS)
        object.__setattr__(self, "seed", _check_seed(owner, self.seed))
        if self.kind == "iso8608":
            if self.level is not None:
                raise ParameterError(
                    f"{owner}.level = {self.level!r} is only used by kind 'track'; leave it None for kind 'iso8608'"
                )
            check_choice(owner, "road_class", self.road_class, ISO8608_CLASSES)
            n_min = ISO8608_N_MIN_CPM if self.n_min_cpm is None else self.n_min_cpm
            n_max = ISO8608_N_MAX_CPM if self.n_max_cpm is None else self.n_max_cpm
            n_min, n_max, w = _check_iso_band(owner, n_min, n_max, self.waviness)
            object.__setattr__(self, "waviness", w)
        else:
            if self.road_class is not None:
                raise ParameterError(
                    f"{owner}.road_class = {self.road_class!r} is only used by kind 'iso8608'; "
                    "leave it None for kind 'track'"
                )
            check_choice(owner, "level", self.level, GERMAN_LEVELS)
            n_min = 1.0 / TRACK_WAVELENGTH_MAX_M if self.n_min_cpm is None else self.n_min_cpm
            n_max = 1.0 / TRACK_WAVELENGTH_MIN_M if self.n_max_cpm is None else self.n_max_cpm
            n_min = check_range(owner, "n_min_cpm", n_min, 0.0, None, lo_open=True, unit="cycle/m")
            n_max = check_range(owner, "n_max_cpm", n_max, n_min, None, lo_open=True, unit="cycle/m")
            if self.waviness != 2.0:
                raise ParameterError(
                    f"{owner}.waviness = {self.waviness!r} is only used by kind 'iso8608'; "
                    "leave it 2.0 for kind 'track'"
                )
        object.__setattr__(self, "n_min_cpm", n_min)
        object.__setattr__(self, "n_max_cpm", n_max)

    @classmethod
    def iso8608(cls, road_class: str, seed: int = 0, **band) -> IrregularitySpec:
        """Road profile of ISO 8608 class ``road_class`` ("A" .. "E")."""
        return cls(kind="iso8608", road_class=road_class, seed=seed, **band)

    @classmethod
    def track(cls, level: str, seed: int = 0, **band) -> IrregularitySpec:
        """Track profile from the German spectrum, ``level`` "low" or "high"."""
        return cls(kind="track", level=level, seed=seed, **band)

    def generate(self, length_m: float, dx_m: float, seed: int | None = None) -> np.ndarray:
        """Profile (m) on the grid ``x_i = i dx`` up to ``length_m``; ``seed`` overrides ``self.seed``."""
        seed = self.seed if seed is None else seed
        if self.kind == "iso8608":
            return iso8608_profile(length_m, dx_m, self.road_class, seed, self.n_min_cpm, self.n_max_cpm, self.waviness)
        return german_track_profile(length_m, dx_m, self.level, seed, 1.0 / self.n_max_cpm, 1.0 / self.n_min_cpm)


def _frozen_float_array(owner: str, name: str, values) -> np.ndarray:
    """Copy ``values`` to a read-only 1-D float array, checking it is finite.

    A copy is taken so that freezing it never freezes (or aliases) the caller's array.
    """
    try:
        arr = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{name} must be a 1-D array of numbers, got {values!r:.80}") from None
    if arr.ndim != 1:
        raise ParameterError(f"{owner}.{name} must be a 1-D array, got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise ParameterError(f"{owner}.{name}[{i}] = {float(arr[i])!r} is not finite; allowed range (-inf, inf)")
    arr.setflags(write=False)
    return arr


def _check_strictly_increasing(owner: str, name: str, arr: np.ndarray, unit: str = "m") -> None:
    bad = np.flatnonzero(np.diff(arr) <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ParameterError(
            f"{owner}.{name}[{i}] = {arr[i]:.6g} {unit} is not greater than the previous value "
            f"{arr[i - 1]:.6g} {unit}; {name} must be strictly increasing"
        )


@dataclass(frozen=True, eq=False)
class IrregularityTable:
    """Measured vertical irregularity ``z_m`` (m) at stations ``distance_m`` (m), linearly
    interpolated.

    ``distance_m`` is strictly increasing with at least two points. Arrays are read-only
    copies. Equality compares the values (``eq`` is written out because numpy arrays do not
    compare to a single bool); the hash follows the values too.
    """

    distance_m: np.ndarray
    z_m: np.ndarray

    def __post_init__(self) -> None:
        owner = "IrregularityTable"
        d = _frozen_float_array(owner, "distance_m", self.distance_m)
        z = _frozen_float_array(owner, "z_m", self.z_m)
        if d.size < 2:
            raise ParameterError(f"{owner}.distance_m has {d.size} point(s); at least 2 are required")
        if z.size != d.size:
            raise ParameterError(f"{owner}.z_m has {z.size} points; it must match distance_m ({d.size} points)")
        _check_strictly_increasing(owner, "distance_m", d)
        object.__setattr__(self, "distance_m", d)
        object.__setattr__(self, "z_m", z)

    def z_at(self, x_m) -> np.ndarray:
        """Irregularity (m) at ``x_m`` (m); clamped to the end values outside the table."""
        return np.interp(x_m, self.distance_m, self.z_m)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, IrregularityTable):
            return NotImplemented
        return np.array_equal(self.distance_m, other.distance_m) and np.array_equal(self.z_m, other.z_m)

    def __hash__(self) -> int:
        return hash((self.distance_m.tobytes(), self.z_m.tobytes()))
