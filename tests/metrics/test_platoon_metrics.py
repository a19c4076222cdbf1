"""Platoon metrics against hand-computed cases (the arithmetic is written out)."""

import math

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.metrics import (
    head_to_tail_ratio,
    jerk_stats,
    min_gap_m,
    spacing_error_stats,
    steady_speed_mask,
    string_stability_ratios,
    time_headway_s,
    time_to_collision_s,
    traction_and_regenerated_energy,
)

ERR = np.array([[1.0, -2.0, 0.5], [0.1, 0.2, -0.3]])


def test_spacing_error_stats_by_hand():
    stats = spacing_error_stats(ERR)
    # row 0: max |.| = 2; rms = sqrt((1 + 4 + 0.25)/3) = sqrt(1.75)
    # row 1: max |.| = 0.3; rms = sqrt((0.01 + 0.04 + 0.09)/3) = sqrt(0.14/3)
    np.testing.assert_allclose(stats["max_abs_m"], [2.0, 0.3])
    np.testing.assert_allclose(stats["rms_m"], [math.sqrt(1.75), math.sqrt(0.14 / 3)])
    one = spacing_error_stats(ERR[0])
    assert isinstance(one["max_abs_m"], float) and one["max_abs_m"] == 2.0


def test_spacing_error_stats_with_mask_by_hand():
    mask = np.array([True, False, True])
    stats = spacing_error_stats(ERR, sample_mask=mask)
    # row 0 on samples 0, 2: [1, 0.5] -> max 1, rms sqrt((1 + 0.25)/2) = sqrt(0.625)
    # row 1 on samples 0, 2: [0.1, -0.3] -> max 0.3, rms sqrt((0.01 + 0.09)/2) = sqrt(0.05)
    np.testing.assert_allclose(stats["max_abs_m"], [1.0, 0.3])
    np.testing.assert_allclose(stats["rms_m"], [math.sqrt(0.625), math.sqrt(0.05)])
    empty = spacing_error_stats(ERR, sample_mask=np.zeros(3, dtype=bool))
    assert np.all(np.isnan(empty["max_abs_m"])) and np.all(np.isnan(empty["rms_m"]))
    with pytest.raises(ParameterError, match="sample_mask"):
        spacing_error_stats(ERR, sample_mask=np.array([1, 0, 1]))
    with pytest.raises(ParameterError, match="sample_mask"):
        spacing_error_stats(ERR, sample_mask=np.ones(4, dtype=bool))


@pytest.mark.parametrize("norm", ["l2", "linf"])
def test_string_stability_on_geometric_sequence(norm):
    # e_i = r^(i-1) e_1 for followers i = 1..4, r = 0.8: every norm scales by r.
    base = np.sin(np.linspace(0, 6, 200)) * 0.3
    r = 0.8
    err = np.vstack([r**i * base for i in range(4)])
    np.testing.assert_allclose(string_stability_ratios(err, norm), [r, r, r], rtol=1e-12)
    assert head_to_tail_ratio(err, norm) == pytest.approx(r**3, rel=1e-12)  # 0.512
    amplifying = np.vstack([1.25**i * base for i in range(3)])
    np.testing.assert_allclose(string_stability_ratios(amplifying, norm), [1.25, 1.25], rtol=1e-12)


def test_string_stability_norms_by_hand():
    # l2: ||row0|| = sqrt(1 + 4 + 0.25) = sqrt(5.25); ||row1|| = sqrt(0.14) -> ratio sqrt(0.14/5.25)
    assert string_stability_ratios(ERR, "l2")[0] == pytest.approx(math.sqrt(0.14 / 5.25))
    # linf: 0.3 / 2 = 0.15
    assert string_stability_ratios(ERR, "linf")[0] == pytest.approx(0.15)
    assert head_to_tail_ratio(ERR, "linf") == pytest.approx(0.15)
    zero_first = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    ratios = string_stability_ratios(zero_first, "linf")
    assert ratios[0] == math.inf and ratios[1] == 0.0


def test_string_stability_validation():
    with pytest.raises(ParameterError, match="n_followers >= 2"):
        string_stability_ratios(ERR[:1])
    with pytest.raises(ParameterError, match="n_followers >= 2"):
        head_to_tail_ratio(ERR[0])
    with pytest.raises(ParameterError, match="norm"):
        string_stability_ratios(ERR, "l1")


