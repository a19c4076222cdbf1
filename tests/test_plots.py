"""Case-study figures: written, valid PNGs, PSD peaks marked at a known sine, clear errors.

Self-contained: small synthetic run files (20 s at 100 Hz) written with ``write_run_hdf5``.
"""

import sys

import matplotlib.image as mpimg
import numpy as np
import pytest

from platoon_env import plots
from platoon_env.io.records import write_run_hdf5
from platoon_env.route import Route

FS = 100.0
DURATION_S = 20.0  # two 10 s Welch segments: 0.1 Hz bins, the test frequencies lie on bins
T = np.arange(1, int(DURATION_S * FS) + 1) / FS
ROUTE = Route(
    name="test route",
    distance_m=np.array([0.0, 300.0, 600.0]),
    elevation_m=np.array([10.0, 14.0, 12.0]),
    speed_limit_start_m=np.array([0.0, 250.0]),
    speed_limit_mps=np.array([16.0, 12.0]),
)

CAR_AZ_HZ, CAR_AZ2_HZ, CAR_AX_HZ = 3.0, 7.5, 1.7
TRAIN_FZ_HZ = 4.2
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _sine(f_hz, amp, phase=0.0):
    return amp * np.sin(2 * np.pi * f_hz * T + phase)


def _noise(seed, scale):
    return scale * np.random.default_rng(seed).standard_normal(T.size)


def _kinematics(i, spacing_m):
    v = np.minimum(2.0 * T, 14.0)
    x = 100.0 - spacing_m * i + np.cumsum(v) / FS
    return {"x_m": x, "v_mps": v}


def _car_file(path, n_cars=4, irregular=True, drop=None):
    rough = 1.0 if irregular else 0.05
    groups = {}
    for i in range(n_cars):
        ch = _kinematics(i, 12.0)
        ch.update(
            {
                "ax_mps2": _sine(CAR_AX_HZ, 0.2, i) + _noise(10 + i, 0.01),
                "az_mps2": rough * (_sine(CAR_AZ_HZ, 0.3, i) + _sine(CAR_AZ2_HZ, 0.1)) + _noise(20 + i, 0.005),
                "tyre_fx_front_n": 2000.0 + rough * _sine(9.0, 300.0),
                "tyre_fx_rear_n": -150.0 + rough * _sine(9.0, 80.0),
                "tyre_fz_front_n": 11500.0 + rough * _sine(12.0, 800.0),
                "tyre_fz_rear_n": 10000.0 + rough * _sine(12.0, 700.0),
            }
        )
        if drop is not None and i == drop[0]:
            del ch[drop[1]]
        groups[f"vehicle_{i}"] = ch
    groups["platoon"] = {f"spacing_error_{k}_m": 0.05 * k * np.exp(-T / 3.0) * np.sin(T) for k in range(1, n_cars)}
    meta = {"summary": {"irregularity": irregular, "topology": "PF", "controller": "adaptive"}}
    return write_run_hdf5(path, T, groups, meta)


def _train_file(path, n_trains=3, layout="TMT", irregular=True):
    n_per = len(layout)
    rough = 1.0 if irregular else 0.05
    groups = {}
    for i in range(n_trains * n_per):
        ch = _kinematics(i, 19.0)
        ch.update(
            {
                "ax_mps2": _sine(1.1, 0.1) + _noise(30 + i, 0.01),
                "az_mps2": rough * _sine(1.3, 0.05) + _noise(40 + i, 0.002),
                "wr_fx_1_n": 15e3 + _sine(2.0, 2e3),
                "wr_fz_1_n": 120e3 + rough * _sine(TRAIN_FZ_HZ, 5e3) + _noise(50 + i, 100.0),
                "coupler_rear_force_n": _sine(0.5, 1e4),
            }
        )
        groups[f"vehicle_{i}"] = ch
    groups["platoon"] = {f"spacing_error_{k}_m": 0.1 * k * np.exp(-T / 4.0) for k in range(1, n_trains)}
    meta = {"summary": {"irregularity": irregular, "topology": "PF"}, "train": {"layout": layout}}
    return write_run_hdf5(path, T, groups, meta)


def _check_pngs(paths, expected_names):
    assert [p.name for p in paths] == expected_names
    for p in paths:
        assert p.stat().st_size > 1000
        assert p.read_bytes()[:8] == PNG_SIGNATURE
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[2] in (3, 4)
        assert img.shape[0] >= 300 and img.shape[1] >= 600
        assert img.std() > 0.01  # not a blank canvas


