"""The compiled train kernel against the plain NumPy reference (exact elementary functions)."""

import numpy as np
import pytest

from platoon_env.dynamics import rail_kernel as rk
from platoon_env.dynamics.polach import polach_creep_force
from platoon_env.dynamics.rail_params import TrainParams
from platoon_env.dynamics.rail_reference import reference_advance_trains

N_PLAT, N_CAR, N_PER = 2, 6, 3  # 2 platoons of 2 trains x 3 carriages (T M T)
DT = 1e-4

# What the kernel must get right where the two once differed (assertion messages below).
SLIP_VELOCITY_BUG = (
    "Polach's friction decay mu(w) must see the true slip velocity w = |Omega r - v| = |s| v_ref, "
    "v_ref = max(|v|, v_floor): the kernel must call `_polach_wheelsets(creep, v_ref, fn, P, j)`; with "
    "`vxw` instead of `v_ref`, w = |s| |v| is too small below v_floor (and 0 at standstill)."
)
BRAKE_REVERSAL_BUG = (
    "rail_kernel.advance_train_platoons, implicit creep: when the spin reverses within a substep and "
    "the friction brake cannot hold the wheel (|need| > tb, locked solution rejected), the rolling "
    "solution keeps the brake torque direction * tb of the START spin, so the brake pushes the wheel "
    "the way it ends up turning (it feeds the reversal instead of opposing it). Fix: in the `if "
    "spin_new * direction < 0.0 or ...` block add `else:` to `if abs(need) <= tb:` that redoes the "
    "rolling solution with t_applied = tb if need > 0.0 else -tb (the sign of the end spin)."
)


