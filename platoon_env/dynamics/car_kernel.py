"""Compiled dynamics of car platoons: one call advances every car of B platoons by n substeps.

Layout (structure of arrays):

- ``state[S_*, b, i]``: float64 ``(N_STATE, B, N)``, car ``i`` of platoon ``b``;
- ``params[P_*, b, i]``: float64 ``(N_PARAM, B, N)``, built by :func:`car_param_vector`;
- ``road[r, j, T_*]``: float64 ``(R, n_points, N_TABLE)``, route tables on a uniform grid of
  spacing ``road_dx[r]`` starting at 0 (``road_index[b]`` picks the table of platoon b);
- ``drive_torque_nm``, ``brake_torque_nm``: float64 ``(B, N)``, held over the call;
- ``records[b, i, k, R_*]``: float64 ``(B, N, n_records, N_REC)``;
- ``status[b]``: int64, 0 healthy, else a ``STATUS_*`` code; a failed platoon is frozen.

Coordinates follow the route (x along it, z normal to the nominal road plane, pitch about the
lateral axis, positive nose-down as in ISO 8855). Vertical positions are displacements from the
static equilibrium on a flat road, so a state of zeros (with wheel x at the axle positions) is
the car at rest on a flat road. The road grade enters only through gravity
(``-m g sin(grade)`` along x, ``-m g cos(grade)`` along z); the road irregularity is the contact
input under each wheel.

Integration: semi-implicit (symplectic) Euler at a fixed step. Two contact laws are stiff at low
speed and are treated so that they cannot chatter:

- the longitudinal slip goes through a first-order relaxation (transient slip) model,
  ``du/dt = (omega r - v) - |v| u / sigma``, ``kappa' = u / sigma`` (Pacejka 2006, sec. 7.2),
  with the decay term integrated implicitly. At standstill the tyre is a spring of stiffness
  ``Kx / sigma`` instead of a slip law whose slope grows like 1/v, which explicit integration
  turns into sign flips from one substep to the next;
- brake torque and rolling-resistance moment are Coulomb torques on the wheel spin, integrated
  implicitly (they stop the wheel exactly, instead of reversing it every substep).

Anti-lock brakes and traction control (:mod:`.slip_control`) act here, per axle and substep: a
modulation factor in [0, 1] per axle (state ``S_SLIP_CONTROL_F/R``, the factor of the last
substep) multiplies the axle's demanded drive and brake torques; at the start of each substep
it dumps, holds or reapplies on the wheel's slip against the axle's speed as the previous
substep left them. The demand's direction (drive or brake) is fixed per call, so the rule is
two selects per axle and the loops stay SIMD. A wheel within adhesion keeps the
factor at exactly 1 (the demand passes bit for bit); ``SlipControlParams.off()`` turns it off.

Performance: the kernel copies the cars into a workspace of blocks of ``LANES`` cars
(``ws[block][row][lane]``: the state, parameters, derived constants and scratch of LANES cars,
row by row) and runs every substep as three short loops over the lanes of one block after the
other (stage 1: road, suspension, tyre loads; stage 2: Magic Formula; stage 3: spin,
accelerations, integration, position on the road). Every access in them is
``ws[q + constant]``, so the compiler can prove the rows distinct and turns each loop into AVX2
code, one lane per car. Cars do not interact within a call (the controllers close the loop
between calls), so the blocks are independent. A last block that is not full is padded with
copies of its own cars, which run along bit for bit (every lane executes the same
instructions) and are never written back.

The Magic Formula (the longest chain of dependent operations, and most of the arithmetic)
bounds each block: stage 2 evaluates the front and rear tyres of a block side by side, two
chains at once. Its coefficients enter in the kernel form of :data:`.tyre.MF_KERNEL_FIELDS`
(products such as ``pCx1 pDx1 lambda_mu`` formed once per call, in the constant rows), and the
chain runs on the magnitude of the slip (see :mod:`.tyre`). When the last
block holds at most two cars (a "packed tail"), its four tyres share one vector and join the
previous block's two tyre vectors in one three-chain call. The packed rows ``W_KAPP``,
``W_FZP`` and ``W_FXP`` hold the tail's slips, loads and forces with the front tyre of its
cars in the lower half of the lanes and the rear tyre in the upper half, where the padding
lanes keep copies of the cars' parameters (the coefficients of those rear tyres). Stages 1 and
3 of a packed tail run for its real cars only, at half width: a lane and the lane half a block
further on are both written, so the vectoriser uses vectors of ``LANES // 2`` (on Zen 1, whose
256-bit operations are two 128-bit ones, that halves their loads, stores and arithmetic); the
loop runs to the number of real cars, which the compiler cannot bound, so that it neither
unrolls the loop nor masks it. The padding lanes' state is not advanced then. For one platoon
of six cars the packed tyres save about a tenth of the time and the half-width stages another
tenth. Results are deterministic; the two code paths may round a tyre force differently in the
last bit, so the same car in a batch of another shape can differ at that level.

What the SIMD loops must avoid, because any of it makes LLVM's loop vectoriser give up (the
remarks of ``llvmlite.binding.set_option('', '-pass-remarks-analysis=loop-vectorize')`` say
which): numba's builtin ``min``/``max`` (calls; :func:`.fastmath.select_min` and ``select_max``
are plain selects), loads inside a conditional expression, libm calls, a stepped ``range``, the
``ZeroDivisionError`` checks of the default error model (hence ``error_model="numpy"``), and
an index that may be negative (numba's wrap-around becomes a select on the address). The road
table is a gather, so each wheel caches the grid segment it is on and the scalar refresh runs
only when a wheel moves onto the next one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .car_params import CarParams
from .fastmath import select_max, select_min, small_angle_sin_cos
from .slip_control import slip_control_factor
from .tyre import MF_KERNEL_FIELDS, magic_formula_fx_pair, magic_formula_fx_triple, mf_kernel_coefficients

# ---- state ----
S_X, S_Z, S_PITCH, S_XWF, S_ZWF, S_XWR, S_ZWR = 0, 1, 2, 3, 4, 5, 6
S_VX, S_VZ, S_PITCH_RATE, S_VXWF, S_VZWF, S_VXWR, S_VZWR = 7, 8, 9, 10, 11, 12, 13
S_OMEGA_F, S_OMEGA_R, S_DEFL_F, S_DEFL_R = 14, 15, 16, 17
#: the slip controller's modulation factor of each axle (ABS / traction control, see below)
S_SLIP_CONTROL_F, S_SLIP_CONTROL_R = 18, 19
N_STATE = 20
STATE_NAMES = (
    "x_m",
    "z_m",
    "pitch_rad",
    "x_front_wheel_m",
    "z_front_wheel_m",
    "x_rear_wheel_m",
    "z_rear_wheel_m",
    "vx_mps",
    "vz_mps",
    "pitch_rate_radps",
    "vx_front_wheel_mps",
    "vz_front_wheel_mps",
    "vx_rear_wheel_mps",
    "vz_rear_wheel_mps",
    "omega_front_radps",
    "omega_rear_radps",
    "tyre_deflection_front_m",
    "tyre_deflection_rear_m",
    "slip_control_front",
    "slip_control_rear",
)

# ---- parameters ----
_PARAM_NAMES = (
    "m_s",
    "i_y",
    "m_uf",
    "m_ur",
    "i_wf",
    "i_wr",
    "r_w",
    "a_s",
    "b_s",
    "h_att",
    "kzf",
    "czf",
    "kzr",
    "czr",
    "kx",
    "cx",
    "kt",
    "ct",
    "fs0f",
    "fs0r",
    "dt0f",
    "dt0r",
    "n_tyre",
    "sigma",
    "c_low",
    "v_low",
    "f_r",
    "cda",
    "drive_f",
    "brake_f",
    "g",
    "fz0",
    "pcx1",
    "pdx1",
    "pdx2",
    "pex1",
    "pex2",
    "pex3",
    "pex4",
    "pkx1",
    "pkx2",
    "pkx3",
    "phx1",
    "phx2",
    "pvx1",
    "pvx2",
    "lam_mu",
    "abs_on",
    "tcs_on",
    "sc_dump",
    "sc_reapply",
    "sc_v_floor",
    "sc_dump_rate",
    "sc_reapply_rate",
)
(
    P_M_S,
    P_I_Y,
    P_M_UF,
    P_M_UR,
    P_I_WF,
    P_I_WR,
    P_R_W,
    P_A_S,
    P_B_S,
    P_H_ATT,
    P_KZF,
    P_CZF,
    P_KZR,
    P_CZR,
    P_KX,
    P_CX,
    P_KT,
    P_CT,
    P_FS0F,
    P_FS0R,
    P_DT0F,
    P_DT0R,
    P_N_TYRE,
    P_SIGMA,
    P_C_LOW,
    P_V_LOW,
    P_F_R,
    P_CDA,
    P_DRIVE_F,
    P_BRAKE_F,
    P_G,
    P_FZ0,
    P_PCX1,
    P_PDX1,
    P_PDX2,
    P_PEX1,
    P_PEX2,
    P_PEX3,
    P_PEX4,
    P_PKX1,
    P_PKX2,
    P_PKX3,
    P_PHX1,
    P_PHX2,
    P_PVX1,
    P_PVX2,
    P_LAM_MU,
    P_ABS_ON,
    P_TCS_ON,
    P_SC_DUMP,
    P_SC_REAPPLY,
    P_SC_V_FLOOR,
    P_SC_DUMP_RATE,
    P_SC_REAPPLY_RATE,
) = range(54)
N_PARAM = len(_PARAM_NAMES)

# ---- road table columns ----
T_Z, T_SLOPE, T_SIN, T_COS = 0, 1, 2, 3
N_TABLE = 4

# ---- records ----
RECORD_NAMES = (
    "x_m",
    "v_mps",
    "z_m",
    "pitch_rad",
    "ax_mps2",
    "az_mps2",
    "pitch_acc_radps2",
    "tyre_fx_front_n",
    "tyre_fx_rear_n",
    "tyre_fz_front_n",
    "tyre_fz_rear_n",
    "susp_fz_front_n",
    "susp_fz_rear_n",
    "susp_fx_front_n",
    "susp_fx_rear_n",
    "slip_front",
    "slip_rear",
    "omega_front_radps",
    "omega_rear_radps",
    "drive_torque_nm",
    "brake_torque_nm",
    "slip_control_front",
    "slip_control_rear",
)
(
    R_X,
    R_V,
    R_Z,
    R_PITCH,
    R_AX,
    R_AZ,
    R_PITCH_ACC,
    R_FX_F,
    R_FX_R,
    R_FZ_F,
    R_FZ_R,
    R_FSZ_F,
    R_FSZ_R,
    R_FSX_F,
    R_FSX_R,
    R_SLIP_F,
    R_SLIP_R,
    R_OMEGA_F,
    R_OMEGA_R,
    R_DRIVE,
    R_BRAKE,
    R_SLIP_CONTROL_F,
    R_SLIP_CONTROL_R,
) = range(len(RECORD_NAMES))
N_REC = len(RECORD_NAMES)

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_PITCH = 2  # carbody pitched beyond 0.35 rad
STATUS_SUSPENSION = 3  # a suspension stretched beyond 0.5 m
STATUS_INPUT = 4  # non-finite torque demand
STATUS_MESSAGES = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "non-finite state (numerical blow-up)",
    STATUS_PITCH: "carbody pitch beyond 0.35 rad (numerical blow-up or roll-over)",
    STATUS_SUSPENSION: "suspension deflection beyond 0.5 m (numerical blow-up)",
    STATUS_INPUT: "non-finite drive or brake torque demand",
}


def car_param_vector(p: CarParams) -> np.ndarray:
    """The kernel's parameter column for one car (length :data:`N_PARAM`)."""
    g = p.gravity_mps2
    a_s = p.sprung_cg_to_front_axle_m
    b_s = p.wheelbase_m - a_s
    m_s = p.sprung_mass_kg
    fs0f = m_s * g * b_s / p.wheelbase_m
    fs0r = m_s * g * a_s / p.wheelbase_m
    kt = p.tyre_vertical_stiffness_per_tyre_npm * p.tyres_per_axle
    t = p.tyre
    sc = p.slip_control
    values = dict(
        m_s=m_s,
        i_y=p.pitch_inertia_kgm2,
        m_uf=p.unsprung_mass_front_kg,
        m_ur=p.unsprung_mass_rear_kg,
        i_wf=p.spin_inertia_front_kgm2,
        i_wr=p.spin_inertia_rear_kgm2,
        r_w=p.wheel_radius_m,
        a_s=a_s,
        b_s=b_s,
        h_att=p.sprung_cg_height_m - p.wheel_radius_m,
        kzf=p.susp_vertical_stiffness_front_npm,
        czf=p.susp_vertical_damping_front_nspm,
        kzr=p.susp_vertical_stiffness_rear_npm,
        czr=p.susp_vertical_damping_rear_nspm,
        kx=p.susp_longitudinal_stiffness_npm,
        cx=p.susp_longitudinal_damping_nspm,
        kt=kt,
        ct=p.tyre_vertical_damping_per_tyre_nspm * p.tyres_per_axle,
        fs0f=fs0f,
        fs0r=fs0r,
        dt0f=(fs0f + p.unsprung_mass_front_kg * g) / kt,
        dt0r=(fs0r + p.unsprung_mass_rear_kg * g) / kt,
        n_tyre=float(p.tyres_per_axle),
        sigma=p.relaxation_length_m,
        c_low=p.low_speed_damping_nspm,
        v_low=p.low_speed_threshold_mps,
        f_r=p.rolling_resistance_coeff,
        cda=0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2,
        drive_f=p.front_drive_share,
        brake_f=p.front_brake_share,
        g=g,
        fz0=t.fz0_n,
        pcx1=t.pcx1,
        pdx1=t.pdx1,
        pdx2=t.pdx2,
        pex1=t.pex1,
        pex2=t.pex2,
        pex3=t.pex3,
        pex4=t.pex4,
        pkx1=t.pkx1,
        pkx2=t.pkx2,
        pkx3=t.pkx3,
        phx1=t.phx1,
        phx2=t.phx2,
        pvx1=t.pvx1,
        pvx2=t.pvx2,
        lam_mu=t.friction_scale,
        abs_on=1.0 if sc.brakes else 0.0,
        tcs_on=1.0 if sc.traction else 0.0,
        sc_dump=sc.dump_slip,
        sc_reapply=sc.reapply_slip,
        sc_v_floor=sc.speed_floor_mps,
        sc_dump_rate=sc.dump_rate_per_s,
        sc_reapply_rate=sc.reapply_rate_per_s,
    )
    return np.array([values[n] for n in _PARAM_NAMES], dtype=np.float64)


