"""Plain NumPy reference of the car right-hand side and integrator (tests and benchmarks only).

It evaluates the same model as :func:`platoon_env.dynamics.car_kernel.advance_car_platoons`,
written independently in vectorised NumPy over all cars. The Magic Formula's ``atan``, ``sin``
and ``exp`` are, by default, the NumPy twins of the kernel's polynomials
(:mod:`.fastmath`, within 4e-9 of libm), because those polynomials are part of the model: the
tyre law is allowed 1e-6 of the exact formula (it stays within 2e-8), while kernel and reference
must agree within 1e-9 over 1,000 substeps, which only the same functions allow.
``elementary="exact"`` uses ``np.arctan``, ``np.sin`` and ``np.exp`` instead; the tests bound the
difference that makes to a trajectory. The pitch's sin and cos are NumPy's in both (the
kernel's Taylor polynomials are exact to 3e-13 over the allowed pitch range). The tests require
kernel and reference to agree within 1e-9 relative over 1,000 substeps; the benchmark reports
the speed ratio. It is deliberately simple and slow.
"""

from __future__ import annotations

import numpy as np

from . import car_kernel as ck
from .fastmath import fast_atan_np, fast_exp_small_np, fast_sin_np
from .tyre import load_dependence_limit

_ELEMENTARY = {"polynomial": (fast_atan_np, fast_sin_np, fast_exp_small_np), "exact": (np.arctan, np.sin, np.exp)}


def _mf(kappa, fz, P, elementary, limit):
    """Magic Formula per tyre; P is the (N_PARAM, m) parameter block, ``limit`` each car's
    :func:`.tyre.load_dependence_limit`."""
    atan, sin, exp = _ELEMENTARY[elementary]
    fz0 = P[ck.P_FZ0]
    fz_pos = np.maximum(fz, 0.0)
    dfz = (np.minimum(fz_pos, (1.0 + limit) * fz0) - fz0) / fz0
    mu = (P[ck.P_PDX1] + P[ck.P_PDX2] * dfz) * P[ck.P_LAM_MU]
    kx = kappa + P[ck.P_PHX1] + P[ck.P_PHX2] * dfz
    e = np.minimum(
        (P[ck.P_PEX1] + P[ck.P_PEX2] * dfz + P[ck.P_PEX3] * dfz**2) * (1.0 - P[ck.P_PEX4] * np.sign(kx)), 1.0
    )
    b = (P[ck.P_PKX1] + P[ck.P_PKX2] * dfz) * exp(P[ck.P_PKX3] * dfz) / (P[ck.P_PCX1] * mu)
    bk = b * kx
    fx = mu * fz_pos * sin(P[ck.P_PCX1] * atan(bk - e * (bk - atan(bk))))
    fx = fx + fz_pos * (P[ck.P_PVX1] + P[ck.P_PVX2] * dfz) * P[ck.P_LAM_MU]
    return np.where(fz > 0.0, fx, 0.0)


def _road(table, dx, x):
    n = table.shape[0]
    s = np.clip(x / dx, 0.0, n - 1.0)
    j = np.minimum(s.astype(np.int64), n - 2)
    f = s - j
    lo, hi = table[j], table[j + 1]
    z = lo[:, ck.T_Z] + f * (hi[:, ck.T_Z] - lo[:, ck.T_Z])
    slope = (hi[:, ck.T_Z] - lo[:, ck.T_Z]) / dx
    sg = lo[:, ck.T_SIN] + f * (hi[:, ck.T_SIN] - lo[:, ck.T_SIN])
    cg = lo[:, ck.T_COS] + f * (hi[:, ck.T_COS] - lo[:, ck.T_COS])
    return z, slope, sg, cg


def _coulomb(omega, free_torque, coulomb_torque, inertia, h):
    w_free = omega + h * free_torque / inertia
    dw = h * coulomb_torque / inertia
    w_new = np.where(w_free > dw, w_free - dw, np.where(w_free < -dw, w_free + dw, 0.0))
    return w_new, (w_free - w_new) * inertia / h


