"""Physics of the compiled train kernel against analytic results. Every assertion here can fail.

Conventions (from :mod:`platoon_env.dynamics.rail_kernel`): x along the track, z up, pitch
positive nose-down; creep force positive when it pushes the wheelset forward (traction);
creepage ``s = (Omega r - v) / max(|v|, v_floor)``; coupler force positive in TENSION, the coupler
behind carriage k acts with +F on carriage k + 1 and -F on carriage k. Carriage 0 leads.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np
import pytest

from platoon_env.dynamics import rail_kernel as rk
from platoon_env.dynamics.polach import POLACH_DRY, POLACH_WET, polach_creep_force, polach_initial_slope_n
from platoon_env.dynamics.rail_params import (
    RailCarriageParams,
    TractionEnvelope,
    TrainParams,
    contact_constants,
    distribute_train_force,
)
from platoon_env.dynamics.slip_control import SlipControlParams
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
from platoon_env.route import Route

LEVEL = Route.uniform(5000.0, 25.0, kind="track", name="level", friction="dry")
LEVEL_WET = Route.uniform(5000.0, 25.0, kind="track", name="level wet", friction="wet")
H = 1e-4  # the wrapper's default step [s]


def _train(train=None, route=LEVEL, dt=H, rec=0.01, v0=0.0, **kw):
    """One train on ``route``, at rest (or rolling at ``v0``) at static equilibrium."""
    sim = TrainPlatoonDynamics(train or TrainParams(), n_trains=1, routes=route, dt_s=dt, record_interval_s=rec, **kw)
    sim.reset(x_m=sim.default_positions()[None, :], v_mps=v0)
    return sim


def _equivalent_mass(c: RailCarriageParams) -> float:
    """m + 4 I / r^2: a wheelset rolling without (changing) slip has Omega = v / r, so its spin
    energy I Omega^2 / 2 = (I / r^2) v^2 / 2 adds I / r^2 to the translating mass."""
    m = c.carbody_mass_kg + 2 * c.bogie_mass_kg + 4 * c.wheelset_mass_kg
    return m + 4 * c.wheelset_spin_inertia_kgm2 / c.wheel_radius_m**2


def _davis_n(c: RailCarriageParams, v_mps, lead: bool):
    """Davis magnitude A + B V + C V^2 [N] with V in km/h; C times the lead-car multiplier."""
    d = c.davis
    v_kmh = 3.6 * np.asarray(v_mps)
    c_term = d.c_n_per_kmh2 * (d.lead_car_c_multiplier if lead else 1.0)
    return d.a_n + d.b_n_per_kmh * v_kmh + c_term * v_kmh**2


def _peak_frequency(signal, fs, f_lo, f_hi):
    """FFT peak (Hann window, 16x zero padding) of ``signal`` between f_lo and f_hi [Hz]."""
    sig = signal - signal.mean()
    n = len(sig) * 16
    spec = np.abs(np.fft.rfft(sig * np.hanning(len(sig)), n))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    band = (f > f_lo) & (f < f_hi)
    return f[band][np.argmax(spec[band])]


def _sign_flips(x):
    """Boolean per consecutive pair: the sign changed (zeros do not count)."""
    s = np.sign(x)
    return s[1:] * s[:-1] < 0


def _alternations(x):
    """Number of substeps at which the sign flipped twice in a row (+ - + chatter)."""
    f = _sign_flips(x)
    return int(np.sum(f[1:] & f[:-1]))


# --------------------------------------------------------------------------- static loads


def test_static_wheelset_loads_are_a_quarter_of_the_carriage_weight():
    """Disturbed and left to settle on level smooth track (brakes applied so nothing rolls),
    every wheelset of a 6-carriage train carries m g / 4 (m = carbody + 2 bogies + 4 wheelsets),
    and the settled state is the kernel's declared zero (vertical displacements from equilibrium)."""
    train = TrainParams()
    c = train.carriage
    sim = _train(train, rec=0.01)
    x0 = sim.positions_m.copy()
    # carbody 3 cm up and pitched 4 mrad, bogies 5 mm down, front wheelsets 0.2 mm up
    sim.state[rk.S_ZC] += 0.03
    sim.state[rk.S_THC] += 0.004
    for kb in range(2):
        sim.state[rk.S_BOGIE + 6 * kb + rk.B_Z] -= 0.005
    for q in (0, 2):
        sim.state[rk.S_WHEELSET + 5 * q + rk.W_Z] += 0.0002
    r = sim.advance(0.0, 10e3, 15.0)
    assert np.all(sim.status == rk.STATUS_OK)
    quarter = 0.25 * (c.carbody_mass_kg + 2 * c.bogie_mass_kg + 4 * c.wheelset_mass_kg) * c.gravity_mps2
    assert quarter == pytest.approx(c.static_wheelset_load_n, rel=1e-12)
    for q in range(1, 5):
        fz = r.channel(f"wr_fz_{q}_n")[0]  # (carriage, sample)
        # the disturbance was real: the first samples are far from static ...
        assert np.abs(fz[:, :20] / quarter - 1.0).max() > 0.05
        # ... and after settling every wheelset carries a quarter of its carriage's weight
        settled = fz[:, -50:].mean(axis=1)
        assert np.abs(settled / quarter - 1.0).max() < 1e-3, (q, settled / quarter - 1.0)
    assert np.abs(r.channel("z_m")[0, :, -1]).max() < 1e-5
    assert np.abs(r.channel("pitch_rad")[0, :, -1]).max() < 1e-6
    assert np.abs(sim.positions_m[0] - x0[0]).max() < 5e-3  # held by the brakes


