"""ISO 2631-1 weightings, weighted RMS, comfort categories; Sperling's index.

Independent checks: the printed table of ISO 2631-1:1997 (Table 3), scipy.signal.freqs of the
weighting polynomials built here from the Annex A formulas, a time-domain scipy filter, and
hand arithmetic.
"""

import math

import numpy as np
import pytest
from scipy import signal

from platoon_env._validation import ParameterError
from platoon_env.metrics import (
    comfort_category_iso2631,
    iso2631_weighted_rms,
    iso2631_weighting_response,
    sperling_index,
    sperling_weighting,
)

# ISO 2631-1:1997 Table 3, weighting factors x 1000 at the nominal one-third-octave
# frequencies (Hz).
TABLE3_FREQ_HZ = [
    0.5,
    0.63,
    0.8,
    1.0,
    1.25,
    1.6,
    2.0,
    2.5,
    3.15,
    4.0,
    5.0,
    6.3,
    8.0,
    10.0,
    12.5,
    16.0,
    20.0,
    25.0,
    31.5,
    40.0,
    50.0,
    63.0,
    80.0,
]
TABLE3_WK_X1000 = [
    418,
    459,
    477,
    482,
    484,
    494,
    531,
    631,
    804,
    967,
    1039,
    1054,
    1036,
    988,
    902,
    768,
    636,
    513,
    405,
    314,
    246,
    186,
    132,
]
TABLE3_WD_X1000 = [
    853,
    944,
    992,
    1011,
    1008,
    968,
    890,
    776,
    642,
    512,
    409,
    323,
    253,
    212,
    161,
    125,
    100,
    80.0,
    63.2,
    49.4,
    38.8,
    29.5,
    21.1,
]


def test_wk_matches_iso_table3():
    w = np.abs(iso2631_weighting_response(TABLE3_FREQ_HZ, "Wk"))
    # The table prints three significant digits: 0.5 % covers the rounding.
    np.testing.assert_allclose(w, np.array(TABLE3_WK_X1000) / 1000.0, rtol=5e-3)
    assert abs(w[TABLE3_FREQ_HZ.index(1.0)] - 0.482) < 1e-3
    assert abs(w[TABLE3_FREQ_HZ.index(4.0)] - 0.967) < 1e-3
    assert abs(w[TABLE3_FREQ_HZ.index(5.0)] - 1.039) < 1e-3


def test_wd_matches_iso_table3():
    freq = np.array(TABLE3_FREQ_HZ)
    table = np.array(TABLE3_WD_X1000) / 1000.0
    w = np.abs(iso2631_weighting_response(freq, "Wd"))
    # 10 Hz is left out: the printed 212 breaks the table's own smooth -20 dB/decade run
    # (253 at 8 Hz, 161 at 12.5 Hz; 253/1.26 = 201) and the Annex A formula gives 0.2017.
    keep = freq != 10.0
    np.testing.assert_allclose(w[keep], table[keep], rtol=5e-3)
    assert abs(w[~keep][0] - 0.2017) < 1e-3