def test_jerk_stats_by_hand():
    # a = [0, 1, 4, 9, 16] at fs = 1 Hz; numpy.gradient:
    # ends one-sided: 1 - 0 = 1, 16 - 9 = 7; inside central: (4-0)/2 = 2, (9-1)/2 = 4, (16-4)/2 = 6
    # jerk = [1, 2, 4, 6, 7]: rms = sqrt((1 + 4 + 16 + 36 + 49)/5) = sqrt(21.2), peak 7
    stats = jerk_stats([0.0, 1.0, 4.0, 9.0, 16.0], 1.0)
    assert stats["rms_mps3"] == pytest.approx(math.sqrt(21.2))
    assert stats["peak_mps3"] == pytest.approx(7.0)
    # fs = 10 Hz scales the jerk by 10
    rows = jerk_stats(np.vstack([[0.0, 1.0, 4.0, 9.0, 16.0], np.zeros(5)]), 10.0)
    np.testing.assert_allclose(rows["peak_mps3"], [70.0, 0.0])


def test_jerk_stats_optional_lowpass():
    fs = 100.0
    t = np.arange(0, 50.0, 1 / fs)  # 10 periods of 0.2 Hz
    slow = np.sin(2 * np.pi * 0.2 * t)  # jerk amplitude 2 pi 0.2 = 1.2566 m/s^3
    accel = slow + 0.05 * np.sin(2 * np.pi * 20.0 * t)  # ripple adds 0.05 * 2 pi 20 = 6.28 m/s^3
    raw = jerk_stats(accel, fs)
    assert raw["peak_mps3"] > 5.0
    smooth = jerk_stats(accel, fs, lowpass_hz=1.0)
    # gain at 0.2 Hz: 1/sqrt(1 + 0.2^4) = 0.9992; at 20 Hz: 1/sqrt(1 + 20^4) = 1/400
    assert smooth["peak_mps3"] == pytest.approx(2 * np.pi * 0.2, rel=2e-2)
    assert smooth["rms_mps3"] == pytest.approx(2 * np.pi * 0.2 / math.sqrt(2), rel=2e-2)
    with pytest.raises(ParameterError, match="lowpass_hz"):
        jerk_stats(accel, fs, lowpass_hz=60.0)


def test_energy_of_constant_force_and_speed():
    fs = 10.0
    n = 101  # 10 s
    force = np.full(n, 1000.0)
    speed = np.full(n, 20.0)
    db = np.full(n, -500.0)  # sign of the dynamic-brake force does not matter
    out = traction_and_regenerated_energy(force, speed, fs, dynamic_brake_force_n=db, regen_efficiency=0.8)
    # traction 1000 N * 20 m/s * 10 s = 200 kJ; regenerated 0.8 * 500 N * 20 m/s * 10 s = 80 kJ
    assert out["traction_j"] == pytest.approx(200e3)
    assert out["regenerated_j"] == pytest.approx(80e3)
    assert traction_and_regenerated_energy(force, speed, fs)["regenerated_j"] == 0.0


def test_energy_trapezoid_and_clipping_by_hand():
    # power F v = [0, 10, 10, -10] W at fs = 1 Hz; clipped [0, 10, 10, 0]
    # trapezoid: (0 + 10)/2 + (10 + 10)/2 + (10 + 0)/2 = 5 + 10 + 5 = 20 J
    force = np.array([[0.0, 5.0, 5.0, -5.0], [1.0, 1.0, 1.0, 1.0]])
    speed = np.array([[2.0, 2.0, 2.0, 2.0], [1.0, 2.0, 3.0, 4.0]])
    # row 1: power [1, 2, 3, 4] -> (1+2)/2 + (2+3)/2 + (3+4)/2 = 7.5 J
    out = traction_and_regenerated_energy(force, speed, 1.0)
    np.testing.assert_allclose(out["traction_j"], [20.0, 7.5])
    with pytest.raises(ParameterError, match="same shape"):
        traction_and_regenerated_energy(force, speed[:, :3], 1.0)
    with pytest.raises(ParameterError, match="regen_efficiency"):
        traction_and_regenerated_energy(force, speed, 1.0, regen_efficiency=1.2)


def test_min_gap():
    gaps = np.array([[30.0, 29.5, 29.8], [31.0, 30.2, 30.9]])
    np.testing.assert_allclose(min_gap_m(gaps), [29.5, 30.2])
    assert min_gap_m(gaps[0]) == 29.5