# --------------------------------------------------------------------------- vertical modes


def _undamped(c: RailCarriageParams) -> RailCarriageParams:
    return replace(
        c,
        primary_vertical_damping_nspm=0.0,
        secondary_vertical_damping_nspm=0.0,
        contact_damping_nspm=0.0,
        primary_longitudinal_damping_nspm=0.0,
        secondary_longitudinal_damping_nspm=0.0,
    )


def _chain_frequencies_hz(c: RailCarriageParams) -> np.ndarray:
    """Exact undamped frequencies of the symmetric (bounce) motion.

    With both bogies moving alike and no pitch, each half of the carriage is a 3-mass chain:
    half carbody M1 = m_c / 2 on the secondary k1 = kz_s (one bogie's), bogie M2 = m_b on the
    primary k2 = 2 kz_p (two wheelsets), wheelsets M3 = 2 m_w on the contact k3 = 2 k_ct::

        M1 z1'' = -k1 (z1 - z2)
        M2 z2'' = +k1 (z1 - z2) - k2 (z2 - z3)
        M3 z3'' = +k2 (z2 - z3) - k3 z3
    """
    m = np.diag([0.5 * c.carbody_mass_kg, c.bogie_mass_kg, 2 * c.wheelset_mass_kg])
    k1, k2, k3 = c.secondary_vertical_stiffness_npm, 2 * c.primary_vertical_stiffness_npm, 2 * c.contact_stiffness_npm
    k = np.array([[k1, -k1, 0.0], [-k1, k1 + k2, -k2], [0.0, -k2, k2 + k3]])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(m, k)).real)
    return np.sqrt(w2) / (2 * math.pi)


def _closed_form_estimates_hz(c: RailCarriageParams) -> tuple[float, float, float]:
    """Textbook one-mass estimates (each neglects the other masses' motion).

    - carbody bounce: the half carbody on secondary, primary and contact in series
      (bogie and wheelset masses neglected: they are 0.31 of the half carbody, but move little);
    - bogie bounce: the bogie between the secondary (carbody held: its mode is 7x slower) and
      the primary in series with the contact (wheelset mass neglected: its mode is 6x faster);
    - wheelset on the contact: one wheelset on contact + primary, the bogie held.
    """
    k1, k2, k3 = c.secondary_vertical_stiffness_npm, 2 * c.primary_vertical_stiffness_npm, 2 * c.contact_stiffness_npm
    k_series = 1.0 / (1.0 / k1 + 1.0 / k2 + 1.0 / k3)
    f_carbody = math.sqrt(k_series / (0.5 * c.carbody_mass_kg)) / (2 * math.pi)
    f_bogie = math.sqrt((k1 + k2 * k3 / (k2 + k3)) / c.bogie_mass_kg) / (2 * math.pi)
    f_wheelset = math.sqrt((c.contact_stiffness_npm + c.primary_vertical_stiffness_npm) / c.wheelset_mass_kg) / (
        2 * math.pi
    )
    return f_carbody, f_bogie, f_wheelset


