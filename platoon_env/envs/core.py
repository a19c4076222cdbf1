"""Batched platoon core shared by the PettingZoo, Gymnasium and vector environments.

:class:`PlatoonCore` holds ``B`` independent platoons (one leader under the cruise control plus
``N`` followers) of one vehicle family and advances all of them with five compiled calls in three
stages per control period and no Python loop over platoons or followers. The pipeline is the one of
:func:`platoon_env.simulate.simulate_car_platoon` / :func:`~platoon_env.simulate.simulate_train_platoon`
(the env-equals-driver test holds them together):

1. :func:`~platoon_env.envs.step_kernel.demand_step`: the leader's cruise control gives its T/B
   force from the route limits, platoon-aware (the limits from its front back to the last
   vehicle's rear, the traction reserve of every vehicle on the worst grade along the platoon),
   or its full brake during an emergency brake; each follower's acceleration demand (from its
   action, or from the adaptive law for the non-learning followers) is capped by the speed
   supervision below the vehicle's permitted speed, clipped to the drive mode's limits (in an
   emergency: down to the full brake) and, if ``jerk_limit``, rate limited at the mode's jerk,
   then delayed by the first-order ``actuator_lag_s`` (the kernel of
   :func:`~platoon_env.control.actuators.actuate_acceleration`, as the simulation driver); the
   delivered acceleration becomes a force ``m_eq a + resistance(v) + m g sin(grade)``;
2. the plant turns forces into wheel torques (cars: the brake blending of
   :func:`~platoon_env.control.actuators.car_actuation`, regenerative first, friction rest) or
   per-carriage traction and brake forces (trains:
   :func:`~platoon_env.dynamics.rail_params.distribute_train_force`), the multibody dynamics
   of all ``B`` platoons advance by one control period in one kernel call, and the plant
   computes the centres of mass, the period-mean accelerations and (cars) the next period's
   loads (three compiled calls, :meth:`CarPlant.advance_forces
   <platoon_env.plant.CarPlant.advance_forces>`);
3. :func:`~platoon_env.envs.step_kernel.receive_observe_reward`: the period's bookkeeping (clock,
   commands, previous actions, emergency flags; a call of its own before the joins and leaves
   when ``membership_events`` are configured), the V2V channel, what each follower holds, the
   limit preview, the overspeeds, the measurements, observations, rewards, episode ends and the
   infos table of :meth:`PlatoonCore.agent_infos`.

Joins and leaves (``membership_events``): :class:`~platoon_env.control.membership.Membership`
holds each platoon's order, ranks and member count as arrays that both compiled calls and the
law read (the law in rank space, :func:`~platoon_env.control.membership.to_rank_space`); the
followers outside the platoon drive the adjacent lane's speed loop
(:func:`~platoon_env.control.membership.lane_demand_kernel`); Python runs only at an event step
(:meth:`PlatoonCore._apply_events`, after the dynamics and before the observation of that time).
Without events the membership is the identity and every result is as before.

Observation layout of one follower (all entries are physical value / documented scale,
clipped to ``[-obs_clip, obs_clip]``); see :meth:`PlatoonCore.observation_names`:

* own (6): speed, acceleration, spacing error, gap rate (range sensor), previous action,
  rank / N;
* leader slot (5): mask, leader position error ``p_0 - p_i - D_i``, leader speed minus own,
  leader acceleration, age of the leader's data; zeros and mask 0 unless pinned;
* preview (4): mask, speed limit at the leader's front, next limit, distance of the next
  change (ahead of the leader's received front) - mask 0 unless pinned;
* one neighbour slot (5) per relative rank the topology uses (e.g. -1 = predecessor, -2, +1):
  mask, position error ``p_j - p_i - D_ij``, speed difference, the neighbour's acceleration,
  age; zeros and mask 0 where there is no such link (e.g. follower_1's predecessor is the
  leader and sits in the leader slot);
* with ``observe_emergency``, a last entry ``emergency``: 1 while the leader's emergency brake
  is on (action -1 is then the full brake instead of the drive mode's deceleration). Off by
  default, so that the layout, and every policy trained on it, stays as it was;
* with ``observe_actuator``, two last entries ``accel_command`` and ``accel_delivered``: the
  actuator's (limited) command of the last period and the lagged acceleration it delivers at
  the period's end, / ``accel_scale_mps2`` (off by default, for the same reason).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._validation import ParameterError
from ..control import MULTIBODY_LAW_PARAMS
from ..control.communication import ChannelBatch
from ..control.membership import (
    Membership,
    check_events,
    from_rank_space,
    joiners_of,
    lane_demand_kernel,
    start_positions,
    to_rank_space,
)
from ..control.supervision import SpeedSupervision
from ..plant import CarPlant, TrainPlant
from ..plant import finite as _finite
from .config import PlatoonEnvConfig, TrainPlatoonConfig
from .step_kernel import (
    COLUMN_KEYS,
    REWARD_KEYS,
    SCALE_KEYS,
    TERM_KEYS,
    actions_to_accel,
    demand_step,
    period_bookkeeping,
    receive_observe_reward,
)

OWN_NAMES = ("speed", "accel", "spacing_error", "gap_rate", "prev_action", "rank")
LEADER_NAMES = ("leader_mask", "leader_position_error", "leader_relative_speed", "leader_accel", "leader_age")
PREVIEW_NAMES = ("preview_mask", "limit_now", "limit_next", "distance_to_next_limit")
SLOT_FIELDS = ("mask", "position_error", "relative_speed", "accel", "age")


def observation_layout(
    slot_offsets, observe_emergency: bool = False, observe_actuator: bool = False
) -> list[tuple[str, str]]:
    """The observation's columns of one follower, in order: ``(group, name)`` pairs, groups
    ``own``, ``leader``, ``preview``, ``rank<offset>`` (one per neighbour slot) and
    ``emergency`` and ``actuator``. The one layout spec: :attr:`PlatoonCore.observation_names` and the column
    indices the core writes come from it."""
    cols = [("own", n) for n in OWN_NAMES] + [("leader", n) for n in LEADER_NAMES]
    cols += [("preview", n) for n in PREVIEW_NAMES]
    for o in slot_offsets:
        cols += [(f"rank{o:+d}", f"rank{o:+d}_{f}") for f in SLOT_FIELDS]
    if observe_emergency:
        cols.append(("emergency", "emergency"))
    if observe_actuator:
        cols += [("actuator", "accel_command"), ("actuator", "accel_delivered")]
    return cols


def _resolve_route(cfg: PlatoonEnvConfig, road: bool):
    from ..route import IrregularitySpec, Route, default_metro_line, default_road, load_route

    route = cfg.route
    if route is None:
        route = default_road() if road else default_metro_line()
    elif isinstance(route, str) or hasattr(route, "__fspath__"):
        route = load_route(route)
    elif not isinstance(route, Route):
        raise ParameterError(
            f"{type(cfg).__name__}.route must be None, a Route or a file path, got {type(route).__name__}"
        )
    want = "road" if road else "track"
    if route.kind != want:
        raise ParameterError(f"{type(cfg).__name__}.route = {route.name!r} is a {route.kind}; allowed: kind {want!r}")
    if cfg.irregularity is None:
        route = route.with_irregularity(None)
    else:
        seed = getattr(route.irregularity, "seed", 2022) if route.irregularity is not None else 2022
        if road:
            spec = IrregularitySpec(kind="iso8608", road_class=cfg.irregularity, seed=seed)
        else:
            spec = IrregularitySpec(kind="track", level=cfg.irregularity, seed=seed)
        old = route.irregularity
        if not (
            isinstance(old, IrregularitySpec)
            and old.kind == spec.kind
            and old.road_class == spec.road_class
            and old.level == spec.level
        ):
            route = route.with_irregularity(spec)
    return route.with_friction("dry")  # friction is set per platoon (tyre / Polach parameters)


def _make_plant(cfg: PlatoonEnvConfig, train: bool, n_platoons: int, route, pool_seeds):
    """The plant of B platoons of the env's vehicles, with its pool of irregularity realisations."""
    record = cfg.record_interval_s or cfg.control_period_s
    if train:
        from ..dynamics.rail_params import TrainParams
        from ..dynamics.train_platoon import TrainPlatoonDynamics

        base = cfg.train if cfg.train is not None else TrainParams()
        if not isinstance(base, TrainParams):
            raise ParameterError(f"TrainPlatoonConfig.train must be a TrainParams, got {type(base).__name__}")
        sim = TrainPlatoonDynamics(
            base,
            n_trains=cfg.n_followers + 1,
            n_platoons=n_platoons,
            routes=route,
            dt_s=cfg.dt_s,
            record_interval_s=record,
            irregularity_seeds=[pool_seeds[0]] * n_platoons,
            rail="dry",
        )
        plant = TrainPlant(sim, cfg.control_period_s)
    else:
        from ..dynamics import CarParams, CarPlatoonDynamics

        base = cfg.car if cfg.car is not None else CarParams()
        if not isinstance(base, CarParams):
            raise ParameterError(f"CarPlatoonConfig.car must be a CarParams, got {type(base).__name__}")
        sim = CarPlatoonDynamics(
            base,
            n_cars=cfg.n_followers + 1,
            n_platoons=n_platoons,
            routes=route,
            dt_s=cfg.dt_s,
            record_interval_s=record,
            irregularity_seeds=[pool_seeds[0]] * n_platoons,
        )
        plant = CarPlant(sim, base, cfg.control_period_s, cfg.vehicle_length_m)
    plant.use_irregularity_pool(pool_seeds)
    return plant


