"""Physics of the 2D car against analytic results. Every assertion here can fail."""

import math

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics import car_kernel as ck
from platoon_env.dynamics.car_params import CarParams
from platoon_env.dynamics.car_platoon import CarPlatoonDynamics
from platoon_env.route import IrregularitySpec, Route

FLAT = Route.uniform(2000.0, 30.0, name="flat")


def _single(p=None, route=FLAT, dt=1e-4, rec=0.01, **kw):
    return CarPlatoonDynamics(p or CarParams(), n_cars=1, routes=route, dt_s=dt, record_interval_s=rec, **kw)


def test_static_equilibrium_weight_and_axle_split():
    p = CarParams()
    sim = _single(p)
    sim.reset(x_m=[[100.0]])
    r = sim.advance(0.0, 0.0, 2.0)
    fz_f = r.channel("tyre_fz_front_n")[0, 0, -50:].mean()
    fz_r = r.channel("tyre_fz_rear_n")[0, 0, -50:].mean()
    weight = p.mass_kg * p.gravity_mps2
    assert abs((fz_f + fz_r) / weight - 1.0) < 1e-3
    # front/rear split equals the axle-distance ratio b/a
    assert abs((fz_f / fz_r) / (p.cg_to_rear_axle_m / p.cg_to_front_axle_m) - 1.0) < 1e-3
    # and the car stays where it was put
    assert abs(sim.positions_m[0, 0] - 100.0) < 1e-3


def _quarter_car_frequencies(m_s, m_u, k_s, k_t):
    """Undamped 2-DOF quarter car: roots of m_s m_u w^4 - (m_s (k_s + k_t) + m_u k_s) w^2 + k_s k_t."""
    a = m_s * m_u
    b = -(m_s * (k_s + k_t) + m_u * k_s)
    c = k_s * k_t
    disc = math.sqrt(b * b - 4 * a * c)
    w2 = sorted([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])
    return [math.sqrt(w) / (2 * math.pi) for w in w2]


def _peak_frequency(signal, fs, f_lo, f_hi):
    sig = signal - signal.mean()
    n = len(sig) * 16
    spec = np.abs(np.fft.rfft(sig * np.hanning(len(sig)), n))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    band = (f > f_lo) & (f < f_hi)
    return f[band][np.argmax(spec[band])]


def test_free_decay_bounce_and_wheel_hop_match_two_dof_quarter_cars():
    """With pitch inertia I = m_s a_s b_s and k_f a_s = k_r b_s the half car splits exactly into
    two quarter cars; undamped, their frequencies are the analytic 2-DOF values."""
    base = CarParams()
    a_s = base.sprung_cg_to_front_axle_m
    b_s = base.wheelbase_m - a_s
    k_f = 63e3
    p = CarParams(
        pitch_inertia_kgm2=base.sprung_mass_kg * a_s * b_s,
        susp_vertical_stiffness_front_npm=k_f,
        susp_vertical_stiffness_rear_npm=k_f * a_s / b_s,
        susp_vertical_damping_front_nspm=0.0,
        susp_vertical_damping_rear_nspm=0.0,
        tyre_vertical_damping_per_tyre_nspm=0.0,
    )
    sim = _single(p, rec=1e-3)
    sim.reset(x_m=[[100.0]])
    sim.state[ck.S_Z] += 0.02  # body up 2 cm
    sim.state[ck.S_ZWF] -= 0.004  # front wheel down 4 mm
    sim.state[ck.S_ZWR] += 0.004
    r = sim.advance(0.0, 300.0, 40.0)  # brakes on: no rolling
    z_body = r.channel("z_m")[0, 0]
    fz_f = r.channel("tyre_fz_front_n")[0, 0]
    assert fz_f.min() > 0.0  # the tyre never left the road: the linear analysis applies
    fs = 1000.0
    kt = 2 * p.tyre_vertical_stiffness_per_tyre_npm
    f_bounce, f_hop = _quarter_car_frequencies(
        p.sprung_mass_kg * b_s / p.wheelbase_m, p.unsprung_mass_front_kg, k_f, kt
    )
    assert 1.0 < f_bounce < 1.6 and 9.0 < f_hop < 13.0
    measured_bounce = _peak_frequency(z_body, fs, 0.5, 3.0)
    measured_hop = _peak_frequency(fz_f, fs, 6.0, 20.0)
    assert abs(measured_bounce / f_bounce - 1.0) < 0.03
    assert abs(measured_hop / f_hop - 1.0) < 0.03


