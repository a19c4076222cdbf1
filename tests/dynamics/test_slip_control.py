"""Anti-lock brakes and traction control (cars), wheel-slide protection and anti-slip control
(trains): demands beyond adhesion on wet roads and rails, against the adhesion limits of the
parameter sets and against the same vehicles without protection."""
import dataclasses

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics.car_params import CarParams
from platoon_env.dynamics.car_platoon import CarPlatoonDynamics
from platoon_env.dynamics.slip_control import SlipControlParams
from platoon_env.dynamics.tyre import MagicFormulaParams
from platoon_env.route import Route

ROAD = Route.uniform(3000.0, 40.0, name="flat")
CHUNK_S = 0.05  # the demands are constant: a few long calls


def _longest_run_s(mask, dt):
    """Longest stretch of consecutive True samples [s]."""
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best * dt


def _car_stop(p, brake_torque_nm, v0=25.0):
    sim = CarPlatoonDynamics(p, n_cars=1, routes=ROAD)
    sim.reset(x_m=[[50.0]], v_mps=v0)
    x0 = sim.positions_m[0, 0]
    recs = []
    while sim.speeds_mps[0, 0] > 0.05 and len(recs) < 400:
        recs.append(sim.advance(0.0, brake_torque_nm, CHUNK_S))
    ch = {n: np.concatenate([r.channel(n)[0, 0] for r in recs]) for n in recs[0].channels}
    return v0**2 / (2.0 * (sim.positions_m[0, 0] - x0)), ch, sim.record_interval_s


def _locked_s(p, ch, dt):
    """Longest time any axle spent locked (rim speed below 5 % of the car's) above 2.5 m/s."""
    v = ch["v_mps"]
    return max(_longest_run_s((ch[f"omega_{a}_radps"] * p.wheel_radius_m < 0.05 * v) & (v > 2.5), dt)
               for a in ("front", "rear"))


def test_wet_road_full_brake_stops_near_the_adhesion_limit_without_locking():
    """1.5 x the friction-brake envelope from 25 m/s on the wet road: both axles' demands exceed
    their adhesion (front 19.5 kN against about 15 kN under load transfer)."""
    wet = MagicFormulaParams.mf52("wet")
    p = CarParams(tyre=wet)
    torque = 1.5 * p.max_friction_brake_force_n * p.wheel_radius_m
    decel, ch, dt = _car_stop(p, torque)
    limit = p.adhesion_force_limit_n("wet", braking=True) / p.mass_kg  # mu_peak g, about 9.6 m/s^2
    assert _locked_s(p, ch, dt) <= 0.05
    assert ch["slip_front"].min() > -0.35 and ch["slip_rear"].min() > -0.35
    assert 0.90 * limit <= decel <= limit  # measured 0.948
    assert ch["slip_control_front"].min() < 0.5 and ch["slip_control_rear"].min() < 0.5  # both axles cycled
    # without protection both axles lock and the car slides on the locked-wheel friction
    p_off = dataclasses.replace(p, slip_control=SlipControlParams.off())
    decel_off, ch_off, _ = _car_stop(p_off, torque)
    assert _locked_s(p_off, ch_off, dt) > 2.0
    assert decel >= 1.3 * decel_off  # measured 9.12 against 6.05 m/s^2


def test_dry_road_normal_braking_is_unchanged_by_the_protection():
    """0.4 g on a dry road: the controller never acts, and the run is bit for bit the unprotected one."""
    p = CarParams()
    torque = 0.4 * p.mass_kg * p.gravity_mps2 * p.wheel_radius_m
    decel, ch, _ = _car_stop(p, torque)
    decel_off, ch_off, _ = _car_stop(dataclasses.replace(p, slip_control=SlipControlParams.off()), torque)
    assert np.all(ch["slip_control_front"] == 1.0) and np.all(ch["slip_control_rear"] == 1.0)
    for name in ("v_mps", "tyre_fx_front_n", "tyre_fx_rear_n", "omega_rear_radps", "brake_torque_nm"):
        np.testing.assert_array_equal(ch[name], ch_off[name])
    assert decel == decel_off


def test_wet_road_traction_beyond_adhesion_is_held_near_the_limit():
    """1.5 x the drive-force envelope from standstill on the wet road (front drive): the front
    wheels do not spin away, and the tyre force is close to what the front axle's load allows
    (the static load less the load transfer of the acceleration, m a h / L)."""
    p = CarParams(tyre=MagicFormulaParams.mf52("wet"))
    torque = 1.5 * p.max_drive_force_n * p.wheel_radius_m

    def launch(params):
        sim = CarPlatoonDynamics(params, n_cars=1, routes=ROAD)
        sim.reset(x_m=[[50.0]], v_mps=0.0)
        recs = [sim.advance(torque, 0.0, CHUNK_S) for _ in range(60)]  # 3 s
        return {n: np.concatenate([r.channel(n)[0, 0] for r in recs]) for n in ("slip_front", "tyre_fx_front_n", "ax_mps2", "v_mps")}

    ch = launch(p)
    assert ch["slip_front"].max() < 0.5 and np.abs(ch["slip_front"][-100:]).max() < 0.25
    late = slice(100, None)  # after the first second
    accel = np.diff(ch["v_mps"]).mean() / 0.01
    mu_front = p.peak_friction_coefficients("wet")[0]
    transfer = p.mass_kg * accel * p.cg_height_m / p.wheelbase_m
    limit = mu_front * (p.static_axle_loads_n[0] - transfer)
    assert 0.9 * limit <= ch["tyre_fx_front_n"][late].mean() <= 1.02 * limit  # measured 0.97
    ch_off = launch(dataclasses.replace(p, slip_control=SlipControlParams.off()))
    assert ch_off["slip_front"][-1] > 10.0  # unprotected, the wheels spin away
    assert ch["v_mps"][-1] > 1.5 * ch_off["v_mps"][-1]


def test_slip_control_parameters_are_validated_by_name():
    with pytest.raises(ParameterError, match="dump_slip"):
        SlipControlParams(dump_slip=0.05, reapply_slip=0.1)
    with pytest.raises(ParameterError, match="dump_rate_per_s"):
        SlipControlParams(dump_rate_per_s=0.0)
    with pytest.raises(ParameterError, match="brakes"):
        SlipControlParams(brakes="yes")
    with pytest.raises(ParameterError, match="slip_control"):
        CarParams(slip_control=None)