def test_bounce_frequencies_from_free_decay_match_the_analytic_estimates():
    """Undamped single carriage, symmetric initial disturbance, 40 s free decay at 1 kHz.

    The closed-form estimates are shown to be within 1 % of the exact 3-mass chain for these
    (default, undamped) parameters; the simulated FFT peaks must be within 3 % of the estimates
    (and, tighter, within 0.5 % of the chain). The wheelset-on-contact mode is reported too (the
    paper sees it near 40 Hz)."""
    c = _undamped(RailCarriageParams())
    train = TrainParams(layout="T", carriage=c)
    exact = _chain_frequencies_hz(c)
    estimate = np.array(_closed_form_estimates_hz(c))
    assert np.all(np.abs(estimate / exact - 1.0) < 0.01), estimate / exact - 1.0
    sim = _train(train, rec=1e-3)
    sim.state[rk.S_ZC] += 0.02
    for kb in range(2):
        sim.state[rk.S_BOGIE + 6 * kb + rk.B_Z] += 0.005
    for q in range(4):
        sim.state[rk.S_WHEELSET + 5 * q + rk.W_Z] += 2e-4
    r = sim.advance(0.0, 0.0, 40.0)
    assert sim.status[0] == rk.STATUS_OK
    z = r.channel("z_m")[0, 0]
    sec = r.channel("secondary_fz_1_n")[0, 0]
    fz = r.channel("wr_fz_1_n")[0, 0]
    assert fz.min() > 0.0  # the contact never opened: the linear chain applies
    assert np.abs(r.channel("pitch_rad")[0, 0]).max() < 1e-9  # symmetric: no pitch mode excited
    measured = np.array(
        [
            _peak_frequency(z, 1000.0, 0.3, 2.0),
            _peak_frequency(sec, 1000.0, 3.0, 12.0),
            _peak_frequency(fz, 1000.0, 20.0, 80.0),
        ]
    )
    # measured (defaults): 0.803, 5.886, 37.22 Hz; chain 0.8034, 5.8858, 37.222 Hz
    assert np.all(np.abs(measured / estimate - 1.0) < 0.03), (measured, estimate)
    assert np.all(np.abs(measured / exact - 1.0) < 0.005), (measured, exact)
    assert 0.5 < measured[0] < 1.2 and 4.0 < measured[1] < 8.0
    assert 30.0 < measured[2] < 50.0  # wheelset on the contact spring


# --------------------------------------------------------------------------- coast-down


def test_coast_down_of_a_six_carriage_train_matches_davis_over_equivalent_mass():
    """Level straight track, no traction or brake, from 20 m/s.

    Every carriage has the same acceleration a, its wheelsets roll (Omega = v / r, creepage
    constant), so summing the carriages (couplers are internal) and the wheelset spin equations::

        sum_i (m + 4 I / r^2) a = - sum_i R_i(v),   R_i = A + B V + C_i V^2 (V km/h, C_0 = 2.5 C)

    Couplers: the front part 0..k has m_eq (k + 1) a = -sum_{i<=k} R_i - F_k, hence
    F_k = -sum_{i<=k} R_i + (k + 1)/N sum_i R_i < 0: the draggier lead car is pushed
    (compression) by the rest."""
    train = TrainParams()
    c = train.carriage
    n = train.n_carriages
    m_eq = _equivalent_mass(c)
    assert m_eq == pytest.approx(c.equivalent_mass_kg, rel=1e-12)
    sim = _train(train, rec=0.01, v0=20.0)
    sim.advance(0.0, 0.0, 2.0)  # let the suspension settle under the resistance
    r = sim.advance(0.0, 0.0, 24.0)
    assert sim.status[0] == rk.STATUS_OK
    v = r.channel("v_mps")[0].mean(axis=0)
    t = r.time_s
    w = 100  # 1 s averages at both ends (removes any residual oscillation)
    measured = -(v[-w:].mean() - v[:w].mean()) / (t[-w:].mean() - t[:w].mean())
    resist = sum(_davis_n(c, v, lead=(i == 0)) for i in range(n))  # (samples,)
    expected = np.mean(resist / (n * m_eq))
    assert 0.015 < expected < 0.04
    assert abs(measured / expected - 1.0) < 0.01, (measured, expected)
    # the quasi-static coupler forces of the drag distribution, averaged over the last 10 s: at
    # these small loads (< 1 kN, the gears barely past their slack, the damper hardly engaged) the
    # train's "accordion" modes ring down slowly (+-40 N after 5 s, +-3 N after 25 s), so a
    # 1 s average would still carry 1-2 % of them
    tail = slice(-1000, None)
    f = r.channel("coupler_rear_force_n")[0, :, tail].mean(axis=1)
    rr = np.array([_davis_n(c, v[tail], lead=(i == 0)) for i in range(n)])  # (carriage, sample)
    pred = np.array([np.mean(-rr[: k + 1].sum(axis=0) + (k + 1) / n * rr.sum(axis=0)) for k in range(n - 1)])
    assert np.all(pred < -100.0) and np.all(f[: n - 1] < 0.0)
    assert np.allclose(f[: n - 1], pred, rtol=0.02), (f, pred)
    assert f[n - 1] == 0.0  # nothing behind the last carriage


# --------------------------------------------------------------------------- traction start


