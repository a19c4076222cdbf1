"""Compiled dynamics of train platoons: every carriage of B platoons advanced by n substeps in one call.

A platoon is a row of N carriages (for example 3 trains x 6 carriages = 18); ``coupled[b, i]``
says whether carriage i is coupled to carriage i + 1 (the same train) or not (the next train).

Each carriage (2D: x, z and pitch for every body):

- carbody (x, z, pitch), two bogies (x, z, pitch), four wheelsets (x, z, spin);
- secondary suspension bogie-carbody and primary suspension wheelset-bogie, each a vertical and
  a longitudinal spring-damper, attached at their real heights so that longitudinal forces pitch
  the bodies;
- wheel-rail contact per wheelset: a unilateral vertical spring-damper (80 MN/m) on the track
  irregularity and the Polach creep force for the longitudinal direction;
- traction and dynamic brake as motor torque on the wheelsets of motor carriages (reaction on the
  bogie frame), friction brake as a Coulomb torque on every wheelset (reaction on the bogie frame);
- Davis running resistance (lead carriage of each train with its own C), Roeckl curving
  resistance from the track curvature, gravity with the grade;
- polymer draft-gear couplers between the carbody ends of coupled carriages.
- wheel-slide protection and anti-slip control (:mod:`.slip_control`) per wheelset and substep:
  a modulation factor in [0, 1] (state ``S_SLIP_CONTROL + j``, the factor of the last substep)
  multiplies the wheelset's motor torque (traction or dynamic brake) and friction-brake capacity;
  at the start of each substep it dumps, holds or reapplies on the slip speed the previous one
  left (branch-free; exactly 1 while the wheelset is within adhesion, so normal braking and
  traction are unchanged).

Layout: ``state[S_*, b, i]`` (N_STATE, B, N); ``params[P_*, b, i]`` (N_PARAM, B, N) from
:func:`rail_param_vector`; ``track[r, j, T_*]`` (R, n, N_TABLE) on a uniform grid of spacing
``track_dx[r]``; inputs per carriage and call: ``traction_force_n`` (at the rail, positive
traction, negative dynamic brake; split equally over the four wheelsets of a motor carriage) and
``brake_force_n`` (friction brake at the rail, >= 0, over all four wheelsets).

Coordinates: x along the track, z normal to it, pitch positive nose-down, vertical positions as
displacements from static equilibrium on level track (so a state of zeros with the nominal x is
the carriage at rest). Sign conventions: creep force positive when it pushes the wheelset
forward (traction); creepage ``s = (Omega r - v) / max(|v|, v_floor)``; coupler deflection
positive in extension and force positive in tension (see :mod:`.coupler`). A coupler behind the
last motor carriage is in tension under traction (F > 0) and in compression under dynamic
braking (F < 0); with distributed traction (T-M-M-M-M-T) the couplers ahead of the first motor
carriage see the opposite sign, because the motor carriages push the leading trailer.

Integration: semi-implicit Euler, with the wheel-rail creep treated linearly implicitly. The
creep force's slope by slip velocity grows like 1/speed; explicit integration then flips its sign
every substep at low speed (while staying bounded). Here the slip velocity ``xi = Omega r - v`` of
each wheelset is advanced by a linearised backward-Euler step using the Polach slope,
``dxi = h (r a_spin - a_x - mu F) / (1 + h mu dF/dxi)`` with ``mu = r^2/I + 1/m``, and the creep
force consistent with that step drives both the spin and the wheelset's longitudinal motion. The
friction brake is a Coulomb torque: a wheelset it can hold is locked (Omega = 0) and the creep
force is then solved with the locked wheel. ``implicit_creep = 0`` switches to the plain explicit
creep force (for demonstrations and tests only).

Performance. The kernel copies the carriages into a workspace of blocks of ``LANES`` carriages
(``ws[block][row][lane]``: state, parameters, derived constants and scratch of LANES carriages,
row by row) and runs every substep block by block as three SIMD loops over the lanes, one lane
per carriage: (1) the rear coupler, both bogies' secondary suspension and their wheelsets'
primary suspension, contact and creepage; (2) Polach's creep force and slope, two wheelsets'
chains side by side; (3) the linearly implicit creep step and the brake (branch-free: every
candidate solution is evaluated, the brake logic selects), then one semi-implicit Euler step of
the wheelsets, bogies and carbody, and the carbody's coupler ends for the next substep. Every
access in them is ``ws[q + constant]`` (bogie and wheelset indices are literals in those
functions, never loop variables), so the compiler proves the rows distinct and turns each loop
into AVX2 code. The couplers join neighbouring lanes and blocks: the rows they read at a
neighbour's offset have spare slots that scalar copies keep current (see :data:`W_X_FRONT`).

The track is a gather: each body caches the grid segment it is on (with Roeckl's resistance,
the curvature being constant over a segment) and the scalar refresh runs only for the
carriages of a block that moved onto another segment, about once per grid spacing. Results are
independent of the layout and bit-identical from call to call; the fastmath flags allow
contraction and reciprocals but not reassociation, which would reorder the sums of positions
(``(x_bogie + lever) - x_wheelset``, 100 m apart from the origin) whose rounding the stiff
suspension and contact springs amplify, and move the kernel away from the reference. What the
SIMD loops must avoid, because any of it makes LLVM's loop vectoriser give up: numba's builtin
``min``/``max`` (:func:`.fastmath.select_min`/``select_max`` instead), loads inside a conditional
expression, libm calls, a loop over bodies inside the lane loop, and scalar code between the
stage loops whose indices may be negative (numba's wrap-around).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .coupler import draft_gear_force
from .fastmath import select_max, select_min
from .polach import polach_creep_force_and_slope_pair
from .rail_params import RailCarriageParams, TrainParams, contact_constants
from .rail_resistance import KMH_PER_MPS, roeckl_specific_resistance_n_per_kn
from .slip_control import slip_control_factor

# ---- state (per carriage) ----
S_XC, S_ZC, S_THC, S_VXC, S_VZC, S_OMC = range(6)
S_BOGIE = 6  # bogie k (0 front, 1 rear) at S_BOGIE + 6 k: x, z, pitch, vx, vz, pitch rate
S_WHEELSET = 18  # wheelset j (0..3 front to rear) at S_WHEELSET + 5 j: x, z, vx, vz, spin
B_X, B_Z, B_TH, B_VX, B_VZ, B_OM = range(6)
W_X, W_Z, W_VX, W_VZ, W_SPIN = range(5)
S_SLIP_CONTROL = 38  # wheelset j's slip-control (WSP / anti-slip) modulation factor at S_SLIP_CONTROL + j
N_STATE = 42


def state_names() -> tuple[str, ...]:
    names = [
        "carbody_x_m",
        "carbody_z_m",
        "carbody_pitch_rad",
        "carbody_vx_mps",
        "carbody_vz_mps",
        "carbody_pitch_rate_radps",
    ]
    for k in range(2):
        names += [f"bogie{k + 1}_{n}" for n in ("x_m", "z_m", "pitch_rad", "vx_mps", "vz_mps", "pitch_rate_radps")]
    for j in range(4):
        names += [f"wheelset{j + 1}_{n}" for n in ("x_m", "z_m", "vx_mps", "vz_mps", "spin_radps")]
    names += [f"wheelset{j + 1}_slip_control" for j in range(4)]
    return tuple(names)


STATE_NAMES = state_names()
assert len(STATE_NAMES) == N_STATE

# ---- parameters (per carriage) ----
_PARAM_NAMES = (
    "m_c",
    "i_c",
    "m_b",
    "i_b",
    "m_w",
    "i_w",
    "r_w",
    "half_bogie",
    "half_wheelbase",
    "half_length",
    "dz_sec_c",
    "dz_sec_b",
    "dz_pri_b",
    "dz_cpl",  # attachment heights relative to the body CGs
    "kz_p",
    "cz_p",
    "kx_p",
    "cx_p",
    "kz_s",
    "cz_s",
    "kx_s",
    "cx_s",
    "k_ct",
    "c_ct",
    "f0_sec",
    "f0_pri",
    "d0_ct",  # static preloads and contact deflection
    "motor",
    "davis_a",
    "davis_b",
    "davis_c",
    "davis_band",
    "g",
    "cp_a",
    "cp_b",
    "c11",
    "k_a",
    "k_s",
    "mu0",
    "a_ratio",
    "b_sm",
    "shear",  # Polach (one wheel)
    "v_floor",
    "cg_slack",
    "cg_travel",
    "cg_k0",
    "cg_k3",
    "cg_eta",
    "cg_vt",
    "cg_c",
    "cg_klock",
    "cg_engage",  # coupler
    "sc_brakes_on",
    "sc_traction_on",
    "sc_dump",
    "sc_reapply",
    "sc_v_floor",
    "sc_dump_rate",  # slip control
    "sc_reapply_rate",
)
(
    P_M_C,
    P_I_C,
    P_M_B,
    P_I_B,
    P_M_W,
    P_I_W,
    P_R_W,
    P_HALF_BOGIE,
    P_HALF_WHEELBASE,
    P_HALF_LENGTH,
    P_DZ_SEC_C,
    P_DZ_SEC_B,
    P_DZ_PRI_B,
    P_DZ_CPL,
    P_KZ_P,
    P_CZ_P,
    P_KX_P,
    P_CX_P,
    P_KZ_S,
    P_CZ_S,
    P_KX_S,
    P_CX_S,
    P_K_CT,
    P_C_CT,
    P_F0_SEC,
    P_F0_PRI,
    P_D0_CT,
    P_MOTOR,
    P_DAVIS_A,
    P_DAVIS_B,
    P_DAVIS_C,
    P_DAVIS_BAND,
    P_G,
    P_CP_A,
    P_CP_B,
    P_C11,
    P_K_A,
    P_K_S,
    P_MU0,
    P_A_RATIO,
    P_B_SM,
    P_SHEAR,
    P_V_FLOOR,
    P_CG_SLACK,
    P_CG_TRAVEL,
    P_CG_K0,
    P_CG_K3,
    P_CG_ETA,
    P_CG_VT,
    P_CG_C,
    P_CG_KLOCK,
    P_CG_ENGAGE,
    P_SC_BRAKES_ON,
    P_SC_TRACTION_ON,
    P_SC_DUMP,
    P_SC_REAPPLY,
    P_SC_V_FLOOR,
    P_SC_DUMP_RATE,
    P_SC_REAPPLY_RATE,
) = range(len(_PARAM_NAMES))
N_PARAM = len(_PARAM_NAMES)

# ---- track table columns ----
T_Z, T_SLOPE, T_SIN, T_COS, T_CURV = range(5)
N_TABLE = 5

# ---- records (per carriage) ----
RECORD_NAMES = (
    "x_m",
    "v_mps",
    "z_m",
    "pitch_rad",
    "ax_mps2",
    "az_mps2",
    "pitch_acc_radps2",
    "coupler_front_force_n",
    "coupler_front_deflection_m",
    "coupler_rear_force_n",
    "coupler_rear_deflection_m",
    "wr_fz_1_n",
    "wr_fz_2_n",
    "wr_fz_3_n",
    "wr_fz_4_n",
    "wr_fx_1_n",
    "wr_fx_2_n",
    "wr_fx_3_n",
    "wr_fx_4_n",
    "creepage_1",
    "creepage_2",
    "creepage_3",
    "creepage_4",
    "secondary_fz_1_n",
    "secondary_fz_2_n",
    "traction_force_n",
    "brake_force_n",
    "slip_control_1",
    "slip_control_2",
    "slip_control_3",
    "slip_control_4",
)
(
    R_X,
    R_V,
    R_Z,
    R_PITCH,
    R_AX,
    R_AZ,
    R_PITCH_ACC,
    R_CPL_F_FRONT,
    R_CPL_D_FRONT,
    R_CPL_F_REAR,
    R_CPL_D_REAR,
    R_FZ1,
    R_FZ2,
    R_FZ3,
    R_FZ4,
    R_FX1,
    R_FX2,
    R_FX3,
    R_FX4,
    R_S1,
    R_S2,
    R_S3,
    R_S4,
    R_SEC1,
    R_SEC2,
    R_TRACTION,
    R_BRAKE,
    R_SC1,
    R_SC2,
    R_SC3,
    R_SC4,
) = range(len(RECORD_NAMES))
N_REC = len(RECORD_NAMES)

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_PITCH = 2
STATUS_SUSPENSION = 3
STATUS_INPUT = 4
STATUS_MESSAGES = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "non-finite state (numerical blow-up)",
    STATUS_PITCH: "carbody or bogie pitch beyond 0.35 rad (numerical blow-up)",
    STATUS_SUSPENSION: "suspension deflection beyond 0.3 m (numerical blow-up or derailment)",
    STATUS_INPUT: "non-finite traction or brake demand",
}

#: speed below which creepage is referred to this floor instead of the speed itself [m/s]
CREEP_SPEED_FLOOR_MPS = 0.05


def rail_param_vector(
    c: RailCarriageParams, motor: bool, lead: bool, train: TrainParams, rail: str | None = None
) -> np.ndarray:
    """The kernel's parameter column of one carriage (length :data:`N_PARAM`).

    ``motor``: the carriage has traction motors; ``lead``: it leads its train (Davis C times
    the lead-car multiplier); ``rail``: "dry"/"wet" overrides the train's Polach set.
    """
    from .._validation import check_choice
    from .polach import POLACH_DRY, POLACH_WET

    if rail is not None:
        check_choice("rail_param_vector", "rail", rail, ("dry", "wet"))
    polach = train.polach if rail is None else (POLACH_DRY if rail == "dry" else POLACH_WET)
    g = c.gravity_mps2
    a_m, b_m, c11 = contact_constants(c, polach)
    f0_sec = 0.5 * c.carbody_mass_kg * g
    f0_pri = 0.5 * (f0_sec + c.bogie_mass_kg * g)
    cpl = train.coupler
    sc = train.slip_control
    d_a, d_b, d_c = c.davis.coefficients(lead_car=lead)
    v = dict(
        m_c=c.carbody_mass_kg,
        i_c=c.carbody_pitch_inertia_kgm2,
        m_b=c.bogie_mass_kg,
        i_b=c.bogie_pitch_inertia_kgm2,
        m_w=c.wheelset_mass_kg,
        i_w=c.wheelset_spin_inertia_kgm2,
        r_w=c.wheel_radius_m,
        half_bogie=0.5 * c.bogie_centre_spacing_m,
        half_wheelbase=0.5 * c.wheelset_spacing_m,
        half_length=0.5 * c.length_m,
        dz_sec_c=c.secondary_height_m - c.carbody_cg_height_m,
        dz_sec_b=c.secondary_height_m - c.bogie_cg_height_m,
        dz_pri_b=c.wheel_radius_m - c.bogie_cg_height_m,
        dz_cpl=c.coupler_height_m - c.carbody_cg_height_m,
        kz_p=c.primary_vertical_stiffness_npm,
        cz_p=c.primary_vertical_damping_nspm,
        kx_p=c.primary_longitudinal_stiffness_npm,
        cx_p=c.primary_longitudinal_damping_nspm,
        kz_s=c.secondary_vertical_stiffness_npm,
        cz_s=c.secondary_vertical_damping_nspm,
        kx_s=c.secondary_longitudinal_stiffness_npm,
        cx_s=c.secondary_longitudinal_damping_nspm,
        k_ct=c.contact_stiffness_npm,
        c_ct=c.contact_damping_nspm,
        f0_sec=f0_sec,
        f0_pri=f0_pri,
        d0_ct=(f0_pri + c.wheelset_mass_kg * g) / c.contact_stiffness_npm,
        motor=1.0 if motor else 0.0,
        davis_a=d_a,
        davis_b=d_b,
        davis_c=d_c,
        davis_band=c.davis.static_band_mps,
        g=g,
        cp_a=a_m,
        cp_b=b_m,
        c11=c11,
        k_a=polach.k_a,
        k_s=polach.k_s,
        mu0=polach.mu0,
        a_ratio=polach.a_ratio,
        b_sm=polach.b_sm,
        shear=polach.shear_modulus_pa,
        v_floor=CREEP_SPEED_FLOOR_MPS,
        cg_slack=cpl.slack_m,
        cg_travel=cpl.travel_m,
        cg_k0=cpl.initial_stiffness_npm,
        cg_k3=cpl.hardening_npm3,
        cg_eta=cpl.unloading_ratio,
        cg_vt=cpl.switch_velocity_mps,
        cg_c=cpl.damping_nspm,
        cg_klock=cpl.lockup_stiffness_npm,
        cg_engage=cpl.damping_engagement_m,
        sc_brakes_on=1.0 if sc.brakes else 0.0,
        sc_traction_on=1.0 if sc.traction else 0.0,
        sc_dump=sc.dump_slip,
        sc_reapply=sc.reapply_slip,
        sc_v_floor=sc.speed_floor_mps,
        sc_dump_rate=sc.dump_rate_per_s,
        sc_reapply_rate=sc.reapply_rate_per_s,
    )
    return np.array([v[n] for n in _PARAM_NAMES], dtype=np.float64)


def carriage_rest_state(c: RailCarriageParams, x_m: float = 0.0, v_mps: float = 0.0) -> np.ndarray:
    """A carriage at static equilibrium on level track, carbody centre at ``x_m``, rolling at ``v_mps``."""
    s = np.zeros(N_STATE)
    s[S_XC] = x_m
    s[S_VXC] = v_mps
    hb, hw = 0.5 * c.bogie_centre_spacing_m, 0.5 * c.wheelset_spacing_m
    for k, sb in enumerate((1.0, -1.0)):
        o = S_BOGIE + 6 * k
        s[o + B_X] = x_m + sb * hb
        s[o + B_VX] = v_mps
        for q, sw in enumerate((1.0, -1.0)):
            w = S_WHEELSET + 5 * (2 * k + q)
            s[w + W_X] = x_m + sb * hb + sw * hw
            s[w + W_VX] = v_mps
            s[w + W_SPIN] = v_mps / c.wheel_radius_m
    s[S_SLIP_CONTROL : S_SLIP_CONTROL + 4] = 1.0  # motors and brakes as demanded
    return s


@njit(cache=True, inline="always")
def track_lookup(table, inv_dx, x):
    """Irregularity [m], its slope, sin and cos of the grade, curvature [1/m] at x (clamped)."""
    n = table.shape[0]
    s = min(max(x * inv_dx, 0.0), n - 1.0)
    j = min(int(s), n - 2)
    f = s - j
    z0 = table[j, T_Z]
    z1 = table[j + 1, T_Z]
    return (
        z0 + f * (z1 - z0),
        (z1 - z0) * inv_dx,
        table[j, T_SIN] + f * (table[j + 1, T_SIN] - table[j, T_SIN]),
        table[j, T_COS] + f * (table[j + 1, T_COS] - table[j, T_COS]),
        table[j, T_CURV],
    )


# ---- the workspace of one call ----
#: carriages per SIMD block: one AVX2 register holds 4 doubles
LANES = 4

# Derived per-carriage constants of one call. C_ACTIVE is 1.0, or 0.0 for a carriage of a failed
# platoon and for the padding lanes; C_STEP is dt times C_ACTIVE.
(
    C_INV_MC,
    C_INV_IC,
    C_INV_MB,
    C_INV_IB,
    C_INV_MW,
    C_MU_W,
    C_T_MOTOR,
    C_T_BRAKE,
    C_INV_DX,
    C_INV_BAND,
    C_BAND_POS,
    C_ACTIVE,
    C_STEP,
    C_POLACH_STIFFNESS,
    C_MU_DECAYING,
    C_MU_INF,  # Polach's combined constants
    C_R_IW,
    C_R_H,
    C_H_IW,
    C_IW_H,  # r/I, r/dt, dt/I, I/dt of the wheelsets
    C_COUPLED,  # 1.0 if coupled to the next carriage
    # slip control: the demand's direction (+1 traction, -1 brake, 0 none or its controller off) and
    # the factor's change per substep when dumping and reapplying (zero for a frozen carriage)
    C_SC_DIR,
    C_SC_H_DUMP,
    C_SC_H_REAPPLY,
) = range(24)
N_CONST = 24

# Scratch rows of a carriage.
(
    W_SC,
    W_CC,
    W_RZ_FRONT,
    W_RZ_REAR,  # carbody pitch sin/cos and coupler lever arms, start of the substep
    W_X_REAR,
    W_V_REAR,  # x and rate of the rear coupler end
    # the track under the carbody: grid position, cached segment (index, start values and increments)
    W_GRID_C,
    W_SEG_C,
    W_SG0_C,
    W_DSG_C,
    W_CG0_C,
    W_DCG_C,
    W_CURVING,
    W_AX_C,
    W_AZ_C,
    W_ALPHA_C,
    W_BRAKE,
    W_MOVED,
) = range(18)  # how many of its bodies moved onto another track segment in the substep
# The couplers join neighbouring lanes, and the last lane of a block to the first of the next.
# So that the SIMD stages can read a neighbour's value at a constant offset, these rows come in
# pairs: the x and rate of the front coupler end are followed by a row whose first slot holds
# the first carriage of the next block (the next carriage of lane l is slot l + 1); the force and
# deflection of the rear coupler are preceded by a row whose last slot holds the last carriage of
# the previous block (the previous carriage of lane l, whose rear coupler is l's front one, is
# slot l - 1). Scalar copies after each block's stages keep those slots current.
W_X_FRONT = 18
W_V_FRONT = 20
W_F_REAR = 23
W_D_REAR = 25
# per bogie kb at W_BOGIE + N_WB kb: secondary force on the bogie (x) and the carbody (z), its
# pitch moment on the carbody, the bogie's accelerations and pitch moment without the wheel torques
W_BOGIE = 26
(WB_SEC_FX, WB_SEC_FZ, WB_SEC_M, WB_AX, WB_AZ, WB_MOMENT) = range(6)
N_WB = 6
# per wheelset w at W_WHEEL + N_WW w: the cached track segment under it (as for the carbody), the
# contact and creep quantities, its accelerations without the creep force, the creep force
W_WHEEL = W_BOGIE + 2 * N_WB
(
    WW_GRID,
    WW_SEG,
    WW_Z0,
    WW_DZ,
    WW_SL,
    WW_SG0,
    WW_DSG,
    WW_CG0,
    WW_DCG,
    WW_FN,
    WW_VREF,
    WW_H_OVER_VREF,
    WW_CREEP,
    WW_AX,
    WW_AZ,
    WW_FCR,
    WW_SLOPE,
    WW_FX,
) = range(18)
N_WW = 18
N_WORK = W_WHEEL + 4 * N_WW

# A block holds everything of LANES carriages, row by row: state, parameters, constants, scratch.
_ROW_PARAM = N_STATE
_ROW_CONST = _ROW_PARAM + N_PARAM
_ROW_WORK = _ROW_CONST + N_CONST
BLOCK = (_ROW_WORK + N_WORK) * LANES

_FASTMATH = {"contract", "arcp", "nsz"}


@njit(cache=True, inline="always")
def _lane(c):
    """Offset in the workspace of row 0 of carriage (lane) c."""
    return (c // LANES) * BLOCK + c % LANES


@njit(cache=True, inline="always")
def _bogie_row(kb, row):
    return W_BOGIE + N_WB * kb + row


@njit(cache=True, inline="always")
def _wheel_row(w, row):
    return W_WHEEL + N_WW * w + row


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FASTMATH)
def advance_train_platoons(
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
    record_every,
    phase,
    implicit_creep,
    records,
    status,
):
    """Advance every carriage of every platoon by ``n_substeps`` steps of ``dt`` seconds.

    ``coupled[b, i]`` (bool) couples carriage i to i + 1. ``phase``: substeps already run modulo
    ``record_every``. Returns the number of records written per carriage. A platoon whose state
    becomes non-finite or implausible is flagged in ``status`` and not advanced further.
    """
    n_car = state.shape[2]
    m = state.shape[1] * n_car
    n_blk = (m + LANES - 1) // LANES
    n_points = track.shape[1]
    h = dt
    ws, car_track = _new_workspace(
        state, params, track, track_dx, track_index, coupled, traction_force_n, brake_force_n, dt, status
    )

    n_rec_max = records.shape[2]
    to_record = record_every - phase
    k_rec = 0
    for _substep in range(n_substeps):
        # one block of LANES carriages after the other, each stage a SIMD loop over the lanes
        for blk in range(n_blk):
            q0 = blk * BLOCK
            for lane in range(LANES):
                _couplers_suspension_and_contact(ws, q0 + lane, h)
            # the next block's first carriage needs the rear coupler of this one's last
            if blk + 1 < n_blk:
                _share_rear_coupler(ws, blk)
            for lane in range(LANES):
                _creep_forces(ws, q0 + lane)
            moved = 0
            # a literal flag per loop, so that each is compiled without the other branch
            if implicit_creep:
                for lane in range(LANES):
                    moved += _advance_carriage(ws, q0 + lane, True, n_points)
            else:
                for lane in range(LANES):
                    moved += _advance_carriage(ws, q0 + lane, False, n_points)
            # the track segments the bodies moved onto (a gather, about once per grid spacing)
            if moved:
                for c in range(blk * LANES, (blk + 1) * LANES):
                    if ws[_lane(c) + LANES * (_ROW_WORK + W_MOVED)] != 0.0:
                        _refresh_track_segments(ws, c, track, car_track[c], False)
        # the front coupler end of each block's first carriage for the previous block, next substep
        for blk in range(n_blk - 1):
            _share_front_end(ws, blk)
        to_record -= 1
        if to_record == 0:
            to_record = record_every
            _check_health(ws, m, n_car, status, h)
            if k_rec < n_rec_max:
                _write_records(records, k_rec, ws, m, n_car)
            k_rec += 1
    _check_health(ws, m, n_car, status, h)
    st = state.reshape(N_STATE, m)
    for c in range(m):
        q = _lane(c)
        for v in range(N_STATE):
            st[v, c] = ws[q + LANES * v]
    return k_rec


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _couplers_suspension_and_contact(ws, q, h):
    """Stage 1 (SIMD) for the carriage at ``ws[q]``: its rear coupler, both bogies with their
    wheelsets. The bogie and wheelset indices are constants here, so every row offset is one (a
    loop over them would make the offsets variable, and the vectoriser could not prove the rows
    distinct)."""
    _rear_coupler(ws, q)
    _bogie_and_wheelset_forces(ws, q, 0, h)
    _bogie_and_wheelset_forces(ws, q, 1, h)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _creep_forces(ws, q):
    """Stage 2 (SIMD): the creep forces of the four wheelsets (see :func:`_couplers_suspension_and_contact`)."""
    _polach_wheelsets(ws, q, 0)
    _polach_wheelsets(ws, q, 2)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _advance_carriage(ws, q, implicit, n_points):
    """Stage 3 (SIMD): one semi-implicit Euler step of the carriage at ``ws[q]``, wheelsets first
    (their brake torques react on the bogies); returns how many of its bodies moved onto another
    track segment."""
    gr0, gl0 = _creep_gains(ws, q, 0)
    gr1, gl1 = _creep_gains(ws, q, 1)
    gr2, gl2 = _creep_gains(ws, q, 2)
    gr3, gl3 = _creep_gains(ws, q, 3)
    t0, m0, moved0 = _advance_wheelset(ws, q, 0, implicit, n_points, gr0, gl0)
    t1, m1, moved1 = _advance_wheelset(ws, q, 1, implicit, n_points, gr1, gl1)
    t2, m2, moved2 = _advance_wheelset(ws, q, 2, implicit, n_points, gr2, gl2)
    t3, m3, moved3 = _advance_wheelset(ws, q, 3, implicit, n_points, gr3, gl3)
    hj = ws[q + LANES * (_ROW_CONST + C_STEP)]
    _advance_bogie(ws, q, 0, hj, t0 - m0, t1 - m1)
    _advance_bogie(ws, q, 1, hj, t2 - m2, t3 - m3)
    ws[q + LANES * (_ROW_WORK + W_BRAKE)] = (t0 + t1 + t2 + t3) / ws[q + LANES * (_ROW_PARAM + P_R_W)]
    moved = moved0 + moved1 + moved2 + moved3 + _advance_carbody(ws, q, n_points)
    ws[q + LANES * (_ROW_WORK + W_MOVED)] = moved
    return moved


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FASTMATH)
def _new_workspace(state, params, track, track_dx, track_index, coupled, traction_force_n, brake_force_n, dt, status):
    """The workspace of one call (blocks of LANES carriages: state, parameters, constants, scratch)
    and the track of each lane; flags platoons with a non-finite input (:data:`STATUS_INPUT`).

    The padding lanes of the last block repeat the last carriage, frozen and never written back."""
    n_car = state.shape[2]
    m = state.shape[1] * n_car
    n_blk = (m + LANES - 1) // LANES
    n_lane = n_blk * LANES
    h = dt
    st = state.reshape(N_STATE, m)
    P = params.reshape(N_PARAM, m)
    ws = np.zeros(n_blk * BLOCK)
    car_track = np.empty(n_lane, dtype=np.int64)
    for c in range(n_lane):
        j = min(c, m - 1)
        b = j // n_car
        i = j - b * n_car
        q = _lane(c)
        for v in range(N_STATE):
            ws[q + LANES * v] = st[v, j]
        for v in range(N_PARAM):
            ws[q + LANES * (_ROW_PARAM + v)] = P[v, j]
        car_track[c] = track_index[b]
        tf = traction_force_n[b, i]
        bf = brake_force_n[b, i]
        if not (math.isfinite(tf) and math.isfinite(bf)):
            status[b] = STATUS_INPUT
            tf = 0.0
            bf = 0.0
        r_w = P[P_R_W, j]
        i_w = P[P_I_W, j]
        m_w = P[P_M_W, j]
        band = P[P_DAVIS_BAND, j]
        t_motor = 0.25 * tf * r_w * P[P_MOTOR, j]  # per wheelset [N m]
        cst = q + LANES * _ROW_CONST
        ws[cst + LANES * C_INV_MC] = 1.0 / P[P_M_C, j]
        ws[cst + LANES * C_INV_IC] = 1.0 / P[P_I_C, j]
        ws[cst + LANES * C_INV_MB] = 1.0 / P[P_M_B, j]
        ws[cst + LANES * C_INV_IB] = 1.0 / P[P_I_B, j]
        ws[cst + LANES * C_INV_MW] = 1.0 / m_w
        ws[cst + LANES * C_MU_W] = r_w * r_w / i_w + 1.0 / m_w
        ws[cst + LANES * C_T_MOTOR] = t_motor
        ws[cst + LANES * C_T_BRAKE] = 0.25 * max(bf, 0.0) * r_w  # friction-brake capacity per wheelset [N m]
        ws[cst + LANES * C_INV_DX] = 1.0 / track_dx[track_index[b]]
        ws[cst + LANES * C_INV_BAND] = 1.0 / band if band > 0.0 else 1.0
        ws[cst + LANES * C_BAND_POS] = 1.0 if band > 0.0 else 0.0
        # a wheelset: its two wheels at half its load each are, in Polach's law, one wheel at
        # its load with twice a wheel's G pi a b c11 / 4 (exactly: the factors are powers of 2)
        ws[cst + LANES * C_POLACH_STIFFNESS] = (
            (0.5 * math.pi) * P[P_SHEAR, j] * P[P_CP_A, j] * P[P_CP_B, j] * P[P_C11, j]
        )
        ws[cst + LANES * C_MU_DECAYING] = P[P_MU0, j] * (1.0 - P[P_A_RATIO, j])
        ws[cst + LANES * C_MU_INF] = P[P_MU0, j] * P[P_A_RATIO, j]
        ws[cst + LANES * C_R_IW] = r_w / i_w
        ws[cst + LANES * C_R_H] = r_w / h
        ws[cst + LANES * C_H_IW] = h / i_w
        ws[cst + LANES * C_IW_H] = i_w / h
        ws[cst + LANES * C_COUPLED] = 1.0 if c < m and coupled[b, i] and i + 1 < n_car else 0.0
        # the net demand's direction for forward motion picks anti-slip (traction) or wheel-slide
        # protection (dynamic and friction brake); a controller switched off sees no direction
        net = t_motor - ws[cst + LANES * C_T_BRAKE]
        ws[cst + LANES * C_SC_DIR] = (
            P[P_SC_TRACTION_ON, j] if net > 0.0 else (-P[P_SC_BRAKES_ON, j] if net < 0.0 else 0.0)
        )
    for c in range(n_lane):
        q = _lane(c)
        _set_active(ws, c, c < m and status[min(c, m - 1) // n_car] == STATUS_OK, h)
        _carbody_ends(ws, q, ws[q + LANES * S_XC], ws[q + LANES * S_THC], ws[q + LANES * S_VXC], ws[q + LANES * S_OMC])
        _locate_on_track(ws, q, track.shape[1])
        _refresh_track_segments(ws, c, track, car_track[c], True)
    for blk in range(n_blk - 1):
        _share_front_end(ws, blk)
    return ws, car_track


@njit(cache=True, inline="always")
def _pitch_sin_cos(x):
    """``(sin x, cos x)`` for pitch angles ``|x| <= 0.35`` rad (beyond, the health check stops the
    platoon): the Taylor polynomials of :func:`.fastmath.small_angle_sin_cos` (to ``x^9`` and
    ``x^10``, truncation below 2e-13) by Horner's rule in ``x^2`` with their coefficients, 11
    multiply-adds instead of about 20: the kernel is bound by its multiply units."""
    u = x * x
    s = x + (x * u) * (-1.0 / 6.0 + u * (1.0 / 120.0 + u * (-1.0 / 5040.0 + u * (1.0 / 362880.0))))
    c = 1.0 + u * (-0.5 + u * (1.0 / 24.0 + u * (-1.0 / 720.0 + u * (1.0 / 40320.0 + u * (-1.0 / 3628800.0)))))
    return s, c


@njit(cache=True, inline="always")
def _set_active(ws, c, active, dt):
    cst = _lane(c) + LANES * _ROW_CONST
    par = _lane(c) + LANES * _ROW_PARAM
    h = dt if active else 0.0
    ws[cst + LANES * C_ACTIVE] = 1.0 if active else 0.0
    ws[cst + LANES * C_STEP] = h
    ws[cst + LANES * C_SC_H_DUMP] = h * ws[par + LANES * P_SC_DUMP_RATE]
    ws[cst + LANES * C_SC_H_REAPPLY] = h * ws[par + LANES * P_SC_REAPPLY_RATE]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _carbody_ends(ws, q, xc, thc, vxc, omc):
    """Pitch sin/cos of the carbody whose row 0 is ``ws[q]``, the lever arms of its couplers and
    where its coupler ends are, for the next substep (stage 1 reads the next carriage's front end,
    which another lane, or the next block, computes)."""
    L = LANES
    par = q + L * _ROW_PARAM
    wk = q + L * _ROW_WORK
    s_c, c_c = _pitch_sin_cos(thc)
    hl = ws[par + L * P_HALF_LENGTH]
    dz = ws[par + L * P_DZ_CPL]
    # front end (+hl, dz) and rear end (-hl, dz) in the body frame
    rx_front = hl * c_c + dz * s_c
    rz_front = -hl * s_c + dz * c_c
    rx_rear = -hl * c_c + dz * s_c
    rz_rear = hl * s_c + dz * c_c
    ws[wk + L * W_SC] = s_c
    ws[wk + L * W_CC] = c_c
    ws[wk + L * W_RZ_FRONT] = rz_front
    ws[wk + L * W_RZ_REAR] = rz_rear
    ws[wk + L * W_X_FRONT] = xc + rx_front
    ws[wk + L * W_V_FRONT] = vxc + rz_front * omc
    ws[wk + L * W_X_REAR] = xc + rx_rear
    ws[wk + L * W_V_REAR] = vxc + rz_rear * omc


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _rear_coupler(ws, q):
    """Stage 1 (SIMD): the draft gear between the rear end of the carriage at ``ws[q]`` and the front
    end of the next one (zero if they are not coupled): zero at the nominal coupled spacing,
    deflection positive in extension."""
    L = LANES
    par = q + L * _ROW_PARAM
    wk = q + L * _ROW_WORK
    coupled = ws[q + L * (_ROW_CONST + C_COUPLED)] != 0.0
    defl = ws[wk + L * W_X_REAR] - ws[wk + L * W_X_FRONT + 1]
    rate = ws[wk + L * W_V_REAR] - ws[wk + L * W_V_FRONT + 1]
    f = draft_gear_force(
        defl,
        rate,
        ws[par + L * P_CG_SLACK],
        ws[par + L * P_CG_TRAVEL],
        ws[par + L * P_CG_K0],
        ws[par + L * P_CG_K3],
        ws[par + L * P_CG_ETA],
        ws[par + L * P_CG_VT],
        ws[par + L * P_CG_C],
        ws[par + L * P_CG_KLOCK],
        ws[par + L * P_CG_ENGAGE],
    )
    ws[wk + L * W_F_REAR] = f if coupled else 0.0
    ws[wk + L * W_D_REAR] = defl if coupled else 0.0


@njit(cache=True, inline="always")
def _share_rear_coupler(ws, blk):
    """The rear coupler of block blk's last carriage, for the next block (see :data:`W_F_REAR`)."""
    last = blk * BLOCK + LANES * _ROW_WORK + LANES - 1
    ghost = (blk + 1) * BLOCK + LANES * _ROW_WORK - 1
    ws[ghost + LANES * W_F_REAR] = ws[last + LANES * W_F_REAR]
    ws[ghost + LANES * W_D_REAR] = ws[last + LANES * W_D_REAR]


