"""The compiled part of an env step after the dynamics: measurements, observations, rewards
and episode ends of all B platoons in one call.

:func:`observe_reward` is what :class:`~platoon_env.envs.core.PlatoonCore` runs once per control
period after the dynamics kernel and the V2V channel: for every active platoon it measures the
followers' spacing errors, bumper gaps and gap rates (range sensor), writes each follower's
observation row column by column of the core's layout (:func:`~platoon_env.envs.core.observation_layout`),
computes the jerk of the period-mean acceleration, the weighted reward terms, the collisions and
the episode ends. Plain loops over platoons and followers inside numba (the layout is a few
dozen columns): no NumPy temporaries, no Python per platoon or follower.

Column indices come in as an ``int64`` array (:data:`COLUMN_KEYS` order, -1 where the layout has
no such column), the scales and the reward parameters as ``float64`` arrays
(:data:`SCALE_KEYS`, :data:`REWARD_KEYS` order): the core builds them once from its
configuration (:meth:`PlatoonCore.kernel_constants <platoon_env.envs.core.PlatoonCore>`).
Spacing policies enter as ``(standstill_m, headway_s)``: the desired gap behind a vehicle at
speed ``v`` is ``standstill + headway v`` (constant spacing: headway 0), as
:mod:`platoon_env.control.spacing_policy` defines it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..control.actuators import actuate_acceleration_kernel
from ..control.communication import channel_transmit
from ..control.cruise import (
    ROW_FORCE_OUT,
    ROW_MARGIN,
    ROW_MAX_DECEL,
    ROW_PLANNING,
    ROW_PREVIEW,
    leader_cruise_block_kernel,
)
from ..control.supervision import feedforward_force_n, platoon_accel_ceiling_kernel
from ..route.kernels import (
    accel_cap,
    grade_at,
    max_grade_over,
    minimum,
    next_limit_change,
    overspeed,
    reference_speed,
    segment_value,
    unpack_tables,
)

#: the observation columns the kernel writes, in the order of its ``columns`` argument
COLUMN_KEYS = (
    "speed",
    "accel",
    "spacing_error",
    "gap_rate",
    "prev_action",
    "rank",
    "leader_mask",
    "leader_position_error",
    "leader_relative_speed",
    "leader_accel",
    "leader_age",
    "preview_mask",
    "limit_now",
    "limit_next",
    "distance_to_next_limit",
    "emergency",
    "accel_command",
    "accel_delivered",
)
#: the scales, in the order of the kernel's ``scales`` argument
SCALE_KEYS = (
    "position_scale_m",
    "speed_scale_mps",
    "relative_speed_scale_mps",
    "accel_scale_mps2",
    "age_scale_s",
    "distance_scale_m",
    "obs_clip",
    "jerk_scale_mps3",
    "power_scale_w",
    "overspeed_scale_mps",
)
#: the reward parameters, in the order of the kernel's ``reward`` argument
REWARD_KEYS = (
    "w_spacing",
    "w_relative_speed",
    "w_jerk",
    "w_energy",
    "w_safety",
    "w_overspeed",
    "safety_gap_m",
    "min_gap_m",
    "collision_penalty",
    "collision_step_cost",
)
#: the reward terms, in the order of the kernel's ``terms`` output's first axis
TERM_KEYS = ("spacing", "relative_speed", "jerk", "energy", "safety", "overspeed")

# indices into the constant arrays (module constants: numba freezes them at compile time)
(C_SPEED, C_ACCEL, C_ERR, C_GAP_RATE, C_PREV, C_RANK, C_LMASK, C_LPOS, C_LVEL, C_LACC, C_LAGE) = range(11)
(C_PMASK, C_LIM_NOW, C_LIM_NEXT, C_DIST, C_EMERGENCY, C_CMD, C_DELIVERED) = range(11, 18)
(S_POS, S_VEL, S_REL, S_ACC, S_AGE, S_DIST, S_CLIP, S_JERK, S_POWER, S_OVER) = range(10)
(R_SPACING, R_REL, R_JERK, R_ENERGY, R_SAFETY, R_OVER, R_SAFE_GAP, R_MIN_GAP, R_PENALTY, R_MAX_COST) = range(10)
_CAP = 100.0  # every quadratic term is capped at 100 after its scale


@njit(cache=True)
def _clean(value: float, nan: float, posinf: float, neginf: float) -> float:
    if math.isnan(value):
        return nan
    if value == math.inf:
        return posinf
    if value == -math.inf:
        return neginf
    return value


@njit(cache=True)
def _put(row, column: int, value: float, clip: float) -> None:
    """Write one observation entry: non-finite read as 0 / +-clip, then clipped (float32 row)."""
    if column < 0:
        return
    v = _clean(value, 0.0, clip, -clip)
    row[column] = min(max(v, -clip), clip)


@njit(cache=True)
def observe_reward(
    active,
    status,
    x_m,
    v_mps,
    accel_mps2,
    body_m,
    rear_m,
    received,
    age_s,
    preview,
    overspeed_mps,
    prev_action,
    prev_cmd,
    lag_state,
    emergency,
    traction_power_w,
    steps,
    lead_front_m,
    gap_policy,
    policy,
    vehicle_length_m: float,
    route_length_m: float,
    max_steps: int,
    dt_s: float,
    rank,
    pinned,
    slot_offsets,
    slot_sender,
    slot_valid,
    slot_columns,
    columns,
    scales,
    reward,
    obs,
    spacing_error_m,
    bumper_gap_m,
    gap_rate_mps,
    jerk_mps3,
    mean_accel_mps2,
    rewards,
    terms,
    collided,
    terminated,
    truncated,
    order,
    member_rank,
    n_members,
    score: bool,
) -> None:
    """Measure, observe and (``score``) reward the active platoons (B platoons, V = N + 1 vehicles, leader first).

    Inputs: ``active`` (B,) bool; ``status`` (B,) the kernel's health flag (0: healthy);
    ``x_m, v_mps, accel_mps2`` (B, V) controller coordinates, speeds, period-mean accelerations;
    ``body_m, rear_m`` (B, V) front and rear reference positions (the gap runs from the vehicle
    ahead's ``rear_m`` to a vehicle's ``body_m``); ``received`` (B, N, V, 3), ``age_s`` (B, N, V)
    what each follower holds from every vehicle and its age; ``preview`` (B, N, 3) the current
    limit, the next one and the distance to it at the leader's received front (scaled limits);
    ``overspeed_mps`` (B, V); ``prev_action, prev_cmd, lag_state, traction_power_w`` (B, N);
    ``emergency`` (B,) bool; ``steps`` (B,) the step count after this step; ``lead_front_m`` (B,);
    ``gap_policy`` / ``policy`` ``(standstill_m, headway_s)`` of the physical gap and of the
    controller coordinates; ``rank`` (N,) 1..N; ``pinned`` (N,) bool; the neighbour slots
    ``slot_offsets`` (S,), ``slot_sender`` (S, N) int, ``slot_valid`` (S, N) bool,
    ``slot_columns`` (S,) each slot's first column; ``columns``, ``scales``, ``reward`` as the
    module says.

    Outputs (written for the active platoons only): ``obs`` (B, N, D) float32; ``spacing_error_m,
    bumper_gap_m, gap_rate_mps, jerk_mps3, rewards`` (B, N); ``mean_accel_mps2`` (B, N) (in/out:
    the previous period's, then this one's); ``terms`` (6, B, N) the weighted costs
    (:data:`TERM_KEYS`); ``collided`` (B, N) bool; ``terminated, truncated`` (B,) bool.
    Without ``score`` (at a reset) only the measurements and the observation are written.

    Membership (:class:`~platoon_env.control.membership.Membership`): ``order`` (B, V) the
    members in platoon order, ``member_rank`` (B, V) each vehicle's rank (-1 outside),
    ``n_members`` (B,). A member's vehicle ahead is the member of the rank before it, its rank,
    pinning and neighbour slots are those of its rank (slots to ranks beyond the members are
    empty). A follower outside the platoon is no collision partner and gets spacing error, gap
    and gap rate NaN, an observation row of zeros, reward and terms 0 (its jerk is measured).
    """
    n_platoons, n_followers = spacing_error_m.shape
    clip = scales[S_CLIP]
    ps, vs, rvs, acs, ags = scales[S_POS], scales[S_VEL], scales[S_REL], scales[S_ACC], scales[S_AGE]
    ds = scales[S_DIST]
    big = np.finfo(np.float64).max
    for b in range(n_platoons):
        if not active[b]:
            continue
        failed = status[b] != 0
        any_collision = False
        for i in range(n_followers):
            k = i + 1  # the follower's vehicle index
            own_x, own_v, own_a = x_m[b, k], v_mps[b, k], accel_mps2[b, k]
            row = obs[b, i]
            for c in range(row.shape[0]):
                row[c] = 0.0
            r_k = member_rank[b, k]
            if r_k < 0:  # outside the platoon (adjacent lane): not measured, not scored
                spacing_error_m[b, i] = np.nan
                bumper_gap_m[b, i] = np.nan
                gap_rate_mps[b, i] = np.nan
                if score:
                    jerk_mps3[b, i] = (own_a - mean_accel_mps2[b, i]) / dt_s
                    mean_accel_mps2[b, i] = own_a
                    for q in range(terms.shape[0]):
                        terms[q, b, i] = 0.0
                    collided[b, i] = False
                    rewards[b, i] = 0.0
                continue
            fi = r_k - 1  # the follower's index in rank space
            ahead = order[b, fi]  # the member ahead of it
            err = rear_m[b, ahead] - body_m[b, k] - (gap_policy[0] + gap_policy[1] * own_v)
            gap = rear_m[b, ahead] - body_m[b, k] - vehicle_length_m
            rate = v_mps[b, ahead] - own_v
            spacing_error_m[b, i] = err
            bumper_gap_m[b, i] = gap
            gap_rate_mps[b, i] = rate
            # ---- observation row
            _put(row, columns[C_SPEED], own_v / vs, clip)
            _put(row, columns[C_ACCEL], own_a / acs, clip)
            _put(row, columns[C_ERR], err / ps, clip)
            _put(row, columns[C_GAP_RATE], rate / rvs, clip)
            _put(row, columns[C_PREV], prev_action[b, i], clip)
            _put(row, columns[C_RANK], rank[fi] / n_followers, clip)
            if columns[C_EMERGENCY] >= 0:
                _put(row, columns[C_EMERGENCY], 1.0 if emergency[b] else 0.0, clip)
            _put(row, columns[C_CMD], prev_cmd[b, i] / acs, clip)
            _put(row, columns[C_DELIVERED], lag_state[b, i] / acs, clip)
            if pinned[fi]:
                lead_x, lead_v, lead_a = received[b, i, 0, 0], received[b, i, 0, 1], received[b, i, 0, 2]
                offset = rank[fi] * (policy[0] + policy[1] * own_v)
                _put(row, columns[C_LMASK], 1.0, clip)
                _put(row, columns[C_LPOS], (lead_x - own_x - offset) / ps, clip)
                _put(row, columns[C_LVEL], (lead_v - own_v) / rvs, clip)
                _put(row, columns[C_LACC], lead_a / acs, clip)
                _put(row, columns[C_LAGE], age_s[b, i, 0] / ags, clip)
                if columns[C_PMASK] >= 0:
                    _put(row, columns[C_PMASK], 1.0, clip)
                    _put(row, columns[C_LIM_NOW], preview[b, i, 0] / vs, clip)
                    _put(row, columns[C_LIM_NEXT], preview[b, i, 1] / vs, clip)
                    _put(row, columns[C_DIST], min(preview[b, i, 2], clip * ds) / ds, clip)
            for s in range(slot_offsets.shape[0]):
                if not slot_valid[s, fi] or slot_sender[s, fi] >= n_members[b]:
                    continue
                j = order[b, slot_sender[s, fi] + 1]
                n_gaps = -float(slot_offsets[s])
                snd_x, snd_v, snd_a = received[b, i, j, 0], received[b, i, j, 1], received[b, i, j, 2]
                v_rear = own_v if slot_offsets[s] < 0 else snd_v
                d = n_gaps * (policy[0] + policy[1] * v_rear)
                c = slot_columns[s]
                _put(row, c, 1.0, clip)
                _put(row, c + 1, (snd_x - own_x - d) / ps, clip)
                _put(row, c + 2, (snd_v - own_v) / rvs, clip)
                _put(row, c + 3, snd_a / acs, clip)
                _put(row, c + 4, age_s[b, i, j] / ags, clip)
            if not score:
                continue
            # ---- jerk of the period-mean acceleration, then the reward terms
            jerk = (own_a - mean_accel_mps2[b, i]) / dt_s
            jerk_mps3[b, i] = jerk
            mean_accel_mps2[b, i] = own_a
            # a failed platoon's values are not physical: read as 0 (gap: -1, no collision)
            e = _clean(err, 0.0, big, -big) if failed else err
            g = _clean(gap, -1.0, big, -big) if failed else gap
            r = _clean(rate, 0.0, big, -big) if failed else rate
            jk = _clean(jerk, 0.0, big, -big) if failed else jerk
            pw = _clean(traction_power_w[b, i], 0.0, big, -big) if failed else traction_power_w[b, i]
            ov = _clean(overspeed_mps[b, k], 0.0, big, -big) if failed else overspeed_mps[b, k]
            t_spacing = reward[R_SPACING] * min((e / ps) ** 2, _CAP)
            t_rel = reward[R_REL] * min((r / rvs) ** 2, _CAP)
            t_jerk = reward[R_JERK] * min((jk / scales[S_JERK]) ** 2, _CAP)
            t_energy = reward[R_ENERGY] * min(pw / scales[S_POWER], _CAP)
            short = min(max((reward[R_SAFE_GAP] - g) / reward[R_SAFE_GAP], 0.0), 1.0)
            t_safety = reward[R_SAFETY] * short * short
            t_over = reward[R_OVER] * min((max(ov, 0.0) / scales[S_OVER]) ** 2, _CAP)
            terms[0, b, i] = t_spacing
            terms[1, b, i] = t_rel
            terms[2, b, i] = t_jerk
            terms[3, b, i] = t_energy
            terms[4, b, i] = t_safety
            terms[5, b, i] = t_over
            hit = (g < reward[R_MIN_GAP]) and not failed
            collided[b, i] = hit
            any_collision = any_collision or hit
            cost = t_spacing + t_rel + t_jerk + t_energy + t_safety + t_over
            if failed:
                rewards[b, i] = 0.0
            elif hit:
                # a collision costs its penalty plus every remaining step at the largest per-step
                # cost, so that ending an episode by crashing never pays more than driving it out
                # (collision_cost "penalty": a per-step cost of 0, the penalty alone)
                remaining = max(max_steps - steps[b], 0)
                rewards[b, i] = -cost - (reward[R_PENALTY] + remaining * reward[R_MAX_COST])
            else:
                rewards[b, i] = -cost
        if not score:
            continue
        at_end = lead_front_m[b] >= route_length_m - 1.0
        terminated[b] = any_collision
        truncated[b] = (not any_collision) and (steps[b] >= max_steps or at_end or failed)


@njit(cache=True)
def receive_observe_reward(
    has_channel: bool,
    channel_args,
    links,
    route_packed,
    front_offset_m: float,
    limit_scale,
    t_s,
    payload,
    received,
    age_s,
    preview,
    overspeed_mps,
    observe_args,
    outputs,
    membership,
    score: bool,
    info_args,
    bookkeeping,
) -> bool:
    """The whole observation side of a step in one call: the V2V channel
    (:func:`~platoon_env.control.communication.channel_transmit` with ``channel_args`` of
    :meth:`ChannelBatch.kernel_args <platoon_env.control.communication.ChannelBatch.kernel_args>`,
    if ``has_channel``), what each follower holds (the channel's output on the ``links`` (N, V),
    its own sensors' true states elsewhere), the speed-limit preview at the leader's received
    front, every vehicle's overspeed over its extent (the route's compiled queries on
    ``route_packed`` = :meth:`Route.packed_kernel_tables <platoon_env.route.Route.packed_kernel_tables>`, the
    limits times ``limit_scale`` (B,)), then :func:`observe_reward` with ``observe_args`` (its
    arguments from ``active`` to ``reward``, without the four computed here), ``outputs``
    (its outputs) and ``membership`` ``(order, member_rank, n_members, member)``
    (:meth:`Membership.kernel_args <platoon_env.control.membership.Membership.kernel_args>`),
    and last each active platoon's infos, :func:`info_table` into ``info_args`` = ``(command_mps2,
    delivered_mps2, force_n, traction_power_w, out)`` with ``out`` (B, N, 11 + T) (in this call:
    a separate call of its own cost more than the table's writes). ``bookkeeping`` =
    ``(run, actions, emergency_brake_s)``: with ``run``, :func:`period_bookkeeping` of the period
    just run comes first, on ``actions`` (B, N) (the step's clock, commands and flags: in the same
    call when nothing happens between them, that is without membership events).

    ``payload`` (B, V, 3) is written with every vehicle's (controller coordinate, speed,
    acceleration) first;
    ``received`` (B, N, V, 3), ``age_s`` (B, N, V), ``preview`` (B, N, 3) and ``overspeed_mps``
    (B, V) are written for the active platoons. Returns True when the channel needs its loss
    draws refilled (:meth:`ChannelBatch.refill_draws`) before its next call.
    """
    active = observe_args[0]
    if bookkeeping[0]:
        period_bookkeeping(
            active,
            info_args[0],
            observe_args[8],
            bookkeeping[1],
            observe_args[7],
            observe_args[12],
            t_s,
            observe_args[19],
            observe_args[10],
            bookkeeping[2],
        )
    body_m, rear_m, v_mps = observe_args[5], observe_args[6], observe_args[3]
    pinned = observe_args[21]
    limit_start_m, limit_mps, limit_min_table = unpack_tables(route_packed)[:3]
    # what every vehicle sends: its controller coordinate, speed and acceleration
    x_m, a_mps2 = observe_args[2], observe_args[4]
    for b in range(payload.shape[0]):
        for j in range(payload.shape[1]):
            payload[b, j, 0] = x_m[b, j]
            payload[b, j, 1] = v_mps[b, j]
            payload[b, j, 2] = a_mps2[b, j]
    refill = False
    if has_channel:
        refill = channel_transmit(t_s, payload, active, *channel_args)
    held, held_age = channel_args[-2], channel_args[-1]  # (a stand-in channel's without one)
    n_platoons, n_followers = received.shape[0], received.shape[1]
    n_vehicles = payload.shape[1]
    for b in range(n_platoons):
        if not active[b]:
            continue
        for i in range(n_followers):
            for j in range(n_vehicles):
                linked = has_channel and links[i, j]
                for f in range(3):
                    received[b, i, j, f] = held[b, i, j, f] if linked else payload[b, j, f]
                age_s[b, i, j] = held_age[b, i, j] if linked else 0.0
            r_k = membership[1][b, i + 1]
            if r_k > 0 and pinned[r_k - 1]:
                front = received[b, i, 0, 0] + front_offset_m
                start, limit_next = next_limit_change(limit_start_m, limit_mps, front)
                preview[b, i, 0] = segment_value(limit_start_m, limit_mps, front) * limit_scale[b]
                preview[b, i, 1] = limit_next * limit_scale[b]
                preview[b, i, 2] = start - front
        for k in range(n_vehicles):
            overspeed_mps[b, k] = overspeed(
                limit_start_m,
                limit_min_table,
                limit_scale[b],
                rear_m[b, k] - front_offset_m,
                body_m[b, k] + front_offset_m,
                v_mps[b, k],
            )
    observe_reward(
        *observe_args[:7], received, age_s, preview, overspeed_mps, *observe_args[7:], *outputs, *membership[:3], score
    )
    command_mps2, delivered_mps2, force_n, traction_power_w, info_out = info_args
    spacing_error_m, bumper_gap_m, gap_rate_mps, jerk_mps3 = outputs[1:5]
    terms = outputs[7]
    for b in range(n_platoons):
        if active[b]:
            info_table(
                b,
                spacing_error_m,
                bumper_gap_m,
                gap_rate_mps,
                v_mps,
                a_mps2,
                command_mps2,
                delivered_mps2,
                force_n,
                traction_power_w,
                jerk_mps3,
                overspeed_mps,
                terms,
                info_out[b],
            )
    return refill


@njit(cache=True)
def demand_step(
    active,
    emergency,
    demand_mps2,
    rear_m,
    front_m,
    v_mps,
    traction_n,
    resistance_n,
    gravity_n,
    brake_n,
    mass_kg,
    equivalent_mass_kg,
    gravity_mps2: float,
    route_packed,
    cruise_block,
    cruise_gravity_mps2: float,
    limit_scale,
    leader_length_m: float,
    traction_reserve: float,
    has_supervision: bool,
    supervision_args,
    actuation_limits,
    jerk_limit: bool,
    lag_s: float,
    dt_s: float,
    command_mps2,
    lag_state_mps2,
    delivered_mps2,
    forces_n,
    membership,
) -> None:
    """The whole control side of a step before the dynamics, in one call, for B platoons of V
    vehicles (leader first, N = V - 1 followers); the simulation driver's pipeline
    (:mod:`platoon_env.simulate`):

    1. each leader's T/B force: its full brake (``brake_n``) during an emergency brake, else the
       platoon-aware cruise control (:func:`~platoon_env.control.cruise.leader_cruise_block_kernel`
       on ``cruise_block``, :attr:`LeaderCruiseBatch.block <platoon_env.control.cruise.LeaderCruiseBatch.block>`,
       with ``cruise_gravity_mps2``): the reference speed from the limits between the platoon's
       rear and the leader's front (:func:`~platoon_env.route.kernels.reference_speed`, the drive
       mode's planning fraction, deceleration, margin and preview rows), the acceleration
       every vehicle can follow with ``traction_reserve`` of its traction on the steepest grade
       along the platoon and the preview ahead, the feed-forward on the grade at the leader's
       centre (``leader_length_m`` behind its front);
    2. with ``has_supervision``, the speed supervision caps every vehicle's acceleration below
       its permitted speed (:func:`~platoon_env.route.kernels.accel_cap`, ``supervision_args``
       = :meth:`SpeedSupervision.kernel_args <platoon_env.control.supervision.SpeedSupervision.kernel_args>`):
       the followers' demands (``demand_mps2`` (B, N), capped in place) and the leader's force;
    3. the followers' actuation (:func:`~platoon_env.control.actuators.actuate_acceleration_kernel`:
       ``actuation_limits`` = (max accel, max decel, max jerk) of the drive mode, the jerk limit
       if ``jerk_limit``, the first-order lag ``lag_s``; none in an emergency brake), the command
       and lag state updated in place, the period-mean delivered acceleration in ``delivered_mps2``;
    4. the T/B forces ``forces_n`` (B, V): the leader's, and each follower's feed-forward
       ``m_eq a + resistance + gravity`` of its delivered acceleration (non-finite: 0, the
       kernel then flags the platoon).

    Inputs (B, V) at the step's start: ``rear_m``, ``front_m`` (each vehicle's extent),
    ``v_mps``, the loads ``traction_n``, ``resistance_n``, ``gravity_n`` (at the centre of mass),
    ``brake_n`` (full brake, magnitude), the masses; the leaders' force requests go to the
    block's ``force_out`` row. Platoons with ``active`` False are left untouched. ``membership``
    ``(order, member_rank, n_members, member)`` (:meth:`Membership.kernel_args
    <platoon_env.control.membership.Membership.kernel_args>`): the platoon's rear is its last
    member's, and the acceleration ceiling holds for the members (a vehicle outside the
    platoon drives on its own demand, capped by the supervision like every vehicle).
    """
    n_platoons, n_vehicles = v_mps.shape
    route_tables = unpack_tables(route_packed)  # the route's six arrays (:meth:`Route.packed_kernel_tables`)
    limit_start_m, limit_mps, limit_min_table = route_tables[0], route_tables[1], route_tables[2]
    station_m, station_grade, grade_max_table = route_tables[3], route_tables[4], route_tables[5]
    planning_fraction, max_decel_mps2 = cruise_block[ROW_PLANNING], cruise_block[ROW_MAX_DECEL]
    margin_mps, preview_s = cruise_block[ROW_MARGIN], cruise_block[ROW_PREVIEW]
    v_ref = np.empty(n_platoons)
    v_lead = np.empty(n_platoons)
    ceiling = np.full(n_platoons, np.inf)
    worst_grade = np.zeros(n_platoons)
    grade_lead = np.empty(n_platoons)
    resistance_lead = np.empty(n_platoons)
    cruising = np.zeros(n_platoons, dtype=np.bool_)
    order, n_members, member = membership[0], membership[2], membership[3]
    for b in range(n_platoons):
        front, rear = front_m[b, 0], rear_m[b, order[b, n_members[b]]]
        v0 = v_mps[b, 0]
        v_lead[b] = v0
        resistance_lead[b] = resistance_n[b, 0]
        cruising[b] = active[b] and not emergency[b]
        v_ref[b] = reference_speed(
            limit_start_m,
            limit_mps,
            limit_min_table,
            planning_fraction[b],
            max_decel_mps2[b],
            margin_mps[b],
            preview_s[b],
            limit_scale[b],
            front,
            v0,
            rear,
        )
        grade_lead[b] = grade_at(station_m, station_grade, front - 0.5 * leader_length_m)
        # the acceleration every vehicle can follow on the steepest grade along the platoon and its preview
        lookahead = max(v0, 0.0) * preview_s[b]
        worst_grade[b] = max_grade_over(station_m, station_grade, grade_max_table, rear, front + lookahead)
    platoon_accel_ceiling_kernel(
        traction_n,
        resistance_n,
        mass_kg,
        equivalent_mass_kg,
        gravity_mps2,
        worst_grade,
        np.full(n_platoons, traction_reserve),
        member,
        active,
        ceiling,
    )
    leader_cruise_block_kernel(
        cruise_block, cruise_gravity_mps2, v_ref, v_lead, dt_s, ceiling, cruising, grade_lead, resistance_lead
    )
    force_request = cruise_block[ROW_FORCE_OUT]
    max_accel = np.empty(n_platoons)
    max_decel = np.empty(n_platoons)
    max_jerk = np.empty(n_platoons)
    for b in range(n_platoons):
        max_accel[b] = actuation_limits[0]
        max_decel[b] = actuation_limits[1]
        max_jerk[b] = actuation_limits[2] if jerk_limit else np.inf
        if not active[b]:
            continue
        leader = -brake_n[b, 0] if emergency[b] else force_request[b]
        if has_supervision:
            for k in range(n_vehicles):
                cap = accel_cap(
                    limit_start_m,
                    limit_mps,
                    limit_min_table,
                    supervision_args[0],
                    supervision_args[1],
                    supervision_args[2],
                    limit_scale[b],
                    rear_m[b, k],
                    front_m[b, k],
                    v_mps[b, k],
                )
                if k == 0:
                    if not emergency[b]:
                        lead_cap = feedforward_force_n(
                            equivalent_mass_kg[b, 0], cap, resistance_n[b, 0], gravity_n[b, 0]
                        )
                        leader = minimum(leader, lead_cap)
                else:
                    demand_mps2[b, k - 1] = minimum(demand_mps2[b, k - 1], cap)
        forces_n[b, 0] = leader
    actuate_acceleration_kernel(
        demand_mps2,
        command_mps2,
        lag_state_mps2,
        max_accel,
        max_decel,
        max_jerk,
        emergency,
        active,
        dt_s,
        lag_s,
        command_mps2,
        delivered_mps2,
        lag_state_mps2,
    )
    for b in range(n_platoons):
        if not active[b]:
            continue
        for k in range(n_vehicles):
            if k > 0:
                forces_n[b, k] = feedforward_force_n(
                    equivalent_mass_kg[b, k], delivered_mps2[b, k - 1], resistance_n[b, k], gravity_n[b, k]
                )
            if not math.isfinite(forces_n[b, k]):  # a blown-up platoon: frozen and flagged by the kernel
                forces_n[b, k] = 0.0


__all__ = [
    "COLUMN_KEYS",
    "REWARD_KEYS",
    "SCALE_KEYS",
    "TERM_KEYS",
    "demand_step",
    "observe_reward",
    "info_table",
    "receive_observe_reward",
]


@njit(cache=True)
def period_bookkeeping(
    active,
    command_mps2,
    prev_command_mps2,
    actions,
    prev_action,
    steps,
    t_s,
    dt_s: float,
    emergency,
    emergency_brake_s: float,
) -> None:
    """The clock and the records of the period just run, for the ``active`` platoons (B,): the
    command of the period (``command_mps2`` from the actuators' ``prev_command_mps2``), the
    actions clipped to [-1, 1] as the previous action, the step count and time, and the leader's
    emergency brake, on from ``emergency_brake_s`` (NaN: never) so that the next period brakes."""
    n_platoons, n_followers = prev_action.shape
    for b in range(n_platoons):
        if not active[b]:
            continue
        for i in range(n_followers):
            command_mps2[b, i] = prev_command_mps2[b, i]
            prev_action[b, i] = min(max(actions[b, i], -1.0), 1.0)
        # the time of a step count, not a running sum: the same clock as the driver's
        t_s[b] = steps[b] * dt_s + dt_s
        steps[b] += 1
        if t_s[b] >= emergency_brake_s - 1e-9:
            emergency[b] = True


@njit(cache=True)
def actions_to_accel(
    actions, emergency, max_accel_mps2: float, max_decel_mps2: float, emergency_decel_mps2: float, out
):
    """Normalised actions (rows, n) -> acceleration demands [m/s^2] in ``out``: each action
    clipped to [-1, 1], +1 the drive mode's ``max_accel_mps2``, -1 its ``max_decel_mps2``, or
    ``emergency_decel_mps2`` in the rows whose leader brakes in an emergency (``emergency``
    (rows,)). Returns whether every action is finite (a NaN action stays NaN, an infinite one
    is clipped: the caller refuses either)."""
    n_rows, n = actions.shape
    finite = True
    for r in range(n_rows):
        decel = emergency_decel_mps2 if emergency[r] else max_decel_mps2
        for i in range(n):
            a = actions[r, i]
            finite = finite and math.isfinite(a)
            if a > 1.0:
                a = 1.0
            elif a < -1.0:
                a = -1.0
            out[r, i] = a * max_accel_mps2 if a >= 0.0 else a * decel
    return finite


@njit(cache=True)
def info_table(
    b: int,
    spacing_error_m,
    gap_m,
    gap_rate_mps,
    speed_mps,
    accel_mps2,
    command_mps2,
    delivered_mps2,
    force_n,
    traction_power_w,
    jerk_mps3,
    overspeed_mps,
    terms,
    out,
) -> None:
    """Platoon ``b``'s per-follower infos as one table ``out`` (N, 11 + T): row i holds
    follower i's quantities in :attr:`PlatoonCore.AGENT_INFO_KEYS
    <platoon_env.envs.core.PlatoonCore.AGENT_INFO_KEYS>` order (the per-vehicle arrays (B, V)
    read at vehicle i + 1, the per-follower ones (B, N) at i), then its reward terms ``terms``
    (T, B, N) negated (costs, reported as rewards). One call, so that the infos are one
    ``tolist()`` of this table: stacking the eleven arrays in NumPy cost more than the dicts."""
    n_followers = out.shape[0]
    n_terms = terms.shape[0]
    for i in range(n_followers):
        out[i, 0] = spacing_error_m[b, i]
        out[i, 1] = gap_m[b, i]
        out[i, 2] = gap_rate_mps[b, i]
        out[i, 3] = speed_mps[b, i + 1]
        out[i, 4] = accel_mps2[b, i + 1]
        out[i, 5] = command_mps2[b, i]
        out[i, 6] = delivered_mps2[b, i]
        out[i, 7] = force_n[b, i + 1]
        out[i, 8] = traction_power_w[b, i + 1]
        out[i, 9] = jerk_mps3[b, i]
        out[i, 10] = overspeed_mps[b, i + 1]
        for k in range(n_terms):
            out[i, 11 + k] = -terms[k, b, i]