ANNEX_A_PARAMS = {  # f1, f2, f3, f4, Q4, f5, Q5, f6, Q6 (Hz)
    "Wk": (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    "Wd": (0.4, 100.0, 2.0, 2.0, 0.63, None, None, None, None),
}


def _annex_a_polynomials(weighting):
    """Numerator and denominator in s (rad/s) of the Annex A product, built independently."""
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = ANNEX_A_PARAMS[weighting]
    w1, w2, w3, w4 = (2 * math.pi * f for f in (f1, f2, f3, f4))
    # high-pass   s^2 / (s^2 + sqrt2 w1 s + w1^2)
    # low-pass    w2^2 / (s^2 + sqrt2 w2 s + w2^2)
    # transition  (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2) = (w4^2/w3)(s + w3) / (s^2 + w4/Q4 s + w4^2)
    num = np.polymul([1.0, 0.0, 0.0], np.array([1.0, w3]) * w2**2 * w4**2 / w3)
    den = np.polymul(
        np.polymul([1.0, math.sqrt(2) * w1, w1**2], [1.0, math.sqrt(2) * w2, w2**2]), [1.0, w4 / q4, w4**2]
    )
    if f5 is not None:
        w5, w6 = 2 * math.pi * f5, 2 * math.pi * f6
        # step (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) * (w5/w6)^2, coefficients as written
        num = np.polymul(num, np.array([1 / w5**2, 1 / (q5 * w5), 1.0]) * (w5 / w6) ** 2)
        den = np.polymul(den, [1 / w6**2, 1 / (q6 * w6), 1.0])
    return num, den


@pytest.mark.parametrize("weighting", ["Wk", "Wd"])
def test_weighting_equals_scipy_freqs_of_annex_a_polynomials(weighting):
    num, den = _annex_a_polynomials(weighting)
    f = np.logspace(-2, 3, 400)
    _, h_scipy = signal.freqs(num, den, worN=2 * np.pi * f)
    np.testing.assert_allclose(iso2631_weighting_response(f, weighting), h_scipy, rtol=1e-10)


def test_weighting_response_edges():
    assert iso2631_weighting_response(0.0, "Wk") == 0.0
    h = iso2631_weighting_response([3.0, -3.0], "Wd")
    assert h[1] == pytest.approx(np.conj(h[0]))
    assert iso2631_weighting_response(np.ones((2, 3)), "Wk").shape == (2, 3)
    with pytest.raises(ParameterError, match="weighting"):
        iso2631_weighting_response(1.0, "Wz")
    with pytest.raises(ParameterError, match="f_hz"):
        iso2631_weighting_response([1.0, np.nan])


def test_weighted_rms_of_4hz_sine():
    fs, amplitude = 100.0, 0.8
    t = np.arange(0, 20.0, 1 / fs)
    a = amplitude * np.sin(2 * np.pi * 4.0 * t) + 9.81  # gravity offset removed by the detrend
    expected = amplitude / math.sqrt(2) * 0.96718  # |Wk(4 Hz)|
    assert iso2631_weighted_rms(a, fs, "Wk") == pytest.approx(expected, rel=1e-2)
    assert iso2631_weighted_rms(a, fs, "Wk") == pytest.approx(expected, rel=1e-4)  # on a bin: exact


def test_weighted_rms_off_bin_sine_and_rows():
    fs = 100.0
    t = np.arange(0, 20.13, 1 / fs)  # 80.5 periods of 4 Hz: leakage, still within 1 %
    a = np.vstack([np.sin(2 * np.pi * 4.0 * t), 0.5 * np.sin(2 * np.pi * 1.0 * t)])
    got = iso2631_weighted_rms(a, fs, "Wd")
    w = np.abs(iso2631_weighting_response([4.0, 1.0], "Wd"))
    np.testing.assert_allclose(got, np.array([1.0, 0.5]) / math.sqrt(2) * w, rtol=1e-2)
    assert got.shape == (2,)


def test_weighted_rms_matches_time_domain_filter_on_noise():
    # Independent route: discretise the analogue Wk with scipy's bilinear transform (at
    # fs = 2 kHz its frequency warping is < 1 % below 60 Hz) and filter band-limited noise in
    # the time domain; the first 50 s (filter start-up) are dropped from both.
    fs = 2000.0
    rng = np.random.default_rng(3)
    x = signal.sosfiltfilt(signal.butter(4, 60.0, fs=fs, output="sos"), rng.normal(size=int(400 * fs)))
    b, a = signal.bilinear(*_annex_a_polynomials("Wk"), fs=fs)
    y = signal.lfilter(b, a, x)
    skip = int(50 * fs)
    rms_time = np.sqrt(np.mean(y[skip:] ** 2))
    assert iso2631_weighted_rms(x[skip:], fs, "Wk") == pytest.approx(rms_time, rel=1e-2)


def test_weighted_rms_validation():
    with pytest.raises(ParameterError, match="fs_hz"):
        iso2631_weighted_rms(np.zeros(10), 0.0)
    with pytest.raises(ParameterError, match="accel_mps2"):
        iso2631_weighted_rms(np.array([0.0, np.inf, 1.0]), 100.0)
    with pytest.raises(ParameterError, match="shape"):
        iso2631_weighted_rms(np.zeros((2, 2, 2)), 100.0)
    with pytest.raises(ParameterError, match="weighting"):
        iso2631_weighted_rms(np.zeros(10), 100.0, "Wb")


def test_sperling_weighting_by_hand():
    # f = 1: numerator 1.911 + 0.25^2 = 1.9735; denominator (1 - 0.2777)^2 + (1.563 - 0.0368)^2
    #        = 0.7223^2 + 1.5262^2 = 0.52171729 + 2.32928644 = 2.85100373
    b1 = 0.588 * math.sqrt(1.9735 / 2.85100373)
    assert b1 == pytest.approx(0.489212, abs=1e-6)
    assert sperling_weighting(1.0) == pytest.approx(b1, rel=1e-12)
    assert sperling_weighting(0.0) == 0.0
    assert sperling_weighting(-1.0) == pytest.approx(b1, rel=1e-12)


def test_sperling_index_of_1hz_sine_by_hand():
    fs, amplitude = 100.0, 1.0
    # 60 whole periods: the linear detrend then costs only 5e-5 of Wz (it is O(1/periods^2)).
    t = np.arange(0, 60.0, 1 / fs)
    a = amplitude * np.sin(2 * np.pi * 1.0 * t)
    b1 = 0.588 * math.sqrt(1.9735 / 2.85100373)  # B(1 Hz) = 0.489212
    a_w = amplitude / math.sqrt(2) * b1  # 0.345925 m/s^2 (weighted RMS)
    wz = 4.42 * a_w**0.3  # 4.42 * 0.727268 = 3.21453
    assert wz == pytest.approx(3.21453, abs=1e-5)
    assert sperling_index(a, fs) == pytest.approx(wz, rel=1e-4)
    # Sperling's original single-tone form, peak amplitude in cm/s^2: (a_peak B)^0.3
    # = (100 * 0.489212)^0.3 = 3.21254; differs only by 4.42 vs (100 sqrt 2)^0.3 = 4.41728.
    assert sperling_index(a, fs) == pytest.approx((100 * amplitude * b1) ** 0.3, rel=1e-3)
    rows = sperling_index(np.vstack([a, 2 * a]), fs)
    assert rows[1] / rows[0] == pytest.approx(2**0.3, rel=1e-9)


@pytest.mark.parametrize(
    "a_w, severe, mild",
    [
        (0.0, "not uncomfortable", "not uncomfortable"),
        (0.3, "not uncomfortable", "not uncomfortable"),
        (0.315, "a little uncomfortable", "a little uncomfortable"),
        (0.55, "fairly uncomfortable", "a little uncomfortable"),  # in 0.315-0.63 and 0.5-1
        (0.7, "fairly uncomfortable", "fairly uncomfortable"),
        (0.9, "uncomfortable", "fairly uncomfortable"),  # in 0.5-1 and 0.8-1.6
        (1.3, "very uncomfortable", "uncomfortable"),  # in 0.8-1.6 and 1.25-2.5
        (1.8, "very uncomfortable", "very uncomfortable"),
        (2.0, "extremely uncomfortable", "very uncomfortable"),  # in 1.25-2.5 and > 2
        (3.0, "extremely uncomfortable", "extremely uncomfortable"),
    ],
)
def test_comfort_categories(a_w, severe, mild):
    assert comfort_category_iso2631(a_w) == severe
    assert comfort_category_iso2631(a_w, overlap_rule="least_severe") == mild


def test_comfort_category_validation():
    with pytest.raises(ParameterError, match=r"a_w = -0.1 m/s\^2 is outside the allowed range \[0, inf\)"):
        comfort_category_iso2631(-0.1)
    with pytest.raises(ParameterError, match="overlap_rule"):
        comfort_category_iso2631(0.2, overlap_rule="middle")