def _coast_down(grade):
    p = CarParams()
    route = Route.uniform(3000.0, 40.0, grade=grade, name="grade")
    sim = _single(p, route=route)
    sim.reset(x_m=[[50.0]], v_mps=25.0)
    sim.advance(0.0, 0.0, 1.0)  # let the tyre deflections settle
    r = sim.advance(0.0, 0.0, 10.0)
    v = r.channel("v_mps")[0, 0]
    t = r.time_s
    decel_measured = -(v[-1] - v[0]) / (t[-1] - t[0])
    theta = math.atan(grade)
    # m_eq dv/dt = -(f_r m g cos(theta) + 0.5 rho Cd A v^2 + m g sin(theta)), mean over the window
    aero = 0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2 * np.mean(v**2)
    resist = p.rolling_resistance_coeff * p.mass_kg * p.gravity_mps2 * math.cos(theta) + aero
    expected = (resist + p.mass_kg * p.gravity_mps2 * math.sin(theta)) / p.equivalent_mass_kg
    return decel_measured, expected, resist / p.equivalent_mass_kg


def test_coast_down_flat_road_matches_resistance_over_mass():
    measured, expected, _ = _coast_down(0.0)
    assert 0.1 < expected < 0.3
    assert abs(measured / expected - 1.0) < 0.01


def test_coast_down_on_a_grade_adds_g_sin_theta():
    measured, expected, resistance_only = _coast_down(0.04)
    assert abs(measured / expected - 1.0) < 0.01
    # what the grade adds beyond rolling and air resistance is g sin(theta) (per equivalent mass)
    p = CarParams()
    g_sin = p.gravity_mps2 * math.sin(math.atan(0.04)) * p.mass_kg / p.equivalent_mass_kg
    assert abs((measured - resistance_only) / g_sin - 1.0) < 0.02


def _no_alternation(x):
    """True unless the sign flips on two consecutive substeps somewhere (chatter)."""
    s = np.sign(x)
    flips = s[1:] * s[:-1] < 0
    return not np.any(flips[1:] & flips[:-1])


def test_standstill_start_with_full_drive_torque_is_smooth():
    p = CarParams()
    sim = _single(p, rec=1e-4)  # every substep
    sim.reset(x_m=[[50.0]])
    torque = p.max_drive_force_n * p.wheel_radius_m
    r = sim.advance(torque, 0.0, 3.0)
    data = r.data[0, 0]
    assert np.all(np.isfinite(data))
    fx = r.channel("tyre_fx_front_n")[0, 0]
    assert _no_alternation(fx)
    slip = r.channel("slip_front")[0, 0]
    assert 0.0 < slip[-1] < 0.2 and np.abs(slip).max() < 0.3
    v = r.channel("v_mps")[0, 0]
    accel = (v[-1] - v[5000]) / (r.time_s[-1] - r.time_s[5000])
    assert 2.0 < accel < p.max_drive_force_n / p.mass_kg * 1.01


def test_braking_to_a_stop_is_smooth_and_holds():
    p = CarParams()
    sim = _single(p, rec=1e-4)
    sim.reset(x_m=[[50.0]], v_mps=15.0)
    brake = 0.6 * p.mass_kg * p.gravity_mps2 * p.wheel_radius_m
    r = sim.advance(0.0, brake, 5.0)
    assert np.all(np.isfinite(r.data))
    for ch in ("tyre_fx_front_n", "tyre_fx_rear_n"):
        assert _no_alternation(r.channel(ch)[0, 0])
    slip = r.channel("slip_front")[0, 0]
    assert -0.2 < slip.min() <= 0.0
    v = r.channel("v_mps")[0, 0]
    x = r.channel("x_m")[0, 0]
    assert abs(v[-1]) < 0.01
    # after the stop the body rocks back on its suspension and tyres (a few cm at most) and the
    # locked wheels hold it: no roll-back
    stop = np.argmax(v <= 0.0)
    assert 0 < stop < len(v) - 10000
    assert x[stop:].min() > x[stop] - 0.05 and abs(x[-1] - x[stop]) < 0.03
    # deceleration while sliding-free braking is close to 0.6 g
    k = np.searchsorted(-v, -10.0)
    k2 = np.searchsorted(-v, -3.0)
    decel = (v[k] - v[k2]) / (r.time_s[k2] - r.time_s[k])
    assert abs(decel / (0.6 * p.gravity_mps2) - 1.0) < 0.1