def _open_pyplot_figures():
    plt = sys.modules.get("matplotlib.pyplot")
    return None if plt is None else list(plt.get_fignums())


def test_car_figures_written_and_peaks_marked(tmp_path):
    rec = _car_file(tmp_path / "irr" / "records.h5")
    smooth = _car_file(tmp_path / "smooth" / "records.h5", irregular=False)
    before = _open_pyplot_figures()
    paths = plots.write_car_figures(tmp_path / "figs", rec, smooth, route=ROUTE)
    assert _open_pyplot_figures() == before  # no pyplot figure left behind
    _check_pngs(
        paths,
        [
            "fig_elevation_speed.png",
            "fig_spacing_errors.png",
            "fig_tyre_forces_last_car.png",
            "fig_follower3_accel_psd.png",
        ],
    )

    df = 1.0 / plots.PSD_SEGMENT_S
    peaks = plots.car_psd_peaks(rec)
    assert peaks["az_mps2"][0] == pytest.approx(CAR_AZ_HZ, abs=df / 2)  # largest peak first
    assert peaks["az_mps2"][1] == pytest.approx(CAR_AZ2_HZ, abs=df / 2)
    assert peaks["ax_mps2"][0] == pytest.approx(CAR_AX_HZ, abs=df / 2)
    # the figure itself records what it marks: the same frequencies
    marked = plots.read_marked_peaks(tmp_path / "figs" / "fig_follower3_accel_psd.png")
    np.testing.assert_allclose(marked["az_mps2"], peaks["az_mps2"], atol=1e-6)
    np.testing.assert_allclose(marked["ax_mps2"], peaks["ax_mps2"], atol=1e-6)
    assert plots.read_marked_peaks(paths[0]) == {}


def test_train_figures_written_and_peaks_marked(tmp_path):
    rec = _train_file(tmp_path / "irr" / "records.h5")
    paths = plots.write_train_figures(tmp_path / "figs", rec, route=ROUTE)  # without smooth run
    _check_pngs(
        paths,
        [
            "fig_elevation_speed.png",
            "fig_spacing_errors.png",
            "fig_wheel_rail_forces.png",
            "fig_coupler_force_accel.png",
            "fig_wheel_rail_fz_psd.png",
        ],
    )
    peaks = plots.train_psd_peaks(rec)["wr_fz_1_n"]
    assert peaks[0] == pytest.approx(TRAIN_FZ_HZ, abs=0.05)
    marked = plots.read_marked_peaks(paths[-1])["wr_fz_1_n"]
    assert marked[0] == pytest.approx(TRAIN_FZ_HZ, abs=0.05)


def test_missing_channel_names_file_and_channel(tmp_path):
    rec = _car_file(tmp_path / "records.h5", drop=(3, "tyre_fz_rear_n"))
    out = tmp_path / "figs"
    with pytest.raises(ValueError, match=r"records\.h5.*vehicle_3/tyre_fz_rear_n"):
        plots.write_car_figures(out, rec, route=ROUTE)
    assert not out.exists() or not any(out.iterdir())  # checked before any figure is written

    smooth = _car_file(tmp_path / "smooth.h5", drop=(3, "az_mps2"), irregular=False)
    with pytest.raises(ValueError, match=r"smooth\.h5.*vehicle_3/az_mps2"):
        plots.write_car_figures(out, _car_file(tmp_path / "ok.h5"), smooth, route=ROUTE)

    too_few = _car_file(tmp_path / "three.h5", n_cars=3)  # no follower 3
    with pytest.raises(ValueError, match="vehicle_3"):
        plots.write_car_figures(out, too_few, route=ROUTE)

    train = _train_file(tmp_path / "train.h5", layout="TM")  # 2 carriages: no carriage 3
    with pytest.raises(ValueError, match="carriage 3"):
        plots.write_train_figures(out, train, route=ROUTE)


def test_decimation_keeps_extremes_and_order():
    n = 100_000
    t = np.arange(n) * 0.01
    y = np.sin(t) + 0.01 * np.random.default_rng(1).standard_normal(n)
    y[12_345] = 5.0
    y[77_777] = -4.0
    td, yd = plots.decimate_for_plot(t, y)
    assert td.size <= plots.MAX_PLOT_POINTS + 3
    assert np.all(np.diff(td) > 0)
    assert yd.max() == 5.0 and yd.min() == -4.0
    assert td[-1] == t[-1]
    _, short_y = plots.decimate_for_plot(t[:100], y[:100])
    np.testing.assert_array_equal(short_y, y[:100])