@functools.cache
def _full_demand_start(friction: str, implicit: bool, duration_s: float = 2.0):
    """A 6-carriage TMMMMT start from standstill at full demand, every substep recorded."""
    sim = _train(route=LEVEL_WET if friction == "wet" else LEVEL, rec=H, implicit_creep=implicit)
    trac, fric, splits = sim.distribute(1e9)
    r = sim.advance(trac, fric, duration_s)
    return sim, r, trac[0].copy(), splits[0][0]


def _motor_wheelset_creep_force(train: TrainParams, trac_per_car: float, accel: float) -> tuple[float, float]:
    """Steady rolling: I Omega' = T r / 4 - r F with Omega' = a / r gives, per wheelset,
    F_motor = T / 4 - I a / r^2 and F_trailer = -I a / r^2 (the rail spins the trailer up)."""
    c = train.carriage
    spin = c.wheelset_spin_inertia_kgm2 * accel / c.wheel_radius_m**2
    return 0.25 * trac_per_car - spin, -spin


def test_full_traction_start_on_dry_rail_is_smooth_with_implicit_creep():
    sim, r, trac, split = _full_demand_start("dry", True)
    train = sim.train
    c = train.carriage
    assert sim.status[0] == rk.STATUS_OK and np.all(np.isfinite(r.data))
    assert split.achieved_n == pytest.approx(train.n_motor * train.traction.max_force_n)
    for i in range(train.n_carriages):
        for q in range(1, 5):
            fx = r.channel(f"wr_fx_{q}_n")[0, i]
            assert not np.any(_sign_flips(fx)), (i, q)  # never a sign change, let alone chatter
    # the train accelerates at (sum T - sum R) / sum m_eq (quasi-static after 1 s)
    v = r.channel("v_mps")[0].mean(axis=0)
    t = r.time_s
    k = len(t) // 2
    accel = (v[-1] - v[k]) / (t[-1] - t[k])
    resist = sum(_davis_n(c, v[k:].mean(), lead=(i == 0)) for i in range(train.n_carriages))
    expected = (trac.sum() - resist) / (train.n_carriages * _equivalent_mass(c))
    assert 0.9 < expected < 1.1
    assert abs(accel / expected - 1.0) < 0.01
    f_motor, f_trailer = _motor_wheelset_creep_force(train, trac.max(), expected)
    a_m, b_m, c11 = contact_constants(c, POLACH_DRY)
    k0 = 2 * polach_initial_slope_n(a_m, b_m, c11, POLACH_DRY)  # per wheelset, both wheels
    for i, kind in enumerate(train.layout):
        for q in range(1, 5):
            fx = r.channel(f"wr_fx_{q}_n")[0, i, -2000:].mean()
            s = r.channel(f"creepage_{q}")[0, i, -2000:].mean()
            if kind == "M":
                assert abs(fx / f_motor - 1.0) < 5e-3, (i, q, fx, f_motor)
                # micro-slip on dry rail: above the linear (Kalker-Polach initial slope) creepage,
                # but not by much (F/Q <= 0.19 of mu0 = 0.55)
                assert f_motor / k0 < s < 1.3 * f_motor / k0, (i, q, s, f_motor / k0)
            else:
                assert abs(fx / f_trailer - 1.0) < 0.03, (i, q, fx, f_trailer)
                assert s < 0.0


def test_explicit_creep_chatters_at_low_speed_which_is_why_the_kernel_is_implicit():
    """The same start with the plain explicit creep force.

    At low speed the creep law's slope by slip velocity is k0 / v. Explicit Euler on the slip
    velocity xi of a rolling wheelset, xi' = -(r^2 / I + 1 / m) (k0 / v) xi = -mu k0 / v xi, is
    stable only for h mu k0 / v < 2: below v* = h mu k0 / 2 (1.36 m/s with h = 0.1 ms) the force
    flips sign every substep, bounded by the adhesion limit. A trailer wheelset runs at s ~ 0,
    at the full slope k0, so its chatter must end at v* (motor wheelsets, at a finite creepage
    with a smaller slope, stop earlier). Above v* both treatments give the same force."""
    sim, r, _trac, _split = _full_demand_start("dry", False)
    _, r_imp, _, _ = _full_demand_start("dry", True)
    train = sim.train
    c = train.carriage
    a_m, b_m, c11 = contact_constants(c, POLACH_DRY)
    k0 = 2 * polach_initial_slope_n(a_m, b_m, c11, POLACH_DRY)
    mu = c.wheel_radius_m**2 / c.wheelset_spin_inertia_kgm2 + 1.0 / c.wheelset_mass_kg
    v_star = H * mu * k0 / 2.0
    assert 0.5 < v_star < 1.9  # reached within the 2 s run at about 1 m/s^2
    assert sim.status[0] == rk.STATUS_OK and np.all(np.isfinite(r.data))
    v = r.channel("v_mps")[0].mean(axis=0)
    for i, kind in enumerate(train.layout):
        for q in range(1, 5):
            fx = r.channel(f"wr_fx_{q}_n")[0, i]
            fz = r.channel(f"wr_fz_{q}_n")[0, i]
            assert _alternations(fx) > 1000, (i, q)  # + - + - chatter, thousands of substeps
            assert np.abs(fx).max() <= POLACH_DRY.mu0 * fz.max() * 1.001  # ... but bounded
            last_flip = np.nonzero(_sign_flips(fx))[0][-1]
            if kind == "T":
                assert abs(v[last_flip] / v_star - 1.0) < 0.03, (i, q, v[last_flip], v_star)
            else:
                assert 0.3 * v_star < v[last_flip] < v_star, (i, q, v[last_flip], v_star)
            # once stable, explicit and implicit agree
            f_imp = r_imp.channel(f"wr_fx_{q}_n")[0, i, -1]
            assert abs(fx[-1] - f_imp) < 1e-3 * abs(f_imp) + 1.0, (i, q, fx[-1], f_imp)