def car_rest_state(p: CarParams, x_m: float = 0.0, v_mps: float = 0.0) -> np.ndarray:
    """State of a car at static equilibrium on a flat road, CG at ``x_m``, rolling at ``v_mps``."""
    s = np.zeros(N_STATE)
    a_s = p.sprung_cg_to_front_axle_m
    s[S_X] = x_m
    s[S_XWF] = x_m + a_s
    s[S_XWR] = x_m - (p.wheelbase_m - a_s)
    s[S_VX] = s[S_VXWF] = s[S_VXWR] = v_mps
    s[S_OMEGA_F] = s[S_OMEGA_R] = v_mps / p.wheel_radius_m
    s[S_SLIP_CONTROL_F] = s[S_SLIP_CONTROL_R] = 1.0  # brakes and drive as demanded
    return s


@njit(cache=True, inline="always")
def _grid_position(x, inv_dx, n_points):
    """Position ``x`` in grid units of a road table of ``n_points``, clamped to the table."""
    return select_min(select_max(x * inv_dx, 0.0), n_points - 1.0)


@njit(cache=True, inline="always")
def road_lookup(table, inv_dx, x):
    """Irregularity [m], its slope, sin and cos of the grade at route position x (clamped)."""
    n = table.shape[0]
    s = _grid_position(x, inv_dx, n)
    j = min(int(s), n - 2)
    f = s - j
    z0 = table[j, T_Z]
    z1 = table[j + 1, T_Z]
    return (
        z0 + f * (z1 - z0),
        (z1 - z0) * inv_dx,
        table[j, T_SIN] + f * (table[j + 1, T_SIN] - table[j, T_SIN]),
        table[j, T_COS] + f * (table[j + 1, T_COS] - table[j, T_COS]),
    )