@njit(cache=True, inline="always")
def _share_front_end(ws, blk):
    """The front coupler end of the next block's first carriage, for block blk (see :data:`W_X_FRONT`)."""
    first = (blk + 1) * BLOCK + LANES * _ROW_WORK
    ghost = blk * BLOCK + LANES * _ROW_WORK + LANES
    ws[ghost + LANES * W_X_FRONT] = ws[first + LANES * W_X_FRONT]
    ws[ghost + LANES * W_V_FRONT] = ws[first + LANES * W_V_FRONT]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _grid_position(x, inv_dx, n_points):
    """Position ``x`` in grid units of a track table of ``n_points``, clamped to the table."""
    return select_min(select_max(x * inv_dx, 0.0), n_points - 1.0)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _moved(ws, grid_row, seg_row, x, inv_dx, n_points):
    """Store the grid position of x; 1 if it is no longer on the cached segment (the segment index
    is :func:`track_lookup`'s ``min(int(s), n - 2)``, as a float; ``floor`` keeps it in SIMD)."""
    s = _grid_position(x, inv_dx, n_points)
    ws[grid_row] = s
    return 1 if select_min(np.floor(s), n_points - 2.0) != ws[seg_row] else 0


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _locate_on_track(ws, q, n_points):
    """The grid positions of the carbody and the wheelsets of the carriage at ``ws[q]``."""
    L = LANES
    wk = q + L * _ROW_WORK
    inv_dx = ws[q + L * (_ROW_CONST + C_INV_DX)]
    _moved(ws, wk + L * W_GRID_C, wk + L * W_SEG_C, ws[q + L * S_XC], inv_dx, n_points)
    for w in range(4):
        _moved(
            ws,
            wk + L * _wheel_row(w, WW_GRID),
            wk + L * _wheel_row(w, WW_SEG),
            ws[q + L * (S_WHEELSET + 5 * w + W_X)],
            inv_dx,
            n_points,
        )


