"""HDF5 run records: round trip, units from names, clear errors."""

import h5py
import numpy as np
import pytest

from platoon_env.io import read_run_hdf5, unit_of, write_run_hdf5


def test_round_trip_and_units(tmp_path):
    t = np.arange(5) * 0.01
    groups = {"car_0": {"v_mps": np.linspace(0, 1, 5), "tyre_fz_front_n": np.full(5, 1e4), "slip_front": np.zeros(5)}}
    path = write_run_hdf5(tmp_path / "r.h5", t, groups, {"seed": 3, "arr": np.array([1.0, 2.0])})
    t2, g2, meta = read_run_hdf5(path)
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_array_equal(g2["car_0"]["v_mps"], groups["car_0"]["v_mps"])
    assert meta == {"seed": 3, "arr": [1.0, 2.0]}
    with h5py.File(path) as f:  # plain h5py sees units
        assert f["car_0/v_mps"].attrs["unit"] == "m/s"
        assert f["car_0/tyre_fz_front_n"].attrs["unit"] == "N"
        assert f["car_0/slip_front"].attrs["unit"] == "1"


def test_unit_suffixes():
    assert unit_of("ax_mps2") == "m/s^2"
    assert unit_of("pitch_acc_radps2") == "rad/s^2"
    assert unit_of("drive_torque_nm") == "N m"
    assert unit_of("x_m") == "m"


def test_shape_mismatch_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"channel car_0/v_mps has shape \(3,\), expected \(5,\)"):
        write_run_hdf5(tmp_path / "r.h5", np.zeros(5), {"car_0": {"v_mps": np.zeros(3)}}, {})
    with pytest.raises(FileNotFoundError, match="no run file"):
        read_run_hdf5(tmp_path / "nope.h5")