# --------------------------------------------------------------------------- wet rail


def test_wet_start_at_full_demand_creeps_far_more_than_dry_but_still_adheres():
    """Wet Polach set (kA 0.3, kS 0.1, mu0 0.3): at the metro's full demand the motor wheelsets
    run at several times the dry creepage. The demand per wheelset, F/Q <= 0.19 on the most
    unloaded (leading) axle, stays below the wet curve's peak (computed here, about 0.27 at
    this speed), so there is no macro-slip: the demanded force is transmitted."""
    sim_d, r_d, _, _ = _full_demand_start("dry", True)
    sim, r, trac, _ = _full_demand_start("wet", True)
    train = sim.train
    c = train.carriage
    assert sim.status[0] == rk.STATUS_OK and np.all(np.isfinite(r.data))
    v = r.channel("v_mps")[0].mean(axis=0)
    accel = (v[-1] - v[len(v) // 2]) / (r.time_s[-1] - r.time_s[len(v) // 2])
    f_motor, _ = _motor_wheelset_creep_force(train, trac.max(), accel)
    a_m, b_m, c11 = contact_constants(c, POLACH_WET)
    v_end = v[-1]
    ratios = []
    for i, kind in enumerate(train.layout):
        if kind != "M":
            continue
        for q in range(1, 5):
            fx = r.channel(f"wr_fx_{q}_n")[0, i]
            fz = r.channel(f"wr_fz_{q}_n")[0, i]
            s_wet = r.channel(f"creepage_{q}")[0, i, -1000:].mean()
            s_dry = r_d.channel(f"creepage_{q}")[0, i, -1000:].mean()
            ratios.append(s_wet / s_dry)
            assert s_wet > 4.0 * s_dry, (i, q, s_wet, s_dry)
            assert 0.003 < s_wet < 0.05  # still micro-slip, not a spinning wheel
            assert abs(fx[-1000:].mean() / f_motor - 1.0) < 0.01
            assert np.all(np.abs(fx) < POLACH_WET.mu0 * fz)
            # why it adheres: the wet curve's peak at this wheel load and speed exceeds the demand
            q_wheel = 0.5 * fz[-1000:].mean()
            s_grid = np.logspace(-4, 0, 300)
            peak = (
                max(polach_creep_force(s, s * v_end, q_wheel, a_m, b_m, c11, *POLACH_WET.kernel_args()) for s in s_grid)
                / q_wheel
            )
            assert 0.2 < peak < POLACH_WET.mu0
            assert f_motor / fz[-1000:].mean() < peak
    assert 4.0 < min(ratios) and max(ratios) < 12.0  # measured 4.6 - 7.7


def test_wet_start_beyond_adhesion_slips_and_the_creep_force_saturates_at_mu_q():
    """An over-powered train (200 kN per motor carriage, 50 kN per wheelset, above mu0 Q = 34 -
    44 kN on wet rail) without anti-slip control cannot be carried: the wheels spin up
    (macro-slip), the creep force is capped by the adhesion limit mu(w) Q with Polach's falling
    friction mu(w) = mu0 ((1 - A) exp(-B w) + A), w = |s| |v_wheelset|, and everything stays
    finite. (With the control on, tests/dynamics/test_slip_control.py.)"""
    base = TrainParams()
    train = replace(
        base,
        traction=TractionEnvelope(max_force_n=200e3, base_speed_mps=base.traction.base_speed_mps),
        slip_control=SlipControlParams.off(),
    )
    sim = _train(train, route=LEVEL_WET, rec=H)
    trac, fric, _ = sim.distribute(1e9)
    assert trac.max() == pytest.approx(200e3)
    r = sim.advance(trac, fric, 2.0 - H)
    pre = sim.state.copy()  # the state the last substep's creep force is evaluated from
    last = sim.advance(trac, fric, H)
    assert sim.status[0] == rk.STATUS_OK and np.all(np.isfinite(r.data)) and np.all(np.isfinite(last.data))
    c = train.carriage
    for i, kind in enumerate(train.layout):
        if kind != "M":
            continue
        for q in range(1, 5):
            fx = r.channel(f"wr_fx_{q}_n")[0, i]
            fz = r.channel(f"wr_fz_{q}_n")[0, i]
            assert np.all(np.abs(fx) <= POLACH_WET.mu0 * fz * (1 + 1e-9))  # mu(w) <= mu0
            s = last.channel(f"creepage_{q}")[0, i, 0]
            f = last.channel(f"wr_fx_{q}_n")[0, i, 0]
            load = last.channel(f"wr_fz_{q}_n")[0, i, 0]
            v_w = pre[rk.S_WHEELSET + 5 * (q - 1) + rk.W_VX, 0, i]
            spin = pre[rk.S_WHEELSET + 5 * (q - 1) + rk.W_SPIN, 0, i]
            assert s > 1.0  # gross slip: the wheel turns more than twice as fast as it rolls
            assert spin * c.wheel_radius_m > 5.0 * abs(v_w)
            mu_w = POLACH_WET.friction_coefficient(abs(s) * abs(v_w))
            assert 0.97 < f / (mu_w * load) <= 1.0 + 1e-9, (i, q, f / (mu_w * load))
            assert f < 0.25 * trac[0, i]  # less than the demand per wheelset
    # the train still moves forward, but at less than half the speed the demand would give
    v_end = r.channel("v_mps")[0, :, -1].mean()
    v_demand = trac.sum() / (train.n_carriages * _equivalent_mass(c)) * 2.0
    assert 0.0 < v_end < 0.5 * v_demand, (v_end, v_demand)


# --------------------------------------------------------------------------- couplers


def _quasi_static_coupler_forces(train: TrainParams, trac: np.ndarray, v: float) -> np.ndarray:
    """Couplers of a train moving as one body: all carriages share a = (sum T - sum R) / sum m_eq;
    the part behind coupler k (carriages k+1..N-1) gets +F_k from it, so
    F_k = sum_{i>k} (m_eq a - T_i + R_i) (tension positive). Friction brakes shared by mass do
    not change these forces (they decelerate every carriage alike)."""
    c = train.carriage
    n = train.n_carriages
    m_eq = _equivalent_mass(c)
    rr = np.array([_davis_n(c, v, lead=(i == 0)) for i in range(n)])
    t = np.array([trac[i] if train.layout[i] == "M" else 0.0 for i in range(n)])
    a = (t.sum() - rr.sum()) / (n * m_eq)
    return np.array([np.sum(m_eq * a - t[k + 1 :] + rr[k + 1 :]) for k in range(n - 1)])


@pytest.mark.parametrize("mode", ["dynamic brake", "traction"])
def test_couplers_behind_and_ahead_of_the_motor_cars_under_braking_and_traction(mode):
    """Sign convention: coupler force F > 0 is TENSION (the coupler pulls the carriages together:
    +F on the rear carriage, -F on the front one), F < 0 compression.

    TMMMMT, dynamic brake on the four motor carriages only (no friction brake): the unbraked rear
    trailer pushes on the last motor carriage, so the coupler behind it (coupler 4) is in
    COMPRESSION, while the unbraked front trailer is held back by the motors: coupler 0 in
    TENSION. Traction reverses both: coupler 4 pulls the rear trailer (tension), and the
    motors PUSH the front trailer, so the FRONT coupler is in compression under traction (the
    kernel docstring's "traction puts the couplers in tension" holds only behind the motors).
    Quantitatively the quasi-static forces F_k = sum_{i>k} (m_eq a - T_i + R_i) hold."""
    train = TrainParams()
    v0, demand = (10.0, -250e3) if mode == "dynamic brake" else (3.0, 1e9)
    sim = _train(train, rec=0.01, v0=v0)
    trac, fric, splits = sim.distribute(demand)
    assert np.all(fric == 0.0)  # dynamic brake only (or traction only)
    motors = [i for i, k in enumerate(train.layout) if k == "M"]
    assert np.all(trac[0, motors] != 0.0) and np.all(np.delete(trac[0], motors) == 0.0)
    r = sim.advance(trac, fric, 4.0)
    assert sim.status[0] == rk.STATUS_OK
    f = r.channel("coupler_rear_force_n")[0, :, -100:].mean(axis=1)  # last second
    f_front = r.channel("coupler_front_force_n")[0, :, -100:].mean(axis=1)
    assert np.allclose(f[:-1], f_front[1:], rtol=0, atol=1e-9)  # the same coupler seen from both sides
    v = r.channel("v_mps")[0, :, -100:].mean()
    pred = _quasi_static_coupler_forces(train, trac[0], v)
    behind_last_motor = motors[-1]  # coupler 4, between M and the rear T
    front = 0  # coupler 0, between the front T and the first M
    if mode == "dynamic brake":
        assert f[behind_last_motor] < -30e3  # compression
        assert f[front] > 30e3  # tension
        defl = r.channel("coupler_rear_deflection_m")[0, :, -1]
        assert defl[behind_last_motor] < -0.5 * train.coupler.slack_m and defl[front] > 0.5 * train.coupler.slack_m
    else:
        assert f[behind_last_motor] > 30e3  # tension
        assert f[front] < -30e3  # compression
    assert np.all(np.sign(pred[[front, behind_last_motor]]) == np.sign(f[[front, behind_last_motor]]))
    assert np.allclose(f[:-1], pred, rtol=0, atol=0.01 * np.abs(pred).max()), (f, pred)


# --------------------------------------------------------------------------- force distribution


def test_traction_is_split_equally_over_the_motor_cars_within_the_envelope():
    train = TrainParams()
    env = train.traction
    motors = [i for i, k in enumerate(train.layout) if k == "M"]
    n_m = len(motors)
    assert n_m == 4
    # within the envelope: exactly the demand, equally over the motor carriages, none on trailers
    s = distribute_train_force(train, 200e3, 5.0)
    assert s.achieved_n == pytest.approx(200e3, rel=1e-12)
    for i, f in enumerate(s.traction_n):
        assert f == pytest.approx(50e3 if i in motors else 0.0, abs=1e-9)
    assert sum(s.dynamic_brake_n) == 0.0 and sum(s.friction_brake_n) == 0.0
    # saturated below the base speed: constant force, the achieved force is reported
    for v in (0.0, 0.5 * env.base_speed_mps, env.base_speed_mps):
        s = distribute_train_force(train, 1e9, v)
        assert s.achieved_n == pytest.approx(n_m * env.max_force_n, rel=1e-12)
        assert s.traction_n[motors[0]] == pytest.approx(env.max_force_n, rel=1e-12)
    # above the base speed: constant power F v = F_max v_base per motor carriage
    for v in (1.2 * env.base_speed_mps, 2.0 * env.base_speed_mps, env.cutoff_speed_mps):
        s = distribute_train_force(train, 1e9, v)
        assert s.traction_n[motors[0]] * v == pytest.approx(env.max_force_n * env.base_speed_mps, rel=1e-12)
        assert s.achieved_n == pytest.approx(n_m * env.max_force_n * env.base_speed_mps / v, rel=1e-12)
    assert distribute_train_force(train, 1e9, 1.01 * env.cutoff_speed_mps).achieved_n == 0.0
    # a demand below the constant-power envelope is still met exactly
    v = 2.0 * env.base_speed_mps
    s = distribute_train_force(train, 100e3, v)
    assert s.achieved_n == pytest.approx(100e3) and s.traction_n[motors[-1]] == pytest.approx(25e3)
    # a different motor layout: the same total over 2 motors
    two = TrainParams.with_motors(6, (1, 4))
    s = distribute_train_force(two, 100e3, 5.0)
    assert s.traction_n == (0.0, 50e3, 0.0, 0.0, 50e3, 0.0)


def test_braking_takes_the_dynamic_brake_first_then_friction_by_mass_capped():
    train = TrainParams()
    dyn = train.dynamic_brake
    n, n_m = train.n_carriages, train.n_motor
    motors = [i for i, k in enumerate(train.layout) if k == "M"]
    v = 8.0  # within the constant-force range, above the fade
    assert dyn.fade_speed_mps < v <= dyn.base_speed_mps
    # small demand: all on the dynamic brake, motor carriages only
    s = distribute_train_force(train, -200e3, v)
    assert s.achieved_n == pytest.approx(-200e3)
    assert all(f == pytest.approx(50e3 if i in motors else 0.0) for i, f in enumerate(s.dynamic_brake_n))
    assert sum(s.friction_brake_n) == 0.0 and sum(s.traction_n) == 0.0
    # beyond the dynamic capacity: the rest on the friction brakes of every carriage, by mass
    demand = 500e3
    s = distribute_train_force(train, -demand, v)
    dyn_total = n_m * dyn.max_force_n
    assert sum(s.dynamic_brake_n) == pytest.approx(dyn_total)
    per_mass = (demand - dyn_total) / train.mass_kg  # identical carriages: equal shares
    assert all(f == pytest.approx(per_mass * train.carriage.mass_kg) for f in s.friction_brake_n)
    assert s.achieved_n == pytest.approx(-demand)
    # saturated: each friction brake at its load-weighed cap, the achieved force reported
    cap = train.friction_brake_max_decel_mps2 * train.carriage.mass_kg
    s = distribute_train_force(train, -1e7, v)
    assert all(f == pytest.approx(cap) for f in s.friction_brake_n)
    assert s.achieved_n == pytest.approx(-(dyn_total + n * cap))
    # low speed: the dynamic brake fades linearly, friction takes over the same demand
    v_low = 0.5 * dyn.fade_speed_mps
    s = distribute_train_force(train, -demand, v_low)
    assert s.dynamic_brake_n[motors[0]] == pytest.approx(0.5 * dyn.max_force_n)
    assert s.achieved_n == pytest.approx(-demand)
    assert sum(s.friction_brake_n) == pytest.approx(demand - 0.5 * dyn_total)
    # at standstill no dynamic brake at all
    assert sum(distribute_train_force(train, -100e3, 0.0).dynamic_brake_n) == 0.0
    # a trailer-only train brakes on friction alone
    s = distribute_train_force(TrainParams(layout="TT"), -60e3, v)
    assert s.dynamic_brake_n == (0.0, 0.0) and s.friction_brake_n == (30e3, 30e3)
    with pytest.raises(ValueError, match="not finite"):
        distribute_train_force(train, math.nan, v)


def test_platoon_distribute_splits_every_train_at_its_own_speed():
    sim = TrainPlatoonDynamics(TrainParams(), n_trains=2, routes=LEVEL, dt_s=H, record_interval_s=0.01)
    sim.reset(x_m=sim.default_positions()[None, :], v_mps=np.repeat([5.0, 20.0], 6)[None, :])
    trac, fric, splits = sim.distribute([[1e9, -300e3]])
    env = sim.train.traction
    assert trac[0, 1] == pytest.approx(env.max_force_n)  # train 0 at 5 m/s: constant force
    assert np.all(trac[0, 6:][[1, 2, 3, 4]] < 0.0)  # train 1 brakes dynamically ...
    dyn = sim.train.dynamic_brake.force_n(20.0)
    assert trac[0, 7] == pytest.approx(-dyn)  # ... at its constant-power limit at 20 m/s
    assert fric[0, 6] == pytest.approx((300e3 - 4 * dyn) / 6)  # the rest on friction
    assert np.all(fric[0, :6] == 0.0) and np.all(trac[0, [0, 5, 6, 11]] == 0.0)
    assert splits[0][1].achieved_n == pytest.approx(-300e3)


def test_reset_settles_carriages_on_the_irregular_track():
    """At rest on the German-low irregularity, the wheel loads stay within 1 % of the static load
    (placed at level-track heights, an 80 MN/m contact turned the first millimetre into a 300 kN
    spike and lifted wheels off the rail)."""
    from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
    from platoon_env.route import default_metro_line

    sim = TrainPlatoonDynamics(n_trains=2, routes=default_metro_line(), irregularity_seeds=7)
    sim.reset()
    assert np.ptp(sim.state[rk.S_WHEELSET + rk.W_Z]) > 1e-3  # the wheelsets do sit on a rough track
    zero = np.zeros((1, sim.n_carriages))
    rec = sim.advance(zero, zero, 0.2)
    fz = np.stack([rec.channel(f"wr_fz_{j}_n")[0] for j in range(1, 5)])
    static = sim.train.carriage.static_wheelset_load_n
    assert np.abs(fz / static - 1.0).max() < 0.01


def test_integrate_substeps_in_short_calls_equals_one_advance_bit_for_bit():
    # what a train split across MPI ranks relies on: many short calls (record phase carried
    # over between them) give the records and state of one call per control period
    one, many = TrainPlatoonDynamics(n_trains=2), TrainPlatoonDynamics(n_trains=2)
    for sim in (one, many):
        sim.reset(v_mps=6.0)
    trac = np.tile([0.0, 2e4, 2e4, 2e4, 2e4, 0.0], 2)[None, :]  # T-M-M-M-M-T
    fric = np.zeros((1, 12))
    ref = [one.advance(trac, fric, 0.01) for _ in range(3)]
    parts = [many.integrate_substeps(trac, fric, k) for k in [7] * 42 + [6]]  # 300 substeps
    assert np.array_equal(
        np.concatenate([r.data for r in ref], axis=2), np.concatenate([p.data for p in parts], axis=2)
    )
    assert np.array_equal(np.concatenate([r.time_s for r in ref]), np.concatenate([p.time_s for p in parts]))
    assert np.array_equal(one.state, many.state) and many.time_s == pytest.approx(0.03)
