"""Plain NumPy reference of the train right-hand side and integrator (tests and benchmarks only).

It evaluates the same model as :func:`platoon_env.dynamics.rail_kernel.advance_train_platoons`,
written independently in vectorised NumPy over all carriages (arrays of shape ``(m,)``) and
wheelsets (``(4, m)``), with NumPy's exact elementary functions (``np.sin``/``np.cos`` of the
pitch angles, ``np.exp``/``np.arctan`` in Polach) in place of the kernel's polynomials. The force
elements are written again from their documented formulas, not imported from the kernel:

- Polach's creep force and its slope dF/ds from the docstrings of :mod:`.polach`, with the
  friction decay ``mu(w)`` evaluated at the TRUE slip velocity ``w = |Omega r - v|`` (below the
  creep speed floor this is ``|s| v_floor``, not ``|s| |v|``);
- the polymer draft gear from the docstring of :mod:`.coupler`;
- Davis (signed, ramped over the static band) and Roeckl from the docstrings of
  :mod:`.rail_resistance` (weight with the model's gravity ``P_G``).

Same stage semantics as the kernel: every force from the state at the start of the substep,
then semi-implicit Euler (velocities first, positions with the new velocities). The creep is
linearly implicit (backward Euler on the slip velocity xi = Omega r - v, linearised with
k = dF/dxi), solved in closed form rather than through the kernel's increments:

- locked wheel (Omega_new = 0): ``F_lock = (F - k (Omega r + h a_x)) / (1 + h k / m)``, held by
  the brake torque ``T_lock = T_motor - r F_lock + I Omega / h``;
- the friction brake is Coulomb in the backward-Euler sense: ``T = T_lock`` (wheel locked) if
  ``|T_lock| <= T_brake``, else ``T = T_brake sgn(T_lock)``, against the spin at the END of the
  substep (the end spin falls linearly with T and vanishes at T_lock), with the rolling solution
  ``F = (F + k h (r (T_motor - T) / I - a_x)) / (1 + h k (r^2/I + 1/m))``.

This is the kernel's rolling/locked branch logic, except where the spin reverses through zero
and the brake cannot hold the wheel: there the brake acts against the new spin (see
``tests/dynamics/test_rail_kernel_vs_reference.py``). ``implicit_creep=False`` gives the explicit
creep force with the Coulomb brake on the free spin. The tests require kernel and reference to
agree within 1e-9 relative over 1,000 substeps; the benchmark reports the speed ratio. No health
checks, no record phase. It is deliberately simple and slow.
"""

from __future__ import annotations

import numpy as np

from . import rail_kernel as rk

KMH_PER_MPS = 3.6


def _track(track, track_dx, idx, x):
    """Linear interpolation in the track tables ``track[idx]`` at x (clamped); x and idx same shape."""
    n = track.shape[1]
    inv_dx = 1.0 / track_dx[idx]  # as the kernel: x * (1/dx), so that both pick the same node at a node
    s = np.clip(x * inv_dx, 0.0, n - 1.0)
    j = np.minimum(s.astype(np.int64), n - 2)
    f = s - j
    lo = track[idx, j]
    hi = track[idx, j + 1]
    z = lo[..., rk.T_Z] + f * (hi[..., rk.T_Z] - lo[..., rk.T_Z])
    slope = (hi[..., rk.T_Z] - lo[..., rk.T_Z]) * inv_dx
    sg = lo[..., rk.T_SIN] + f * (hi[..., rk.T_SIN] - lo[..., rk.T_SIN])
    cg = lo[..., rk.T_COS] + f * (hi[..., rk.T_COS] - lo[..., rk.T_COS])
    return z, slope, sg, cg, lo[..., rk.T_CURV]  # curvature: piecewise constant (left node)


