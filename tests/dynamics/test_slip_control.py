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
    return max(
        _longest_run_s((ch[f"omega_{a}_radps"] * p.wheel_radius_m < 0.05 * v) & (v > 2.5), dt)
        for a in ("front", "rear")
    )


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
        return {
            n: np.concatenate([r.channel(n)[0, 0] for r in recs])
            for n in ("slip_front", "tyre_fx_front_n", "ax_mps2", "v_mps")
        }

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


@pytest.mark.parametrize(
    "slip_speed, speed, direction, expected",
    [
        (-6.0, 25.0, -1.0, 0.5 - 0.1),  # braking, slip -0.24 beyond -0.20: dump
        (-3.0, 25.0, -1.0, 0.5),  # slip -0.12, between the thresholds: hold
        (-1.0, 25.0, -1.0, 0.5 + 0.02),  # slip -0.04: reapply
        (6.0, 25.0, -1.0, 0.5 + 0.02),  # a wheel faster than the road under a brake demand: not locking
        (6.0, 25.0, 1.0, 0.5 - 0.1),  # traction, slip +0.24: dump
        (-0.5, 1.0, -1.0, 0.5 - 0.1),  # below the 2 m/s floor: a fixed 0.4 m/s slip speed
        (-0.3, 1.0, -1.0, 0.5),
        (-6.0, 25.0, 0.0, 0.5 + 0.02),  # no demand (or the controller off): back to 1
    ],
)
def test_slip_control_law_dumps_holds_and_reapplies(slip_speed, speed, direction, expected):
    from platoon_env.dynamics.slip_control import slip_control_factor

    sc = SlipControlParams()  # dump above 0.20, reapply below 0.10, floor 2 m/s
    args = (direction, sc.dump_slip, sc.reapply_slip, sc.speed_floor_mps, 0.1, 0.02)
    assert slip_control_factor(0.5, slip_speed, speed, *args) == pytest.approx(expected, abs=1e-15)
    assert slip_control_factor(0.05, -6.0, 25.0, -1.0, *args[1:]) == 0.0  # clipped to [0, 1]
    assert slip_control_factor(0.99, 0.0, 25.0, -1.0, *args[1:]) == 1.0


def test_slip_control_parameters_are_validated_by_name():
    with pytest.raises(ParameterError, match="dump_slip"):
        SlipControlParams(dump_slip=0.05, reapply_slip=0.1)
    with pytest.raises(ParameterError, match="dump_rate_per_s"):
        SlipControlParams(dump_rate_per_s=0.0)
    with pytest.raises(ParameterError, match="brakes"):
        SlipControlParams(brakes="yes")
    with pytest.raises(ParameterError, match="slip_control"):
        CarParams(slip_control=None)


# --------------------------------------------------------------------------- trains
from platoon_env.dynamics.rail_params import TrainParams  # noqa: E402
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics  # noqa: E402

TRACK = Route.uniform(3000.0, 30.0, kind="track", name="level")


def _train_sim(tp, rail, v0):
    sim = TrainPlatoonDynamics(tp, n_trains=1, routes=TRACK, rail=rail)
    sim.reset(v_mps=v0)
    return sim


def _train_channels(recs, name):
    return np.concatenate([r.channel(name)[0] for r in recs], axis=-1)  # (carriages, samples)


def _wet_stop(tp, brake_n=300e3, v0=20.0):
    sim = _train_sim(tp, "wet", v0)
    x0 = sim.positions_m[0].mean()
    recs = []
    while sim.train_speeds_mps()[0, 0] > 0.05 and len(recs) < 800:
        recs.append(sim.advance(0.0, brake_n, 0.1))
    return sim.positions_m[0].mean() - x0, recs, sim.record_interval_s