@njit(cache=True, inline="always")
def _segment_index(s, n):
    # a non-finite position (a blow-up the next health check flags) reads segment 0
    return min(int(s), n - 2) if math.isfinite(s) else 0


@njit(cache=True, inline="always")
def _refresh_track_segments(ws, c, track, r, always):
    """Cache the track segment under each body of carriage (lane) c that moved onto another one.

    The curvature is constant over a segment, so Roeckl's curving resistance is cached with it."""
    L = LANES
    q = _lane(c)
    par = q + L * _ROW_PARAM
    wk = q + L * _ROW_WORK
    inv_dx = ws[q + L * (_ROW_CONST + C_INV_DX)]
    n = track.shape[1]
    j = _segment_index(ws[wk + L * W_GRID_C], n)
    if always or ws[wk + L * W_SEG_C] != j:
        ws[wk + L * W_SEG_C] = j
        ws[wk + L * W_SG0_C] = track[r, j, T_SIN]
        ws[wk + L * W_DSG_C] = track[r, j + 1, T_SIN] - track[r, j, T_SIN]
        ws[wk + L * W_CG0_C] = track[r, j, T_COS]
        ws[wk + L * W_DCG_C] = track[r, j + 1, T_COS] - track[r, j, T_COS]
        curv = track[r, j, T_CURV]
        mass = ws[par + L * P_M_C] + 2.0 * ws[par + L * P_M_B] + 4.0 * ws[par + L * P_M_W]
        radius = 1.0 / abs(curv) if curv != 0.0 else math.inf
        ws[wk + L * W_CURVING] = roeckl_specific_resistance_n_per_kn(radius) * mass * ws[par + L * P_G] * 1e-3
    for w in range(4):
        o = wk + L * _wheel_row(w, 0)
        j = _segment_index(ws[o + L * WW_GRID], n)
        if always or ws[o + L * WW_SEG] != j:
            dz = track[r, j + 1, T_Z] - track[r, j, T_Z]
            ws[o + L * WW_SEG] = j
            ws[o + L * WW_Z0] = track[r, j, T_Z]
            ws[o + L * WW_DZ] = dz
            ws[o + L * WW_SL] = dz * inv_dx
            ws[o + L * WW_SG0] = track[r, j, T_SIN]
            ws[o + L * WW_DSG] = track[r, j + 1, T_SIN] - track[r, j, T_SIN]
            ws[o + L * WW_CG0] = track[r, j, T_COS]
            ws[o + L * WW_DCG] = track[r, j + 1, T_COS] - track[r, j, T_COS]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _wheelset_forces(ws, q, w, sw, xb, zb, vxb, vzb, omb, s_b, c_b, h):
    """Primary suspension, vertical contact and creepage of wheelset w (at ``sw`` = +1 front, -1
    rear in its bogie), stored for the next stages; returns what its bogie needs: the primary
    forces (on the wheelset along x, on the bogie up), their lever arms and the grade under it."""
    L = LANES
    par = q + L * _ROW_PARAM
    cst = q + L * _ROW_CONST
    o = q + L * _ROW_WORK + L * _wheel_row(w, 0)
    sv = q + L * (S_WHEELSET + 5 * w)
    hw = ws[par + L * P_HALF_WHEELBASE]
    dzp = ws[par + L * P_DZ_PRI_B]
    # primary attachment point on the bogie (+-hw, dzp), relative to where the wheelset centre
    # sits at nominal
    rx = sw * hw * c_b + dzp * s_b
    rz = -sw * hw * s_b + dzp * c_b
    xw = ws[sv + L * W_X]
    zw = ws[sv + L * W_Z]
    vxw = ws[sv + L * W_VX]
    vzw = ws[sv + L * W_VZ]
    # on the wheelset, +x
    fpx = ws[par + L * P_KX_P] * ((xb + rx) - xw) + ws[par + L * P_CX_P] * ((vxb + rz * omb) - vxw)
    fpz = (
        ws[par + L * P_F0_PRI]
        - ws[par + L * P_KZ_P] * ((zb + rz - dzp) - zw)
        - ws[par + L * P_CZ_P] * ((vzb - rx * omb) - vzw)
    )  # on the bogie, up
    # the track under it: track_lookup's interpolation on the cached segment
    f = ws[o + L * WW_GRID] - ws[o + L * WW_SEG]
    zr = ws[o + L * WW_Z0] + f * ws[o + L * WW_DZ]
    sg = ws[o + L * WW_SG0] + f * ws[o + L * WW_DSG]
    cg = ws[o + L * WW_CG0] + f * ws[o + L * WW_DCG]
    # vertical contact: unilateral spring-damper (no load inside a conditional expression: it
    # could not be vectorised)
    comp = ws[par + L * P_D0_CT] + zr - zw
    fn_spring = select_max(ws[par + L * P_K_CT] * comp + ws[par + L * P_C_CT] * (ws[o + L * WW_SL] * vxw - vzw), 0.0)
    fn = fn_spring if comp > 0.0 else 0.0
    v_ref = select_max(abs(vxw), ws[par + L * P_V_FLOOR])
    inv_mw = ws[cst + L * C_INV_MW]
    g = ws[par + L * P_G]
    inv_vref = 1.0 / v_ref
    ws[o + L * WW_FN] = fn
    ws[o + L * WW_VREF] = v_ref
    ws[o + L * WW_H_OVER_VREF] = h * inv_vref
    ws[o + L * WW_CREEP] = (ws[sv + L * W_SPIN] * ws[par + L * P_R_W] - vxw) * inv_vref
    ws[o + L * WW_AX] = fpx * inv_mw - g * sg  # without the creep force
    ws[o + L * WW_AZ] = (fn - fpz) * inv_mw - g * cg
    return fpx, fpz, rx, rz, sg, cg


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _bogie_and_wheelset_forces(ws, q, kb, h):
    """Stage 1 (SIMD) for bogie kb of the carriage at ``ws[q]``: the secondary suspension, then the
    primary, contact and creepage of its two wheelsets; the bogie's accelerations."""
    L = LANES
    par = q + L * _ROW_PARAM
    cst = q + L * _ROW_CONST
    wk = q + L * _ROW_WORK
    ob = wk + L * _bogie_row(kb, 0)
    sb = q + L * (S_BOGIE + 6 * kb)
    s_c = ws[wk + L * W_SC]
    c_c = ws[wk + L * W_CC]
    hb = ws[par + L * P_HALF_BOGIE]
    dzc = ws[par + L * P_DZ_SEC_C]
    dzb = ws[par + L * P_DZ_SEC_B]
    xb = ws[sb + L * B_X]
    zb = ws[sb + L * B_Z]
    vxb = ws[sb + L * B_VX]
    vzb = ws[sb + L * B_VZ]
    omb = ws[sb + L * B_OM]
    s_b, c_b = _pitch_sin_cos(ws[sb + L * B_TH])
    omc = ws[q + L * S_OMC]
    # secondary: carbody point (sgn hb, dzc), bogie point (0, dzb)
    sgn = 1.0 - 2.0 * kb
    rxc = sgn * hb * c_c + dzc * s_c
    rzc = -sgn * hb * s_c + dzc * c_c
    rxb = dzb * s_b
    rzb = dzb * c_b
    dx = (ws[q + L * S_XC] + rxc) - (xb + rxb)
    dz = (ws[q + L * S_ZC] + rzc) - (zb + rzb) - (dzc - dzb)
    dvx = (ws[q + L * S_VXC] + rzc * omc) - (vxb + rzb * omb)
    dvz = (ws[q + L * S_VZC] - rxc * omc) - (vzb - rxb * omb)
    fx_sec = ws[par + L * P_KX_S] * dx + ws[par + L * P_CX_S] * dvx  # on the bogie
    fz_sec = ws[par + L * P_F0_SEC] - ws[par + L * P_KZ_S] * dz - ws[par + L * P_CZ_S] * dvz  # on the carbody
    ws[ob + L * WB_SEC_FX] = fx_sec
    ws[ob + L * WB_SEC_FZ] = fz_sec
    # pitch moment of the secondary forces on the carbody (force -fx, +fz at (rxc, rzc))
    ws[ob + L * WB_SEC_M] = rzc * (-fx_sec) - rxc * fz_sec
    # on the bogie: +fx, -fz at (rxb, rzb), and the primary forces of its wheelsets
    fpx0, fpz0, rx0, rz0, sg0, cg0 = _wheelset_forces(ws, q, 2 * kb, 1.0, xb, zb, vxb, vzb, omb, s_b, c_b, h)
    fpx1, fpz1, rx1, rz1, sg1, cg1 = _wheelset_forces(ws, q, 2 * kb + 1, -1.0, xb, zb, vxb, vzb, omb, s_b, c_b, h)
    fx = fx_sec - fpx0 - fpx1
    fz = -fz_sec + fpz0 + fpz1
    moment = rzb * fx_sec + rxb * fz_sec + (rz0 * (-fpx0) - rx0 * fpz0) + (rz1 * (-fpx1) - rx1 * fpz1)
    inv_mb = ws[cst + L * C_INV_MB]
    g = ws[par + L * P_G]
    ws[ob + L * WB_AX] = fx * inv_mb - g * (0.5 * (sg0 + sg1))
    ws[ob + L * WB_AZ] = fz * inv_mb - g * (0.5 * (cg0 + cg1))
    ws[ob + L * WB_MOMENT] = moment


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _polach_wheelsets(ws, q, w):
    """Stage 2 (SIMD): Polach's creep force and slope of wheelsets w and w + 1 of the carriage at
    ``ws[q]`` (two wheels at half the load each, see :data:`C_POLACH_STIFFNESS`), side by side.

    The creepage is referred to v_ref, so the slip velocity |s| v_ref enters the friction decay."""
    L = LANES
    par = q + L * _ROW_PARAM
    cst = q + L * _ROW_CONST
    a = q + L * _ROW_WORK + L * _wheel_row(w, 0)
    b = q + L * _ROW_WORK + L * _wheel_row(w + 1, 0)
    f_a, slope_a, f_b, slope_b = polach_creep_force_and_slope_pair(
        ws[a + L * WW_CREEP],
        ws[a + L * WW_VREF],
        ws[a + L * WW_FN],
        ws[b + L * WW_CREEP],
        ws[b + L * WW_VREF],
        ws[b + L * WW_FN],
        ws[cst + L * C_POLACH_STIFFNESS],
        ws[par + L * P_K_A],
        ws[par + L * P_K_S],
        ws[cst + L * C_MU_DECAYING],
        ws[cst + L * C_MU_INF],
        ws[par + L * P_B_SM],
    )
    ws[a + L * WW_FCR] = f_a
    ws[a + L * WW_SLOPE] = slope_a
    ws[b + L * WW_FCR] = f_b
    ws[b + L * WW_SLOPE] = slope_b


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _creep_gains(ws, q, w):
    """The gains ``h k / (1 + h mu k)`` and ``h k / (1 + h k / m)`` of the rolling and the locked
    solution of wheelset w's linearly implicit creep step, k = dF/dxi (see
    :func:`_advance_wheelset`). A separate step so that the four wheelsets' divisions are in
    flight together."""
    L = LANES
    cst = q + L * _ROW_CONST
    o = q + L * _ROW_WORK + L * _wheel_row(w, 0)
    hk = ws[o + L * WW_SLOPE] * ws[o + L * WW_H_OVER_VREF]
    roll_den = 1.0 + hk * ws[cst + L * C_MU_W]
    lock_den = 1.0 + hk * ws[cst + L * C_INV_MW]
    inv_dens = 1.0 / (roll_den * lock_den)  # one division for both
    return hk * (lock_den * inv_dens), hk * (roll_den * inv_dens)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _advance_wheelset(ws, q, w, implicit, n_points, gain_roll, gain_lock):
    """Stage 3 (SIMD): the slip controller's factor of this substep, creep force (linearly
    implicit), brake, semi-implicit Euler step of wheelset w of the carriage at ``ws[q]``.
    Returns the brake and motor torques applied and 1 if the wheelset moved onto another track
    segment (else 0).

    Branch-free: every candidate solution is evaluated and the brake logic selects one."""
    L = LANES
    par = q + L * _ROW_PARAM
    cst = q + L * _ROW_CONST
    o = q + L * _ROW_WORK + L * _wheel_row(w, 0)
    sv = q + L * (S_WHEELSET + 5 * w)
    spin = ws[sv + L * W_SPIN]
    r_w = ws[par + L * P_R_W]
    inv_mw = ws[cst + L * C_INV_MW]
    h_iw = ws[cst + L * C_H_IW]
    vxw0 = ws[sv + L * W_VX]
    # the slip controller: the factor of this substep from the wheelset's slip speed as the last
    # substep left it (dump, hold or reapply); it scales the motor torque and brake capacity
    lam = slip_control_factor(
        ws[q + L * (S_SLIP_CONTROL + w)],
        spin * r_w - vxw0,
        vxw0,
        ws[cst + L * C_SC_DIR],
        ws[par + L * P_SC_DUMP],
        ws[par + L * P_SC_REAPPLY],
        ws[par + L * P_SC_V_FLOOR],
        ws[cst + L * C_SC_H_DUMP],
        ws[cst + L * C_SC_H_REAPPLY],
    )
    ws[q + L * (S_SLIP_CONTROL + w)] = lam
    tm = lam * ws[cst + L * C_T_MOTOR]
    tb = lam * ws[cst + L * C_T_BRAKE]
    f_cr = ws[o + L * WW_FCR]
    a_x = ws[o + L * WW_AX]  # wheelset acceleration without the creep force
    if implicit:
        # Linearised backward Euler on the slip velocity xi with k = dF/dxi. Rolling under a
        # brake torque t (positive against forward spin): F(t) = F + k dxi(t) with
        # dxi(t) = h (r (tm - t) / I - a_x - mu F) / (1 + h mu k), mu = r^2/I + 1/m. Locked
        # (spin 0 at the end of the step): dxi = h (-r spin / h - a_x - F / m) / (1 + h k / m).
        mu = ws[cst + L * C_MU_W]
        r_iw = ws[cst + L * C_R_IW]
        slip_accel = a_x + mu * f_cr  # -d(xi)/dt without the motor and brake torques
        # the brake torque opposes the current spin, at rest the tentative one (the free torque's;
        # when that is zero too, the brake holds the wheelset below and the direction is moot)
        free = tm - r_w * f_cr
        at_rest = spin == 0.0
        direction = math.copysign(1.0, free if at_rest else spin)
        net_dir = tm - direction * tb
        f_dir = f_cr + gain_roll * (r_iw * net_dir - slip_accel)
        spin_dir = spin + h_iw * (net_dir - r_w * f_dir)
        # the brake may hold the wheelset: locked-wheel solution and the torque it takes
        try_lock = (spin_dir * direction < 0.0) | (at_rest & (abs(free) <= tb))
        f_lock = f_cr + gain_lock * (-ws[cst + L * C_R_H] * spin - a_x - inv_mw * f_cr)
        need = tm - r_w * f_lock + spin * ws[cst + L * C_IW_H]
        lock = try_lock & (abs(need) <= tb)
        # if it cannot, the brake slips through zero: its full torque opposes the spin at the
        # end of the step (the sign of need), not the one at its start (need = 0 is held above)
        t_slip = math.copysign(tb, need)
        t_applied = need if lock else (t_slip if try_lock else direction * tb)
        net = tm - t_applied
        f_roll = f_cr + gain_roll * (r_iw * net - slip_accel)
        spin_roll = spin + h_iw * (net - r_w * f_roll)
        f_new = f_lock if lock else f_roll
        spin_new = 0.0 if lock else spin_roll
    else:
        f_new = f_cr
        spin_free = spin + h_iw * (tm - r_w * f_new)
        dw = h_iw * tb
        spin_new = spin_free - dw if spin_free > dw else (spin_free + dw if spin_free < -dw else 0.0)
        t_applied = (spin_free - spin_new) * ws[cst + L * C_IW_H]
    ws[o + L * WW_FX] = f_new
    # a frozen (failed) carriage integrates with a zero step, branch-free so the loop stays SIMD
    hj = ws[cst + L * C_STEP]
    vxw = vxw0 + hj * (a_x + f_new * inv_mw)
    vzw = ws[sv + L * W_VZ] + hj * ws[o + L * WW_AZ]
    xw = ws[sv + L * W_X] + hj * vxw
    ws[sv + L * W_VX] = vxw
    ws[sv + L * W_VZ] = vzw
    ws[sv + L * W_X] = xw
    ws[sv + L * W_Z] += hj * vzw
    ws[sv + L * W_SPIN] = spin_new if ws[cst + L * C_ACTIVE] != 0.0 else spin
    return t_applied, tm, _moved(ws, o + L * WW_GRID, o + L * WW_SEG, xw, ws[cst + L * C_INV_DX], n_points)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _advance_carbody(ws, q, n_points):
    """Semi-implicit Euler step of the carbody (secondary, couplers, resistance, gravity) of the
    carriage at ``ws[q]``; its coupler ends for the next substep. Returns 1 if it moved onto
    another track segment (else 0)."""
    L = LANES
    par = q + L * _ROW_PARAM
    cst = q + L * _ROW_CONST
    wk = q + L * _ROW_WORK
    hj = ws[cst + L * C_STEP]
    g = ws[par + L * P_G]
    # resistance on the carbody: Davis plus Roeckl, opposing the motion, ramped at rest
    v = ws[q + L * S_VXC]
    ramp_band = select_min(select_max(v * ws[cst + L * C_INV_BAND], -1.0), 1.0)
    ramp_sign = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    ramp = ramp_band if ws[cst + L * C_BAND_POS] != 0.0 else ramp_sign
    v_kmh = KMH_PER_MPS * v
    f_res = -(
        (ws[par + L * P_DAVIS_A] + ws[wk + L * W_CURVING]) * ramp
        + v_kmh * (ws[par + L * P_DAVIS_B] + ws[par + L * P_DAVIS_C] * abs(v_kmh))
    )
    # grade at the carbody centre
    f = ws[wk + L * W_GRID_C] - ws[wk + L * W_SEG_C]
    sgc = ws[wk + L * W_SG0_C] + f * ws[wk + L * W_DSG_C]
    cgc = ws[wk + L * W_CG0_C] + f * ws[wk + L * W_DCG_C]
    b0 = wk + L * _bogie_row(0, 0)
    b1 = wk + L * _bogie_row(1, 0)
    f_front = ws[wk + L * W_F_REAR - 1]  # the previous carriage's rear coupler: +F at this one's front end
    f_rear = ws[wk + L * W_F_REAR]  # -F on this (front) carriage at its rear end
    fx = -ws[b0 + L * WB_SEC_FX] - ws[b1 + L * WB_SEC_FX] + f_front - f_rear + f_res
    fz = ws[b0 + L * WB_SEC_FZ] + ws[b1 + L * WB_SEC_FZ]
    moment = (
        ws[b0 + L * WB_SEC_M]
        + ws[b1 + L * WB_SEC_M]
        + ws[wk + L * W_RZ_FRONT] * f_front
        - ws[wk + L * W_RZ_REAR] * f_rear
    )
    ax = fx * ws[cst + L * C_INV_MC] - g * sgc
    az = fz * ws[cst + L * C_INV_MC] - g * cgc
    alpha = moment * ws[cst + L * C_INV_IC]
    vx = v + hj * ax
    vz = ws[q + L * S_VZC] + hj * az
    om = ws[q + L * S_OMC] + hj * alpha
    x = ws[q + L * S_XC] + hj * vx
    th = ws[q + L * S_THC] + hj * om
    ws[q + L * S_VXC] = vx
    ws[q + L * S_VZC] = vz
    ws[q + L * S_OMC] = om
    ws[q + L * S_XC] = x
    ws[q + L * S_ZC] += hj * vz
    ws[q + L * S_THC] = th
    ws[wk + L * W_AX_C] = ax
    ws[wk + L * W_AZ_C] = az
    ws[wk + L * W_ALPHA_C] = alpha
    _carbody_ends(ws, q, x, th, vx, om)
    return _moved(ws, wk + L * W_GRID_C, wk + L * W_SEG_C, x, ws[cst + L * C_INV_DX], n_points)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FASTMATH)