def reference_advance(
    state,
    params,
    road,
    road_dx,
    road_index,
    drive_torque_nm,
    brake_torque_nm,
    n_substeps,
    dt,
    record_every=1,
    elementary="polynomial",
):
    """Advance ``state`` (N_STATE, B, N) in place; returns records (B, N, n_rec, N_REC).

    Same arguments and meaning as the compiled kernel (without health checks and phase);
    ``elementary``: ``"polynomial"`` (the kernel's functions) or ``"exact"`` (NumPy's), for the
    Magic Formula.
    """
    if elementary not in _ELEMENTARY:
        raise ValueError(f"elementary = {elementary!r}; allowed: {sorted(_ELEMENTARY)}")
    n_state, n_plat, n_car = state.shape
    m = n_plat * n_car
    S = state.reshape(n_state, m)
    P = params.reshape(params.shape[0], m)
    plat = np.repeat(np.arange(n_plat), n_car)
    tables = [road[road_index[b]] for b in range(n_plat)]
    limit = np.array(
        [load_dependence_limit(a, b, c) for a, b, c in zip(P[ck.P_PDX1], P[ck.P_PDX2], P[ck.P_PKX3], strict=True)]
    )
    dxs = road_dx[road_index[plat]]
    td = drive_torque_nm.reshape(m)
    tb = brake_torque_nm.reshape(m)
    t_df, t_bf = td * P[ck.P_DRIVE_F], tb * P[ck.P_BRAKE_F]
    t_dr, t_br = td - t_df, tb - t_bf
    # slip control (see .slip_control): the net demand's direction picks traction control
    # (+1) or anti-lock (-1); a controller switched off sees no direction (0)
    net = td - tb
    direction = np.where(net > 0.0, P[ck.P_TCS_ON], np.where(net < 0.0, -P[ck.P_ABS_ON], 0.0))
    a_s, b_s, h_att, r_w = P[ck.P_A_S], P[ck.P_B_S], P[ck.P_H_ATT], P[ck.P_R_W]
    g = P[ck.P_G]
    h = dt
    recs = np.zeros((n_plat, n_car, n_substeps // record_every, ck.N_REC))
    for k in range(n_substeps):
        x, z, th = S[ck.S_X], S[ck.S_Z], S[ck.S_PITCH]
        vx, vz, om = S[ck.S_VX], S[ck.S_VZ], S[ck.S_PITCH_RATE]
        xw = np.stack([S[ck.S_XWF], S[ck.S_XWR]])
        zw = np.stack([S[ck.S_ZWF], S[ck.S_ZWR]])
        vxw = np.stack([S[ck.S_VXWF], S[ck.S_VXWR]])
        vzw = np.stack([S[ck.S_VZWF], S[ck.S_VZWR]])
        w = np.stack([S[ck.S_OMEGA_F], S[ck.S_OMEGA_R]])
        u = np.stack([S[ck.S_DEFL_F], S[ck.S_DEFL_R]])
        # attachment points: body-frame (a_s, -h_att) front, (-b_s, -h_att) rear, pitch nose-down
        px = np.stack([a_s, -b_s])
        pz = np.stack([-h_att, -h_att])
        rx = px * np.cos(th) + pz * np.sin(th)
        rz = -px * np.sin(th) + pz * np.cos(th)
        stretch_z = z + rz + h_att - zw
        kz = np.stack([P[ck.P_KZF], P[ck.P_KZR]])
        cz = np.stack([P[ck.P_CZF], P[ck.P_CZR]])
        fs0 = np.stack([P[ck.P_FS0F], P[ck.P_FS0R]])
        fsz = fs0 - kz * stretch_z - cz * (vz - rx * om - vzw)
        fsx = P[ck.P_KX] * (x + rx - xw) + P[ck.P_CX] * (vx + rz * om - vxw)
        zr = np.empty((2, m))
        sl = np.empty((2, m))
        sg = np.empty((2, m))
        cg = np.empty((2, m))
        for j in range(m):
            for a in range(2):
                zz, ss, sgg, cgg = _road(tables[plat[j]], dxs[j], np.array([xw[a, j]]))
                zr[a, j], sl[a, j], sg[a, j], cg[a, j] = zz[0], ss[0], sgg[0], cgg[0]
        dt0 = np.stack([P[ck.P_DT0F], P[ck.P_DT0R]])
        comp = dt0 + zr - zw
        ftz = np.where(comp > 0.0, np.maximum(P[ck.P_KT] * comp + P[ck.P_CT] * (sl * vxw - vzw), 0.0), 0.0)
        kappa = u / P[ck.P_SIGMA]
        fx = np.stack([P[ck.P_N_TYRE] * _mf(kappa[a], ftz[a] / P[ck.P_N_TYRE], P, elementary, limit) for a in range(2)])
        weight = np.maximum(1.0 - (vxw / P[ck.P_V_LOW]) ** 2, 0.0) ** 2
        fx = fx + P[ck.P_C_LOW] * weight * (w * r_w - vxw)
        rr = P[ck.P_F_R] * ftz * r_w
        t_d = np.stack([t_df, t_dr])
        t_b = np.stack([t_bf, t_br])
        inertia = np.stack([P[ck.P_I_WF], P[ck.P_I_WR]])
        # slip control: this substep's factor from the slip at its start (dump / hold / reapply)
        excess = direction * (w * r_w - vxw)
        ref = np.maximum(np.abs(vxw), P[ck.P_SC_V_FLOOR])
        change = np.where(
            excess > P[ck.P_SC_DUMP] * ref,
            -h * P[ck.P_SC_DUMP_RATE],
            np.where(excess < P[ck.P_SC_REAPPLY] * ref, h * P[ck.P_SC_REAPPLY_RATE], 0.0),
        )
        lam = np.clip(np.stack([S[ck.S_SLIP_CONTROL_F], S[ck.S_SLIP_CONTROL_R]]) + change, 0.0, 1.0)
        S[ck.S_SLIP_CONTROL_F], S[ck.S_SLIP_CONTROL_R] = lam
        t_d = lam * t_d
        t_b = lam * t_b
        w_new, tc = _coulomb(w, t_d - fx * r_w, t_b + rr, inertia, h)
        tb_app = np.where(t_b > 0.0, tc * t_b / np.where(t_b + rr > 0.0, t_b + rr, 1.0), 0.0).sum(axis=0)
        sgc = (sg[0] * b_s + sg[1] * a_s) / (a_s + b_s)
        cgc = (cg[0] * b_s + cg[1] * a_s) / (a_s + b_s)
        ax = (-fsx.sum(axis=0) - P[ck.P_CDA] * vx * np.abs(vx)) / P[ck.P_M_S] - g * sgc
        az = fsz.sum(axis=0) / P[ck.P_M_S] - g * cgc
        alpha = ((rz * -fsx - rx * fsz).sum(axis=0) - t_d.sum(axis=0) + tb_app) / P[ck.P_I_Y]
        m_u = np.stack([P[ck.P_M_UF], P[ck.P_M_UR]])
        axw = (fx + fsx) / m_u - g * sg
        azw = (ftz - fsz) / m_u - g * cg
        vx_n, vz_n, om_n = vx + h * ax, vz + h * az, om + h * alpha
        vxw_n, vzw_n = vxw + h * axw, vzw + h * azw
        S[ck.S_VX], S[ck.S_VZ], S[ck.S_PITCH_RATE] = vx_n, vz_n, om_n
        S[ck.S_X], S[ck.S_Z], S[ck.S_PITCH] = x + h * vx_n, z + h * vz_n, th + h * om_n
        S[ck.S_VXWF], S[ck.S_VXWR] = vxw_n
        S[ck.S_VZWF], S[ck.S_VZWR] = vzw_n
        S[ck.S_XWF], S[ck.S_XWR] = xw + h * vxw_n
        S[ck.S_ZWF], S[ck.S_ZWR] = zw + h * vzw_n
        S[ck.S_OMEGA_F], S[ck.S_OMEGA_R] = w_new
        u_n = (u + h * (w_new * r_w - vxw_n)) / (1.0 + h * np.abs(vxw_n) / P[ck.P_SIGMA])
        S[ck.S_DEFL_F], S[ck.S_DEFL_R] = u_n
        if (k + 1) % record_every == 0:
            kr = (k + 1) // record_every - 1
            R = recs[:, :, kr, :].reshape(m, ck.N_REC)
            R[:, ck.R_X], R[:, ck.R_V], R[:, ck.R_Z], R[:, ck.R_PITCH] = S[ck.S_X], S[ck.S_VX], S[ck.S_Z], S[ck.S_PITCH]
            R[:, ck.R_AX], R[:, ck.R_AZ], R[:, ck.R_PITCH_ACC] = ax, az, alpha
            R[:, ck.R_FX_F], R[:, ck.R_FX_R] = fx
            R[:, ck.R_FZ_F], R[:, ck.R_FZ_R] = ftz
            R[:, ck.R_FSZ_F], R[:, ck.R_FSZ_R] = fsz
            R[:, ck.R_FSX_F], R[:, ck.R_FSX_R] = fsx
            R[:, ck.R_SLIP_F], R[:, ck.R_SLIP_R] = u_n / P[ck.P_SIGMA]
            R[:, ck.R_OMEGA_F], R[:, ck.R_OMEGA_R] = w_new
            R[:, ck.R_DRIVE], R[:, ck.R_BRAKE] = t_d.sum(axis=0), tb_app
            R[:, ck.R_SLIP_CONTROL_F], R[:, ck.R_SLIP_CONTROL_R] = S[ck.S_SLIP_CONTROL_F], S[ck.S_SLIP_CONTROL_R]
            recs[:, :, kr, :] = R.reshape(n_plat, n_car, ck.N_REC)
    return recs