# ------------------------------------------------------------------------------------------
# the core
# ------------------------------------------------------------------------------------------


class PlatoonCore:
    """``n_platoons`` platoons of one configuration, stepped together.

    Args:
        config: a :class:`~platoon_env.envs.config.CarPlatoonConfig` or
            :class:`~platoon_env.envs.config.TrainPlatoonConfig`.
        n_platoons: B (>= 1).
    """

    def __init__(self, config: PlatoonEnvConfig, n_platoons: int = 1) -> None:
        from ..control import AdaptiveSpacingLaw, ConstantSpacing, ConstantTimeHeadway, Topology, platoon_links
        from ..control.cruise import CAR_DRIVE_MODES, TRAIN_DRIVE_MODES

        if isinstance(n_platoons, bool) or not isinstance(n_platoons, (int, np.integer)) or n_platoons < 1:
            raise ParameterError(f"PlatoonCore.n_platoons = {n_platoons!r} must be an integer >= 1")
        self.cfg = cfg = config
        self.train = isinstance(config, TrainPlatoonConfig)
        self.B = int(n_platoons)
        self.N = cfg.n_followers
        self.V = self.N + 1
        self.topology = cfg.topology if isinstance(cfg.topology, Topology) else Topology.named(cfg.topology, self.N)
        # who is in which platoon (joins and leaves: ``membership_events``; else all, always)
        self.events = check_events(cfg.membership_events, self.V, "membership_events", cfg.episode_length_s)
        #: do followers join and leave (fixed ``membership_events`` or drawn per episode)?
        self.membership_changes = bool(self.events) or cfg.random_membership
        self.membership = Membership(self.B, self.V)
        self.links = platoon_links(self.topology)  # (N, N + 1) [leader | followers]
        if self.membership_changes:
            # members change: every follower receives every other vehicle's broadcasts, and its
            # rank's topology says which ones it uses
            self.links = np.ones((self.N, self.V), dtype=bool)
            self.links[np.arange(self.N), np.arange(1, self.V)] = False
        self.modes = TRAIN_DRIVE_MODES if self.train else CAR_DRIVE_MODES
        self.mode = self.modes[cfg.drive_mode]
        self.dt = cfg.control_period_s
        self.max_steps = int(round(cfg.episode_length_s / self.dt))
        self.route = _resolve_route(cfg, road=not self.train)
        self._route_length_m = self.route.length_m
        self.plant = _make_plant(cfg, self.train, self.B, self.route, self._pool_seeds())
        self._check_route_feasible()
        self.supervision = SpeedSupervision.for_mode(self.mode) if cfg.speed_supervision else None
        # spacing policies: ``gap_policy`` on the physical gap (rear reference of the vehicle ahead to
        # own reference), ``policy`` on the controller coordinates (trains: front-carriage centres)
        span = (self.plant.n_per - 1) * self.plant.L if self.train else 0.0
        if cfg.spacing_policy == "constant":
            self.gap_policy = ConstantSpacing(cfg.spacing_m)
            self.policy = ConstantSpacing(span + cfg.spacing_m)
        else:
            self.gap_policy = ConstantTimeHeadway(cfg.standstill_m, cfg.headway_s)
            self.policy = ConstantTimeHeadway(span + cfg.standstill_m, cfg.headway_s)
        self.span_m = span
        adj = self.topology.adjacency.astype(bool)
        rows, cols = np.nonzero(adj)
        self.slot_offsets = tuple(sorted({int(c - r) for r, c in zip(rows, cols, strict=True)}))
        self.layout = observation_layout(self.slot_offsets, cfg.observe_emergency, cfg.observe_actuator)
        self._column = {name: k for k, (_, name) in enumerate(self.layout)}
        self.obs_dim = len(self.layout)
        self.state_dim = 4 * self.V + 3
        # the controllers of all B platoons, one array operation each per step
        self.cruise = self.plant.leader_cruise_batch(self.route)
        max_delay = max(cfg.delay_range_s) if cfg.rand("delay") else cfg.delay_s
        channel_needed = max_delay > 0.0 or cfg.packet_loss > 0.0 or cfg.beacon_period_s > 0.0
        self.channel = (
            ChannelBatch(
                self.B,
                self.links,
                sample_period_s=cfg.beacon_period_s,
                packet_loss=cfg.packet_loss,
                max_delay_s=max_delay,
                min_call_interval_s=self.dt,
            )
            if channel_needed
            else None
        )
        self.law = AdaptiveSpacingLaw(self.topology, self.policy, MULTIBODY_LAW_PARAMS, n_platoons=self.B)
        # per-platoon episode state
        self.rngs: list = [None] * self.B
        self.episode: list[dict] = [{} for _ in range(self.B)]
        self.t = np.zeros(self.B)
        self.steps = np.zeros(self.B, dtype=np.int64)
        self.prev_cmd = np.zeros((self.B, self.N))
        self.prev_action = np.zeros((self.B, self.N))
        self.obs = np.zeros((self.B, self.N, self.obs_dim), dtype=np.float32)
        self.rewards = np.zeros((self.B, self.N))
        self.terminated = np.zeros(self.B, dtype=bool)
        self.truncated = np.zeros(self.B, dtype=bool)
        self.collided = np.zeros((self.B, self.N), dtype=bool)
        self.emergency = np.zeros(self.B, dtype=bool)  # the leader's emergency brake is on
        brake_s = self.cfg.leader_emergency_brake_s
        self._emergency_brake_s = math.nan if brake_s is None else float(brake_s)
        self._all_active = np.ones(self.B, dtype=bool)  # every platoon steps (never written)
        self._demand_shape = (self.B, self.N)
        # receive_observe_reward's bookkeeping argument when it has none to do (the actions' place
        # holds an array of their type)
        self._no_bookkeeping = (False, np.zeros((self.B, self.N)), math.nan)
        self.overspeed = np.zeros((self.B, self.V))  # speed above the lowest limit over each vehicle [m/s]
        self.limit_scale = np.ones(self.B)  # the speed-limit scaling of each platoon's episode
        self.spacing_error = np.zeros((self.B, self.N))
        self.bumper_gap = np.zeros((self.B, self.N))
        self.gap_rate = np.zeros((self.B, self.N))
        self.jerk = np.zeros((self.B, self.N))
        self.cmd = np.zeros((self.B, self.N))
        self.delivered = np.zeros((self.B, self.N))  # period-mean delivered acceleration [m/s^2]
        self.lag_state = np.zeros((self.B, self.N))  # actuator lag output at the period's end [m/s^2]
        self.mean_accel = np.zeros((self.B, self.N))
        self._rx = np.zeros((self.B, self.N, self.V, 3))
        self._age = np.zeros((self.B, self.N, self.V))
        self._preview = np.zeros((self.B, self.N, 3))
        self._terms = np.zeros((len(TERM_KEYS), self.B, self.N))
        # every platoon's infos as a table (:meth:`agent_infos`), written by the observation's call
        self._info_table = np.zeros((self.B, self.N, len(self.AGENT_INFO_KEYS) + len(TERM_KEYS)))
        self._payload = np.zeros((self.B, self.V, 3))
        self._forces = np.zeros((self.B, self.V))
        # per step: which followers left / joined the platoon at the step's end (events only)
        self.left = np.zeros((self.B, self.N), dtype=bool)
        self.joined = np.zeros((self.B, self.N), dtype=bool)
        if self.membership_changes:  # the law's inputs in rank space
            self._own_r = np.zeros((self.B, self.N, 3))
            self._rx_r = np.zeros((self.B, self.N, self.V, 3))
            self._age_r = np.zeros((self.B, self.N, self.V))
            self._law_out = np.zeros((self.B, self.N))
        self._precompute_slots()
        self._kernel_constants()

    @property
    def terms(self) -> dict[str, np.ndarray]:
        """The last step's weighted reward terms, ``{name: (B, N) view}`` in
        :data:`~platoon_env.envs.step_kernel.TERM_KEYS` order (costs: a step's reward is minus
        their sum, less a collision's penalty). Views made on each access: views kept as
        attributes would come back from a pickle as copies, apart from the block the compiled
        call writes."""
        return {k: self._terms[n] for n, k in enumerate(TERM_KEYS)}

    def observation_names(self) -> list[str]:
        """The name of every observation column of a follower (:func:`observation_layout`)."""
        return [name for _, name in self.layout]

    def leader_route(self, b: int):
        """The route as platoon ``b``'s leader sees it in this episode (limits scaled)."""
        if self.limit_scale[b] == 1.0:
            return self.route
        return dataclasses.replace(self.route, speed_limit_mps=self.route.speed_limit_mps * self.limit_scale[b])

    # ------------------------------------------------------------------ setup helpers
    def _check_route_feasible(self) -> None:
        """Refuse a route the vehicles cannot climb or hold (station and grade named), on the
        worst surface an episode can draw, with the leader's traction reserve."""
        from ..control.cruise import LeaderCruiseControl
        from ..dynamics.feasibility import check_route_feasible

        cfg = self.cfg
        can_be_wet = cfg.friction == "wet" or (cfg.rand("friction") and cfg.wet_probability > 0.0)
        vehicle = self.plant.base
        if not self.train and can_be_wet:
            vehicle = vehicle.on_surface("wet")
        check_route_feasible(
            self.route,
            vehicle,
            surface="wet" if can_be_wet else "dry",
            traction_fraction=LeaderCruiseControl.DEFAULT_TRACTION_RESERVE,
            owner=type(cfg).__name__ + ".route",
        )

    def _pool_seeds(self) -> list:
        cfg = self.cfg
        if self.route.irregularity is None:
            return [None]
        base = cfg.irregularity_seed if cfg.irregularity_seed is not None else self.route.irregularity.seed
        if not cfg.rand("irregularity"):
            return [base]
        return [base + k for k in range(cfg.irregularity_pool)]

    def _precompute_slots(self) -> None:
        n = self.N
        idx = np.arange(n)
        self.rank = idx + 1.0
        self.pinned = self.topology.pinning.astype(bool)
        self.slot_sender = []  # per slot: (N,) sender follower index (clamped) and validity
        self.slot_valid = []
        adj = self.topology.adjacency.astype(bool)
        for o in self.slot_offsets:
            j = idx + o
            ok = (j >= 0) & (j < n)
            jc = np.clip(j, 0, n - 1)
            ok &= adj[idx, jc]
            self.slot_sender.append(jc)
            self.slot_valid.append(ok)

    def _kernel_constants(self) -> None:
        """The arrays :func:`~platoon_env.envs.step_kernel.observe_reward` takes from the
        configuration and the layout, built once."""
        cfg = self.cfg
        self._columns = np.array([self._column.get(k, -1) for k in COLUMN_KEYS], dtype=np.int64)
        self._scales = np.array([float(getattr(cfg, k)) for k in SCALE_KEYS])
        self._reward = np.array([float(getattr(cfg, k)) for k in REWARD_KEYS])
        self._slot_offsets = np.array(self.slot_offsets, dtype=np.int64)
        self._slot_sender = np.array(self.slot_sender, dtype=np.int64).reshape(len(self.slot_offsets), self.N)
        self._slot_valid = np.array(self.slot_valid, dtype=bool).reshape(len(self.slot_offsets), self.N)
        self._slot_columns = np.array([self._column[f"rank{o:+d}_mask"] for o in self.slot_offsets], dtype=np.int64)
        self._gap_policy = np.array([self.gap_policy.standstill_m, self.gap_policy.headway_s])
        self._policy = np.array([self.policy.standstill_m, self.policy.headway_s])
        self._vehicle_length_m = float(self.plant.L if self.train else cfg.vehicle_length_m)
        self._route_tables = self.route.packed_kernel_tables()  # one array for the compiled calls
        self._supervision_args = self.supervision.kernel_args() if self.supervision is not None else (0.0, 0.0, 0.0)
        self._actuation_limits = (float(self.max_accel), float(self.max_decel), float(self.mode.max_jerk_mps3))
        self._max_accel, self._max_decel = self._actuation_limits[:2]  # step_actions' scales
        # without a channel, a stand-in's arrays fill the compiled call's channel arguments (never called)
        stand_in = self.channel or ChannelBatch(self.B, self.links, min_call_interval_s=self.dt)
        self._channel_args = stand_in.kernel_args()
        self._membership_args = self.membership.kernel_args()
        # demand_step's arguments after the state's loads: arrays updated in place and constants
        plant = self.plant
        self._demand_tail = (
            plant.mass,
            plant.m_eq,
            float(plant.g),
            self._route_tables,
            self.cruise.block,  # the leaders' cruise state and drive modes (in place, per platoon at each reset)
            float(self.cruise.gravity_mps2),
            self.limit_scale,
            float(plant.length_m),
            float(self.cruise.traction_reserve),
            self.supervision is not None,
            self._supervision_args,
            self._actuation_limits,
            bool(cfg.jerk_limit),
            float(cfg.actuator_lag_s),
            self.dt,
            self.prev_cmd,
            self.lag_state,
            self.delivered,
            self._forces,
            self._membership_args,
        )
        # receive_observe_reward's arguments that are the same objects at every call: its leading
        # ones and observe_reward's after the state's (built once; a tuple of the objects
        # themselves, which a pickle restores as they are)
        self._receive_head = (
            self.channel is not None,
            self._channel_args,
            self.links,
            self._route_tables,
            plant.front_offset_m,
            self.limit_scale,
            self.t,
            self._payload,
            self._rx,
            self._age,
            self._preview,
            self.overspeed,
        )
        self._observe_constants = (
            self._gap_policy,
            self._policy,
            self._vehicle_length_m,
            self._route_length_m,
            self.max_steps,
            self.dt,
            self.rank,
            self.pinned,
            self._slot_offsets,
            self._slot_sender,
            self._slot_valid,
            self._slot_columns,
            self._columns,
            self._scales,
            self._reward,
        )
        self._outputs = (
            self.obs,
            self.spacing_error,
            self.bumper_gap,
            self.gap_rate,
            self.jerk,
            self.mean_accel,
            self.rewards,
            self._terms,
            self.collided,
            self.terminated,
            self.truncated,
        )

    @property
    def max_accel(self) -> float:
        return self.mode.max_accel_mps2

    @property
    def max_decel(self) -> float:
        return self.mode.max_decel_mps2

    #: deceleration [m/s^2] that action -1 stands for while the leader's emergency brake is on:
    #: beyond every vehicle's brake, which caps it (the full brake)
    EMERGENCY_DECEL_MPS2 = 50.0

    def _decel_scale(self, shape):
        """Deceleration of action -1 per platoon, broadcast to an action array of ``shape``
        ((B, N) or (B,) for the platoons, (N,) for the single platoon of B = 1): a number while
        no leader brakes in an emergency (the usual case, without a temporary array)."""
        if not self.emergency.any():
            return self.max_decel
        scale = np.where(self.emergency, self.EMERGENCY_DECEL_MPS2, self.max_decel)
        if len(shape) == 2 or (len(shape) == 1 and self.B > 1 and shape[0] == self.B):
            return scale.reshape((self.B,) + (1,) * (len(shape) - 1))
        return np.full(shape, scale[0]) if len(shape) else scale[0]

    def action_to_accel(self, action) -> np.ndarray:
        """Normalised action in [-1, 1] -> acceleration demand [m/s^2] (clipped first): +1 the drive
        mode's acceleration, -1 its deceleration (the full brake during an emergency brake).
        ``action`` (B, N), (B,) one per platoon, or any shape for platoon 0 (a B = 1 env's (N,))."""
        a = np.asarray(action, dtype=float)
        if a.ndim == 2:
            rows, emergency = a, self.emergency
        elif a.ndim == 1 and self.B > 1 and a.shape[0] == self.B:
            rows, emergency = a.reshape(self.B, 1), self.emergency
        else:
            rows, emergency = a.reshape(1, -1), self.emergency[:1]
        out = np.empty(rows.shape)
        actions_to_accel(*self._action_scales(rows, emergency), out)
        return out.reshape(a.shape)

    @property
    def residual(self) -> bool:
        """Is the action a correction of the adaptive law's demand (``action_mode = "residual"``)?"""
        return self.cfg.action_mode == "residual"

    def demand_from_actions(self, action, law_accel=None) -> np.ndarray:
        """Acceleration demands [m/s^2] of normalised actions (clipped to [-1, 1] first) in the
        configured ``action_mode``: absolute (:meth:`action_to_accel`) or residual,
        ``law_accel + residual_scale_mps2 * action``. ``law_accel``: the adaptive law's demands of
        this step for the same followers (:meth:`law_accel`, which advances the law's state, so
        the caller runs it once per step); needed in residual mode only."""
        if not self.residual:
            return self.action_to_accel(action)
        if law_accel is None:
            raise ValueError("residual action mode: the adaptive law's demands (law_accel) are needed")
        a = _clip_unit(np.asarray(action, dtype=float))
        return np.asarray(law_accel, dtype=float) + self.cfg.residual_scale_mps2 * a

    def accel_to_action(self, accel) -> np.ndarray:
        a = np.asarray(accel, dtype=float)
        return _clip_unit(np.where(a >= 0.0, a / self.max_accel, a / self._decel_scale(a.shape)))

    # ------------------------------------------------------------------ reset
    def reset_platoon(self, b: int, rng: np.random.Generator) -> None:
        """Start a new episode in platoon ``b`` with the randomisation drawn from ``rng``: draw the
        episode's conditions, place the vehicles, start the controllers, clear the episode state,
        observe."""
        self.rngs[b] = rng
        episode = self._draw_episode(rng)
        self._place_platoon(b, episode)
        self._clear_episode_state(b)
        self._observe(np.array([b]))

    def _draw_episode(self, rng: np.random.Generator) -> dict:
        """The conditions of one episode drawn from ``rng`` (start, leader drive mode and limit
        scaling, initial speed and spacing errors, masses, surface, irregularity realisation, V2V
        delay and loss seed)."""
        cfg, N, V = self.cfg, self.N, self.V
        plant = self.plant
        L = self.route.length_m
        rear_margin = 10.0 if self.train else 5.0
        # default start as the simulation driver: the last car's rear axle 5 m / the last train's
        # rear carriage centre 10 m + half a carriage into the route
        start_default = rear_margin + (0.5 * plant.L + self.span_m if self.train else self.plant.base.cg_to_rear_axle_m)
        # Every factor is drawn, always in this order, and the switches only decide whether the
        # draw is used: turning one randomisation off leaves every other draw of a seed unchanged
        # (ablations compare like with like).
        reserve = (
            float(np.max(self.route.speed_limit_mps)) * cfg.episode_length_s
            + V * (self.policy.desired_gap(30.0))
            + 50.0
        )
        hi = max(L - reserve, start_default)
        u_start = float(rng.uniform(0.0, 1.0))
        k_mode = int(rng.integers(len(cfg.leader_drive_modes)))
        u_scale = float(rng.uniform(*cfg.speed_limit_scale))
        u_frac = float(rng.uniform(*cfg.initial_speed_fraction))
        u_err = rng.uniform(*cfg.initial_spacing_error_m, size=N)
        u_mass = rng.uniform(*cfg.mass_factor, size=V)
        u_wet = float(rng.random())
        k_pool_draw = int(rng.integers(len(plant.pool_seeds)))
        u_delay = float(rng.uniform(*cfg.delay_range_s))
        channel_seed = int(rng.integers(2**31 - 1))
        # 1 start position of the last vehicle's reference point
        x_last = start_default + u_start * (hi - start_default) if cfg.rand("start") else start_default
        # 2 speed profile
        if cfg.rand("speed_profile"):
            mode_name, scale, frac = cfg.leader_drive_modes[k_mode], u_scale, u_frac
        else:
            mode_name, scale, frac = cfg.drive_mode, 1.0, 0.0
        # 3 initial spacing errors
        err0 = u_err if cfg.randomize else np.zeros(N)
        # 4 masses, 5 friction, 6 irregularity realisation, 7 delay
        mass_f = u_mass if cfg.rand("mass") else np.ones(V)
        wet = bool(u_wet < cfg.wet_probability) if cfg.rand("friction") else cfg.friction == "wet"
        k_pool = k_pool_draw
        delay = u_delay if cfg.rand("delay") else cfg.delay_s
        # 8 joins and leaves: drawn after everything else, and only when asked for, so that every
        # other draw of a seed is the same with and without them
        events = self._draw_membership_events(rng) if cfg.random_membership else self.events
        # initial speed: a fraction of the lower of the limit at the last vehicle and the next one
        k_seg = int(np.searchsorted(self.route.speed_limit_start_m, x_last, "right")) - 1
        v0 = frac * float(np.min(self.route.speed_limit_mps[k_seg : k_seg + 2] * scale))
        return {
            "start_m": x_last,
            "leader_drive_mode": mode_name,
            "speed_limit_scale": scale,
            "initial_speed_mps": v0,
            "initial_spacing_error_m": err0,
            "mass_factor": mass_f,
            "friction": "wet" if wet else "dry",
            "irregularity_index": k_pool,
            "delay_s": delay,
            "channel_seed": channel_seed,
            "membership_events": events,
        }

    def _draw_membership_events(self, rng: np.random.Generator) -> tuple:
        """One episode's random joins and leaves (config ``random_leave_probability``,
        ``random_join_probability``, ``random_event_window``): a tail join of the last follower
        and a leave of one follower, each with its probability, at uniform times in the window."""
        cfg, N = self.cfg, self.N
        lo, hi = cfg.random_event_window
        u_leave, u_leaver, u_t_leave = rng.random(3)
        u_join, u_t_join = rng.random(2)
        join = bool(u_join < cfg.random_join_probability)
        leave = bool(u_leave < cfg.random_leave_probability)
        horizon = cfg.episode_length_s
        events = []
        if join:
            events.append((round((lo + u_t_join * (hi - lo)) * horizon, 6), "join", N))
        if leave:
            candidates = N - 1 if join else N  # the joiner does not leave
            leaver = 1 + min(int(u_leaver * candidates), candidates - 1)
            events.append((round((lo + u_t_leave * (hi - lo)) * horizon, 6), "leave", leaver))
        try:
            return check_events(tuple(events), self.V, "random membership events", horizon)
        except ParameterError:  # the only member would leave before the joiner joins: no leave
            return check_events(tuple(e for e in events if e[1] == "join"), self.V, "random membership events", horizon)

    def _place_platoon(self, b: int, ep: dict) -> None:
        """Platoon ``b``'s vehicles at their start (the last one first, each behind the one
        ahead at the desired gap plus its initial error), its leader's cruise control, V2V channel
        and spacing law started afresh."""
        N, V = self.N, self.V
        v0, err0 = ep["initial_speed_mps"], ep["initial_spacing_error_m"]
        # carbody positions (trains: front carriages), the last vehicle first, then forwards
        gap0 = float(self.policy.desired_gap(v0))  # every vehicle starts at the speed v0
        x = np.empty(V)
        x[-1] = ep["start_m"]
        for i in range(N - 1, -1, -1):  # follower index i has the vehicle ahead at reference index i
            x[i] = x[i + 1] + gap0 + float(err0[i])
        events = ep["membership_events"]
        joiners = joiners_of(events)
        if joiners:  # joiners in the adjacent lane behind their slots, the rearmost vehicle at the start
            gaps = [gap0 + float(err0[i]) for i in range(N)]
            x = start_positions(gaps, joiners, ep["start_m"])
        self.limit_scale[b] = ep["speed_limit_scale"]
        self.plant.reset_platoon(b, x, v0, ep["mass_factor"], ep["friction"] == "wet", ep["irregularity_index"])
        self.plant.reset_leader(
            self.cruise, b, self.modes[ep["leader_drive_mode"]], limit_scale=ep["speed_limit_scale"]
        )
        if self.channel is not None:
            self.channel.reset_platoon(b, ep["delay_s"], ep["channel_seed"])
        self.law.reset(b)
        if self.membership_changes:
            self.membership.reset_platoon(b, events)
            self.law.n_members[b] = self.membership.n_members[b]
            self._apply_events(b, 0.0)  # those at t = 0
        self.episode[b] = {
            "start_m": ep["start_m"],
            "leader_drive_mode": ep["leader_drive_mode"],
            "speed_limit_scale": ep["speed_limit_scale"],
            "initial_speed_mps": v0,
            "mass_factor": ep["mass_factor"].tolist(),
            "friction": ep["friction"],
            "irregularity_seed": self.plant.pool_seeds[ep["irregularity_index"]],
            "delay_s": ep["delay_s"],
        }
        if self.membership_changes:  # the episode's joins and leaves, as (time_s, kind, follower)
            self.episode[b]["membership_events"] = [e.as_tuple() for e in events]

    def _clear_episode_state(self, b: int) -> None:
        """Platoon ``b``'s clock, actuators, rewards and flags at the start of an episode."""
        self.t[b] = 0.0
        self.steps[b] = 0
        self.prev_cmd[b] = 0.0
        self.prev_action[b] = 0.0
        self.cmd[b] = 0.0
        self.delivered[b] = 0.0
        self.lag_state[b] = 0.0
        self.jerk[b] = 0.0
        self.mean_accel[b] = 0.0
        self.rewards[b] = 0.0
        self.terminated[b] = False
        self.truncated[b] = False
        self.collided[b] = False
        self.left[b] = False
        self.joined[b] = False
        self.emergency[b] = False
        self._update_emergency(np.array([b]))
        self._terms[:, b] = 0.0

    # ------------------------------------------------------------------ observation
    def _observe(self, which: np.ndarray, score: bool = False) -> None:
        """What the platoons ``which`` (indices) receive, their overspeeds and limit previews,
        measurements, observations and (``score``: after a step) jerks, rewards, collisions and
        episode ends: one compiled call for all platoons
        (:func:`~platoon_env.envs.step_kernel.receive_observe_reward`)."""
        active = np.zeros(self.B, dtype=bool)
        active[which] = True
        self._observe_active(active, score)

    def _observe_active(self, active: np.ndarray, score: bool, actions=None) -> None:
        """:meth:`_observe` on the (B,) mask ``active``; ``actions`` (B, N): the period's
        bookkeeping first, in the same compiled call (:func:`period_bookkeeping
        <platoon_env.envs.step_kernel.period_bookkeeping>`)."""
        plant = self.plant
        x, v, body, rear = plant.coordinates()
        a = plant.accel
        front = plant.extent_m()[1]
        observe_args = (
            active,
            plant.status,
            x,
            v,
            a,
            body,
            rear,
            self.prev_action,
            self.prev_cmd,
            self.lag_state,
            self.emergency,
            plant.traction_power[:, 1:],
            self.steps,
            front[:, 0],
        ) + self._observe_constants
        refill = receive_observe_reward(
            *self._receive_head,
            observe_args,
            self._outputs,
            self._membership_args,
            score,
            (self.cmd, self.delivered, plant.force, plant.traction_power, self._info_table),
            self._no_bookkeeping if actions is None else (True, actions, self._emergency_brake_s),
        )
        if refill:
            self.channel.refill_draws()

    # ------------------------------------------------------------------ law followers
    def law_accel(self, which=None) -> np.ndarray:
        """Acceleration demands (B, N) [m/s^2] of the adaptive law (the simulation driver's
        follower controller) from what each follower receives now, for the platoons ``which``
        (default: all; zeros elsewhere); their laws' gains advance. One array operation over
        the platoons (:meth:`AdaptiveSpacingLaw.step_arrays
        <platoon_env.control.AdaptiveSpacingLaw.step_arrays>`)."""
        plant = self.plant
        own = np.stack([plant.ref_positions()[:, 1:], plant.speeds()[:, 1:], plant.accel[:, 1:]], axis=2)
        if which is None:
            if self.membership_changes:
                return self._member_law(own, np.ones(self.B, dtype=bool))
            return self.law.step_arrays(own, self._rx, self._age, self.dt)
        active = np.zeros(self.B, dtype=bool)
        active[np.asarray(which, dtype=np.int64)] = True
        if self.membership_changes:
            out = self._member_law(own, active)
        else:
            out = self.law.step_arrays(own, self._rx, self._age, self.dt, active)
        return np.where(active[:, None], out, 0.0)

    def _member_law(self, own: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The law of the members only, in rank space (:mod:`platoon_env.control.membership`):
        followers outside the platoon get 0 (their lane's speed loop drives them)."""
        order, _, n_members, _ = self._membership_args
        to_rank_space(order, n_members, active, own, self._rx, self._age, self._own_r, self._rx_r, self._age_r)
        u = self.law.step_arrays(self._own_r, self._rx_r, self._age_r, self.dt, active)
        from_rank_space(order, n_members, active, u, self._law_out)
        return self._law_out.copy()

    def _apply_events(self, b: int, t_s: float) -> None:
        """Platoon ``b``'s membership events due now: the membership, the law's members, and
        the ``left`` / ``joined`` flags of this step."""
        x, v = self.plant.ref_positions()[b], self.plant.speeds()[b]
        for ev, index in self.membership.apply_due(b, t_s, x, v):
            if ev.kind == "join":
                self.law.insert_member(b, index)
                self.joined[b, ev.vehicle - 1] = True
            else:
                self.law.remove_member(b, index)
                self.left[b, ev.vehicle - 1] = True

    # ------------------------------------------------------------------ step
    def step(self, accel_demand, actions=None, skip=None) -> None:
        """Advance every platoon by one control period.

        ``accel_demand`` (B, N) [m/s^2]: the followers' acceleration demands (finite);
        ``actions``: the normalised actions (B, N) to record as "previous action" (default:
        derived from the demands); ``skip`` (B,) bool: platoons whose state must not change
        (masked inside the compiled call).
        """
        # a copy: the supervision caps it in place
        demand = np.array(accel_demand, dtype=float).reshape(self.B, self.N)
        act = None if actions is None else np.asarray(actions, dtype=float).reshape(self.B, self.N)
        self._advance(demand, act, skip)

    def step_actions(self, actions) -> bool:
        """Advance every platoon by one control period from the normalised actions (B, N) of the
        absolute action mode (:meth:`action_to_accel`, in the same compiled call that checks
        them): :meth:`step` without the intermediate demand array. Returns False, having
        changed nothing, when an action is not finite (the caller names it)."""
        if self.residual:
            raise ValueError("PlatoonCore.step_actions: residual action mode; use step() with the law's demands")
        act = np.asarray(actions, dtype=float)
        if act.shape != self._demand_shape:
            act = act.reshape(self._demand_shape)
        demand = np.empty(self._demand_shape)
        scales = self._max_accel, self._max_decel, self.EMERGENCY_DECEL_MPS2
        if not actions_to_accel(act, self.emergency, *scales, demand):
            return False
        self._advance(demand, act, None)
        return True

    def _action_scales(self, rows, emergency) -> tuple:
        """:func:`~platoon_env.envs.step_kernel.actions_to_accel`'s arguments before its output."""
        return rows, emergency, float(self.max_accel), float(self.max_decel), self.EMERGENCY_DECEL_MPS2

    def _advance(self, demand: np.ndarray, act, skip) -> None:
        """:meth:`step` on ``demand`` (B, N), owned (capped in place), and the recorded actions
        ``act`` (B, N) or None."""
        dt = self.dt
        active = self._all_active if skip is None else ~np.asarray(skip, dtype=bool)
        plant = self.plant
        rear_m, front_m = plant.extent_m()
        v = plant.speeds()
        if self.membership_changes:  # the followers outside the platoon drive in the adjacent lane
            member, target = self.membership.member, self.membership.lane_target_mps
            policy = self.policy
            lane_demand_kernel(
                plant.ref_positions(), v, member, target, policy.standstill_m, policy.headway_s, active, demand
            )
        traction, resistance, gravity, brake = plant.loads_n(v)
        demand_step(
            active, self.emergency, demand, rear_m, front_m, v, traction, resistance, gravity, brake, *self._demand_tail
        )
        plant.advance_forces(self._forces, active=None if skip is None else active)
        if skip is not None and not active.any():
            return
        if act is None:
            act = self.accel_to_action(demand)
        if self.membership_changes:  # a follower outside the platoon drove its lane's demand, whatever its action
            outside = ~self.membership.member[:, 1:]
            if outside.any():
                act = np.where(outside, self.accel_to_action(demand), act)
        act = np.ascontiguousarray(act, dtype=float)  # one compiled signature
        # the active platoons' clock, commands, previous actions and emergency flags; then the
        # observations, the jerk of the period-mean acceleration of the centre of mass (the
        # longitudinal motion the controller makes, without the suspension vibration that an
        # instantaneous sample aliases), rewards and episode ends
        if not self.membership_changes:
            self._observe_active(active, score=True, actions=act)  # the bookkeeping in the same call
            return
        period_bookkeeping(
            active,
            self.cmd,
            self.prev_cmd,
            act,
            self.prev_action,
            self.steps,
            self.t,
            dt,
            self.emergency,
            self._emergency_brake_s,
        )
        # joins and leaves due now, before the observation of this time
        rows = active[:, None]
        np.copyto(self.left, False, where=rows)
        np.copyto(self.joined, False, where=rows)
        for b in np.flatnonzero(active & (self.t >= self.membership.next_event_s - 1e-9)):
            self._apply_events(int(b), float(self.t[b]))
        self._observe_active(active, score=True)

    def _update_emergency(self, which: np.ndarray) -> None:
        """The leader's emergency brake is on from ``leader_emergency_brake_s`` on: set before the
        observation of that time, so that the step starting then brakes (as the driver does).
        ``which``: the platoons (indices or a (B,) bool mask)."""
        if self.cfg.leader_emergency_brake_s is not None:
            self.emergency[which] |= self.t[which] >= self.cfg.leader_emergency_brake_s - 1e-9

    # ------------------------------------------------------------------ evaluation signals
    def vertical_accel_last_step(self, b: int) -> tuple[float, np.ndarray]:
        """Carbody vertical acceleration of each follower of platoon ``b`` over the last step:
        ``(sample rate [Hz], (N, k) samples [m/s^2])`` (cars: each car; trains: carriage 3 of each
        follower train). Sampled at ``record_interval_s`` (set it to 0.01 s for ride comfort:
        one sample per control period otherwise)."""
        rec = self.plant.last_records
        if rec is None:
            raise RuntimeError("vertical_accel_last_step: no step since the environment was built")
        az = rec.data[b][self.plant.comfort_bodies(), :, rec.channels.index("az_mps2")]
        return 1.0 / self.plant.sim.record_interval_s, az.copy()

    def follower_speed_limits(self, b: int) -> np.ndarray:
        """(N,) legal speed limit [m/s] over each follower of platoon ``b`` (the route's limits,
        not the leader's scaled ones): the lower of the limits at its front and at its rear (a
        limit holds until the rear has cleared it)."""
        plant = self.plant
        front = plant.body_positions()[b, 1:] + plant.front_offset_m
        rear = plant.rear_positions()[b, 1:] - plant.front_offset_m
        return np.minimum(np.asarray(self.route.speed_limit_at(front)), np.asarray(self.route.speed_limit_at(rear)))

    def render_snapshot(self, b: int):
        """What the renderer draws of platoon ``b`` (:class:`~platoon_env.envs.rendering.RenderSnapshot`):
        time, each vehicle's extent and speed, the followers' spacing errors, gaps and collisions,
        the route and the leader's (scaled) limits."""
        from .rendering import RenderSnapshot

        rear, front = self.plant.extent_m()
        return RenderSnapshot(
            time_s=float(self.t[b]),
            rear_m=_finite(rear[b]).copy(),
            front_m=_finite(front[b]).copy(),
            speed_mps=_finite(self.plant.speeds()[b]).copy(),
            spacing_error_m=_finite(self.spacing_error[b]).copy(),
            gap_m=_finite(self.bumper_gap[b]).copy(),
            collided=self.collided[b].copy(),
            route=self.route,
            leader_route=self.leader_route(b),
            vehicle_height_m=3.5 if self.train else 1.5,
            numerical_failure=bool(self.plant.status[b] != 0),
        )

    # ------------------------------------------------------------------ global state / infos
    def global_state(self, b: int) -> np.ndarray:
        """Centralised-critic state of platoon ``b``: per vehicle (leader first) position relative
        to the leader / (position_scale x 10), speed, acceleration, spacing error (0 for the
        leader); then time / episode length, speed limit at the leader's front, and next limit."""
        cfg = self.cfg
        x = self.plant.ref_positions()[b]
        v = self.plant.speeds()[b]
        a = self.plant.accel[b]
        err = np.concatenate([[0.0], self.spacing_error[b]])
        front = self.plant.body_positions()[b, 0] + self.plant.front_offset_m
        scale = self.limit_scale[b]
        _, nxt = self.route.next_limit_change(front)
        s = np.concatenate(
            [
                (x - x[0]) / (10.0 * cfg.position_scale_m),
                v / cfg.speed_scale_mps,
                a / cfg.accel_scale_mps2,
                err / cfg.position_scale_m,
                [
                    self.t[b] / cfg.episode_length_s,
                    float(self.route.speed_limit_at(front)) * scale / cfg.speed_scale_mps,
                    float(nxt) * scale / cfg.speed_scale_mps,
                ],
            ]
        )
        s = _finite(s, nan=0.0, posinf=cfg.obs_clip, neginf=-cfg.obs_clip)
        return np.clip(s, -cfg.obs_clip, cfg.obs_clip).astype(np.float32)

    #: the physical quantities of :meth:`agent_infos`, one row each of its stacked array
    AGENT_INFO_KEYS = (
        "spacing_error_m",
        "gap_m",
        "relative_speed_mps",
        "speed_mps",
        "accel_mps2",
        "accel_command_mps2",
        "accel_delivered_mps2",
        "force_demand_n",
        "traction_power_w",
        "jerk_mps3",
        "overspeed_mps",
    )

    def agent_infos(self, b: int) -> list[dict]:
        """Physical quantities of every follower of platoon ``b`` (SI units), one dict each."""
        failed = bool(self.plant.status[b] != 0)
        table = self._info_table[b]  # written with the state by the observation's compiled call
        rows = (_finite(table) if failed else table).tolist()  # one conversion to Python floats
        build = _agent_info_dict
        emergency, t_s = bool(self.emergency[b]), float(self.t[b])
        out = [build(row, c, emergency, failed, t_s) for row, c in zip(rows, self.collided[b].tolist(), strict=True)]
        if failed:
            message = self.plant.failure_message(b)
            for info in out:
                info["failure_message"] = message
        if self.membership_changes:
            member, left, joined = (
                self.membership.member[b, 1:].tolist(),
                self.left[b].tolist(),
                self.joined[b].tolist(),
            )
            for i, info in enumerate(out):
                info["member"], info["left_platoon"], info["joined_platoon"] = member[i], left[i], joined[i]
        return out

    def agent_info(self, b: int, i: int) -> dict:
        """Physical quantities of follower index ``i`` in platoon ``b`` (SI units)."""
        return self.agent_infos(b)[i]

    def platoon_info(self, b: int) -> dict:
        failed = bool(self.plant.status[b] != 0)
        info = {
            "time_s": float(self.t[b]),
            "spacing_error_m": _finite(self.spacing_error[b]).copy(),
            "gap_m": _finite(self.bumper_gap[b]).copy(),
            "leader_speed_mps": float(_finite(self.plant.speeds()[b, 0])),
            "collision": bool(self.collided[b].any()),
            "overspeed_mps": _finite(self.overspeed[b]).copy(),
            "emergency": bool(self.emergency[b]),
            "numerical_failure": failed,
        }
        if failed:
            info["failure_message"] = self.plant.failure_message(b)
        return info


def _info_dict_builder(keys: tuple[str, ...], term_keys: tuple[str, ...]):
    """``build(row, collision, emergency, numerical_failure, time_s) -> dict``: one follower's
    info dict from its row of the info table (``keys`` then ``term_keys``, the latter nested
    under ``"reward_terms"``). Generated once from the key tuples as a single dict display, the
    way :func:`collections.namedtuple` generates its methods: a display with constant keys
    builds in a third of the time of ``dict(zip(...))`` plus updates (0.8 against 2.3 us a
    follower here), and a step builds one per follower."""
    n = len(keys)
    names = [f"r{k}" for k in range(n + len(term_keys))]
    items = ", ".join(f"{key!r}: {names[k]}" for k, key in enumerate(keys))
    terms = ", ".join(f"{key!r}: {names[n + k]}" for k, key in enumerate(term_keys))
    source = (
        "def build(row, collision, emergency, numerical_failure, time_s):\n"
        f"    {', '.join(names)}, = row\n"
        f"    return {{{items}, 'reward_terms': {{{terms}}}, 'collision': collision, "
        "'emergency': emergency, 'numerical_failure': numerical_failure, 'time_s': time_s}\n"
    )
    namespace: dict = {}
    exec(compile(source, f"<agent info dict of {n} + {len(term_keys)} keys>", "exec"), namespace)
    return namespace["build"]


_agent_info_dict = _info_dict_builder(PlatoonCore.AGENT_INFO_KEYS, TERM_KEYS)


def _clip_unit(a: np.ndarray) -> np.ndarray:
    """``a`` clipped to [-1, 1] (two ufunc calls: ``np.clip``'s wrappers cost more than the
    operation on a step's few actions)."""
    return np.minimum(np.maximum(a, -1.0), 1.0)


def check_actions(actions, names) -> np.ndarray:
    """Finite check with the agent named; returns float array (clipping happens later)."""
    a = np.asarray(actions, dtype=float)
    if not np.isfinite(a).all():
        flat = a.reshape(len(names), -1)
        k = int(np.flatnonzero(~np.isfinite(flat).all(axis=1))[0])
        raise ValueError(
            f"action of {names[k]} is not finite ({flat[k].tolist()}); actions must be finite "
            "numbers in [-1, 1] (values outside are clipped)"
        )
    return a


__all__ = ["PlatoonCore", "check_actions"]