def _advance_bogie(ws, q, kb, hj, t_react_0, t_react_1):
    """Semi-implicit Euler step of bogie kb, with the reactions on its frame of its wheelsets'
    brake minus motor torques (``t_react_0``, ``t_react_1``)."""
    L = LANES
    cst = q + L * _ROW_CONST
    ob = q + L * _ROW_WORK + L * _bogie_row(kb, 0)
    sb = q + L * (S_BOGIE + 6 * kb)
    alpha = (ws[ob + L * WB_MOMENT] + (t_react_0 + t_react_1)) * ws[cst + L * C_INV_IB]
    vx = ws[sb + L * B_VX] + hj * ws[ob + L * WB_AX]
    vz = ws[sb + L * B_VZ] + hj * ws[ob + L * WB_AZ]
    om = ws[sb + L * B_OM] + hj * alpha
    ws[sb + L * B_VX] = vx
    ws[sb + L * B_VZ] = vz
    ws[sb + L * B_OM] = om
    ws[sb + L * B_X] += hj * vx
    ws[sb + L * B_Z] += hj * vz
    ws[sb + L * B_TH] += hj * om


@njit(cache=True)
def _check_health(ws, m, n_car, status, dt):
    """Flag each platoon with a non-finite or implausible carriage and stop advancing it."""
    L = LANES
    for c in range(m):
        b = c // n_car
        if status[b] != STATUS_OK:
            continue
        q = _lane(c)
        code = STATUS_OK
        for v in range(N_STATE):
            if not math.isfinite(ws[q + L * v]):
                code = STATUS_NONFINITE
        if code == STATUS_OK:
            if (
                abs(ws[q + L * S_THC]) > 0.35
                or abs(ws[q + L * (S_BOGIE + B_TH)]) > 0.35
                or abs(ws[q + L * (S_BOGIE + 6 + B_TH)]) > 0.35
            ):
                code = STATUS_PITCH
        if code == STATUS_OK:
            for w in range(4):
                if abs(ws[q + L * (S_WHEELSET + 5 * w + W_Z)]) > 0.3:
                    code = STATUS_SUSPENSION
        if code != STATUS_OK:
            status[b] = code
            for i in range(b * n_car, (b + 1) * n_car):
                _set_active(ws, i, False, dt)