def _polach(s, v_ref, q, P):
    """Polach force F and dF/ds of ONE wheel at creepage s referred to the speed v_ref, load q.

    The slip velocity is w = |s| v_ref = |Omega r - v| (v_ref = max(|v|, v_floor)).

    mu(w) = mu0((1 - A) exp(-B |w|) + A), eps = G pi a b c11 |s| / (4 Q mu),
    F = (2 Q mu / pi)(kA eps / (1 + (kA eps)^2) + atan(kS eps)) sgn(s); the slope differentiates
    through mu as well (w = |s| V_ref at fixed V_ref). Zero for Q <= 0.
    """
    a, b, c11 = P[rk.P_CP_A], P[rk.P_CP_B], P[rk.P_C11]
    ka, ks, mu0, big_a, big_b, g_mod = (
        P[rk.P_K_A],
        P[rk.P_K_S],
        P[rk.P_MU0],
        P[rk.P_A_RATIO],
        P[rk.P_B_SM],
        P[rk.P_SHEAR],
    )
    contact = q > 0.0
    qq = np.where(contact, q, 1.0)
    u = np.abs(s)
    e = np.exp(-big_b * u * v_ref)
    mu = mu0 * ((1.0 - big_a) * e + big_a)
    dmu = -mu0 * (1.0 - big_a) * big_b * v_ref * e
    c = g_mod * np.pi * a * b * c11 / (4.0 * qq)
    eps = c * u / mu
    deps = c / mu - c * u * dmu / mu**2
    br = ka * eps / (1.0 + (ka * eps) ** 2) + np.arctan(ks * eps)
    dbr = ka * (1.0 - (ka * eps) ** 2) / (1.0 + (ka * eps) ** 2) ** 2 + ks / (1.0 + (ks * eps) ** 2)
    force = np.sign(s) * 2.0 * qq * mu * br / np.pi
    slope = 2.0 * qq / np.pi * (dmu * br + mu * dbr * deps)
    return np.where(contact, force, 0.0), np.where(contact, slope, 0.0)


def _draft_gear(x, v, P):
    """Draft-gear force (positive in tension) at extension x and rate v, from :mod:`.coupler`'s law."""
    half = 0.5 * P[rk.P_CG_SLACK]
    sgn = np.sign(x)
    d = np.maximum(np.abs(x) - half, 0.0)  # |x_e|
    x_t = P[rk.P_CG_TRAVEL] - half
    g = np.minimum(d, x_t)
    f_l = P[rk.P_CG_K0] * g + P[rk.P_CG_K3] * g**3
    z = sgn * v / P[rk.P_CG_VT]
    zc = np.clip(z, -1.0, 1.0)
    w = 0.5 + zc * (3.0 - zc**2) / 4.0
    eta = P[rk.P_CG_ETA]
    elastic = sgn * ((eta + (1.0 - eta) * w) * f_l + P[rk.P_CG_KLOCK] * np.maximum(d - x_t, 0.0))
    damping = P[rk.P_CG_C] * v * np.minimum(d / P[rk.P_CG_ENGAGE], 1.0)
    return np.where(d > 0.0, elastic + damping, 0.0)


def _roeckl_n_per_kn(curv):
    """Roeckl: 650/(R - 55) N/kN for R >= 300 m, 500/(R - 30) below, R clamped to >= 50 m; 0 on straight track."""
    k = np.abs(curv)
    r = np.maximum(1.0 / np.where(k > 0.0, k, 1.0), 50.0)
    spec = np.where(r >= 300.0, 650.0 / (r - 55.0), 500.0 / (r - 30.0))
    return np.where(k > 0.0, spec, 0.0)