@njit(cache=True, inline="always")
def _coulomb_spin_step(omega, free_torque, coulomb_torque, h_over_inertia, inertia_over_h):
    """:func:`coulomb_spin_update` with the step-to-inertia ratios precomputed (no division)."""
    w_free = omega + h_over_inertia * free_torque
    dw = h_over_inertia * coulomb_torque
    w_new = w_free - dw if w_free > dw else (w_free + dw if w_free < -dw else 0.0)
    return w_new, (w_free - w_new) * inertia_over_h


@njit(cache=True, inline="always")
def coulomb_spin_update(omega, free_torque, coulomb_torque, inertia, h):
    """Backward-Euler spin update under a Coulomb torque of magnitude ``coulomb_torque``.

    Returns the new speed and the Coulomb torque actually applied (positive when it opposes
    forward rotation). A torque that can hold the wheel stops it at exactly zero instead of
    reversing it every substep, as an explicit ``-T sign(omega)`` would.
    """
    return _coulomb_spin_step(omega, free_torque, coulomb_torque, h / inertia, inertia / h)


# ---- the workspace of one call ----
#: cars per SIMD block: one AVX2 register holds 4 doubles
LANES = 4

# Scratch rows. The road under each wheel is cached per wheel as the grid segment it is on
# (index J as a float, the values at its start and their increments to its end), refreshed
# only when the wheel moves onto another segment: every substep then interpolates in SIMD code
# and the gather from the road table (a scalar loop) runs about once per grid spacing.
(
    W_GRIDF,
    W_GRIDR,
    W_SEGF,
    W_SEGR,
    W_Z0F,
    W_Z0R,
    W_DZF,
    W_DZR,
    W_SLF,
    W_SLR,
    W_SG0F,
    W_SG0R,
    W_DSGF,
    W_DSGR,
    W_CG0F,
    W_CG0R,
    W_DCGF,
    W_DCGR,
    W_SGF,
    W_SGR,
    W_CGF,
    W_CGR,
    # forces and accelerations, kept for the next stage, the records and the health checks
    W_FSZF,
    W_FSZR,
    W_FSXF,
    W_FSXR,
    W_FTZF,
    W_FTZR,
    W_MOMENT,
    W_KAPF,
    W_KAPR,
    W_FXF,
    W_FXR,
    W_SZF,
    W_SZR,
    W_AX,
    W_AZ,
    W_ALPHA,
    W_TBAPP,
    # a packed tail's four tyres in one vector each, front tyres in the lower half of the lanes,
    # rear tyres in the upper half (see the module docstring): slip, load, force
    W_KAPP,
    W_FZP,
    W_FXP,
) = range(42)
N_WORK = 42

# Derived per-car constants of one call. The step and the step-to-inertia ratios are zero for a
# car of a failed platoon (see _set_active).
(
    C_INV_MS,
    C_INV_IY,
    C_INV_MUF,
    C_INV_MUR,
    C_GRADE_F,
    C_GRADE_R,
    C_INV_SIGMA,
    C_INV_VLOW,
    C_INV_DX,
    C_ROLL,
    C_TDF,
    C_TDR,
    C_TBF,
    C_TBR,
    C_H_IWF,
    C_H_IWR,
    C_IWF_H,
    C_IWR_H,
    C_STEP,
    # the slip controller: the demand's direction (+1 drive, -1 brake, 0 none or its controller
    # switched off) and the factor's change per substep when it dumps and when it reapplies
    C_SC_DIR,
    C_SC_H_DUMP,
    C_SC_H_REAPPLY,
) = range(22)
#: then the Magic Formula's coefficients in the kernel form (tyre.MF_KERNEL_FIELDS) of each
#: axle's tyres together, row by row
C_MF = 22
_N_MF = len(MF_KERNEL_FIELDS)
assert _N_MF == 19, "_tyre_coefficients spells out 19 coefficient rows"
N_CONST = C_MF + _N_MF

