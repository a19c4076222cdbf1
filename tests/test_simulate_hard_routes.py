"""The simulation driver on hard routes of our own: every vehicle within its limit, bounded
spacing errors, no collision; the leader's emergency brake; infeasible routes refused."""

import json

import pytest

from platoon_env._validation import ParameterError
from platoon_env.cli import main
from platoon_env.route import Route, load_route
from platoon_env.route.examples import hard_road, hard_track
from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon

#: documented bounds on hard routes (README, "Speed limits and hard routes")
CAR_SPACING_BOUND_M = 0.5
TRAIN_SPACING_BOUND_M = 0.25
TRAIN_TRAINING_STEP_S = 6.25e-4  # the validated training step (bench/rail_step_validation.py)


def _assert_platoon_ok(s, bound_m):
    assert not s["numerical_failure"]
    tol = s["supervision"]["tolerance_mps"]
    assert max(s["max_overspeed_mps"]) <= tol, s["max_overspeed_mps"]
    assert max(s["max_abs_spacing_error_m"]) <= bound_m, s["max_abs_spacing_error_m"]
    assert not any(s["collision"])
    assert len(s["max_overspeed_mps"]) == s["n_followers"] + 1 == len(s["speed_violation_time_s"])


@pytest.mark.parametrize("topology", ["PF", "BD"])
def test_cars_on_a_hard_wet_road(topology):
    s = simulate_car_platoon(None, route=hard_road(), topology=topology, progress=False, seed=7)
    _assert_platoon_ok(s, CAR_SPACING_BOUND_M)
    assert s["sim_time_s"] > 70.0  # the whole route


def test_trains_on_a_hard_wet_track():
    s = simulate_train_platoon(
        None, route=hard_track(), topology="PF", progress=False, seed=7, dt_s=TRAIN_TRAINING_STEP_S
    )
    _assert_platoon_ok(s, TRAIN_SPACING_BOUND_M)
    assert s["sim_time_s"] > 150.0


def _uniform(kind, kmh, friction, length_m):
    return Route.uniform(length_m, kmh / 3.6, name=f"uniform {kmh} km/h", kind=kind, friction=friction)


@pytest.mark.parametrize("friction", ["dry", "wet"])
def test_car_leader_emergency_brake_from_top_speed(friction):
    s = simulate_car_platoon(
        None,
        route=_uniform("road", 100, friction, 3000.0),
        topology="PF",
        progress=False,
        irregularity=False,
        leader_event="emergency-brake",
    )
    ev = s["leader_event"]
    assert ev["triggered"] and ev["trigger_speed_mps"] > 100 / 3.6 - 0.8
    # the car's full brake, 20 kN on 2.23 t equivalent: about 9 m/s^2 where the tyres allow it
    assert ev["leader_mean_decel_mps2"] > (8.0 if friction == "dry" else 7.5)  # ABS holds the wet stop near mu g
    assert s["sim_time_s"] < ev["triggered_at_s"] + ev["leader_stopping_time_s"] + 10.0  # ends at standstill
    assert not any(s["collision"]) and min(s["min_gap_m"]) > 0.5
    assert min(s["min_gap_m"]) < 7.1 - 0.2  # the followers did close in


def test_train_leader_emergency_brake_at_a_given_time():
    s = simulate_train_platoon(
        None,
        route=_uniform("track", 80, "dry", 4000.0),
        topology="PF",
        progress=False,
        irregularity=False,
        leader_event="emergency-brake",
        leader_event_time_s=60.0,
        dt_s=TRAIN_TRAINING_STEP_S,
    )
    ev = s["leader_event"]
    assert ev["triggered_at_s"] == pytest.approx(60.0, abs=0.011)
    assert 1.6 < ev["leader_mean_decel_mps2"] < 2.6  # dynamic + friction brake: 2.1 m/s^2 of the train's mass
    assert not any(s["collision"])


def test_leader_event_errors_name_the_option():
    with pytest.raises(ParameterError, match="leader_event"):
        simulate_car_platoon(None, duration_s=1.0, leader_event="stop", progress=False)
    with pytest.raises(ParameterError, match="leader_event_time_s"):
        simulate_car_platoon(None, duration_s=1.0, leader_event_time_s=3.0, progress=False)


def test_infeasible_routes_are_refused_with_station_and_grade():
    d = [0.0, 500.0, 1000.0, 1500.0]
    steep_road = Route(
        name="wall",
        distance_m=d,
        elevation_m=[0.0, 0.0, 150.0, 150.0],
        speed_limit_start_m=[0.0],
        speed_limit_mps=[20.0],
        kind="road",
        friction="ice",
    )
    with pytest.raises(ParameterError, match=r"grade 15\.00 % at station 500\.0 m .* climb on a ice"):
        simulate_car_platoon(None, route=steep_road, duration_s=1.0, progress=False)
    steep_track = Route(
        name="ramp",
        distance_m=d,
        elevation_m=[0.0, 0.0, 100.0, 100.0],
        speed_limit_start_m=[0.0],
        speed_limit_mps=[20.0],
        kind="track",
    )
    with pytest.raises(ParameterError, match=r"route 'ramp' is infeasible: grade 10\.00 % at station 500\.0 m"):
        simulate_train_platoon(None, route=steep_track, duration_s=1.0, progress=False)
    # 3 % is within what the metro trains climb with their reserve (8.2 %) and hold
    simulate_train_platoon(None, route=hard_track(), duration_s=0.1, progress=False)


def test_cli_leader_event(tmp_path, capsys):
    route = tmp_path / "flat.json"
    route.write_text(
        json.dumps(
            {
                "name": "flat",
                "kind": "road",
                "elevation": {"distance_m": [0, 2000], "elevation_m": [0, 0]},
                "speed_limits": [{"start_m": 0, "limit_kmh": 60}],
            }
        )
    )
    load_route(route)
    rc = main(
        [
            "simulate",
            "car",
            "--route",
            str(route),
            "--leader-event",
            "emergency-brake",
            "--leader-event-time",
            "8",
            "--out",
            str(tmp_path / "run"),
            "--no-irregularity",
            "--no-figures",
            "--quiet",
        ]
    )
    assert rc == 0
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["leader_event"]["triggered_at_s"] == pytest.approx(8.0, abs=0.011)
    assert "max_overspeed_mps" in s and len(s["min_gap_m"]) == 5