def test_same_seed_bit_identical_different_seed_differs():
    route = Route.uniform(1000.0, 30.0).with_irregularity(IrregularitySpec.iso8608("C", seed=1))

    def run(seed):
        sim = CarPlatoonDynamics(n_cars=2, routes=route, irregularity_seeds=seed)
        sim.reset(v_mps=15.0)
        return sim.advance(200.0, 0.0, 2.0).data

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def _open_loop_run(dt):
    """60 s, one car, on the default road with ISO irregularity: launch, cruise, brake, relaunch."""
    sim = CarPlatoonDynamics(n_cars=1, dt_s=dt)
    sim.reset()
    out = []
    for k in range(600):
        t = k * 0.1
        drive = 1400.0 if t < 15 else (250.0 if t < 35 else (0.0 if t < 45 else 900.0))
        brake = 1500.0 if 35 <= t < 45 else 0.0
        out.append(sim.advance(drive, brake, 0.1).data[0, 0])
    return np.concatenate(out)


@pytest.mark.slow
def test_halving_the_step_changes_speed_and_tyre_forces_by_less_than_half_a_percent():
    coarse = _open_loop_run(1e-4)
    fine = _open_loop_run(5e-5)
    v_c, v_f = coarse[:, ck.R_V], fine[:, ck.R_V]
    assert v_f.max() > 15.0
    assert np.abs(v_c - v_f).max() / np.abs(v_f).max() < 5e-3
    for ch in (ck.R_FX_F, ck.R_FX_R, ck.R_FZ_F, ck.R_FZ_R):
        err = np.linalg.norm(coarse[:, ch] - fine[:, ch]) / np.linalg.norm(fine[:, ch])
        assert err < 5e-3, ck.RECORD_NAMES[ch]


def test_invalid_parameters_name_the_field_and_range():
    with pytest.raises(ParameterError, match=r"CarParams\.mass_kg = -5 kg is outside the allowed range"):
        CarParams(mass_kg=-5.0)
    with pytest.raises(ParameterError, match=r"tyre_vertical_stiffness_per_tyre_npm"):
        CarParams(tyre_vertical_stiffness_per_tyre_npm=0.0)
    with pytest.raises(ParameterError, match=r"front_drive_share = 1.5 is outside the allowed range \[0, 1\]"):
        CarParams(front_drive_share=1.5)


def test_step_beyond_the_stability_bound_is_refused():
    p = CarParams()
    bound, mode = p.stability_step_bound_s()
    assert 1e-4 < bound < 1e-2
    with pytest.raises(ParameterError, match=r"dt_s = .* is outside the allowed range \(0, .*\] s: the .* mode"):
        _single(p, dt=2 * bound, rec=2 * bound * 10)
    # a stiffer tyre lowers the bound
    stiff = CarParams(tyre_vertical_stiffness_per_tyre_npm=2e7)
    assert stiff.stability_step_bound_s()[0] < bound


def test_bad_torque_input_is_a_named_error():
    sim = _single()
    with pytest.raises(ValueError, match=r"drive_torque_nm\[0, 0\] = nan is not finite"):
        sim.advance(np.nan, 0.0, 0.01)
    with pytest.raises(ValueError, match=r"brake_torque_nm\[0, 0\] = -1 N m is negative"):
        sim.advance(0.0, -1.0, 0.01)


def test_blow_up_ends_with_a_flag_not_silent_nans():
    # a deliberately absurd state: wheel 3 m below the road -> huge tyre force
    sim = _single()
    sim.reset(x_m=[[100.0]])
    sim.state[ck.S_ZWF] = -3.0
    sim.advance(0.0, 0.0, 0.5)
    assert sim.status[0] != ck.STATUS_OK
    assert "blow-up" in sim.failure_message(0) or "beyond" in sim.failure_message(0)


def test_reset_settles_cars_on_the_irregular_road():
    """At rest on the ISO class B road, the tyre loads stay within 0.5 % of the static axle loads."""
    from platoon_env.route import default_road

    sim = CarPlatoonDynamics(CarParams(), n_cars=6, routes=default_road(), irregularity_seeds=3)
    sim.reset()
    assert np.ptp(sim.state[ck.S_ZWF]) > 1e-3
    zero = np.zeros((1, 6))
    rec = sim.advance(zero, zero, 0.2)
    front, rear = CarParams().static_axle_loads_n
    assert np.abs(rec.channel("tyre_fz_front_n")[0] / front - 1.0).max() < 5e-3
    assert np.abs(rec.channel("tyre_fz_rear_n")[0] / rear - 1.0).max() < 5e-3