def _scenario(min_speed=0.0):
    """2 platoons x 2 TMT trains, initial speeds floored at ``min_speed``.

    Platoon 0 (dry rail, track 0: irregularity, rising grade, curves of 250 m / -800 m / straight):
    train 0 cruises at 15 m/s with some traction, train 1 starts from standstill at full traction.
    Platoon 1 (wet rail, track 1: irregularity, falling grade, straight then curves of 300 m and
    45 m, clamped to Roeckl's 50 m): train 0 creeps at 5 cm/s, at the creep speed floor, and
    brakes (the wheels of its first two carriages lock and slide below the floor, the third
    rolls on slowly), train 1 brakes from 12 m/s with the dynamic brake on its motor carriage and
    the friction brake on its trailers.
    """
    train = TrainParams(layout="TMT")
    c = train.carriage
    speeds = np.maximum(np.array([[15.0] * 3 + [0.0] * 3, [0.05] * 3 + [12.0] * 3]), min_speed)
    x = np.empty(N_CAR)
    pos = 40.0
    for i in reversed(range(N_CAR)):
        x[i] = pos + 2e-4 * i  # couplers start inside their slack, at different offsets
        pos += c.length_m + (30.0 if i % N_PER == 0 else 0.0)
    state = np.zeros((rk.N_STATE, N_PLAT, N_CAR))
    params = np.zeros((rk.N_PARAM, N_PLAT, N_CAR))
    coupled = np.zeros((N_PLAT, N_CAR), dtype=np.bool_)
    for b in range(N_PLAT):
        for i in range(N_CAR):
            k = i % N_PER
            coupled[b, i] = k < N_PER - 1
            params[:, b, i] = rk.rail_param_vector(
                c, train.layout[k] == "M", k == 0, train, rail="wet" if b == 1 else None
            )
            state[:, b, i] = rk.carriage_rest_state(c, x_m=x[i], v_mps=speeds[b, i])
    n = 3001
    xs = np.arange(n) * 0.1
    track = np.zeros((2, n, rk.N_TABLE))
    track[0, :, rk.T_Z] = 0.0015 * np.sin(2 * np.pi * xs / 3.7) + 0.0008 * np.sin(2 * np.pi * xs / 0.9 + 1.0)
    track[1, :, rk.T_Z] = 0.001 * np.sin(2 * np.pi * xs / 2.3 + 0.4)
    track[0, :, rk.T_SIN] = 0.01 + 0.01 * np.sin(xs / 20.0)
    track[1, :, rk.T_SIN] = -0.02 + 0.005 * np.cos(xs / 7.0)
    band = (xs // 0.5) % 3
    track[0, :, rk.T_CURV] = np.where(band == 0, 1 / 250.0, np.where(band == 1, -1 / 800.0, 0.0))
    track[1, :, rk.T_CURV] = np.where(xs < 100.0, 0.0, np.where(band == 2, 1 / 45.0, 1 / 300.0))
    for r in range(2):
        track[r, :, rk.T_COS] = np.sqrt(1.0 - track[r, :, rk.T_SIN] ** 2)
        track[r, :, rk.T_SLOPE] = np.gradient(track[r, :, rk.T_Z], 0.1)
    dx = np.array([0.1, 0.1])
    track_index = np.array([0, 1])
    # traction on trailers (5 kN on [0, 2]) must be ignored by the motor flag
    traction = np.array([[0.0, 30e3, 5e3, 0.0, 86.3e3, 0.0], [0.0, 0.0, 0.0, 0.0, -60e3, 0.0]])
    brake = np.array([[0.0] * 6, [250e3, 60e3, 20e3, 20e3, 0.0, 20e3]])
    return state, params, track, dx, track_index, coupled, traction, brake


def _run_both(min_speed=0.0, implicit=True, n=1000, beyond_adhesion=False):
    state, params, track, dx, ti, cpl, trac, brake = _scenario(min_speed)
    if beyond_adhesion:
        # demands the rail cannot take: 400 kN traction on the cruising train's motor carriage
        # (dry adhesion about 0.45 x 523 kN) and 300 kN friction brake on every carriage of the
        # wet train braking from 12 m/s (about 0.25 x 523 kN)
        trac[0, 1] = 400e3
        brake[1, 3:] = 300e3
    s_kernel, s_ref = state.copy(), state.copy()
    recs = np.zeros((N_PLAT, N_CAR, n, rk.N_REC))
    status = np.zeros(N_PLAT, dtype=np.int64)
    written = rk.advance_train_platoons(
        s_kernel, params, track, dx, ti, cpl, trac, brake, n, DT, 1, 0, 1 if implicit else 0, recs, status
    )
    recs_ref = reference_advance_trains(
        s_ref, params, track, dx, ti, cpl, trac, brake, n, DT, 1, implicit_creep=implicit
    )
    assert written == n
    assert np.all(status == rk.STATUS_OK)
    return s_kernel, s_ref, recs, recs_ref


def _errors(s_kernel, s_ref, recs, recs_ref):
    """(max state error, its name, max record error, its name).

    States relative to max(|ref|, 1e-3) (1 mm, 1 mm/s, 1 mrad, 1 mrad/s). Records relative to each
    channel's peak over the run, per carriage but at least a tenth of the channel's peak over all
    carriages: a coupler that carries 100 N between two carriages at rest sits at the rounding
    floor of 100 m positions (1e-14 m) times a 10 MN/m gear.
    """
    rel_state = np.abs(s_kernel - s_ref) / np.maximum(np.abs(s_ref), 1e-3)
    i_s = np.unravel_index(rel_state.argmax(), rel_state.shape)
    peak = np.abs(recs_ref).max(axis=2, keepdims=True)
    peak = np.maximum(np.maximum(peak, 0.1 * peak.max(axis=(0, 1), keepdims=True)), 1e-6)
    rel_rec = np.abs(recs - recs_ref) / peak
    i_r = np.unravel_index(rel_rec.argmax(), rel_rec.shape)
    return (
        rel_state.max(),
        f"{rk.STATE_NAMES[i_s[0]]} of carriage {i_s[1:]}",
        rel_rec.max(),
        f"{rk.RECORD_NAMES[i_r[3]]} of carriage {i_r[:2]} at record {i_r[2]}",
    )


def _wheelset_rows(field):
    return [rk.S_WHEELSET + 5 * q + field for q in range(4)]


def test_kernel_matches_reference_over_1000_substeps():
    """Everything, including a start from standstill and locked wheels below v_floor."""
    s_kernel, s_ref, recs, recs_ref = _run_both()
    # the scenario really exercised what it claims
    assert s_ref[rk.S_VXC, 0, 3:].mean() > 0.02  # the standstill train moves off
    # the creeping train: wheels locked by the brake (spin exactly 0), sliding below v_floor
    assert np.all(s_ref[_wheelset_rows(rk.W_SPIN), 1, :2] == 0.0) and np.all(s_ref[rk.S_VXC, 1, :2] > 0.0)
    assert recs_ref[1, 0, :, rk.R_S1 : rk.R_S1 + 4].min() < -0.3  # s = -v / v_floor
    assert recs_ref[..., rk.R_FZ1 : rk.R_FZ1 + 4].min() == 0.0  # a wheel off the rail for a while
    # couplers: the starting motor carriage pushes the one ahead and pulls the one behind; in the
    # braking train the lightly braked rear trailer pushes the motor carriage
    assert recs_ref[0, 3, :, rk.R_CPL_F_REAR].min() < -1e3 and recs_ref[0, 4, :, rk.R_CPL_F_REAR].max() > 1e3
    assert recs_ref[1, 4, :, rk.R_CPL_F_REAR].min() < -1e3
    assert np.all(recs_ref[:, [0, 2, 3, 5], :, rk.R_TRACTION] == 0.0)  # trailers ignore traction
    e_state, n_state, e_rec, n_rec = _errors(s_kernel, s_ref, recs, recs_ref)
    assert e_state < 1e-9 and e_rec < 1e-9, (
        f"kernel != reference: state {e_state:.3g} ({n_state}), records {e_rec:.3g} ({n_rec}). "
        f"If this is a low-speed wheelset (|v| < 5 cm/s): {SLIP_VELOCITY_BUG}"
    )


def test_kernel_matches_reference_above_the_creep_speed_floor():
    """Same scenario with every speed >= 1 m/s (traction, braking, locking and sliding wheels):
    it does not depend on the slip-velocity argument of Polach, so it guards the rest of the kernel."""
    s_kernel, s_ref, recs, recs_ref = _run_both(min_speed=1.0)
    assert np.abs(s_ref[_wheelset_rows(rk.W_VX)]).min() > 0.2
    assert np.all(s_ref[_wheelset_rows(rk.W_SPIN), 1, 0] == 0.0)  # locked at speed, sliding
    assert recs_ref[1, 0, :, rk.R_S1 : rk.R_S1 + 4].min() == -1.0
    e_state, n_state, e_rec, n_rec = _errors(s_kernel, s_ref, recs, recs_ref)
    assert e_state < 1e-9, f"state error {e_state:.3g} in {n_state}"
    assert e_rec < 1e-9, f"record error {e_rec:.3g} in {n_rec}"


def test_kernel_matches_reference_with_the_slip_control_acting():
    """Demands beyond adhesion: wheel-slide protection dumps the brakes of the wet train and
    anti-slip control the motor torque of the dry one, within the first 600 substeps."""
    s_kernel, s_ref, recs, recs_ref = _run_both(n=600, beyond_adhesion=True)
    factors = recs_ref[..., rk.R_SC1 : rk.R_SC1 + 4]
    assert factors[0, 1].min() < 0.9  # anti-slip on the motor carriage
    assert factors[1, 3:].min() < 0.9  # wheel-slide protection on the braking train
    assert np.all(factors[0, 3:] == 1.0)  # the standstill start within adhesion is untouched
    e_state, n_state, e_rec, n_rec = _errors(s_kernel, s_ref, recs, recs_ref)
    assert e_state < 1e-9, f"state error {e_state:.3g} in {n_state}"
    assert e_rec < 1e-9, f"record error {e_rec:.3g} in {n_rec}"


def test_explicit_creep_matches_the_reference():
    """``implicit_creep = 0``: explicit Polach force and the Coulomb brake on the free spin (speeds
    >= 3 m/s, where the explicit creep mode h (r^2/I + 1/m) dF/dxi ~ 2.3 / v stays below 2)."""
    s_kernel, s_ref, recs, recs_ref = _run_both(min_speed=3.0, implicit=False)
    assert np.any(s_ref[_wheelset_rows(rk.W_SPIN), 1, 0] == 0.0)  # the Coulomb brake locks a wheelset
    e_state, n_state, e_rec, n_rec = _errors(s_kernel, s_ref, recs, recs_ref)
    assert e_state < 1e-9, f"state error {e_state:.3g} in {n_state}"
    assert e_rec < 1e-9, f"record error {e_rec:.3g} in {n_rec}"


def test_polach_friction_sees_the_true_slip_velocity_below_the_speed_floor():
    """A locked wheelset sliding at 2 cm/s (< v_floor = 5 cm/s), explicit creep, one substep: the
    recorded creep force is Polach's at creepage -v/v_floor AND slip velocity |Omega r - v| = v."""
    train = TrainParams(layout="T")
    c = train.carriage
    params = rk.rail_param_vector(c, False, True, train)[:, None, None].copy()
    state = rk.carriage_rest_state(c, x_m=50.0, v_mps=0.02)[:, None, None].copy()
    state[_wheelset_rows(rk.W_SPIN)] = 0.0
    track = np.zeros((1, 1001, rk.N_TABLE))
    track[..., rk.T_COS] = 1.0
    recs = np.zeros((1, 1, 1, rk.N_REC))
    status = np.zeros(1, dtype=np.int64)
    rk.advance_train_platoons(
        state,
        params,
        track,
        np.array([0.1]),
        np.array([0]),
        np.zeros((1, 1), np.bool_),
        np.zeros((1, 1)),
        np.array([[1e6]]),
        1,
        DT,
        1,
        0,
        0,
        recs,
        status,
    )
    R = recs[0, 0, 0]
    p = params[:, 0, 0]
    creep = -0.02 / rk.CREEP_SPEED_FLOOR_MPS
    assert R[rk.R_S1] == pytest.approx(creep, rel=1e-12)
    expected = [
        2.0
        * polach_creep_force(
            creep,
            0.02,
            0.5 * R[rk.R_FZ1 + q],
            p[rk.P_CP_A],
            p[rk.P_CP_B],
            p[rk.P_C11],
            p[rk.P_K_A],
            p[rk.P_K_S],
            p[rk.P_MU0],
            p[rk.P_A_RATIO],
            p[rk.P_B_SM],
            p[rk.P_SHEAR],
        )
        for q in range(4)
    ]
    np.testing.assert_allclose(R[rk.R_FX1 : rk.R_FX1 + 4], expected, rtol=1e-12, err_msg=SLIP_VELOCITY_BUG)


@pytest.mark.parametrize("case", ["held", "reversing"])
def test_friction_brake_is_coulomb_at_a_spin_reversal(case):
    """A motor carriage over 5 substeps, wheels near zero spin, traction against the friction brake:

    - held (at standstill, so below v_floor): wheelsets 1 mm ahead of their axleboxes (the primary
      pulls them back), 100 kN traction against 80 kN friction brake: the brake (with the creep
      force) can hold them, so they stay locked;
    - reversing (sliding at 0.5 m/s on wet rail, above v_floor): wheels turning forward at
      2 mrad/s, a 200 kN dynamic brake overpowering the sliding friction and a 19 kN friction
      brake: the spin reverses, and the brake must then act against the NEW spin.
    """
    train = TrainParams(layout="M")
    c = train.carriage
    params = rk.rail_param_vector(c, True, True, train, rail="dry" if case == "held" else "wet")[:, None, None].copy()
    if case == "held":
        state = rk.carriage_rest_state(c, x_m=50.0, v_mps=0.0)[:, None, None].copy()
        state[_wheelset_rows(rk.W_X)] += 1e-3
        trac, brake = 100e3, 80e3
        bug = SLIP_VELOCITY_BUG
    else:
        state = rk.carriage_rest_state(c, x_m=50.0, v_mps=0.5)[:, None, None].copy()
        state[_wheelset_rows(rk.W_SPIN)] = 0.002
        trac, brake = -200e3, 19e3
        bug = BRAKE_REVERSAL_BUG
    track = np.zeros((1, 1001, rk.N_TABLE))
    track[..., rk.T_COS] = 1.0
    args = (
        params,
        track,
        np.array([0.1]),
        np.array([0]),
        np.zeros((1, 1), np.bool_),
        np.array([[trac]]),
        np.array([[brake]]),
        5,
        DT,
    )
    s_kernel, s_ref = state.copy(), state.copy()
    recs = np.zeros((1, 1, 5, rk.N_REC))
    rk.advance_train_platoons(s_kernel, *args, 1, 0, 1, recs, np.zeros(1, dtype=np.int64))
    recs_ref = reference_advance_trains(s_ref, *args, 1)
    spin = s_ref[_wheelset_rows(rk.W_SPIN), 0, 0]
    if case == "held":
        assert np.all(spin == 0.0)
    else:
        assert np.all(spin < 0.0) and np.all(recs_ref[0, 0, :, rk.R_BRAKE] == -brake)  # against the new spin
    scale = np.maximum(np.abs(s_ref), 1e-3)
    assert np.all(np.abs(s_kernel - s_ref) < 1e-9 * scale), (
        f"{case}: kernel spin {s_kernel[_wheelset_rows(rk.W_SPIN), 0, 0]}, brake record "
        f"{recs[0, 0, :, rk.R_BRAKE]} N; reference spin {spin}, brake record {recs_ref[0, 0, :, rk.R_BRAKE]} N. "
        f"{bug}"
    )
    np.testing.assert_allclose(recs, recs_ref, rtol=1e-9, atol=1e-9 * np.abs(recs_ref).max(), err_msg=bug)


def test_record_phase_spans_calls():
    """Records every 7 substeps land at the same instants, bit for bit, whether the run is split or not."""
    state, params, track, dx, ti, cpl, trac, brake = _scenario()
    s_one, s_split = state.copy(), state.copy()
    status = np.zeros(N_PLAT, dtype=np.int64)
    r_one = np.zeros((N_PLAT, N_CAR, 10, rk.N_REC))
    assert (
        rk.advance_train_platoons(s_one, params, track, dx, ti, cpl, trac, brake, 70, DT, 7, 0, 1, r_one, status) == 10
    )
    r_a = np.zeros((N_PLAT, N_CAR, 10, rk.N_REC))
    r_b = np.zeros((N_PLAT, N_CAR, 10, rk.N_REC))
    na = rk.advance_train_platoons(s_split, params, track, dx, ti, cpl, trac, brake, 30, DT, 7, 0, 1, r_a, status)
    nb = rk.advance_train_platoons(s_split, params, track, dx, ti, cpl, trac, brake, 40, DT, 7, 30 % 7, 1, r_b, status)
    assert (na, nb) == (4, 6)
    assert np.all(status == rk.STATUS_OK)
    np.testing.assert_array_equal(np.concatenate([r_a[:, :, :na], r_b[:, :, :nb]], axis=2), r_one)
    np.testing.assert_array_equal(s_split, s_one)


@pytest.mark.parametrize("which, bad", [("traction", np.nan), ("brake", np.inf)])
def test_non_finite_input_flags_the_platoon_and_freezes_it_only(which, bad):
    state, params, track, dx, ti, cpl, trac, brake = _scenario()
    s_clean, s_bad = state.copy(), state.copy()
    status_clean = np.zeros(N_PLAT, dtype=np.int64)
    status = np.zeros(N_PLAT, dtype=np.int64)
    r_clean = np.zeros((N_PLAT, N_CAR, 10, rk.N_REC))
    recs = np.zeros((N_PLAT, N_CAR, 10, rk.N_REC))
    rk.advance_train_platoons(
        s_clean, params, track, dx, ti, cpl, trac, brake, 100, DT, 10, 0, 1, r_clean, status_clean
    )
    (trac if which == "traction" else brake)[1, 2] = bad
    rk.advance_train_platoons(s_bad, params, track, dx, ti, cpl, trac, brake, 100, DT, 10, 0, 1, recs, status)
    assert status[1] == rk.STATUS_INPUT and status[0] == rk.STATUS_OK
    np.testing.assert_array_equal(s_bad[:, 1], state[:, 1])  # frozen where it was
    np.testing.assert_array_equal(s_bad[:, 0], s_clean[:, 0])  # the other platoon is untouched by it
    np.testing.assert_array_equal(recs[0], r_clean[0])
    assert np.all(np.isfinite(s_bad)) and np.all(np.isfinite(recs))
