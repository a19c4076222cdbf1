"""Leader cruise control and car brake blending."""

import pytest

from platoon_env._validation import ParameterError
from platoon_env.control.actuators import car_actuation
from platoon_env.control.cruise import CAR_DRIVE_MODES, TRAIN_DRIVE_MODES, DriveMode, LeaderCruiseControl
from platoon_env.dynamics.car_params import CarParams
from platoon_env.route import Route

ROUTE = Route(
    name="r",
    distance_m=[0, 3000],
    elevation_m=[0, 0],
    speed_limit_start_m=[0, 1000, 1500],
    speed_limit_mps=[25.0, 10.0, 20.0],
)


def _cruise(mode=CAR_DRIVE_MODES["normal"], length=5.0):
    return LeaderCruiseControl(ROUTE, mode, 2300.0, length, lambda v: 0.0, mass_kg=2200.0)


def test_limit_holds_until_the_rear_clears_it():
    c = _cruise(length=100.0)
    assert c.limit_over_vehicle(1550.0) == 10.0  # front in the 20 m/s section, rear still in 10
    assert c.limit_over_vehicle(1650.0) == 20.0


def test_braking_curve_ahead_of_a_lower_limit():
    c = _cruise()
    m = c.mode
    x = 1000.0 - 100.0 - 20.0 * m.preview_s
    expected = ((10.0 - m.margin_mps) ** 2 + 2 * m.planning_fraction * m.max_decel_mps2 * 100.0) ** 0.5
    assert c.reference_speed(x, 20.0) == pytest.approx(expected)
    assert c.reference_speed(100.0, 0.0) == pytest.approx(25.0 - m.margin_mps)


def test_acceleration_and_jerk_limits_hold():
    c = _cruise()
    m = c.mode
    accel = []
    for _ in range(300):  # 3 s from standstill: a large speed error
        f = c.force_demand(10.0, 0.0, 0.01)
        accel.append(f / 2300.0)
    assert max(accel) <= m.max_accel_mps2 + 1e-12
    jerk = max(abs(b - a) / 0.01 for a, b in zip(accel, accel[1:], strict=False))
    assert jerk <= m.max_jerk_mps3 + 1e-9
    assert accel[-1] > 0.5 * m.max_accel_mps2


def test_grade_and_resistance_are_fed_forward():
    route = Route.uniform(2000.0, 20.0, grade=0.05)
    c = LeaderCruiseControl(route, CAR_DRIVE_MODES["eco"], 2300.0, 5.0, lambda v: 300.0, mass_kg=2200.0)
    c.force_demand(100.0, 19.7, 0.01)  # at the command speed: no error
    f = c.force_demand(100.0, 19.7, 0.01)
    assert f == pytest.approx(300.0 + 2200.0 * 9.81 * 0.05 / (1 + 0.05**2) ** 0.5, rel=1e-3)


def test_car_brake_blending_regen_first():
    ev = CarParams(max_regen_brake_force_n=4000.0, max_regen_brake_power_w=60e3)
    a = car_actuation(ev, -10000.0, 10.0)
    assert a.regen_brake_n == pytest.approx(4000.0) and a.friction_brake_n == pytest.approx(6000.0)
    assert a.drive_torque_nm == pytest.approx(-4000.0 * ev.wheel_radius_m)
    assert car_actuation(ev, -10000.0, 30.0).regen_brake_n == pytest.approx(2000.0)  # power limited
    plain = car_actuation(CarParams(), -10000.0, 10.0)  # no dynamic brake: DB limit zero
    assert plain.regen_brake_n == 0.0 and plain.friction_brake_n == pytest.approx(10000.0)
    assert car_actuation(CarParams(), 1e6, 40.0).traction_n == pytest.approx(CarParams().max_drive_power_w / 40.0)


def test_modes_validate():
    assert set(CAR_DRIVE_MODES) == {"eco", "normal", "sport"} and set(TRAIN_DRIVE_MODES) == {"normal", "fast"}
    with pytest.raises(ParameterError, match=r"DriveMode\('x'\)\.max_jerk_mps3 = 0 is outside"):
        DriveMode("x", 1.0, 1.0, 0.0)
