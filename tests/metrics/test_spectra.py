"""Welch PSD and mean square amplitude spectrum against scipy.signal; spectral peaks."""

import numpy as np
import pytest
from scipy import signal

from platoon_env._validation import ParameterError
from platoon_env.metrics import mean_square_amplitude_spectrum, psd_peaks, psd_welch

FS = 100.0  # the paper's output rate (results saved every 10 ms)


def _noisy_record(seconds=120.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(0, seconds, 1 / FS)
    x = 3.0 + np.sin(2 * np.pi * 1.0 * t) + 0.5 * np.sin(2 * np.pi * 40.0 * t) + 0.3 * rng.normal(size=t.size)
    return t, x


@pytest.mark.parametrize(
    "segment_s, overlap, window",
    [(10.0, 0.5, "hann"), (2.56, 0.5, "hann"), (5.01, 0.25, "hamming"), (3.0, 0.0, "boxcar"), (4.0, 0.9, "hann")],
)
def test_psd_welch_equals_scipy(segment_s, overlap, window):
    _, x = _noisy_record()
    f, pxx = psd_welch(x, FS, segment_s=segment_s, overlap=overlap, window=window)
    nperseg = int(round(segment_s * FS))
    f_ref, p_ref = signal.welch(
        x,
        FS,
        window=window,
        nperseg=nperseg,
        noverlap=int(np.floor(overlap * nperseg)),
        detrend="constant",
        scaling="density",
    )
    np.testing.assert_allclose(f, f_ref, rtol=1e-12)
    np.testing.assert_allclose(pxx, p_ref, rtol=1e-10, atol=1e-10 * p_ref.max())


def test_psd_welch_rows_short_record_and_parseval():
    _, x = _noisy_record(seconds=30.0)
    rows = np.vstack([x, 2 * x])
    f, pxx = psd_welch(rows, FS)
    assert pxx.shape == (2, f.size)
    np.testing.assert_allclose(pxx[1], 4 * pxx[0], rtol=1e-12)
    # Record (5 s) shorter than the 10 s segment: one segment of the whole record, as scipy.
    short = x[:500]
    f_s, p_s = psd_welch(short, FS)
    f_ref, p_ref = signal.welch(short, FS, window="hann", nperseg=500, noverlap=250)
    np.testing.assert_allclose(p_s, p_ref, rtol=1e-10)
    assert f_s[1] == pytest.approx(0.2)
    # White noise: the density integrates to its variance.
    noise = np.random.default_rng(1).normal(scale=0.7, size=200_000)
    f_n, p_n = psd_welch(noise, FS, segment_s=2.0)
    assert np.sum(p_n) * (f_n[1] - f_n[0]) == pytest.approx(0.49, rel=2e-2)


def test_mean_square_amplitude_spectrum():
    _, x = _noisy_record()
    f, msa = mean_square_amplitude_spectrum(x, FS)
    f_ref, p_ref = signal.periodogram(x, FS, window="boxcar", detrend="constant", scaling="spectrum")
    np.testing.assert_allclose(f, f_ref, rtol=1e-12)
    np.testing.assert_allclose(msa, p_ref, rtol=1e-10, atol=1e-12 * p_ref.max())
    # Parseval with the rectangular window: the bins sum to the variance.
    assert np.sum(msa) == pytest.approx(np.var(x), rel=1e-10)
    # A unit sine on a bin carries its mean square 1/2 at that bin; 0.5 amplitude -> 0.125.
    df = f[1] - f[0]
    assert msa[int(round(1.0 / df))] == pytest.approx(0.5, rel=5e-2)  # + a little noise
    assert msa[int(round(40.0 / df))] == pytest.approx(0.125, rel=1e-1)
    # Welch-averaged form equals scipy's scaling="spectrum".
    f_w, msa_w = mean_square_amplitude_spectrum(x, FS, segment_s=10.0, window="hann")
    _, ref_w = signal.welch(x, FS, window="hann", nperseg=1000, noverlap=500, scaling="spectrum")
    np.testing.assert_allclose(msa_w, ref_w, rtol=1e-10, atol=1e-12 * ref_w.max())
    assert msa_w[10] == pytest.approx(0.5, rel=5e-2)  # Hann keeps a bin-centred tone at A^2/2


def test_psd_peaks_finds_1hz_and_40hz():
    _, x = _noisy_record()
    f, pxx = psd_welch(x, FS)
    peaks = psd_peaks(f, pxx, n=2)
    np.testing.assert_allclose(peaks, [1.0, 40.0], atol=1e-9)  # larger tone first
    assert psd_peaks(f, pxx, n=1, f_min=2.0)[0] == pytest.approx(40.0)
    assert psd_peaks(f, pxx, n=1, f_max=20.0)[0] == pytest.approx(1.0)
    three = psd_peaks(f, pxx, n=3)
    assert three.size == 3 and np.all(np.abs(three[2] - three[:2]) >= 0.5)


def test_psd_peaks_separation_and_ordering_by_hand():
    f = np.arange(0.0, 1.1, 0.1)  # 0.0 .. 1.0 Hz
    p = np.array([9, 1, 5, 4, 6, 1, 0, 3, 0, 2, 8], dtype=float)
    # interior local maxima: 0.2 (5), 0.4 (6), 0.7 (3); 0.0 and 1.0 are end bins, never peaks
    np.testing.assert_allclose(psd_peaks(f, p, n=5, f_min=0.0, min_separation_hz=0.0), [0.4, 0.2, 0.7])
    # 0.2 lies within 0.25 Hz of the higher 0.4 peak and is skipped
    np.testing.assert_allclose(psd_peaks(f, p, n=5, f_min=0.0, min_separation_hz=0.25), [0.4, 0.7])
    np.testing.assert_allclose(psd_peaks(f, p, n=1, f_min=0.0), [0.4])
    assert psd_peaks(f, p, n=2, f_min=0.8).size == 0


def test_spectra_validation():
    x = np.zeros(1000)
    with pytest.raises(ParameterError, match=r"psd_welch.fs_hz = 0 Hz is outside the allowed range \(0, inf\)"):
        psd_welch(x, 0.0)
    with pytest.raises(ParameterError, match="overlap"):
        psd_welch(x, FS, overlap=1.0)
    with pytest.raises(ParameterError, match="segment_s"):
        psd_welch(x, FS, segment_s=0.01)
    with pytest.raises(ParameterError, match="window"):
        psd_welch(x, FS, window="flattop")
    with pytest.raises(ParameterError, match="finite"):
        psd_welch(np.array([1.0, np.nan, 2.0]), FS)
    with pytest.raises(ParameterError, match="shape"):
        mean_square_amplitude_spectrum(np.zeros((2, 3, 4)), FS)
    f = np.linspace(0, 10, 11)
    with pytest.raises(ParameterError, match="same shape"):
        psd_peaks(f, np.zeros(10))
    with pytest.raises(ParameterError, match="strictly increasing"):
        psd_peaks(f[::-1], np.zeros(11))
    with pytest.raises(ParameterError, match="psd_peaks.n"):
        psd_peaks(f, np.zeros(11), n=0)
    with pytest.raises(ParameterError, match="f_max"):
        psd_peaks(f, np.zeros(11), f_min=2.0, f_max=1.0)
