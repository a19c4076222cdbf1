"""The plant layer between the controllers and the dynamics (platoon_env.plant)."""

import numpy as np
import pytest

from platoon_env.control.supervision import grade_force_n, platoon_accel_ceiling_mps2
from platoon_env.dynamics import CarParams, CarPlatoonDynamics
from platoon_env.dynamics.rail_params import TrainParams, distribute_train_force
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
from platoon_env.plant import CarPlant, TrainPlant
from platoon_env.route import Route, default_metro_line


def _ramp():
    return Route(
        name="ramp",
        kind="road",
        distance_m=np.array([0.0, 300.0, 2000.0]),
        elevation_m=np.array([0.0, 0.0, 85.0]),
        speed_limit_start_m=np.array([0.0, 800.0]),
        speed_limit_mps=np.array([20.0, 12.0]),
    )


def _car_plant(n_platoons=2):
    car = CarParams()
    sim = CarPlatoonDynamics(car, n_cars=3, n_platoons=n_platoons, routes=_ramp(), dt_s=1e-4, record_interval_s=0.1)
    sim.reset(x_m=np.array([[290.0, 278.0, 266.0]] * n_platoons), v_mps=10.0)
    return CarPlant(sim, car, 0.1, 4.9), car


def test_feedforward_force_is_mass_times_accel_plus_loads():
    plant, car = _car_plant()
    v = plant.speeds()
    grade = np.asarray(plant.route.grade_at(plant.ref_positions()))
    want = (
        car.equivalent_mass_kg * 0.7 + car.running_resistance_n(v) + grade_force_n(car.mass_kg, car.gravity_mps2, grade)
    )
    np.testing.assert_allclose(plant.feedforward_force_n(0.7), want, rtol=1e-12)
    assert (grade[:, 0] > 0).all()  # the leader is on the ramp: the grade term counts


def test_accel_ceiling_equals_the_single_platoon_formula():
    plant, car = _car_plant()
    v = plant.speeds()
    rear, front = plant.extent_m()
    got = plant.accel_ceiling_mps2(plant.route, rear[:, -1], front[:, 0], np.array([15.0, 15.0]), v, 0.75)
    for b in range(2):
        traction = np.minimum(car.traction_limit_n(v[b]), car.adhesion_force_limit_n())
        want = platoon_accel_ceiling_mps2(
            plant.route,
            rear[b, -1],
            front[b, 0],
            15.0,
            traction,
            car.running_resistance_n(v[b]),
            car.mass_kg,
            car.equivalent_mass_kg,
            car.gravity_mps2,
            0.75,
        )
        assert got[b] == pytest.approx(want, rel=1e-12)
    members = np.array([[True, True, False], [True, True, True]])
    assert plant.accel_ceiling_mps2(plant.route, rear[:, -1], front[:, 0], 15.0, v, 0.75, members)[1] == pytest.approx(
        got[1]
    )


def test_skipped_platoon_is_frozen_inside_the_kernel_call():
    plant, _ = _car_plant()
    before = plant.sim.state.copy()
    plant.advance(np.array([3000.0, 3000.0]), np.full((2, 2), 0.5), active=np.array([True, False]))
    after = plant.sim.state
    assert not np.allclose(after[:, 0], before[:, 0])  # platoon 0 moved
    np.testing.assert_array_equal(after[:, 1], before[:, 1])  # platoon 1 did not
    assert (plant.status == 0).all()  # the skip leaves no status behind
    assert plant.accel[1].tolist() == [0.0, 0.0, 0.0] and abs(plant.accel[0, 0]) > 0.01


def test_train_plant_blends_as_the_scalar_function():
    train = TrainParams()
    sim = TrainPlatoonDynamics(train, n_trains=2, n_platoons=1, dt_s=5e-4, record_interval_s=0.1)
    plant = TrainPlant(sim, 0.1)
    v = np.array([[3.0, 15.0]])
    for demand in (250e3, -180e3, -2e6):
        trac, fric = sim.carriage_forces(np.array([[demand, demand]]), v, plant.carriage_mass)
        for t in range(2):
            s = distribute_train_force(train, demand, float(v[0, t]))
            sl = slice(6 * t, 6 * t + 6)
            np.testing.assert_allclose(trac[0, sl], np.subtract(s.traction_n, s.dynamic_brake_n), rtol=1e-12)
            np.testing.assert_allclose(fric[0, sl], s.friction_brake_n, rtol=1e-12)
    # the full brake is what the blending gives a demand beyond it
    full = plant.max_brake_force_n(v)
    _, dyn_fric = sim.carriage_forces(-full * 3.0, v, plant.carriage_mass)
    assert dyn_fric.sum() > 0