# A block holds everything of LANES cars, row by row: state, parameters, constants, scratch.
_ROW_PARAM = N_STATE
_ROW_CONST = _ROW_PARAM + N_PARAM
_ROW_WORK = _ROW_CONST + N_CONST
BLOCK = (_ROW_WORK + N_WORK) * LANES

_FASTMATH = {"contract", "arcp", "nsz", "reassoc"}


@njit(cache=True, inline="always")
def _lane(c):
    """Offset in the workspace of row 0 of car (lane) c."""
    return (c // LANES) * BLOCK + c % LANES


@njit(cache=True)
def centre_of_mass_kernel(state, mass_fraction, position_out, speed_out):
    """Each car's centre of mass (carbody and axles) and its speed, in place: ``state``
    (N_STATE, B, N), ``mass_fraction`` (3, B, N) (carbody, front axle, rear axle), outputs
    (B, N) [m], [m/s]. The controllers' coordinate of a car
    (:meth:`CarPlatoonDynamics.centre_of_mass_m
    <platoon_env.dynamics.CarPlatoonDynamics.centre_of_mass_m>`); not fast-math, so that it
    equals the NumPy expression ``w0 x + w1 x_front + w2 x_rear`` bit for bit."""
    for b in range(state.shape[1]):
        for i in range(state.shape[2]):
            w0, w1, w2 = mass_fraction[0, b, i], mass_fraction[1, b, i], mass_fraction[2, b, i]
            position_out[b, i] = w0 * state[S_X, b, i] + w1 * state[S_XWF, b, i] + w2 * state[S_XWR, b, i]
            speed_out[b, i] = w0 * state[S_VX, b, i] + w1 * state[S_VXWF, b, i] + w2 * state[S_VXWR, b, i]


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FASTMATH)
def advance_car_platoons(
    state,
    params,
    road,
    road_dx,
    road_index,
    drive_torque_nm,
    brake_torque_nm,
    n_substeps,
    dt,
    record_every,
    phase,
    records,
    status,
):
    """Advance all cars of all platoons by ``n_substeps`` steps of ``dt`` seconds.

    ``phase`` is the number of substeps already run modulo ``record_every``; a record is
    written after every substep whose global index is a multiple of ``record_every``, and each
    car's health is checked there and at the end of the call (a failed platoon gets a
    ``STATUS_*`` code and is not advanced any further). Returns the number of records written.
    """
    n_plat = state.shape[1]
    n_car = state.shape[2]
    m = n_plat * n_car
    n_blk = (m + LANES - 1) // LANES
    n_lane = n_blk * LANES
    n_points = road.shape[1]
    # zeros: the packed rows of a one-car tail have lanes no stage writes (they give Fx = 0)
    ws = np.zeros(n_blk * BLOCK)
    lane_road = np.empty(n_lane, dtype=np.int64)
    # the car each lane runs: itself, or for a padding lane a car of the same (last) block
    last_block = (n_blk - 1) * LANES
    lane_car = np.empty(n_lane, dtype=np.int64)
    for c in range(n_lane):
        lane_car[c] = c if c < m else last_block + (c - last_block) % (m - last_block)
    # when the last block's tyres fit one vector, the last two blocks run together; the other
    # blocks run one by one (max(., 0) lets the compiler see that the block offsets, loop
    # indices times BLOCK, are not negative: numba's wrap-around of a negative index would
    # turn the accesses into gathers)
    n_tail = m - last_block
    packed_tail = n_blk >= 2 and n_tail <= LANES // 2
    n_single = max(n_blk - 2 if packed_tail else n_blk, 0)
    for c in range(n_lane):
        j = lane_car[c]
        b = j // n_car
        i = j - b * n_car
        q = _lane(c)
        for v in range(N_STATE):
            ws[q + LANES * v] = state[v, b, i]
        par = q + LANES * _ROW_PARAM
        for v in range(N_PARAM):
            ws[par + LANES * v] = params[v, b, i]
        lane_road[c] = road_index[b]
        td = drive_torque_nm[b, i]
        tb = brake_torque_nm[b, i]
        if not (math.isfinite(td) and math.isfinite(tb)):
            status[b] = STATUS_INPUT
            td = 0.0
            tb = 0.0
        inv_wb = 1.0 / (params[P_A_S, b, i] + params[P_B_S, b, i])
        cst = q + LANES * _ROW_CONST
        ws[cst + LANES * C_INV_MS] = 1.0 / params[P_M_S, b, i]
        ws[cst + LANES * C_INV_IY] = 1.0 / params[P_I_Y, b, i]
        ws[cst + LANES * C_INV_MUF] = 1.0 / params[P_M_UF, b, i]
        ws[cst + LANES * C_INV_MUR] = 1.0 / params[P_M_UR, b, i]
        ws[cst + LANES * C_GRADE_F] = params[P_B_S, b, i] * inv_wb
        ws[cst + LANES * C_GRADE_R] = params[P_A_S, b, i] * inv_wb
        ws[cst + LANES * C_INV_SIGMA] = 1.0 / params[P_SIGMA, b, i]
        mf = mf_kernel_coefficients(
            params[P_FZ0, b, i],
            params[P_PCX1, b, i],
            params[P_PDX1, b, i],
            params[P_PDX2, b, i],
            params[P_PEX1, b, i],
            params[P_PEX2, b, i],
            params[P_PEX3, b, i],
            params[P_PEX4, b, i],
            params[P_PKX1, b, i],
            params[P_PKX2, b, i],
            params[P_PKX3, b, i],
            params[P_PHX1, b, i],
            params[P_PHX2, b, i],
            params[P_PVX1, b, i],
            params[P_PVX2, b, i],
            params[P_LAM_MU, b, i],
            params[P_N_TYRE, b, i],
        )
        for v in range(_N_MF):
            ws[cst + LANES * (C_MF + v)] = mf[v]
        ws[cst + LANES * C_INV_VLOW] = 1.0 / params[P_V_LOW, b, i]
        ws[cst + LANES * C_INV_DX] = 1.0 / road_dx[road_index[b]]
        ws[cst + LANES * C_ROLL] = params[P_F_R, b, i] * params[P_R_W, b, i]
        ws[cst + LANES * C_TDF] = td * params[P_DRIVE_F, b, i]
        ws[cst + LANES * C_TDR] = td - td * params[P_DRIVE_F, b, i]
        ws[cst + LANES * C_TBF] = tb * params[P_BRAKE_F, b, i]
        ws[cst + LANES * C_TBR] = tb - tb * params[P_BRAKE_F, b, i]
        ws[cst + LANES * C_IWF_H] = params[P_I_WF, b, i] / dt
        ws[cst + LANES * C_IWR_H] = params[P_I_WR, b, i] / dt
        # the net demand's direction for forward motion picks the controller: traction control
        # for drive, anti-lock for brake; a controller switched off sees no direction
        net = td - tb
        ws[cst + LANES * C_SC_DIR] = (
            params[P_TCS_ON, b, i] if net > 0.0 else (-params[P_ABS_ON, b, i] if net < 0.0 else 0.0)
        )
    for c in range(n_lane):
        _set_active(ws, c, status[lane_car[c] // n_car] == STATUS_OK, dt)
        # cache every wheel's road segment; the substeps refresh only those of wheels that moved
        _locate_on_road(ws, _lane(c), n_points)
        _refresh_road_segments(ws, c, road[lane_road[c]], True)

    n_rec_max = records.shape[2]
    to_record = record_every - phase
    k_rec = 0
    for _substep in range(n_substeps):
        # ---- stages 1-3 for one block of LANES cars after the other, each a SIMD loop ----
        moved = 0
        for blk in range(n_single):
            q = blk * BLOCK
            for lane in range(LANES):
                _body_and_tyre_loads(ws, q + lane, False)
            for lane in range(LANES):
                _tyre_forces(ws, q + lane)
            for lane in range(LANES):
                moved += _spin_and_integrate(ws, q + lane, n_points, False)
        for blk in range(n_single, n_blk - 1):
            # runs once if packed_tail: the last two blocks together, the tail's stages 1 and 3
            # for its real cars only, at half width (see the module docstring)
            q = blk * BLOCK
            for lane in range(LANES):
                _body_and_tyre_loads(ws, q + lane, False)
            for lane in range(n_tail):
                _body_and_tyre_loads(ws, q + BLOCK + lane, True)
            for lane in range(LANES):
                _tyre_forces_with_packed_next(ws, q + lane)
            for lane in range(LANES):
                moved += _spin_and_integrate(ws, q + lane, n_points, False)
            for lane in range(n_tail):
                moved += _spin_and_integrate(ws, q + BLOCK + lane, n_points, True)
        # ---- the road segments the wheels moved onto (a gather, about once per grid spacing) ----
        if moved:
            for c in range(n_lane):
                _refresh_road_segments(ws, c, road[lane_road[c]], False)
        # ---- records and health checks ----
        to_record -= 1
        if to_record == 0:
            to_record = record_every
            _check_health(ws, lane_car, m, n_car, status, dt)
            if k_rec < n_rec_max:
                _write_records(records, k_rec, ws, m, n_car, last_block if packed_tail else m)
            k_rec += 1
    _check_health(ws, lane_car, m, n_car, status, dt)
    for c in range(m):
        b = c // n_car
        i = c - b * n_car
        q = _lane(c)
        for v in range(N_STATE):
            state[v, b, i] = ws[q + LANES * v]
    return k_rec


@njit(cache=True, inline="always")
def _set_active(ws, c, active, dt):
    """Give car (lane) c the step ``dt``, or, frozen, a zero step: every state update, the
    spin's included, then adds zero (branch-free, so the SIMD loops need no select on it)."""
    par = _lane(c) + LANES * _ROW_PARAM
    cst = _lane(c) + LANES * _ROW_CONST
    h = dt if active else 0.0
    ws[cst + LANES * C_STEP] = h
    ws[cst + LANES * C_H_IWF] = h / ws[par + LANES * P_I_WF]
    ws[cst + LANES * C_H_IWR] = h / ws[par + LANES * P_I_WR]
    ws[cst + LANES * C_SC_H_DUMP] = h * ws[par + LANES * P_SC_DUMP_RATE]
    ws[cst + LANES * C_SC_H_REAPPLY] = h * ws[par + LANES * P_SC_REAPPLY_RATE]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _locate_on_road(ws, q, n_points):
    """The grid position of each wheel of the car whose row 0 is ``ws[q]``.

    Returns how many of its wheels are no longer on their cached segment (the segment index
    is :func:`road_lookup`'s ``min(int(s), n - 2)``, as a float; ``floor`` keeps it in SIMD).
    """
    L = LANES
    wk = q + L * _ROW_WORK
    inv_dx = ws[q + L * (_ROW_CONST + C_INV_DX)]
    sf = _grid_position(ws[q + L * S_XWF], inv_dx, n_points)
    sr = _grid_position(ws[q + L * S_XWR], inv_dx, n_points)
    ws[wk + L * W_GRIDF] = sf
    ws[wk + L * W_GRIDR] = sr
    last_segment = n_points - 2.0
    moved_f = select_min(np.floor(sf), last_segment) != ws[wk + L * W_SEGF]
    moved_r = select_min(np.floor(sr), last_segment) != ws[wk + L * W_SEGR]
    return (1 if moved_f else 0) + (1 if moved_r else 0)


@njit(cache=True, inline="always")
def _refresh_road_segments(ws, c, table, always):
    """Cache the road segment under each wheel of car (lane) c that moved onto another one."""
    L = LANES
    wk = _lane(c) + L * _ROW_WORK
    inv_dx = ws[_lane(c) + L * (_ROW_CONST + C_INV_DX)]
    n = table.shape[0]
    for axle in range(2):
        s = ws[wk + L * (W_GRIDF + axle)]
        # a non-finite wheel position (a blow-up the next health check flags) reads segment 0
        j = min(int(s), n - 2) if math.isfinite(s) else 0
        if always or ws[wk + L * (W_SEGF + axle)] != j:
            dz = table[j + 1, T_Z] - table[j, T_Z]
            ws[wk + L * (W_SEGF + axle)] = j
            ws[wk + L * (W_Z0F + axle)] = table[j, T_Z]
            ws[wk + L * (W_DZF + axle)] = dz
            ws[wk + L * (W_SLF + axle)] = dz * inv_dx
            ws[wk + L * (W_SG0F + axle)] = table[j, T_SIN]
            ws[wk + L * (W_DSGF + axle)] = table[j + 1, T_SIN] - table[j, T_SIN]
            ws[wk + L * (W_CG0F + axle)] = table[j, T_COS]
            ws[wk + L * (W_DCGF + axle)] = table[j + 1, T_COS] - table[j, T_COS]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _body_and_tyre_loads(ws, q, packed):
    """Stage 1 for the car whose row 0 is ``ws[q]``: the road under the wheels, kinematics,
    suspension, vertical tyre forces. Every access is ``ws[q + constant]``, so the compiler
    can prove the rows distinct and turn the loop over the lanes of a block into SIMD code.
    ``packed`` (a constant at each call) is True for a packed tail, whose slips and loads go to
    the packed rows (front in this lane, rear half a block further on)."""
    L = LANES
    par = q + L * _ROW_PARAM
    cst = q + L * _ROW_CONST
    wk = q + L * _ROW_WORK
    # the road under each wheel: road_lookup's interpolation on the cached segment
    ff = ws[wk + L * W_GRIDF] - ws[wk + L * W_SEGF]
    fr = ws[wk + L * W_GRIDR] - ws[wk + L * W_SEGR]
    zrf = ws[wk + L * W_Z0F] + ff * ws[wk + L * W_DZF]
    zrr = ws[wk + L * W_Z0R] + fr * ws[wk + L * W_DZR]
    ws[wk + L * W_SGF] = ws[wk + L * W_SG0F] + ff * ws[wk + L * W_DSGF]
    ws[wk + L * W_SGR] = ws[wk + L * W_SG0R] + fr * ws[wk + L * W_DSGR]
    ws[wk + L * W_CGF] = ws[wk + L * W_CG0F] + ff * ws[wk + L * W_DCGF]
    ws[wk + L * W_CGR] = ws[wk + L * W_CG0R] + fr * ws[wk + L * W_DCGR]
    a_s = ws[par + L * P_A_S]
    b_s = ws[par + L * P_B_S]
    h_att = ws[par + L * P_H_ATT]
    z = ws[q + L * S_Z]
    om = ws[q + L * S_PITCH_RATE]
    zwf = ws[q + L * S_ZWF]
    zwr = ws[q + L * S_ZWR]
    vxwf = ws[q + L * S_VXWF]
    vxwr = ws[q + L * S_VXWR]
    vzwf = ws[q + L * S_VZWF]
    vzwr = ws[q + L * S_VZWR]
    s_th, c_th = small_angle_sin_cos(ws[q + L * S_PITCH])
    # attachment points relative to the carbody CG: body frame (a_s, -h_att), (-b_s, -h_att)
    rxf = a_s * c_th - h_att * s_th
    rzf = -a_s * s_th - h_att * c_th
    rxr = -b_s * c_th - h_att * s_th
    rzr = b_s * s_th - h_att * c_th
    # vertical suspension force: compression positive, pushes the body up;
    # longitudinal suspension force: on the wheel, +x
    szf = z + rzf + h_att - zwf
    szr = z + rzr + h_att - zwr
    vz = ws[q + L * S_VZ]
    fszf = ws[par + L * P_FS0F] - ws[par + L * P_KZF] * szf - ws[par + L * P_CZF] * (vz - rxf * om - vzwf)
    fszr = ws[par + L * P_FS0R] - ws[par + L * P_KZR] * szr - ws[par + L * P_CZR] * (vz - rxr * om - vzwr)
    x = ws[q + L * S_X]
    vx = ws[q + L * S_VX]
    kx = ws[par + L * P_KX]
    cx = ws[par + L * P_CX]
    fsxf = kx * (x + rxf - ws[q + L * S_XWF]) + cx * (vx + rzf * om - vxwf)
    fsxr = kx * (x + rxr - ws[q + L * S_XWR]) + cx * (vx + rzr * om - vxwr)
    # tyre vertical: unilateral spring-damper, force only in compression
    # (no load inside a conditional expression: a conditional load cannot be vectorised)
    kt = ws[par + L * P_KT]
    ct = ws[par + L * P_CT]
    slf = ws[wk + L * W_SLF]
    slr = ws[wk + L * W_SLR]
    compf = ws[par + L * P_DT0F] + zrf - zwf
    compr = ws[par + L * P_DT0R] + zrr - zwr
    ftzf = select_max(kt * compf + ct * (slf * vxwf - vzwf), 0.0) if compf > 0.0 else 0.0
    ftzr = select_max(kt * compr + ct * (slr * vxwr - vzwr), 0.0) if compr > 0.0 else 0.0
    ws[wk + L * W_FSZF] = fszf
    ws[wk + L * W_FSZR] = fszr
    ws[wk + L * W_FSXF] = fsxf
    ws[wk + L * W_FSXR] = fsxr
    ws[wk + L * W_FTZF] = ftzf
    ws[wk + L * W_FTZR] = ftzr
    ws[wk + L * W_MOMENT] = -rzf * fsxf - rxf * fszf - rzr * fsxr - rxr * fszr
    ws[wk + L * W_SZF] = szf
    ws[wk + L * W_SZR] = szr
    inv_sigma = ws[cst + L * C_INV_SIGMA]
    kapf = ws[q + L * S_DEFL_F] * inv_sigma
    kapr = ws[q + L * S_DEFL_R] * inv_sigma
    if packed:
        half = L // 2
        ws[wk + L * W_KAPP] = kapf
        ws[wk + L * W_KAPP + half] = kapr
        ws[wk + L * W_FZP] = ftzf
        ws[wk + L * W_FZP + half] = ftzr
    else:
        ws[wk + L * W_KAPF] = kapf
        ws[wk + L * W_KAPR] = kapr


@njit(cache=True, inline="always")
def _tyre_coefficients(ws, q):
    """The Magic Formula coefficients of the car whose row 0 is ``ws[q]`` (MF_KERNEL_FIELDS;
    spelled out, because numba builds a tuple only from a fixed number of elements)."""
    k = q + LANES * (_ROW_CONST + C_MF)
    L = LANES
    return (
        ws[k],
        ws[k + L],
        ws[k + 2 * L],
        ws[k + 3 * L],
        ws[k + 4 * L],
        ws[k + 5 * L],
        ws[k + 6 * L],
        ws[k + 7 * L],
        ws[k + 8 * L],
        ws[k + 9 * L],
        ws[k + 10 * L],
        ws[k + 11 * L],
        ws[k + 12 * L],
        ws[k + 13 * L],
        ws[k + 14 * L],
        ws[k + 15 * L],
        ws[k + 16 * L],
        ws[k + 17 * L],
        ws[k + 18 * L],
    )


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _tyre_forces(ws, q):
    """Stage 2 (SIMD): the Magic Formula for the front and rear tyres of one car."""
    L = LANES
    wk = q + L * _ROW_WORK
    # axle loads in, axle forces out (the coefficients are the axle's, see mf_kernel_coefficients)
    fxf, fxr = magic_formula_fx_pair(
        ws[wk + L * W_KAPF], ws[wk + L * W_FTZF], ws[wk + L * W_KAPR], ws[wk + L * W_FTZR], _tyre_coefficients(ws, q)
    )
    ws[wk + L * W_FXF] = fxf
    ws[wk + L * W_FXR] = fxr


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _tyre_forces_with_packed_next(ws, q):
    """Stage 2 (SIMD) for a lane of a block and of the next block, a packed tail, whose four
    tyres are one vector in the packed rows (the padding lanes of the upper half hold the
    coefficients of the rear tyres). ``W_FXP`` gets the result."""
    L = LANES
    qn = q + BLOCK
    wk = q + L * _ROW_WORK
    wn = qn + L * _ROW_WORK
    fxf, fxr, fx_packed = magic_formula_fx_triple(
        ws[wk + L * W_KAPF],
        ws[wk + L * W_FTZF],
        ws[wk + L * W_KAPR],
        ws[wk + L * W_FTZR],
        _tyre_coefficients(ws, q),
        ws[wn + L * W_KAPP],
        ws[wn + L * W_FZP],
        _tyre_coefficients(ws, qn),
    )
    ws[wk + L * W_FXF] = fxf
    ws[wk + L * W_FXR] = fxr
    ws[wn + L * W_FXP] = fx_packed


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _spin_and_integrate(ws, q, n_points, packed):
    """Stage 3 (SIMD): wheel spin, accelerations, one semi-implicit Euler step; then where the
    wheels are on the road (returns :func:`_locate_on_road`'s count of wheels that moved).
    ``packed`` (a constant at each call): the tyre forces are in ``W_FXP`` (front in this lane,
    rear half a block further on), and their final values go back there."""
    L = LANES
    par = q + L * _ROW_PARAM
    cst = q + L * _ROW_CONST
    wk = q + L * _ROW_WORK
    fx_at_f = wk + L * W_FXP if packed else wk + L * W_FXF
    fx_at_r = wk + L * W_FXP + L // 2 if packed else wk + L * W_FXR
    r_w = ws[par + L * P_R_W]
    vxwf = ws[q + L * S_VXWF]
    vxwr = ws[q + L * S_VXWR]
    wf = ws[q + L * S_OMEGA_F]
    wr = ws[q + L * S_OMEGA_R]
    ftzf = ws[wk + L * W_FTZF]
    ftzr = ws[wk + L * W_FTZR]
    # low-speed contact damping on the slip speed (Pacejka's low-speed correction)
    c_low = ws[par + L * P_C_LOW]
    inv_vlow = ws[cst + L * C_INV_VLOW]
    qf = vxwf * inv_vlow
    qr = vxwr * inv_vlow
    gf = select_max(1.0 - qf * qf, 0.0)
    gr = select_max(1.0 - qr * qr, 0.0)
    fxf = ws[fx_at_f] + c_low * gf * gf * (wf * r_w - vxwf)
    fxr = ws[fx_at_r] + c_low * gr * gr * (wr * r_w - vxwr)
    # the slip controllers: each axle's factor for this substep from its wheel's slip speed
    # against the axle's speed as the last substep left them (dump, hold or reapply); it scales
    # the axle's demanded torques
    sc_dir = ws[cst + L * C_SC_DIR]
    sc_dump = ws[par + L * P_SC_DUMP]
    sc_reapply = ws[par + L * P_SC_REAPPLY]
    sc_floor = ws[par + L * P_SC_V_FLOOR]
    sc_h_dump = ws[cst + L * C_SC_H_DUMP]
    sc_h_reapply = ws[cst + L * C_SC_H_REAPPLY]
    lam_f = slip_control_factor(
        ws[q + L * S_SLIP_CONTROL_F],
        wf * r_w - vxwf,
        vxwf,
        sc_dir,
        sc_dump,
        sc_reapply,
        sc_floor,
        sc_h_dump,
        sc_h_reapply,
    )
    lam_r = slip_control_factor(
        ws[q + L * S_SLIP_CONTROL_R],
        wr * r_w - vxwr,
        vxwr,
        sc_dir,
        sc_dump,
        sc_reapply,
        sc_floor,
        sc_h_dump,
        sc_h_reapply,
    )
    ws[q + L * S_SLIP_CONTROL_F] = lam_f
    ws[q + L * S_SLIP_CONTROL_R] = lam_r
    # wheel spin: drive torque explicit; brake and rolling resistance as implicit Coulomb torques
    t_df = lam_f * ws[cst + L * C_TDF]
    t_dr = lam_r * ws[cst + L * C_TDR]
    t_bf = lam_f * ws[cst + L * C_TBF]
    t_br = lam_r * ws[cst + L * C_TBR]
    roll = ws[cst + L * C_ROLL]
    rrf = roll * ftzf
    rrr = roll * ftzr
    # the brake's share of the applied Coulomb torque reacts on the carbody (rolling resistance
    # reacts on the road); the shares do not wait for the spin update
    brake_share_f = t_bf / (t_bf + rrf) if t_bf > 0.0 else 0.0
    brake_share_r = t_br / (t_br + rrr) if t_br > 0.0 else 0.0
    wf_new, tcf = _coulomb_spin_step(wf, t_df - fxf * r_w, t_bf + rrf, ws[cst + L * C_H_IWF], ws[cst + L * C_IWF_H])
    wr_new, tcr = _coulomb_spin_step(wr, t_dr - fxr * r_w, t_br + rrr, ws[cst + L * C_H_IWR], ws[cst + L * C_IWR_H])
    tb_app = tcf * brake_share_f + tcr * brake_share_r
    # grade at the carbody CG, interpolated between the axles
    g = ws[par + L * P_G]
    sgf = ws[wk + L * W_SGF]
    sgr = ws[wk + L * W_SGR]
    cgf = ws[wk + L * W_CGF]
    cgr = ws[wk + L * W_CGR]
    grade_f = ws[cst + L * C_GRADE_F]
    grade_r = ws[cst + L * C_GRADE_R]
    sgc = sgf * grade_f + sgr * grade_r
    cgc = cgf * grade_f + cgr * grade_r
    fsxf = ws[wk + L * W_FSXF]
    fsxr = ws[wk + L * W_FSXR]
    fszf = ws[wk + L * W_FSZF]
    fszr = ws[wk + L * W_FSZR]
    inv_ms = ws[cst + L * C_INV_MS]
    inv_muf = ws[cst + L * C_INV_MUF]
    inv_mur = ws[cst + L * C_INV_MUR]
    vx = ws[q + L * S_VX]
    ax = (-fsxf - fsxr - ws[par + L * P_CDA] * vx * abs(vx)) * inv_ms - g * sgc
    az = (fszf + fszr) * inv_ms - g * cgc
    alpha = (ws[wk + L * W_MOMENT] - t_df - t_dr + tb_app) * ws[cst + L * C_INV_IY]
    axwf = (fxf + fsxf) * inv_muf - g * sgf
    azwf = (ftzf - fszf) * inv_muf - g * cgf
    axwr = (fxr + fsxr) * inv_mur - g * sgr
    azwr = (ftzr - fszr) * inv_mur - g * cgr
    # a frozen (failed) car integrates with a zero step, branch-free so the loop stays SIMD
    hj = ws[cst + L * C_STEP]
    # semi-implicit Euler: velocities first, positions with the new velocities
    vx += hj * ax
    vz = ws[q + L * S_VZ] + hj * az
    om = ws[q + L * S_PITCH_RATE] + hj * alpha
    vxwf += hj * axwf
    vzwf = ws[q + L * S_VZWF] + hj * azwf
    vxwr += hj * axwr
    vzwr = ws[q + L * S_VZWR] + hj * azwr
    ws[q + L * S_VX] = vx
    ws[q + L * S_VZ] = vz
    ws[q + L * S_PITCH_RATE] = om
    ws[q + L * S_VXWF] = vxwf
    ws[q + L * S_VZWF] = vzwf
    ws[q + L * S_VXWR] = vxwr
    ws[q + L * S_VZWR] = vzwr
    ws[q + L * S_OMEGA_F] = wf_new
    ws[q + L * S_OMEGA_R] = wr_new
    ws[q + L * S_X] += hj * vx
    ws[q + L * S_Z] += hj * vz
    ws[q + L * S_PITCH] += hj * om
    ws[q + L * S_XWF] += hj * vxwf
    ws[q + L * S_ZWF] += hj * vzwf
    ws[q + L * S_XWR] += hj * vxwr
    ws[q + L * S_ZWR] += hj * vzwr
    # tyre deflection relaxation, decay term implicit
    inv_sigma = ws[cst + L * C_INV_SIGMA]
    ws[q + L * S_DEFL_F] = (ws[q + L * S_DEFL_F] + hj * (wf_new * r_w - vxwf)) / (1.0 + hj * abs(vxwf) * inv_sigma)
    ws[q + L * S_DEFL_R] = (ws[q + L * S_DEFL_R] + hj * (wr_new * r_w - vxwr)) / (1.0 + hj * abs(vxwr) * inv_sigma)
    # kept for the records
    ws[fx_at_f] = fxf
    ws[fx_at_r] = fxr
    ws[wk + L * W_AX] = ax
    ws[wk + L * W_AZ] = az
    ws[wk + L * W_ALPHA] = alpha
    ws[wk + L * W_TBAPP] = tb_app
    return _locate_on_road(ws, q, n_points)


@njit(cache=True)
def _check_health(ws, lane_car, m, n_car, status, dt):
    """Flag each platoon with a non-finite or implausible car and stop advancing it (and the
    padding lanes that repeat its cars)."""
    for c in range(m):
        q = _lane(c)
        b = c // n_car
        if status[b] != STATUS_OK:
            continue
        wk = q + LANES * _ROW_WORK
        code = STATUS_OK
        for v in range(N_STATE):
            if not math.isfinite(ws[q + LANES * v]):
                code = STATUS_NONFINITE
        if code == STATUS_OK and abs(ws[q + LANES * S_PITCH]) > 0.35:
            code = STATUS_PITCH
        if code == STATUS_OK and (abs(ws[wk + LANES * W_SZF]) > 0.5 or abs(ws[wk + LANES * W_SZR]) > 0.5):
            code = STATUS_SUSPENSION
        if code != STATUS_OK:
            status[b] = code
            for lane in range(lane_car.size):
                if lane_car[lane] // n_car == b:
                    _set_active(ws, lane, False, dt)


@njit(cache=True)
def _write_records(records, k_rec, ws, m, n_car, first_packed):
    """Record every car; cars from ``first_packed`` on are a packed tail (forces in W_FXP)."""
    for c in range(m):
        b = c // n_car
        i = c - b * n_car
        q = _lane(c)
        cst = q + LANES * _ROW_CONST
        wk = q + LANES * _ROW_WORK
        R = records[b, i, k_rec]
        R[R_X] = ws[q + LANES * S_X]
        R[R_V] = ws[q + LANES * S_VX]
        R[R_Z] = ws[q + LANES * S_Z]
        R[R_PITCH] = ws[q + LANES * S_PITCH]
        R[R_AX] = ws[wk + LANES * W_AX]
        R[R_AZ] = ws[wk + LANES * W_AZ]
        R[R_PITCH_ACC] = ws[wk + LANES * W_ALPHA]
        if c < first_packed:
            R[R_FX_F] = ws[wk + LANES * W_FXF]
            R[R_FX_R] = ws[wk + LANES * W_FXR]
        else:
            R[R_FX_F] = ws[wk + LANES * W_FXP]
            R[R_FX_R] = ws[wk + LANES * W_FXP + LANES // 2]
        R[R_FZ_F] = ws[wk + LANES * W_FTZF]
        R[R_FZ_R] = ws[wk + LANES * W_FTZR]
        R[R_FSZ_F] = ws[wk + LANES * W_FSZF]
        R[R_FSZ_R] = ws[wk + LANES * W_FSZR]
        R[R_FSX_F] = ws[wk + LANES * W_FSXF]
        R[R_FSX_R] = ws[wk + LANES * W_FSXR]
        R[R_SLIP_F] = ws[q + LANES * S_DEFL_F] * ws[cst + LANES * C_INV_SIGMA]
        R[R_SLIP_R] = ws[q + LANES * S_DEFL_R] * ws[cst + LANES * C_INV_SIGMA]
        R[R_OMEGA_F] = ws[q + LANES * S_OMEGA_F]
        R[R_OMEGA_R] = ws[q + LANES * S_OMEGA_R]
        # the drive torque applied: the demand times the factors of the substep just run
        R[R_DRIVE] = (
            ws[q + LANES * S_SLIP_CONTROL_F] * ws[cst + LANES * C_TDF]
            + ws[q + LANES * S_SLIP_CONTROL_R] * ws[cst + LANES * C_TDR]
        )
        R[R_BRAKE] = ws[wk + LANES * W_TBAPP]
        R[R_SLIP_CONTROL_F] = ws[q + LANES * S_SLIP_CONTROL_F]
        R[R_SLIP_CONTROL_R] = ws[q + LANES * S_SLIP_CONTROL_R]