@njit(cache=True)
def _write_records(records, k_rec, ws, m, n_car):
    L = LANES
    for c in range(m):
        b = c // n_car
        i = c - b * n_car
        q = _lane(c)
        wk = q + L * _ROW_WORK
        R = records[b, i, k_rec]
        R[R_X] = ws[q + L * S_XC]
        R[R_V] = ws[q + L * S_VXC]
        R[R_Z] = ws[q + L * S_ZC]
        R[R_PITCH] = ws[q + L * S_THC]
        R[R_AX] = ws[wk + L * W_AX_C]
        R[R_AZ] = ws[wk + L * W_AZ_C]
        R[R_PITCH_ACC] = ws[wk + L * W_ALPHA_C]
        R[R_CPL_F_FRONT] = ws[wk + L * W_F_REAR - 1]
        R[R_CPL_D_FRONT] = ws[wk + L * W_D_REAR - 1]
        R[R_CPL_F_REAR] = ws[wk + L * W_F_REAR]
        R[R_CPL_D_REAR] = ws[wk + L * W_D_REAR]
        for w in range(4):
            R[R_FZ1 + w] = ws[wk + L * _wheel_row(w, WW_FN)]
            R[R_FX1 + w] = ws[wk + L * _wheel_row(w, WW_FX)]
            R[R_S1 + w] = ws[wk + L * _wheel_row(w, WW_CREEP)]
        R[R_SEC1] = ws[wk + L * _bogie_row(0, WB_SEC_FZ)]
        R[R_SEC2] = ws[wk + L * _bogie_row(1, WB_SEC_FZ)]
        R[R_BRAKE] = ws[wk + L * W_BRAKE]
        # the motor force applied: the demand times the factors of the substep just run
        factors = 0.0
        for w in range(4):
            R[R_SC1 + w] = ws[q + L * (S_SLIP_CONTROL + w)]
            factors += ws[q + L * (S_SLIP_CONTROL + w)]
        R[R_TRACTION] = factors * ws[q + L * (_ROW_CONST + C_T_MOTOR)] / ws[q + L * (_ROW_PARAM + P_R_W)]
