"""Speed supervision of every vehicle, the platoon-wide traction reserve, and the route's range queries."""

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.control.cruise import CAR_DRIVE_MODES, LeaderCruiseControl
from platoon_env.control.supervision import (
    SpeedSupervision,
    overspeed_mps,
    permitted_speed_mps,
    platoon_accel_ceiling_mps2,
    sustainable_accel_mps2,
    violation_stats,
)
from platoon_env.route import Route

ROUTE = Route(
    name="r",
    distance_m=[0, 1000, 2000, 3000],
    elevation_m=[0, 0, 30, 30],
    speed_limit_start_m=[0, 1000, 1500],
    speed_limit_mps=[25.0, 10.0, 20.0],
)


def test_speed_limit_over_a_stretch_is_the_lowest_it_touches():
    assert ROUTE.speed_limit_over(900.0, 999.0) == 25.0
    assert ROUTE.speed_limit_over(900.0, 1000.0) == 10.0  # the front has reached the 10 m/s section
    assert ROUTE.speed_limit_over(1499.0, 1600.0) == 10.0  # the rear has not cleared it yet
    assert ROUTE.speed_limit_over(1500.0, 2500.0) == 20.0
    assert ROUTE.speed_limit_over(-50.0, 5000.0) == 10.0  # clamped outside the route
    assert ROUTE.speed_limit_over(1600.0, 1400.0) == 10.0  # either order
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 3000, 500)
    b = a + rng.uniform(0, 800, 500)
    brute = [
        min(ROUTE.speed_limit_mps[(ROUTE.speed_limit_start_m <= y) & (np.r_[ROUTE.speed_limit_start_m[1:], 1e9] > x)])
        for x, y in zip(a, b, strict=True)
    ]
    np.testing.assert_array_equal(ROUTE.speed_limit_over(a, b), brute)


def test_max_grade_over_finds_stations_inside_and_ends():
    g = ROUTE.station_grades()
    assert ROUTE.max_grade_over(1500.0, 1600.0) == pytest.approx(float(ROUTE.grade_at(1600.0)))
    assert ROUTE.max_grade_over(0.0, 3000.0) == pytest.approx(g.max())
    assert ROUTE.max_grade_over(2500.0, 3000.0) == pytest.approx(float(ROUTE.grade_at(2500.0)))
    x0 = np.linspace(0, 2900, 200)
    dense = [np.max(ROUTE.grade_at(np.linspace(x, x + 100.0, 2001))) for x in x0]
    np.testing.assert_allclose(ROUTE.max_grade_over(x0, x0 + 100.0), dense, atol=1e-12)


def test_permitted_speed_has_braking_curves_to_lower_limits_ahead():
    d = 1.2
    v = permitted_speed_mps(ROUTE, 800.0, 900.0, d)
    assert v == pytest.approx(np.sqrt(10.0**2 + 2 * d * 100.0))
    assert permitted_speed_mps(ROUTE, 0.0, 10.0, d) == 25.0  # the braking curve is far above the limit
    assert permitted_speed_mps(ROUTE, 1400.0, 1600.0, d) == 10.0
    arr = permitted_speed_mps(ROUTE, np.array([800.0, 1400.0]), np.array([900.0, 1600.0]), d)
    np.testing.assert_allclose(arr, [np.sqrt(100 + 240), 10.0])


def test_accel_cap_binds_only_near_the_intervention_speed():
    sup = SpeedSupervision(decel_mps2=1.0, gain_per_s=2.0, allowance_mps=0.2)
    cap = sup.accel_cap_mps2(
        ROUTE, np.array([0.0, 0.0, 1400.0]), np.array([5.0, 5.0, 1600.0]), np.array([20.0, 25.1, 11.0])
    )
    np.testing.assert_allclose(cap, [2 * 5.2, 2 * 0.1, 2 * (10.2 - 11.0)])
    with pytest.raises(ParameterError, match="tolerance_mps"):
        SpeedSupervision(decel_mps2=1.0, allowance_mps=0.6, tolerance_mps=0.5)
    with pytest.raises(ParameterError, match="decel_mps2"):
        SpeedSupervision(decel_mps2=0.0)


def test_violation_stats_count_excursions_time_and_worst():
    over = np.array([[-1.0, 0.2, 0.3, -0.1, 0.5, -1.0], [-1.0] * 6, [np.nan, 0.1, -1, -1, -1, -1]])
    s = violation_stats(over, 0.01)
    assert s["speed_violation_count"] == [2, 0, 1]
    np.testing.assert_allclose(s["speed_violation_time_s"], [0.03, 0.0, 0.01])
    np.testing.assert_allclose(s["max_overspeed_mps"], [0.5, 0.0, 0.1])
    np.testing.assert_allclose(overspeed_mps(ROUTE, [1400.0], [1600.0], [12.0]), [2.0])


def test_platoon_ceiling_is_the_weakest_vehicle_on_the_steepest_grade():
    m, meq, g = np.array([1000.0, 1200.0]), np.array([1100.0, 1300.0]), 9.81
    trac, res = np.array([3000.0, 3000.0]), np.array([100.0, 100.0])
    # the platoon straddles the 3 % climb that starts at 1000 m: its worst grade, not the leader's
    c = platoon_accel_ceiling_mps2(ROUTE, 900.0, 990.0, 20.0, trac, res, m, meq, g, 0.75)
    grade = float(ROUTE.max_grade_over(900.0, 1010.0))
    assert grade > 0.01
    want = min(
        (0.75 * 3000.0 - 100.0 - mi * g * grade / np.sqrt(1 + grade**2)) / mq for mi, mq in zip(m, meq, strict=True)
    )
    assert c == pytest.approx(want)
    assert sustainable_accel_mps2(1000.0, 900.0, 200.0, 100.0, 1.0) == pytest.approx(-1.0)


def test_platoon_aware_leader_waits_for_the_rear_and_slows_for_a_negative_ceiling():
    cruise = LeaderCruiseControl(ROUTE, CAR_DRIVE_MODES["normal"], 2300.0, 5.0, lambda v: 0.0, mass_kg=2200.0)
    # the leader's front is past the 10 -> 20 m/s change, the platoon's rear is not
    assert cruise.reference_speed(1600.0, 10.0) == pytest.approx(20.0 - 0.3)
    assert cruise.reference_speed(1600.0, 10.0, rear_m=1450.0) == pytest.approx(10.0 - 0.3)
    c2 = LeaderCruiseControl(ROUTE, CAR_DRIVE_MODES["normal"], 2300.0, 5.0, lambda v: 0.0, mass_kg=2200.0)
    for _ in range(300):  # held at its speed, then a ceiling below zero: it brakes (within its jerk limit)
        f = c2.force_demand(100.0, 15.0, 0.01, accel_ceiling_mps2=-0.5)
    grade = float(ROUTE.grade_at(100.0 - 2.5))
    assert c2.accel == pytest.approx(-0.5)
    assert f == pytest.approx(-0.5 * 2300.0 + 2200.0 * 9.81 * grade / np.sqrt(1 + grade**2), rel=1e-9)
