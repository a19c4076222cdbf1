"""Irregularity spectra, synthesis and PSD estimation (platoon_env.route.irregularity)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.integrate import quad

from platoon_env._validation import ParameterError
from platoon_env.route import (
    IrregularitySpec,
    Route,
    estimate_psd,
    german_track_profile,
    german_track_psd,
    iso8608_profile,
    iso8608_psd,
)
from platoon_env.route.irregularity import ISO8608_GD0_M3, grid_point_count

DX = 0.05
LONG_M = 10_000.0  # long enough for the variance of one realisation to match the integral


def _iso_band_variance(road_class: str, n_min: float, n_max: float, waviness: float = 2.0) -> float:
    return quad(lambda n: float(iso8608_psd(n, road_class, waviness)), n_min, n_max, limit=200)[0]


def _track_band_variance(level: str, wl_min: float, wl_max: float) -> float:
    return quad(lambda om: float(german_track_psd(om, level)), 2 * np.pi / wl_max, 2 * np.pi / wl_min, limit=200)[0]


# ------------------------------------------------------------------------------ ISO 8608
@pytest.mark.parametrize("road_class", list("ABCDE"))
def test_iso8608_variance_equals_integral_of_one_sided_psd(road_class):
    z = iso8608_profile(LONG_M, DX, road_class, seed=7)
    expected = _iso_band_variance(road_class, 0.011, 2.83)
    assert np.var(z) == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize("index, road_class", list(enumerate("ABCDE")))
def test_iso8608_psd_slope_and_level_per_class(index, road_class):
    z = iso8608_profile(LONG_M, DX, road_class, seed=100 + index)
    n, psd = estimate_psd(z, DX, segment_points=4096)
    band = (n >= 0.05) & (n <= 2.0)
    slope, intercept = np.polyfit(np.log(n[band] / 0.1), np.log(psd[band]), 1)
    assert slope == pytest.approx(-2.0, abs=0.1)
    # level at n0 = 0.1 cycle/m: the class geometric mean
    assert math.exp(intercept) == pytest.approx(ISO8608_GD0_M3[road_class], rel=0.12)


def test_iso8608_classes_are_a_factor_four_apart_in_psd():
    n = np.array([0.05, 0.1, 1.0])
    for lower, upper in zip("ABCD", "BCDE", strict=True):
        np.testing.assert_allclose(iso8608_psd(n, upper) / iso8608_psd(n, lower), 4.0)


def test_iso8608_waviness_sets_the_slope():
    z = iso8608_profile(LONG_M, DX, "C", seed=3, waviness=2.5)
    n, psd = estimate_psd(z, DX, segment_points=4096)
    band = (n >= 0.05) & (n <= 2.0)
    slope = np.polyfit(np.log(n[band]), np.log(psd[band]), 1)[0]
    assert slope == pytest.approx(-2.5, abs=0.1)


def test_iso8608_band_limits_are_respected():
    z = iso8608_profile(LONG_M, DX, "C", seed=5, n_min_cpm=0.1, n_max_cpm=1.0)
    assert np.var(z) == pytest.approx(_iso_band_variance("C", 0.1, 1.0), rel=0.03)
    n, psd = estimate_psd(z, DX, segment_points=4096)
    in_band = psd[(n > 0.2) & (n < 0.8)].mean()
    assert psd[(n > 1.5) & (n < 5.0)].max() < 1e-3 * in_band


def test_content_above_the_grid_nyquist_is_dropped():
    dx = 0.25  # Nyquist 2 cycle/m, below the default n_max = 2.83
    z = iso8608_profile(LONG_M, dx, "B", seed=1)
    assert np.var(z) == pytest.approx(_iso_band_variance("B", 0.011, 2.0), rel=0.03)


# ------------------------------------------------------------------------ German spectrum
@pytest.mark.parametrize("level", ["low", "high"])
def test_german_variance_equals_integral_of_one_sided_psd_in_rad_per_m(level):
    z = german_track_profile(LONG_M, DX, level, seed=11)
    expected = _track_band_variance(level, 0.5, 80.0)
    assert np.var(z) == pytest.approx(expected, rel=0.03)


def test_german_psd_level_in_cycles_per_metre_is_two_pi_s_v():
    z = german_track_profile(LONG_M, DX, "high", seed=12)
    n, psd = estimate_psd(z, DX, segment_points=4096)
    band = (n >= 0.05) & (n <= 1.5)
    ratio = psd[band] / (2 * np.pi * german_track_psd(2 * np.pi * n[band], "high"))
    assert np.exp(np.mean(np.log(ratio))) == pytest.approx(1.0, rel=0.12)


def test_german_levels_differ_by_the_ratio_of_a_v():
    low = german_track_profile(2000.0, DX, "low", seed=4)
    high = german_track_profile(2000.0, DX, "high", seed=4)
    # same phases, amplitudes scale with sqrt(A_v)
    np.testing.assert_allclose(high, low * math.sqrt(1.08e-6 / 4.032e-7), rtol=1e-9, atol=1e-15)


def test_german_wavelength_band():
    z = german_track_profile(LONG_M, DX, "low", seed=2, wavelength_min_m=2.0, wavelength_max_m=20.0)
    assert np.var(z) == pytest.approx(_track_band_variance("low", 2.0, 20.0), rel=0.03)


# -------------------------------------------------------------------- grid and determinism
@pytest.mark.parametrize("length, dx", [(100.0, 0.05), (100.01, 0.05), (99.99, 0.05), (10_000.0, 0.05), (7.0, 0.1)])
def test_profile_grid_covers_the_length(length, dx):
    z = iso8608_profile(length, dx, "A", seed=0)
    assert z.size == grid_point_count(length, dx) == math.ceil(round(length / dx, 6)) + 1
    assert (z.size - 1) * dx >= length - 1e-9
    assert (z.size - 2) * dx < length


def test_profiles_have_zero_mean():
    assert abs(iso8608_profile(1234.5, DX, "D", seed=9).mean()) < 1e-15
    assert abs(german_track_profile(1234.5, DX, "high", seed=9).mean()) < 1e-15


def test_same_seed_is_bit_identical_and_different_seed_differs():
    a = iso8608_profile(500.0, DX, "B", seed=2022)
    b = iso8608_profile(500.0, DX, "B", seed=2022)
    c = iso8608_profile(500.0, DX, "B", seed=2023)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    assert abs(np.corrcoef(a, c)[0, 1]) < 0.5
    t1 = german_track_profile(500.0, DX, "low", seed=1)
    assert t1.tobytes() == german_track_profile(500.0, DX, "low", seed=1).tobytes()
    assert not np.array_equal(t1, german_track_profile(500.0, DX, "low", seed=2))


def test_synthesis_is_fast():
    iso8608_profile(LONG_M, DX, "B", seed=0)  # warm-up
    start = time.perf_counter()
    z = german_track_profile(LONG_M + 0.1, DX, "low", seed=0)  # 200 003 points
    elapsed = time.perf_counter() - start
    assert z.size == 200_003
    assert elapsed < 0.5  # about 10 ms in practice; generous for loaded CI machines


# ------------------------------------------------------------------------- PSD estimator
def test_estimate_psd_of_white_noise_is_one_sided():
    sigma, dx = 0.3, 0.1
    z = np.random.default_rng(0).normal(0.0, sigma, 2**17)
    n, psd = estimate_psd(z, dx, segment_points=1024)
    assert n[-1] == pytest.approx(1 / (2 * dx))
    # one-sided white-noise density: 2 sigma^2 dx
    assert psd[1:-1].mean() == pytest.approx(2 * sigma**2 * dx, rel=0.03)
    assert np.sum(psd) * (n[1] - n[0]) == pytest.approx(sigma**2, rel=0.03)


def test_estimate_psd_of_a_sine_integrates_to_its_variance():
    dx = 0.05
    x = np.arange(2**16) * dx
    z = 0.01 * np.sin(2 * np.pi * 0.5 * x)
    n, psd = estimate_psd(z, dx)
    assert n[np.argmax(psd)] == pytest.approx(0.5, abs=n[1])
    assert np.sum(psd) * n[1] == pytest.approx(0.01**2 / 2, rel=0.03)


def test_estimate_psd_validates_inputs():
    with pytest.raises(ParameterError, match="estimate_psd.dx_m"):
        estimate_psd(np.zeros(100), -1.0)
    with pytest.raises(ParameterError, match="estimate_psd.segment_points = 1e\\+06"):
        estimate_psd(np.zeros(100), 0.1, segment_points=10**6)
    with pytest.raises(ParameterError, match="estimate_psd.z"):
        estimate_psd(np.zeros((4, 4)), 0.1)


# ------------------------------------------------------------------------- IrregularitySpec
def test_spec_defaults_and_generate():
    road = IrregularitySpec.iso8608("C", seed=5)
    assert (road.n_min_cpm, road.n_max_cpm, road.waviness) == (0.011, 2.83, 2.0)
    np.testing.assert_array_equal(road.generate(300.0, DX), iso8608_profile(300.0, DX, "C", 5))
    np.testing.assert_array_equal(road.generate(300.0, DX, seed=6), iso8608_profile(300.0, DX, "C", 6))
    track = IrregularitySpec.track("high", seed=5)
    assert track.n_min_cpm == pytest.approx(1 / 80) and track.n_max_cpm == pytest.approx(2.0)
    np.testing.assert_array_equal(track.generate(300.0, DX), german_track_profile(300.0, DX, "high", 5))
    assert road == IrregularitySpec(kind="iso8608", road_class="C", seed=5)
    assert hash(road) == hash(IrregularitySpec(kind="iso8608", road_class="C", seed=5))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kind="fractal", road_class="A"), r"IrregularitySpec.kind = 'fractal'"),
        (dict(kind="iso8608", road_class="F"), r"IrregularitySpec.road_class = 'F'.*\('A', 'B', 'C', 'D', 'E'\)"),
        (dict(kind="iso8608"), r"IrregularitySpec.road_class = None"),
        (dict(kind="track", level="medium"), r"IrregularitySpec.level = 'medium'.*\('low', 'high'\)"),
        (dict(kind="track", level="low", road_class="A"), r"IrregularitySpec.road_class = 'A'"),
        (dict(kind="iso8608", road_class="A", level="low"), r"IrregularitySpec.level = 'low'"),
        (dict(kind="iso8608", road_class="A", seed=-1), r"IrregularitySpec.seed = -1"),
        (dict(kind="iso8608", road_class="A", seed=1.5), r"IrregularitySpec.seed = 1.5"),
        (dict(kind="iso8608", road_class="A", n_min_cpm=1.0, n_max_cpm=0.5), r"IrregularitySpec.n_max_cpm = 0.5"),
        (dict(kind="iso8608", road_class="A", waviness=9.0), r"IrregularitySpec.waviness = 9 is outside"),
    ],
)
def test_spec_validation_names_the_field(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        IrregularitySpec(**kwargs)


def test_profile_argument_validation():
    with pytest.raises(ParameterError, match="iso8608_profile.road_class = 'Z'"):
        iso8608_profile(100.0, DX, "Z", seed=0)
    with pytest.raises(ParameterError, match="iso8608_profile.dx_m = 0 "):
        iso8608_profile(100.0, 0.0, "A", seed=0)
    with pytest.raises(ParameterError, match="german_track_profile.wavelength_max_m = 0.1"):
        german_track_profile(100.0, DX, "low", seed=0, wavelength_max_m=0.1)


def test_route_sample_uses_the_spec_and_the_seed_override():
    route = Route.uniform(800.0, 20.0, irregularity=IrregularitySpec.iso8608("B", seed=2022))
    samples = route.sample(DX)
    np.testing.assert_array_equal(samples.irregularity_m, iso8608_profile(800.0, DX, "B", 2022))
    assert samples.irregularity_m.size == samples.x_m.size
    again = route.sample(DX)
    assert again.irregularity_m.tobytes() == samples.irregularity_m.tobytes()
    other = route.sample(DX, seed=1)
    np.testing.assert_array_equal(other.irregularity_m, iso8608_profile(800.0, DX, "B", 1))