def test_compiled_car_period_equals_its_parts_bit_for_bit():
    """CarPlant.advance_forces (blending, kernel, centres of mass, accelerations and the next
    loads in three compiled calls) against the same steps through the public pieces, one by one."""
    from platoon_env.control.actuators import car_actuation_batch
    from platoon_env.dynamics.car_params import car_envelope_kernel

    plant, car = _car_plant()
    sim_ref = CarPlatoonDynamics(car, n_cars=3, n_platoons=2, routes=_ramp(), dt_s=1e-4, record_interval_s=0.1)
    sim_ref.reset(x_m=np.array([[290.0, 278.0, 266.0]] * 2), v_mps=10.0)
    forces = np.array([[2500.0, -4000.0, 900.0], [-12000.0, 300.0, 1500.0]])
    for _ in range(3):
        v = sim_ref.centre_of_mass_speed_mps()
        drive, brake, traction, _, _ = car_actuation_batch(
            forces,
            v,
            wheel_radius_m=car.wheel_radius_m,
            max_drive_force_n=car.max_drive_force_n,
            max_drive_power_w=car.max_drive_power_w,
            max_friction_brake_force_n=car.max_friction_brake_force_n,
            max_regen_brake_force_n=car.max_regen_brake_force_n,
            max_regen_brake_power_w=car.max_regen_brake_power_w,
        )
        records = sim_ref.advance(drive, brake, 0.1)
        plant.advance_forces(forces)
        speed = sim_ref.centre_of_mass_speed_mps()
        np.testing.assert_array_equal(plant.sim.state, sim_ref.state)
        np.testing.assert_array_equal(plant.last_records.data, records.data)
        np.testing.assert_array_equal(plant.ref_positions(), sim_ref.centre_of_mass_m())
        np.testing.assert_array_equal(plant.speeds(), speed)
        np.testing.assert_array_equal(plant.accel, (speed - v) / 0.1)
        np.testing.assert_array_equal(plant.traction_power, traction * np.abs(v))
        got = plant.loads_n(plant.speeds())
        trac, full = np.empty((2,) + v.shape)
        adhesion = np.full(v.shape, car.adhesion_force_limit_n())
        car_envelope_kernel(speed, adhesion, np.ones(2, dtype=bool), *car.envelope_kernel_args(), trac, full)
        grade = np.asarray(plant.route.grade_at(sim_ref.centre_of_mass_m()))
        want = (trac, car.running_resistance_n(speed), grade_force_n(car.mass_kg, car.gravity_mps2, grade), full)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-9)
        forces = -forces * 0.8  # drive, then brake


def test_compiled_train_period_equals_its_parts_bit_for_bit():
    """TrainPlant.advance_forces (distribution, kernel, centres of mass and accelerations in three
    compiled calls) against the same steps through the public pieces, one by one, on the paper's
    step and irregular metro line (where the kernel called from inside another compiled function
    differed from it in the 14th digit)."""
    train = TrainParams()

    def front():
        sim = TrainPlatoonDynamics(
            train, n_trains=3, routes=default_metro_line(), dt_s=1e-4, record_interval_s=0.01, irregularity_seeds=0
        )
        sim.reset(gap_m=30.0 - train.carriage.length_m)  # at rest, as the simulation driver starts
        return sim

    plant, sim_ref = TrainPlant(front(), 0.01), front()
    mass = sim_ref.carriage_masses_kg()
    forces = np.array([[150e3, -1.5e6, 40e3]])  # the second beyond the full brake
    for _ in range(3):
        v = sim_ref.train_centre_of_mass_speed_mps()
        capped = np.maximum(forces, -train.max_brake_force_n(v, mass))
        trac, fric = sim_ref.carriage_forces(capped, v, mass)
        records = sim_ref.advance(trac, fric, 0.01)
        plant.advance_forces(forces)
        speed = sim_ref.train_centre_of_mass_speed_mps()
        np.testing.assert_array_equal(plant.sim.state, sim_ref.state)
        np.testing.assert_array_equal(plant.last_records.data, records.data)
        np.testing.assert_array_equal(plant.ref_positions(), sim_ref.train_centre_of_mass_m() + 2.5 * plant.L)
        np.testing.assert_array_equal(plant.speeds(), speed)
        np.testing.assert_array_equal(plant.accel, (speed - v) / 0.01)
        np.testing.assert_array_equal(plant.force, capped)
        np.testing.assert_array_equal(plant.body_positions(), sim_ref.state[0][:, plant.fronts])
        np.testing.assert_array_equal(plant.rear_positions(), sim_ref.state[0][:, plant.rears])
        forces = -forces * 0.8


def test_train_centre_of_mass_is_the_mass_weighted_mean_of_the_bodies():
    from platoon_env.dynamics import rail_kernel as rk

    train = TrainParams()
    sim = TrainPlatoonDynamics(train, n_trains=2, n_platoons=1, dt_s=5e-4, record_interval_s=0.1)
    rng = np.random.default_rng(3)
    sim.state[:] += rng.normal(0.0, 0.01, sim.state.shape)  # bodies displaced from each other
    c = train.carriage
    st = sim.state[:, 0]
    x = (
        c.carbody_mass_kg * st[rk.S_XC]
        + c.bogie_mass_kg * (st[rk.S_BOGIE] + st[rk.S_BOGIE + 6])
        + c.wheelset_mass_kg * sum(st[rk.S_WHEELSET + 5 * j] for j in range(4))
    ) / c.mass_kg
    np.testing.assert_allclose(sim.train_centre_of_mass_m()[0], x.reshape(2, -1).mean(axis=1), rtol=1e-14)
