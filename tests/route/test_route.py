"""Route, its loaders and the shipped default routes (platoon_env.route)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.route import (
    IrregularitySpec,
    IrregularityTable,
    Route,
    default_metro_line,
    default_road,
    load_route,
    route_from_dict,
    route_to_dict,
    save_route_json,
)

REPO = Path(__file__).resolve().parents[2]
KMH = 3.6


def _route(**overrides) -> Route:
    """A small hand-made route: 300 m, three speed-limit segments, one curve."""
    kwargs = dict(
        name="hand",
        distance_m=[0.0, 100.0, 200.0, 300.0],
        elevation_m=[10.0, 12.0, 12.0, 9.0],
        speed_limit_start_m=[0.0, 100.0, 250.0],
        speed_limit_mps=[10.0, 20.0, 15.0],
        curvature_start_m=[0.0, 50.0, 150.0],
        curvature_1pm=[0.0, 1 / 400.0, 0.0],
    )
    kwargs.update(overrides)
    return Route(**kwargs)


# --------------------------------------------------------------------------------- lookups
@pytest.mark.parametrize("slope", [0.0, 0.035, -0.06])
def test_grade_of_a_constant_slope_route_equals_the_slope(slope):
    d = np.array([0.0, 7.0, 25.0, 26.0, 100.0, 180.0])  # uneven station spacing on purpose
    route = Route("slope", d, 50.0 + slope * d, [0.0], [20.0])
    x = np.linspace(-10.0, 200.0, 97)
    np.testing.assert_allclose(route.grade_at(x), slope, atol=1e-12)
    s = route.sample(0.5)
    np.testing.assert_allclose(s.grade, slope, atol=1e-12)
    np.testing.assert_allclose(s.sin_grade, math.sin(math.atan(slope)), atol=1e-12)
    np.testing.assert_allclose(s.cos_grade, math.cos(math.atan(slope)), atol=1e-12)


def test_grade_is_continuous_central_differences_interpolated():
    route = _route()
    # station grades: ends one-sided, interior central differences
    np.testing.assert_allclose(route.grade_at(route.distance_m), [0.02, 0.01, -0.015, -0.03])
    assert route.grade_at(50.0) == pytest.approx(0.015)
    # no jump across a station
    assert route.grade_at(100.0 - 1e-6) == pytest.approx(route.grade_at(100.0 + 1e-6), abs=1e-8)


def test_elevation_interpolates_and_clamps_beyond_the_ends():
    route = _route()
    assert route.elevation_at(50.0) == pytest.approx(11.0)
    assert route.elevation_at(250.0) == pytest.approx(10.5)
    assert route.elevation_at(-5.0) == 10.0 and route.elevation_at(400.0) == 9.0
    assert route.grade_at(400.0) == route.grade_at(300.0)
    assert isinstance(route.elevation_at(1.0), float)
    assert route.length_m == 300.0


def test_speed_limit_at_hand_cases():
    route = _route()
    x = [-5.0, 0.0, 99.9, 100.0, 249.0, 250.0, 300.0, 1000.0]
    np.testing.assert_array_equal(route.speed_limit_at(x), [10, 10, 10, 20, 20, 15, 15, 15])
    assert route.speed_limit_at(100.0) == 20.0 and isinstance(route.speed_limit_at(100.0), float)
    assert route.speed_change_count == 2


def test_next_limit_change_hand_cases():
    route = _route()
    assert route.next_limit_change(0.0) == (100.0, 20.0)
    assert route.next_limit_change(99.0) == (100.0, 20.0)
    assert route.next_limit_change(100.0) == (250.0, 15.0)  # strictly after x
    assert route.next_limit_change(260.0) == (math.inf, 15.0)
    start, limit = route.next_limit_change(np.array([[0.0, 120.0], [250.0, 5000.0]]))
    np.testing.assert_array_equal(start, [[100.0, 250.0], [math.inf, math.inf]])
    np.testing.assert_array_equal(limit, [[20.0, 15.0], [15.0, 15.0]])


def test_curvature_at():
    route = _route()
    np.testing.assert_allclose(
        route.curvature_at([0.0, 49.0, 50.0, 149.0, 150.0, 999.0]), [0, 0, 1 / 400, 1 / 400, 0, 0]
    )
    assert Route.uniform(100.0, 10.0).curvature_at(50.0) == 0.0


# ---------------------------------------------------------------------------------- sample
@pytest.mark.parametrize("dx", [0.05, 0.07, 1.0, 300.0])
def test_sample_grid_covers_the_route(dx):
    route = _route()
    s = route.sample(dx)
    assert s.x_m[0] == 0.0 and s.x_m[-1] >= route.length_m > s.x_m[-2]
    np.testing.assert_allclose(np.diff(s.x_m), dx)
    assert s.dx_m == dx and s.length_m == 300.0
    for name in ("grade", "sin_grade", "cos_grade", "curvature_1pm", "irregularity_m", "elevation_m"):
        arr = getattr(s, name)
        assert arr.shape == s.x_m.shape
        assert not arr.flags.writeable
    np.testing.assert_array_equal(s.irregularity_m, 0.0)  # smooth route
    np.testing.assert_allclose(s.sin_grade**2 + s.cos_grade**2, 1.0)
    np.testing.assert_allclose(s.curvature_1pm, route.curvature_at(s.x_m))
    assert s.index_at(-1.0) == 0 and s.index_at(1e9) == s.x_m.size - 1
    assert s.index_at(2.5 * dx) == min(2, s.x_m.size - 1)


def test_sample_interpolates_a_measured_table():
    table = IrregularityTable([0.0, 150.0, 300.0], [0.0, 0.003, -0.001])
    s = _route(irregularity=table).sample(0.5)
    np.testing.assert_allclose(s.irregularity_m, np.interp(s.x_m, [0, 150, 300], [0, 0.003, -0.001]))


def test_sample_validates_dx():
    with pytest.raises(ParameterError, match=r"Route.sample.dx_m = -1 m is outside the allowed range \(0, 300\] m"):
        _route().sample(-1.0)


# ---------------------------------------------------------------------- immutability, eq
def test_route_is_immutable_and_does_not_alias_the_callers_arrays():
    d = np.array([0.0, 50.0, 100.0])
    route = Route("r", d, [1.0, 2.0, 3.0], [0.0], [10.0])
    d[1] = 75.0  # the caller keeps a writeable array of its own
    assert route.distance_m[1] == 50.0
    assert not route.distance_m.flags.writeable
    with pytest.raises(ValueError):
        route.elevation_m[0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        route.name = "other"


def test_equality_and_hash_follow_the_values():
    a, b = _route(), _route()
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != _route(elevation_m=[10.0, 12.0, 12.0, 9.5])
    assert a != a.with_friction("wet")
    t1 = IrregularityTable([0, 300], [0, 1e-3])
    assert t1 == IrregularityTable([0.0, 300.0], [0.0, 0.001]) and hash(t1) == hash(
        IrregularityTable([0, 300], [0, 1e-3])
    )


def test_with_irregularity_and_with_friction_return_new_routes():
    route = _route()
    spec = IrregularitySpec.iso8608("C", seed=3)
    rough = route.with_irregularity(spec)
    assert rough.irregularity == spec and route.irregularity is None
    assert rough.with_irregularity(None) == route
    wet = route.with_friction("wet")
    assert wet.friction == "wet" and route.friction == "dry"
    np.testing.assert_array_equal(wet.distance_m, route.distance_m)
    with pytest.raises(ParameterError, match=r"Route.friction = 'mud'"):
        route.with_friction("mud")


# ------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "overrides, match",
    [
        (
            dict(distance_m=[0.0, 100.0, 100.0, 300.0]),
            r"Route.distance_m\[2\] = 100 m is not greater than the previous value 100 m",
        ),
        (
            dict(distance_m=[0.0, 130.0, 120.0, 300.0]),
            r"Route.distance_m\[2\] = 120 m is not greater than the previous value 130",
        ),
        (dict(distance_m=[5.0, 100.0, 200.0, 300.0]), r"Route.distance_m\[0\] = 5 m; the first station must be at 0 m"),
        (dict(distance_m=[0.0], elevation_m=[1.0]), r"Route.distance_m has 1 point"),
        (dict(elevation_m=[1.0, 2.0]), r"Route.elevation_m has 2 points; it must match distance_m \(4 points\)"),
        (dict(elevation_m=[1.0, np.nan, 2.0, 3.0]), r"Route.elevation_m\[1\] = nan is not finite"),
        (
            dict(speed_limit_mps=[10.0, -5.0, 15.0]),
            r"Route.speed_limit_mps\[1\] = -5 m/s is outside the allowed range \(0, 150\] m/s",
        ),
        (dict(speed_limit_mps=[10.0, 10.0, 15.0]), r"Route.speed_limit_mps\[1\] = 10 m/s equals the previous"),
        (
            dict(speed_limit_mps=[10.0, 20.0]),
            r"Route.speed_limit_mps has 2 values; it must match speed_limit_start_m \(3 segments\)",
        ),
        (dict(speed_limit_start_m=[0.0, 250.0, 100.0]), r"Route.speed_limit_start_m\[2\] = 100 m is not greater"),
        (dict(speed_limit_start_m=[10.0, 100.0, 250.0]), r"Route.speed_limit_start_m\[0\] = 10 m"),
        (
            dict(speed_limit_start_m=[0.0, 100.0, 300.0]),
            r"Route.speed_limit_start_m\[2\] = 300 m is outside the allowed range \[0, 300\) m",
        ),
        (
            dict(curvature_1pm=[0.0, 0.5, 0.0]),
            r"Route.curvature_1pm\[1\] = 0.5 1/m is outside the allowed range \[-0.1, 0.1\]",
        ),
        (
            dict(friction="mud"),
            r"Route.friction = 'mud' is not one of the allowed values \('dry', 'wet', 'snow', 'ice'\)",
        ),
        (
            dict(friction="snow", kind="track"),
            r"Route.friction = 'snow' is not one of the allowed values \('dry', 'wet'\)",
        ),
        (dict(kind="rail"), r"Route.kind = 'rail' is not one of the allowed values \('road', 'track'\)"),
        (dict(name=""), r"Route.name = ''"),
        (
            dict(irregularity=IrregularitySpec.track("low")),
            r"Route.irregularity.kind = 'track' does not suit a road route",
        ),
        (
            dict(kind="track", irregularity=IrregularitySpec.iso8608("A")),
            r"Route.irregularity.kind = 'iso8608' does not suit a track",
        ),
        (
            dict(irregularity=IrregularityTable([0, 200], [0, 0])),
            r"Route.irregularity table covers \[0, 200\] m; it must cover the whole route \[0, 300\]",
        ),
        (dict(irregularity="C"), r"Route.irregularity = 'C' must be None"),
    ],
)
def test_route_validation_names_the_field_value_and_range(overrides, match):
    with pytest.raises(ParameterError, match=match):
        _route(**overrides)


def test_wrong_road_class_names_the_field():
    with pytest.raises(ParameterError, match=r"IrregularitySpec.road_class = 'F' is not one of the allowed values"):
        _route(irregularity=IrregularitySpec.iso8608("F"))


def test_irregularity_table_validation():
    with pytest.raises(ParameterError, match=r"IrregularityTable.distance_m\[1\] = 0 m is not greater"):
        IrregularityTable([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    with pytest.raises(
        ParameterError, match=r"IrregularityTable.z_m has 1 points; it must match distance_m \(2 points\)"
    ):
        IrregularityTable([0.0, 1.0], [0.0])


# ------------------------------------------------------------------------------ JSON files
def _rich_route() -> Route:
    """Exercises every schema branch: km/h and non-round limits, signed radii, a table."""
    d = np.linspace(0.0, 500.0, 26)
    return Route(
        name="rich",
        distance_m=d,
        elevation_m=3.0 + 0.01 * d + np.sin(d / 50.0),
        speed_limit_start_m=[0.0, 120.5, 300.0],
        speed_limit_mps=[60 / KMH, math.pi, 80 / KMH],
        curvature_start_m=[0.0, 100.0, 200.0, 350.0],
        curvature_1pm=[0.0, 1 / 300.0, -1 / 777.7, 1 / 3.0e3],
        friction="wet",
        irregularity=IrregularityTable(d, 1e-3 * np.cos(d)),
        kind="track",
    )


@pytest.mark.parametrize(
    "route",
    [
        _rich_route(),
        _route(irregularity=IrregularitySpec.iso8608("D", seed=4, n_min_cpm=0.05, waviness=2.5)),
        Route.uniform(1000.0, 22.0, kind="track", irregularity=IrregularitySpec.track("high", seed=9)),
    ],
    ids=["table", "iso8608", "track"],
)
def test_json_round_trip_is_exact(tmp_path, route):
    path = save_route_json(route, tmp_path / "r.json", comment="test")
    loaded = load_route(path)
    assert loaded == route
    assert route_from_dict(route_to_dict(route)) == route
    data = json.loads(path.read_text())
    assert data["comment"] == "test"


def test_json_writes_readable_units(tmp_path):
    data = route_to_dict(_rich_route())
    assert data["speed_limits"][0] == {"start_m": 0, "limit_kmh": 60}
    assert data["speed_limits"][1] == {"start_m": 120.5, "limit_mps": math.pi}  # no exact km/h form
    assert data["curvature"][0] == {"start_m": 0, "radius_m": None}
    assert data["curvature"][1]["radius_m"] == 300


def test_default_road_round_trips(tmp_path):
    assert load_route(save_route_json(default_road(), tmp_path / "road.json")) == default_road()


def _json_route(**changes) -> dict:
    data = {
        "name": "j",
        "kind": "road",
        "friction": "dry",
        "elevation": {"distance_m": [0, 100, 200, 300], "elevation_m": [1, 2, 3, 4]},
        "speed_limits": [
            {"start_m": 0, "limit_kmh": 50},
            {"start_m": 100, "limit_kmh": 70},
            {"start_m": 200, "limit_kmh": 30},
        ],
        "curvature": [{"start_m": 0, "radius_m": None}, {"start_m": 150, "radius_m": -500}],
        "irregularity": {"kind": "iso8608", "road_class": "C", "seed": 1},
    }
    data.update(changes)
    return data


def _write_json(tmp_path, data, name="road.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_json_minimal_schema_loads(tmp_path):
    route = load_route(_write_json(tmp_path, _json_route()))
    assert route.speed_limit_at(150.0) == pytest.approx(70 / 3.6)
    assert route.curvature_at(200.0) == pytest.approx(-1 / 500)
    assert route.irregularity == IrregularitySpec.iso8608("C", seed=1)
    minimal = {k: v for k, v in _json_route().items() if k in ("name", "kind", "elevation", "speed_limits")}
    route = load_route(_write_json(tmp_path, minimal))
    assert route.friction == "dry" and route.irregularity is None and route.curvature_at(200.0) == 0.0
    assert load_route(_write_json(tmp_path, minimal), friction="wet", name="n").friction == "wet"


@pytest.mark.parametrize(
    "changes, match",
    [
        (
            dict(
                speed_limits=[
                    {"start_m": 0, "limit_kmh": 50},
                    {"start_m": 100, "limit_kmh": 70},
                    {"start_m": 200, "limit_kmh": -10},
                ]
            ),
            r"road.json, field 'speed_limits\[2\].limit_kmh': -10 is outside the allowed range \(0, 540\] km/h",
        ),
        (
            dict(speed_limits=[{"start_m": 0, "limit_kmh": 50}, {"start_m": 100, "limit_kmh": "fast"}]),
            r"road.json, field 'speed_limits\[1\].limit_kmh': 'fast' is not a number",
        ),
        (
            dict(speed_limits=[{"start_m": 0, "limit_kmh": 50}, {"start_m": 100}]),
            r"road.json, field 'speed_limits\[1\]': give exactly one of 'limit_kmh' and 'limit_mps'",
        ),
        (
            dict(speed_limits=[{"start_m": 0, "limit_kmh": 50}, {"start_m": 0, "limit_kmh": 60}]),
            r"road.json, field 'speed_limits\[1\].start_m': 0.0 is not greater than the previous 0.0",
        ),
        (
            dict(elevation={"distance_m": [0, 100, 90, 300], "elevation_m": [1, 2, 3, 4]}),
            r"road.json, field 'elevation.distance_m\[2\]': 90.0 is not greater than the previous 100.0",
        ),
        (
            dict(elevation={"distance_m": [0, 100, 200, 300], "elevation_m": [1, 2, "abc", 4]}),
            r"road.json, field 'elevation.elevation_m\[2\]': 'abc' is not a number",
        ),
        (
            dict(elevation={"distance_m": [0, 100, 200, 300]}),
            r"road.json, field 'elevation': missing key 'elevation_m'",
        ),
        (
            dict(curvature=[{"start_m": 0, "radius_m": 2}]),
            r"road.json, field 'curvature\[0\].radius_m': 2 is outside the allowed range \|radius\| >= 10 m",
        ),
        (
            dict(irregularity={"kind": "iso8608", "road_class": "F", "seed": 1}),
            r"road.json, field 'irregularity': IrregularitySpec.road_class = 'F'",
        ),
        (dict(irregularity={"kind": "iso8608", "class": "C"}), r"road.json, field 'irregularity': unknown key 'class'"),
        (dict(friction="slush"), r"road.json: Route.friction = 'slush' is not one of the allowed values"),
        (dict(speeds=[]), r"road.json, field '<top level>': unknown key 'speeds'"),
    ],
)
def test_json_errors_name_the_field(tmp_path, changes, match):
    with pytest.raises(ParameterError, match=match):
        load_route(_write_json(tmp_path, _json_route(**changes)))


def test_json_syntax_error_names_the_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"name": "x",')
    with pytest.raises(ParameterError, match=r"broken.json: not valid JSON"):
        load_route(path)


# ------------------------------------------------------------------------------- CSV files
def _write_csv(tmp_path, text: str, name="route.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_loads_segments_where_the_value_changes(tmp_path):
    text = (
        "distance_m,elevation_m,speed_limit_kmh,radius_m,irregularity_m\n"
        "0,10,50,,0.000\n"
        "100,11,50,,0.001\n"
        "200,12,80,400,-0.002\n"
        "\n"  # blank lines are skipped
        "300,12.5,80,400,0.000\n"
        "400,12,60,inf,0.001\n"
        "500,11,90,,0.000\n"  # the last row ends the route: its values start nothing
    )
    route = load_route(_write_csv(tmp_path, text), kind="road", friction="wet")
    assert route.name == "route" and route.friction == "wet" and route.length_m == 500.0
    np.testing.assert_array_equal(route.speed_limit_start_m, [0, 200, 400])
    np.testing.assert_allclose(route.speed_limit_mps * 3.6, [50, 80, 60])
    np.testing.assert_array_equal(route.curvature_start_m, [0, 200, 400])
    np.testing.assert_allclose(route.curvature_1pm, [0, 1 / 400, 0])
    assert isinstance(route.irregularity, IrregularityTable)
    assert route.sample(10.0).irregularity_m[20] == pytest.approx(-0.002)


def _csv_with(rows: dict[int, str], n_rows: int = 20) -> str:
    """A valid CSV of ``n_rows`` data rows with some rows replaced (keys: spreadsheet rows)."""
    lines = ["distance_m,elevation_m,speed_limit_kmh"]
    for i in range(n_rows):
        lines.append(f"{i * 10.0},{100 + i * 0.1},{60 if i < 10 else 80}")
    for row, text in rows.items():
        lines[row - 1] = text
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "rows, match",
    [
        ({17: "150,abc,80"}, r"route.csv row 17, field 'elevation_m': 'abc' is not a number"),
        (
            {5: "120,100,60", 4: "130,100,60"},
            r"route.csv row 5, field 'distance_m': 120.0 is not greater than the previous 130.0",
        ),
        ({2: "5,100,60"}, r"route.csv row 2, field 'distance_m': 5 must be 0"),
        (
            {8: "60,100,-30"},
            r"route.csv row 8, field 'speed_limit_kmh': -30 is outside the allowed range \(0, 540\] km/h",
        ),
        ({9: "70,nan,60"}, r"route.csv row 9, field 'elevation_m': 'nan' is not a finite number"),
        ({6: "50,100"}, r"route.csv row 6: expected 3 fields \(distance_m,elevation_m,speed_limit_kmh\), got 2"),
        ({1: "distance_m,elevation,speed_limit_kmh"}, r"route.csv row 1: unknown column 'elevation'"),
        ({1: "distance_m,speed_limit_kmh"}, r"route.csv row 1: missing column 'elevation_m'"),
    ],
)
def test_csv_errors_name_the_row_and_field(tmp_path, rows, match):
    if 1 in rows and rows[1].count(",") == 1:
        text = "distance_m,speed_limit_kmh\n0,60\n10,60\n"
    else:
        text = _csv_with(rows)
    with pytest.raises(ParameterError, match=match):
        load_route(_write_csv(tmp_path, text))


def test_csv_radius_below_the_bound_is_an_error(tmp_path):
    text = "distance_m,elevation_m,speed_limit_kmh,radius_m\n0,1,50,\n10,1,50,5\n20,1,50,\n"
    with pytest.raises(ParameterError, match=r"route.csv row 3, field 'radius_m': 5 is outside"):
        load_route(_write_csv(tmp_path, text))


def test_csv_single_station_is_an_error(tmp_path):
    with pytest.raises(ParameterError, match=r"route.csv: 1 data row\(s\); at least 2"):
        load_route(_write_csv(tmp_path, "distance_m,elevation_m,speed_limit_kmh\n0,1,50\n"))


# ------------------------------------------------------------------------- suffix, missing
def test_unknown_suffix_names_it_and_the_allowed_ones(tmp_path):
    path = tmp_path / "route.txt"
    path.write_text("x")
    with pytest.raises(
        ParameterError, match=r"unsupported route file suffix '.txt'; allowed suffixes \('.csv', '.json'\)"
    ):
        load_route(path)


def test_missing_file_raises_file_not_found_with_the_path(tmp_path):
    path = tmp_path / "nowhere" / "route.json"
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_route(path)


# --------------------------------------------------------------------------- default routes
def test_default_road():
    road = default_road()
    assert road.kind == "road" and road.friction == "dry"
    assert road.length_m == pytest.approx(10_000.0, rel=0.01)
    assert road.speed_change_count == 7
    assert np.all(np.diff(road.speed_limit_mps) != 0)
    assert np.max(np.abs(road.grade_at(np.linspace(0, road.length_m, 20_001)))) <= 0.06
    assert 10.0 <= np.ptp(road.elevation_m) <= 100.0
    assert road.irregularity == IrregularitySpec.iso8608("B", seed=2022)
    # a car at the limit spends at least 40 s in every segment
    seg_len = np.diff(np.append(road.speed_limit_start_m, road.length_m))
    assert np.all(seg_len / road.speed_limit_mps >= 40.0)
    assert road is default_road()  # cached; safe because a Route is immutable


def test_default_metro_line():
    line = default_metro_line()
    assert line.kind == "track" and line.friction == "dry"
    assert 8_000.0 <= line.length_m <= 10_000.0
    assert np.max(line.speed_limit_mps) * 3.6 <= 80.0 + 1e-9
    assert 5 <= line.speed_change_count <= 7
    seg_len = np.diff(np.append(line.speed_limit_start_m, line.length_m))
    assert np.all(seg_len >= 800.0)
    assert np.max(np.abs(line.grade_at(np.linspace(0, line.length_m, 20_001)))) <= 0.03
    radii = 1.0 / np.abs(line.curvature_1pm[line.curvature_1pm != 0])
    assert radii.size >= 2 and np.all((radii >= 300.0 - 1e-9) & (radii <= 1000.0 + 1e-9))
    assert line.irregularity == IrregularitySpec.track("low", seed=2022)


def test_default_files_are_small_and_regenerate_identically():
    data_dir = REPO / "platoon_env" / "route" / "data"
    for name in ("default_road.json", "default_metro_line.json"):
        assert (data_dir / name).stat().st_size < 300_000
    spec = importlib.util.spec_from_file_location("make_default_routes", REPO / "bench" / "make_default_routes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.make_default_road() == default_road()
    assert module.make_default_metro_line() == default_metro_line()
    assert module.main(["--check"]) == 0