def test_wet_rail_brake_beyond_adhesion_stops_at_the_adhesion_limit_without_locked_wheelsets():
    """300 kN friction brake on every carriage from 20 m/s on wet rail (about twice what the rail
    takes): the stopping distance is close to the adhesion-limited one, the integral of
    v / (mu(v) g) with TrainParams.adhesion_coefficient, and no wheelset stays locked."""
    tp = TrainParams(rail="wet")
    distance, recs, dt = _wet_stop(tp)
    speeds = np.linspace(0.0, 20.0, 81)
    mu = np.array([tp.adhesion_coefficient("wet", v) for v in speeds])
    ideal = np.trapezoid(speeds / (mu * tp.carriage.gravity_mps2), speeds)  # about 86 m
    assert ideal / 1.1 < distance < ideal / 0.9  # measured 0.956 of the adhesion-limited deceleration
    v = _train_channels(recs, "v_mps")
    for j in range(1, 5):
        creep = _train_channels(recs, f"creepage_{j}")
        for car in range(tp.n_carriages):
            assert _longest_run_s((creep[car] < -0.95) & (v[car] > 2.0), dt) <= 0.05
        assert _train_channels(recs, f"slip_control_{j}").min() < 0.5  # every wheelset position modulated
    distance_off, recs_off, _ = _wet_stop(dataclasses.replace(tp, slip_control=SlipControlParams.off()))
    locked_off = (_train_channels(recs_off, "creepage_1") < -0.95) & (_train_channels(recs_off, "v_mps") > 2.0)
    assert locked_off.sum(axis=1).min() * dt > 3.0  # unprotected: locked and sliding most of the stop
    assert distance < 0.75 * distance_off  # measured 89.6 m against 145 m


def test_wet_rail_traction_beyond_adhesion_is_held_near_the_limit():
    """2.5 x the motor envelope from standstill on wet rail (more than any wheelset's adhesion):
    no wheelset spins away, and the motor carriages' creep force is close to mu(v) times their
    weight."""
    tp = TrainParams(rail="wet")
    motors = np.array([c == "M" for c in tp.layout])
    demand = np.where(motors, 2.5 * tp.traction.max_force_n, 0.0)[None]
    weight = tp.carriage.mass_kg * tp.carriage.gravity_mps2

    def launch(params):
        sim = _train_sim(params, "wet", 0.0)
        recs = [sim.advance(demand, 0.0, 0.1) for _ in range(80)]  # 8 s
        v = _train_channels(recs, "v_mps")[motors]
        creep = np.stack([_train_channels(recs, f"creepage_{j}")[motors] for j in range(1, 5)])
        fx = sum(_train_channels(recs, f"wr_fx_{j}_n")[motors].sum(axis=0) for j in range(1, 5))
        return v, creep, fx

    v, creep, fx = launch(tp)
    late = slice(100, None)  # after the first second
    slip_speed = np.abs(creep[..., late]) * np.maximum(v[None, :, late], 0.05)
    sc = tp.slip_control
    dump_threshold = sc.dump_slip * np.maximum(v[None, :, late], sc.speed_floor_mps)  # 1.0 m/s below 10 m/s
    assert (slip_speed / dump_threshold).max() < 1.5  # measured 1.31: the overshoot while the factor falls
    v_train = v.mean(axis=0)[late][::50]
    limit = np.array([tp.adhesion_coefficient("wet", s) for s in v_train]) * motors.sum() * weight
    ratio = fx[late][::50] / limit
    assert ratio.mean() > 0.9 and ratio.max() < 1.05  # measured 0.95-0.99
    v_off, creep_off, _ = launch(dataclasses.replace(tp, slip_control=SlipControlParams.off()))
    assert creep_off[..., -1].min() > 2.0  # unprotected, every motor wheelset spins away
    assert v.mean(axis=0)[-1] > 1.2 * v_off.mean(axis=0)[-1]


def test_dry_rail_service_braking_is_unchanged_by_the_protection():
    """A 0.8 m/s^2 service brake (dynamic and friction) from 15 m/s on dry rail: the controller never
    acts, bit for bit the unprotected run."""
    tp = TrainParams()
    out = []
    for params in (tp, dataclasses.replace(tp, slip_control=SlipControlParams.off())):
        sim = _train_sim(params, "dry", 15.0)
        recs = []
        for _ in range(30):
            trac, fric, _splits = sim.distribute(-0.8 * tp.mass_kg)
            recs.append(sim.advance(trac, fric, 0.1))
        out.append(
            {
                n: _train_channels(recs, n)
                for n in ("v_mps", "wr_fx_1_n", "brake_force_n", "traction_force_n", "slip_control_1", "slip_control_4")
            }
        )
    assert np.all(out[0]["slip_control_1"] == 1.0) and np.all(out[0]["slip_control_4"] == 1.0)
    for name in ("v_mps", "wr_fx_1_n", "brake_force_n", "traction_force_n"):
        np.testing.assert_array_equal(out[0][name], out[1][name])
    assert out[0]["traction_force_n"].min() < -1e4  # the dynamic brake took part


def test_train_slip_control_must_be_a_parameter_set():
    with pytest.raises(ParameterError, match="slip_control"):
        TrainParams(slip_control="on")