def reference_advance_trains(
    state,
    params,
    track,
    track_dx,
    track_index,
    coupled,
    traction_force_n,
    brake_force_n,
    n_substeps,
    dt,
    record_every=1,
    implicit_creep=True,
):
    """Advance ``state`` (N_STATE, B, N) in place; returns records (B, N, n_substeps // record_every, N_REC).

    Same arguments and meaning as the compiled kernel (without health checks and record phase;
    inputs are assumed finite).
    """
    n_state, n_plat, n_car = state.shape
    m = n_plat * n_car
    S = state.reshape(n_state, m)
    if not np.shares_memory(S, state):
        raise ValueError("state must be contiguous (it is advanced in place)")
    P = params.reshape(params.shape[0], m)
    plat = np.repeat(np.arange(n_plat), n_car)
    pos = np.tile(np.arange(n_car), n_plat)
    idx_c = np.asarray(track_index)[plat]
    idx_w = np.broadcast_to(idx_c, (4, m))
    cpl = np.asarray(coupled, dtype=bool).reshape(m) & (pos + 1 < n_car)
    front = np.nonzero(cpl)[0]  # front carriage of every coupled pair; the rear one is front + 1
    rear = front + 1
    h = dt

    r_w, i_w, m_w, g = P[rk.P_R_W], P[rk.P_I_W], P[rk.P_M_W], P[rk.P_G]
    m_c, m_b = P[rk.P_M_C], P[rk.P_M_B]
    traction = np.asarray(traction_force_n, dtype=float).reshape(m) * P[rk.P_MOTOR]
    t_m_demand = 0.25 * traction * r_w  # motor torque per wheelset
    t_b_demand = 0.25 * np.maximum(np.asarray(brake_force_n, dtype=float).reshape(m), 0.0) * r_w  # brake capacity
    # slip control (see .slip_control): the net demand's direction picks anti-slip (+1) or
    # wheel-slide protection (-1); a controller switched off sees no direction (0)
    net = t_m_demand - t_b_demand
    sc_dir = np.where(net > 0.0, P[rk.P_SC_TRACTION_ON], np.where(net < 0.0, -P[rk.P_SC_BRAKES_ON], 0.0))
    sc_rows = [rk.S_SLIP_CONTROL + q for q in range(4)]

    # body-frame attachment geometry (x forward, z up; pitch positive nose-down about +y):
    # a body point (px, pz) sits at (px cos + pz sin, -px sin + pz cos) from the CG; its velocity
    # adds (om rz, -om rx); a force (fx, fz) there has the pitch moment rz fx - rx fz.
    def rot(px, pz, th):
        c, s = np.cos(th), np.sin(th)
        return px * c + pz * s, -px * s + pz * c

    sgn_b = np.array([1.0, -1.0])[:, None]  # bogie 0 front, 1 rear
    sgn_w = np.array([1.0, -1.0, 1.0, -1.0])[:, None]  # wheelset within its bogie
    bogie_of = np.array([0, 0, 1, 1])
    ob = [rk.S_BOGIE + 6 * k for k in range(2)]
    ow = [rk.S_WHEELSET + 5 * q for q in range(4)]

    n_rec = n_substeps // record_every
    recs = np.zeros((n_plat, n_car, n_rec, rk.N_REC))
    for k in range(n_substeps):
        xc, zc, thc, vxc, vzc, omc = (S[rk.S_XC + c] for c in range(6))
        xb = np.stack([S[o + rk.B_X] for o in ob])
        zb = np.stack([S[o + rk.B_Z] for o in ob])
        thb = np.stack([S[o + rk.B_TH] for o in ob])
        vxb = np.stack([S[o + rk.B_VX] for o in ob])
        vzb = np.stack([S[o + rk.B_VZ] for o in ob])
        omb = np.stack([S[o + rk.B_OM] for o in ob])
        xw = np.stack([S[o + rk.W_X] for o in ow])
        zw = np.stack([S[o + rk.W_Z] for o in ow])
        vxw = np.stack([S[o + rk.W_VX] for o in ow])
        vzw = np.stack([S[o + rk.W_VZ] for o in ow])
        spin = np.stack([S[o + rk.W_SPIN] for o in ow])
        # slip control: this substep's factor from each wheelset's slip at its start
        excess = sc_dir * (spin * r_w - vxw)
        ref = np.maximum(np.abs(vxw), P[rk.P_SC_V_FLOOR])
        change = np.where(
            excess > P[rk.P_SC_DUMP] * ref,
            -h * P[rk.P_SC_DUMP_RATE],
            np.where(excess < P[rk.P_SC_REAPPLY] * ref, h * P[rk.P_SC_REAPPLY_RATE], 0.0),
        )
        lam = np.clip(np.stack([S[r] for r in sc_rows]) + change, 0.0, 1.0)
        for q, r in enumerate(sc_rows):
            S[r] = lam[q]
        t_m = lam * t_m_demand  # per wheelset (4, m): the factor scales motor torque and brake
        t_b = lam * t_b_demand

        # ---- track ----
        zr, zr_slope, sg_w, cg_w, _ = _track(track, track_dx, idx_w, xw)
        _, _, sg_c, cg_c, curv = _track(track, track_dx, idx_c, xc)

        # ---- running resistance on the carbody ----
        band = P[rk.P_DAVIS_BAND]
        ramp = np.where(band > 0.0, np.clip(vxc / np.where(band > 0.0, band, 1.0), -1.0, 1.0), np.sign(vxc))
        v_kmh = KMH_PER_MPS * vxc
        weight_kn = (m_c + 2.0 * m_b + 4.0 * m_w) * g * 1e-3
        f_res = -(
            (P[rk.P_DAVIS_A] + _roeckl_n_per_kn(curv) * weight_kn) * ramp
            + P[rk.P_DAVIS_B] * v_kmh
            + P[rk.P_DAVIS_C] * v_kmh * np.abs(v_kmh)
        )

        # ---- couplers: rear end (-hl, dz) of the front carriage, front end (+hl, dz) of the rear one ----
        hl, dz_cpl = P[rk.P_HALF_LENGTH], P[rk.P_DZ_CPL]
        ex_f, ez_f = rot(-hl[front], dz_cpl[front], thc[front])
        ex_r, ez_r = rot(hl[rear], dz_cpl[rear], thc[rear])
        defl = (xc[front] + ex_f) - (xc[rear] + ex_r)
        rate = (vxc[front] + omc[front] * ez_f) - (vxc[rear] + omc[rear] * ez_r)
        f_cpl = _draft_gear(defl, rate, P[:, front])
        cf_front = np.zeros(m)
        cd_front = np.zeros(m)
        cf_rear = np.zeros(m)
        cd_rear = np.zeros(m)
        cf_rear[front], cd_rear[front] = f_cpl, defl
        cf_front[rear], cd_front[rear] = f_cpl, defl
        # pitch moments: +F at the front end of the rear carriage, -F at the rear end of the front one
        m_cpl = np.zeros(m)
        m_cpl[rear] += ez_r * f_cpl
        m_cpl[front] += ez_f * (-f_cpl)

        # ---- secondary: carbody point (+-hb, dz_sec_c), bogie point (0, dz_sec_b) ----
        hb, dzc, dzb = P[rk.P_HALF_BOGIE], P[rk.P_DZ_SEC_C], P[rk.P_DZ_SEC_B]
        sx_c, sz_c = rot(sgn_b * hb, dzc, thc)
        sx_b, sz_b = rot(0.0, dzb, thb)
        sdx = (xc + sx_c) - (xb + sx_b)
        sdz = (zc + sz_c - dzc) - (zb + sz_b - dzb)
        sdvx = (vxc + omc * sz_c) - (vxb + omb * sz_b)
        sdvz = (vzc - omc * sx_c) - (vzb - omb * sx_b)
        fsx_b = P[rk.P_KX_S] * sdx + P[rk.P_CX_S] * sdvx  # on the bogie, +x (the carbody gets -fsx_b)
        fsz_c = P[rk.P_F0_SEC] - P[rk.P_KZ_S] * sdz - P[rk.P_CZ_S] * sdvz  # on the carbody, up (the bogie gets -)

        # ---- primary: bogie point (+-hw, dz_pri_b) to the wheelset centre ----
        hw, dzp = P[rk.P_HALF_WHEELBASE], P[rk.P_DZ_PRI_B]
        px_b, pz_b = rot(sgn_w * hw, dzp, thb[bogie_of])
        pdx = (xb[bogie_of] + px_b) - xw
        pdz = (zb[bogie_of] + pz_b - dzp) - zw
        pdvx = (vxb[bogie_of] + omb[bogie_of] * pz_b) - vxw
        pdvz = (vzb[bogie_of] - omb[bogie_of] * px_b) - vzw
        fpx_w = P[rk.P_KX_P] * pdx + P[rk.P_CX_P] * pdvx  # on the wheelset, +x
        fpz_b = P[rk.P_F0_PRI] - P[rk.P_KZ_P] * pdz - P[rk.P_CZ_P] * pdvz  # on the bogie, up

        # ---- wheel-rail contact ----
        comp = P[rk.P_D0_CT] + zr - zw
        fn = np.where(comp > 0.0, np.maximum(P[rk.P_K_CT] * comp + P[rk.P_C_CT] * (zr_slope * vxw - vzw), 0.0), 0.0)
        v_ref = np.maximum(np.abs(vxw), P[rk.P_V_FLOOR])
        xi = spin * r_w - vxw
        creep = xi / v_ref
        f_wheel, slope_wheel = _polach(creep, v_ref, 0.5 * fn, P)
        f_cr, k_xi = 2.0 * f_wheel, 2.0 * slope_wheel / v_ref  # wheelset force and dF/dxi

        a_x = fpx_w / m_w - g * sg_w  # wheelset acceleration without the creep force
        if implicit_creep:
            # locked-wheel solution and the brake torque that holds it; Coulomb: held if the brake
            # can, else its full torque against the end spin, whose sign is that of t_lock
            f_lock = (f_cr - k_xi * (spin * r_w + h * a_x)) / (1.0 + h * k_xi / m_w)
            t_lock = t_m - r_w * f_lock + i_w * spin / h
            lock = np.abs(t_lock) <= t_b
            t_roll = np.sign(t_lock) * t_b
            inv_mu = r_w**2 / i_w + 1.0 / m_w
            f_roll = (f_cr + k_xi * h * (r_w * (t_m - t_roll) / i_w - a_x)) / (1.0 + h * k_xi * inv_mu)
            f_x = np.where(lock, f_lock, f_roll)
            spin_new = np.where(lock, 0.0, spin + h * (t_m - t_roll - r_w * f_roll) / i_w)
            t_brake = np.where(lock, t_lock, t_roll)
        else:
            f_x = f_cr
            spin_free = spin + h * (t_m - r_w * f_x) / i_w
            dw = h * t_b / i_w
            spin_new = np.where(spin_free > dw, spin_free - dw, np.where(spin_free < -dw, spin_free + dw, 0.0))
            t_brake = (spin_free - spin_new) * i_w / h
        axw = a_x + f_x / m_w
        azw = (fn - fpz_b) / m_w - g * cg_w

        # ---- bogies ----
        fxb = fsx_b.copy()
        fzb = -fsz_c.copy()
        mb = sz_b * fsx_b - sx_b * (-fsz_c)
        for q in range(4):
            kb = bogie_of[q]
            fxb[kb] -= fpx_w[q]
            fzb[kb] += fpz_b[q]
            mb[kb] += pz_b[q] * (-fpx_w[q]) - px_b[q] * fpz_b[q] + (t_brake[q] - t_m[q])
        sg_b = 0.5 * (sg_w[0::2] + sg_w[1::2])
        cg_b = 0.5 * (cg_w[0::2] + cg_w[1::2])
        axb = fxb / m_b - g * sg_b
        azb = fzb / m_b - g * cg_b
        alb = mb / P[rk.P_I_B]

        # ---- carbodies ----
        fxc = -fsx_b.sum(axis=0) + cf_front - cf_rear + f_res
        fzc = fsz_c.sum(axis=0)
        mc = (sz_c * (-fsx_b) - sx_c * fsz_c).sum(axis=0) + m_cpl
        axc = fxc / m_c - g * sg_c
        azc = fzc / m_c - g * cg_c
        alc = mc / P[rk.P_I_C]

        # ---- semi-implicit Euler ----
        vxw_n, vzw_n = vxw + h * axw, vzw + h * azw
        vxb_n, vzb_n, omb_n = vxb + h * axb, vzb + h * azb, omb + h * alb
        vxc_n, vzc_n, omc_n = vxc + h * axc, vzc + h * azc, omc + h * alc
        for q, o in enumerate(ow):
            S[o + rk.W_X], S[o + rk.W_Z] = xw[q] + h * vxw_n[q], zw[q] + h * vzw_n[q]
            S[o + rk.W_VX], S[o + rk.W_VZ], S[o + rk.W_SPIN] = vxw_n[q], vzw_n[q], spin_new[q]
        for kb, o in enumerate(ob):
            S[o + rk.B_X], S[o + rk.B_Z], S[o + rk.B_TH] = (
                xb[kb] + h * vxb_n[kb],
                zb[kb] + h * vzb_n[kb],
                thb[kb] + h * omb_n[kb],
            )
            S[o + rk.B_VX], S[o + rk.B_VZ], S[o + rk.B_OM] = vxb_n[kb], vzb_n[kb], omb_n[kb]
        S[rk.S_XC], S[rk.S_ZC], S[rk.S_THC] = xc + h * vxc_n, zc + h * vzc_n, thc + h * omc_n
        S[rk.S_VXC], S[rk.S_VZC], S[rk.S_OMC] = vxc_n, vzc_n, omc_n

        if (k + 1) % record_every == 0:
            R = np.empty((m, rk.N_REC))
            R[:, rk.R_X], R[:, rk.R_V], R[:, rk.R_Z], R[:, rk.R_PITCH] = (
                S[rk.S_XC],
                S[rk.S_VXC],
                S[rk.S_ZC],
                S[rk.S_THC],
            )
            R[:, rk.R_AX], R[:, rk.R_AZ], R[:, rk.R_PITCH_ACC] = axc, azc, alc
            R[:, rk.R_CPL_F_FRONT], R[:, rk.R_CPL_D_FRONT] = cf_front, cd_front
            R[:, rk.R_CPL_F_REAR], R[:, rk.R_CPL_D_REAR] = cf_rear, cd_rear
            R[:, rk.R_FZ1 : rk.R_FZ1 + 4] = fn.T
            R[:, rk.R_FX1 : rk.R_FX1 + 4] = f_x.T
            R[:, rk.R_S1 : rk.R_S1 + 4] = creep.T
            R[:, rk.R_SEC1 : rk.R_SEC1 + 2] = fsz_c.T
            R[:, rk.R_TRACTION] = t_m.sum(axis=0) / r_w
            R[:, rk.R_BRAKE] = t_brake.sum(axis=0) / r_w
            R[:, rk.R_SC1 : rk.R_SC1 + 4] = np.stack([S[r] for r in sc_rows]).T
            recs[:, :, (k + 1) // record_every - 1, :] = R.reshape(n_plat, n_car, rk.N_REC)
    return recs
