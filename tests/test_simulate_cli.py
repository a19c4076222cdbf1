"""``platoon simulate car|train|single-car``: files written, summary content, figures, targets."""

import json
import re

import h5py
import numpy as np
import pytest

from platoon_env.cli import main


def test_cli_single_car_short_run_writes_records_and_summary(tmp_path, capsys):
    out = tmp_path / "car"
    rc = main(["simulate", "single-car", "--out", str(out), "--duration", "20", "--quiet", "--seed", "5"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(capsys.readouterr().out)
    assert summary["sim_time_s"] == pytest.approx(20.0)
    assert summary["numerical_failure"] is False and summary["seed"] == 5
    with h5py.File(out / "records.h5") as f:
        t = f["time_s"][...]
        v = f["car_0/v_mps"][...]
        meta = json.loads(f.attrs["metadata"])
    assert len(t) == 2000 and np.allclose(np.diff(t), 0.01)
    assert 10.0 < v[-1] < 17.0  # accelerating towards the first 60 km/h limit
    assert "numba" in meta["versions"] and meta["car"]["mass_kg"] == 2200.0


def test_cli_rejects_unknown_route_file(tmp_path, capsys):
    assert main(["simulate", "car", "--out", str(tmp_path), "--route", str(tmp_path / "missing.json"), "--quiet"]) == 2
    assert "route file not found" in capsys.readouterr().err


def test_cli_rejects_unknown_drive_mode(tmp_path, capsys):
    assert main(["simulate", "car", "--out", str(tmp_path), "--drive-mode", "fast", "--duration", "1", "--quiet"]) == 2
    assert re.search("drive_mode.*'eco', 'normal', 'sport'", capsys.readouterr().err)


def test_cli_rejects_a_negative_actuator_lag(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["simulate", "car", "--out", str(tmp_path), "--actuator-lag", "-0.2", "--duration", "1", "--quiet"])
    assert e.value.code == 2
    assert (
        "platoon: error: argument --actuator-lag: -0.2 s is outside the allowed range [0, 5] s"
        in capsys.readouterr().err
    )


REQUIRED_KEYS = (
    "max_abs_spacing_error_m",
    "steady_abs_spacing_error_m",
    "leader_speed_violations",
    "topology",
    "sim_time_s",
    "wall_time_s",
    "vertical_accel_psd_peaks_hz",
    "iso2631_wk_rms_mps2",
    "sperling_wz",
    "string_stability_l2",
    "string_stability_linf",
    "model_natural_frequencies_hz",
)


def test_cli_car_case_writes_figures_records_and_summary(tmp_path, capsys):
    out = tmp_path / "car"
    rc = main(["simulate", "car", "--out", str(out), "--duration", "20", "--quiet"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(capsys.readouterr().out)
    for key in REQUIRED_KEYS:
        assert key in summary, key
    assert summary["n_followers"] == 5 and len(summary["max_abs_spacing_error_m"]) == 5
    assert summary["topology"] == "PF" and summary["leader_speed_violations"] == 0
    assert max(summary["max_abs_spacing_error_m"]) < 0.32  # the paper's car target
    assert sorted(summary["figures"]) == sorted(p.name for p in out.glob("*.png")) and len(summary["figures"]) == 4
    assert (out / "smooth" / "records.h5").exists()  # the with/without irregularity comparison
    with h5py.File(out / "records.h5") as f:
        meta = json.loads(f.attrs["metadata"])
        assert f["platoon/spacing_error_5_m"].shape == (2000,)
    assert meta["route"]["name"] and meta["summary"]["seed"] == 2022


def test_cli_train_case_summary_and_topology_option(tmp_path, capsys):
    out = tmp_path / "train"
    rc = main(
        [
            "simulate",
            "train",
            "--out",
            str(out),
            "--duration",
            "20",
            "--quiet",
            "--topology",
            "PLF",
            "--no-compare",
            "--no-figures",
        ]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    for key in REQUIRED_KEYS + ("wheel_rail_fz_psd_peaks_hz",):
        assert key in summary, key
    assert summary["topology"] == "PLF" and summary["n_followers"] == 2
    assert max(summary["max_abs_spacing_error_m"]) < 0.23  # the paper's train target
    assert not (out / "smooth").exists()


@pytest.mark.slow
def test_full_default_road_without_speed_limit_violation(tmp_path):
    from platoon_env.simulate import simulate_single_car

    s = simulate_single_car(tmp_path, progress=False)
    assert s["distance_m"] > 9900.0
    assert s["speed_limit_violation_time_s"] == 0.0
    assert s["max_speed_mps"] > 27.0  # it did reach the 100 km/h section
    assert s["min_tyre_fz_front_n"] > 0.0  # class B road: the front tyre never leaves the road


def test_cli_constant_time_headway_option(tmp_path, capsys):
    out = tmp_path / "cth"
    rc = main(
        [
            "simulate",
            "car",
            "--out",
            str(out),
            "--duration",
            "20",
            "--quiet",
            "--headway",
            "0.6",
            "--no-compare",
            "--no-figures",
            "--no-irregularity",
        ]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    with h5py.File(out / "records.h5") as f:
        gap = f["vehicle_0/x_m"][-1] - f["vehicle_1/x_m"][-1]
        v1 = f["vehicle_1/v_mps"][-1]
        meta = json.loads(f.attrs["metadata"])
    assert meta["headway_s"] == 0.6 and v1 > 10.0
    assert gap == pytest.approx(12.0 + 0.6 * v1, abs=0.5)  # the gap grew with the speed (constant spacing: 12 m)
    assert max(summary["max_abs_spacing_error_m"]) < 1.0


@pytest.mark.parametrize(
    "controller, topology, headway", [("acc", "PF", 1.2), ("ploeg", "PF", 0.7), ("path", "PLF", 0.0)]
)
def test_baseline_controllers_are_measured_against_their_own_spacing_policy(controller, topology, headway):
    from platoon_env.simulate import simulate_car_platoon

    s = simulate_car_platoon(
        None, duration_s=20.0, controller=controller, topology=topology, progress=False, irregularity=False
    )
    assert s["controller"] == controller and s["headway_s"] == headway
    # errors against the controller's own policy (12 m + h v), not against 12 m: at 10-16 m/s a
    # 1.2 s headway is 12-19 m more than constant spacing
    assert max(s["max_abs_spacing_error_m"]) < 0.1


def test_path_cacc_needs_the_leader_link():
    from platoon_env._validation import ParameterError
    from platoon_env.simulate import simulate_car_platoon

    with pytest.raises(ParameterError, match="must receive from the leader"):
        simulate_car_platoon(None, duration_s=1.0, controller="path", topology="PF", progress=False)


def test_every_subcommand_prints_its_help(capsys):
    from platoon_env.cli import main

    for argv in (["--help"], ["simulate", "--help"], ["evaluate", "--help"], ["train", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
    out = capsys.readouterr().out
    assert "95 % intervals" in out and "--leader-event" in out and "--parallel" in out


def test_bad_input_is_one_line_naming_it_and_exit_2(tmp_path, capsys):
    from platoon_env.cli import main

    assert main(["simulate", "car", "--route", str(tmp_path / "missing.json"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("platoon: error:") and "missing.json" in err[0]
    steep = tmp_path / "steep.json"
    steep.write_text(
        '{"name": "steep", "kind": "road", "friction": "ice", '
        '"elevation": {"distance_m": [0, 500, 1000], "elevation_m": [0, 0, 100]}, '
        '"speed_limits": [{"start_m": 0, "limit_kmh": 50}]}'
    )
    assert main(["simulate", "car", "--route", str(steep), "--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "platoon: error: simulate: route 'steep' is infeasible" in err and "station" in err
    with pytest.raises(SystemExit) as e:
        main(["simulate", "car", "--duration", "-5"])
    assert e.value.code == 2 and "argument --duration" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError):  # --debug: the traceback
        main(["--debug", "simulate", "car", "--route", str(tmp_path / "missing.json")])


@pytest.mark.parametrize(
    "option, value, field",
    [
        ("--delay", "-1", "delay_s"),  # an ideal run builds no channel: not passed as ideal
        ("--packet-loss", "-0.1", "packet_loss"),
        ("--control-period", "0", "control_period_s"),
        ("--control-period", "-0.1", "control_period_s"),
    ],
)
def test_bad_run_options_name_their_field_and_exit_2(tmp_path, capsys, option, value, field):
    assert main(["simulate", "car", option, value, "--duration", "1", "--out", str(tmp_path), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert f"platoon: error: simulate.{field} = {value} " in err, err
    assert not (tmp_path / "summary.json").exists()


@pytest.mark.parametrize(
    "case, dt, want",
    [("car", "paper", 1e-4), ("car", "training", "car"), ("train", "training", "train"), ("car", "2.5e-4", 2.5e-4)],
)
def test_cli_dt_accepts_a_step_or_a_named_one(monkeypatch, tmp_path, case, dt, want):
    import platoon_env.simulate as simulate
    from platoon_env.cli import main
    from platoon_env.dynamics.steps import NAMED_STEPS_S

    seen = {}

    def fake_run(out, **kw):  # the driver itself is tested elsewhere: only what --dt resolves to
        seen["dt_s"] = kw["dt_s"]
        raise SystemExit(0)

    monkeypatch.setattr(simulate, f"simulate_{case}_platoon", fake_run)
    with pytest.raises(SystemExit):
        main(["simulate", case, "--dt", dt, "--quiet", "--out", str(tmp_path)])
    assert seen["dt_s"] == (NAMED_STEPS_S[want]["training"] if isinstance(want, str) else want)


def test_cli_dt_rejects_other_names(capsys):
    from platoon_env.cli import main

    with pytest.raises(SystemExit) as e:
        main(["simulate", "car", "--dt", "fast"])
    assert e.value.code == 2 and "argument --dt: 'fast'" in capsys.readouterr().err