def test_time_to_collision_constant_closing():
    fs = 10.0
    t = np.arange(0, 5.0 + 1e-9, 1 / fs)
    closing = np.full(t.size, 2.0)
    gap = 20.0 - 2.0 * t  # 20 m closing at 2 m/s: TTC = (20 - 2t)/2 = 10 - t
    ttc, ttc_min = time_to_collision_s(gap, closing)
    np.testing.assert_allclose(ttc, 10.0 - t)
    assert ttc_min == pytest.approx(5.0)


def test_time_to_collision_opening_and_contact_by_hand():
    gap = np.array([10.0, 10.0, 10.0, -0.1])
    closing = np.array([2.0, 0.0, -1.0, 1.0])
    # closing 2 m/s -> 5 s; not closing -> inf; opening -> inf; gap <= 0 -> 0
    ttc, ttc_min = time_to_collision_s(gap, closing)
    np.testing.assert_array_equal(ttc, [5.0, np.inf, np.inf, 0.0])
    assert ttc_min == 0.0
    _, never = time_to_collision_s(np.vstack([gap[:3], gap[:3]]), np.zeros((2, 3)))
    np.testing.assert_array_equal(never, [np.inf, np.inf])


def test_time_headway_by_hand():
    # 30 m at 15 m/s -> 2 s; 12 m at 24 m/s -> 0.5 s; standing still -> inf
    np.testing.assert_array_equal(time_headway_s([30.0, 12.0, 5.0], [15.0, 24.0, 0.0]), [2.0, 0.5, np.inf])


def test_steady_speed_mask_ramp_then_constant():
    fs = 10.0
    t = np.arange(0, 40.0 + 1e-9, 1 / fs)  # 401 samples
    speed = np.where(t < 10.0, 10.0 + t, 20.0)  # +1 m/s^2 for 10 s, then 20 m/s
    mask = steady_speed_mask(speed, fs, window_s=10.0, accel_tol_mps2=0.05)
    # |a| by central differences: 1 at samples 0..99, 0.5 at sample 100 (the kink), 0 after.
    # Window half-width h = 50 samples (101 samples). For k >= 100 the window holds ramp
    # samples k-50 .. 99 (150 - k of them) plus the kink 0.5, so
    #   mean|a| = (150 - k + 0.5)/101:  k = 145 -> 5.5/101 = 0.0545 (not steady),
    #                                   k = 146 -> 4.5/101 = 0.0446 (steady).
    assert not mask[:146].any()
    assert mask[146:].all()
    assert t[146] == pytest.approx(14.6)


def test_steady_speed_mask_validation_and_oscillation():
    fs = 10.0
    t = np.arange(0, 60.0, 1 / fs)
    # accelerating and braking at 0.5 m/s^2 with a 4 s period: mean a ~ 0 but mean |a| ~ 0.32
    wobble = 20.0 + (0.5 * 4 / (2 * np.pi)) * np.sin(2 * np.pi * t / 4)
    assert not steady_speed_mask(wobble, fs).any()
    with pytest.raises(ParameterError, match="speed_mps must have shape"):
        steady_speed_mask(np.zeros((2, 10)), fs)
    with pytest.raises(ParameterError, match="window_s"):
        steady_speed_mask(np.zeros(10), fs, window_s=0.0)
    with pytest.raises(ParameterError, match="fs_hz"):
        steady_speed_mask(np.zeros(10), -1.0)


def test_common_input_validation():
    with pytest.raises(ParameterError, match=r"spacing_error_stats.err_m must be finite"):
        spacing_error_stats(np.array([[0.0, np.nan]]))
    with pytest.raises(ParameterError, match=r"min_gap_m.gap_m must have shape"):
        min_gap_m(np.zeros((1, 2, 3)))
    with pytest.raises(ParameterError, match="same shape"):
        time_to_collision_s(np.zeros(3), np.zeros(4))
    with pytest.raises(ParameterError, match="same shape"):
        time_headway_s(np.zeros(3), np.zeros((1, 3)))
    with pytest.raises(ParameterError, match="at least 2 sample"):
        jerk_stats([1.0], 10.0)
    with pytest.raises(ParameterError, match="real numbers"):
        min_gap_m(["a", "b"])
