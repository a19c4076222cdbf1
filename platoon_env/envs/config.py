"""Configuration of the platoon environments: one frozen dataclass per environment family.

Every field has an SI default and is validated at construction; a bad value raises
:class:`~platoon_env._validation.ParameterError` naming the field and the allowed values or range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from .._validation import ParameterError, check_choice, check_nonnegative, check_positive, check_range

Range = tuple[float, float]

#: names accepted by ``topology`` (a :class:`~platoon_env.control.Topology` is accepted too)
TOPOLOGIES = ("PF", "PLF", "BD", "BDL", "TPF", "TPLF")
SPACING_POLICIES = ("constant", "cth")
ACTION_MODES = ("absolute", "residual")
COLLISION_COSTS = ("remaining", "penalty")
ROAD_IRREGULARITY = ("A", "B", "C", "D", "E", None)
TRACK_IRREGULARITY = ("low", "high", None)


def _check_pair(owner: str, name: str, value, lo: float | None, hi: float | None, unit: str = "") -> Range:
    try:
        a, b = (float(value[0]), float(value[1]))
        if len(value) != 2:
            raise TypeError
    except (TypeError, ValueError, IndexError):
        raise ParameterError(f"{owner}.{name} must be a pair (low, high), got {value!r}") from None
    check_range(owner, f"{name}[0]", a, lo, hi, unit=unit)
    check_range(owner, f"{name}[1]", b, a, hi, unit=unit)
    return (a, b)


@dataclass(frozen=True)
class PlatoonEnvConfig:
    """Fields shared by the car and the train platoon environments (see the subclasses for
    the vehicle-specific defaults). Units are SI; times in s, distances in m, speeds in m/s."""

    #: number of followers (agents ``follower_1 .. follower_N``; the leader is not an agent)
    n_followers: int = 5
    #: information-flow topology: "PF", "PLF", "BD", "BDL", "TPF", "TPLF" or a Topology
    topology: Any = "PF"
    #: "constant" (constant spacing ``spacing_m``) or "cth" (gap ``standstill_m + headway_s v``)
    spacing_policy: str = "constant"
    #: desired spacing [m] (cars: centre to centre; trains: adjacent carriage centres)
    spacing_m: float = 12.0
    #: CTH standstill spacing [m] (same reference points as ``spacing_m``); 8.5 m between car
    #: centres leaves a 3.6 m bumper gap, clear of the safety term's 3 m
    standstill_m: float = 8.5
    #: CTH time headway [s]
    headway_s: float = 0.6
    #: route: None (the built-in route), a Route, or a JSON/CSV file path
    route: Any = None
    #: surface irregularity class: cars ISO 8608 "A".."E", trains "low"/"high"; None: smooth
    irregularity: str | None = "B"
    #: irregularity seed when it is not randomised (None: the route's own seed)
    irregularity_seed: int | None = None
    #: surface condition when not randomised: "dry" or "wet"
    friction: str = "dry"
    #: V2V transport delay [s] (when not randomised)
    delay_s: float = 0.0
    #: V2V packet-loss probability per link and packet, in [0, 1)
    packet_loss: float = 0.0
    #: V2V broadcast period [s]; 0 broadcasts every control period
    beacon_period_s: float = 0.0
    #: control period of the agents [s]; the RL default is 0.1 s (10 Hz, the rate of typical
    #: CACC implementations and of PPO-friendly horizons); the simulation driver uses 0.01 s
    control_period_s: float = 0.1
    #: dynamics integration step [s], or "paper" (0.1 ms, the paper's step) or "training" (the
    #: family's validated larger step: cars ``CAR_TRAINING_STEP_S``, validated for the PF topology
    #: only, trains ``RAIL_TRAINING_STEP_S``); a name is resolved to its number at construction,
    #: "training" fitted to the bound of the worst mass that ``mass_factor`` draws (trains with the
    #: default range: 0.1 s / 176), a number above that bound refused (``_fit_step_to_masses``)
    dt_s: Any = 1e-4
    #: sampling interval of the dynamics records of a step [s] (None: one per control period);
    #: evaluation sets 0.01 s for ride comfort (``PlatoonCore.vertical_accel_last_step``)
    record_interval_s: float | None = None
    #: episode length [s of simulated time]; the episode is truncated after it
    episode_length_s: float = 60.0
    #: drive mode of the followers (action scaling, jerk limit) and of the leader by default
    drive_mode: str = "normal"
    #: what an action means: "absolute" (+1 the drive mode's maximum acceleration, -1 its maximum
    #: deceleration) or "residual" (residual policy learning: the action scales a bounded
    #: correction of +-``residual_scale_mps2`` added to the adaptive spacing law's demand; the
    #: law runs for every follower every step, so action 0 drives exactly as the law)
    action_mode: str = "absolute"
    #: the largest residual correction [m/s^2] (action +-1); cars: 1.0, two thirds of the normal
    #: mode's 1.5 m/s^2 acceleration, so that the law's demand stays the larger part
    residual_scale_mps2: float = 1.0
    #: rate-limit every follower's acceleration demand at the drive mode's jerk limit. Off by
    #: default, as in the simulation driver: the adaptive law (designed without an actuator
    #: model) becomes oscillatory behind a 2 m/s^3 (cars) / 0.5 m/s^3 (trains) rate limit at a
    #: 0.1 s period (measured, 6 random episodes of 20 s: max spacing errors 7-90 m and 5 of 6
    #: car episodes with a collision, against 1-11 m and none without it). Comfort enters the
    #: reward through the jerk term instead; switch it on to train jerk-limited policies
    jerk_limit: bool = False
    #: speed supervision of every vehicle (:class:`~platoon_env.control.supervision.SpeedSupervision`
    #: of the drive mode, as in the simulation driver): each vehicle's demand is capped below its
    #: permitted speed (the limits over its own extent and the braking curves ahead), whatever
    #: the policy asks; the leader is platoon-aware either way
    speed_supervision: bool = True
    #: the leader brakes at its maximum from this episode time [s] to standstill (None: never); the
    #: followers' deceleration limit is then their full brake (action -1 = full brake, info
    #: ``emergency`` True, the observation ``emergency`` 1 with ``observe_emergency``; the
    #: emergency message is taken to get through at once)
    leader_emergency_brake_s: float | None = None
    #: followers joining and leaving mid-episode, the same in every episode: ``(time_s, kind,
    #: follower)`` tuples (or :class:`~platoon_env.control.membership.MembershipEvent`), kind
    #: "join" or "leave", follower 1 .. n_followers (``follower_<k>``), the semantics of
    #: :mod:`platoon_env.control.membership` (a leaver moves to the adjacent lane and slows down, a
    #: joiner starts there behind its slot and joins at the rank its position gives). A named
    #: topology only. Empty (default): a fixed platoon
    membership_events: tuple = ()
    #: random joins and leaves, drawn per episode and platoon from the reset seed (training on
    #: platoons that change): with probability ``random_leave_probability`` one follower, uniform
    #: among the followers (among all but the last when a join is drawn too), leaves; with
    #: probability ``random_join_probability`` the last follower starts in the adjacent lane and
    #: joins at the tail; each at a time uniform in ``random_event_window`` (fractions of the
    #: episode length). The semantics of ``membership_events``, with which they do not combine;
    #: a named topology and at least 2 followers. A leave that would empty the platoon (the
    #: only member leaving before the joiner joins) is not drawn. 0 (default): none
    random_leave_probability: float = 0.0
    random_join_probability: float = 0.0
    random_event_window: Range = (0.25, 0.75)
    #: append the observation entry ``emergency`` (1 while the leader's emergency brake is on);
    #: off by default so that the observation layout of policies trained without it is kept
    observe_emergency: bool = False
    #: append the observation entries ``accel_command`` (the actuator's command of the last
    #: period, after the mode's limits and the jerk limit) and ``accel_delivered`` (the lagged
    #: acceleration the powertrain and brakes deliver at the period's end), both / ``accel_scale_mps2``:
    #: the actuator state, without which a jerk-limited, lagged follower is not Markov in its
    #: observation. Off by default so that the layout of policies trained without it is kept
    observe_actuator: bool = False
    #: first-order lag [s] from each follower's (limited) acceleration command to what its
    #: powertrain and brakes deliver (:func:`~platoon_env.control.actuators.actuate_acceleration`,
    #: the simulation driver's ``actuator_lag_s`` too). 0 (default): delivered at once, as before.
    #: Literature values: ``CAR_ACTUATOR_LAG_S`` = 0.1 s (Ploeg et al. 2011),
    #: ``TRAIN_ACTUATOR_LAG_S`` = 0.7 s (in ``platoon_env.control.actuators``); the
    #: ``*-actuator`` scenario suites use them
    actuator_lag_s: float = 0.0
    #: length of a vehicle for the bumper gap [m] (trains: one carriage, the gap is coupler face
    #: to coupler face between the trains)
    vehicle_length_m: float = 4.9
    #: collision: a bumper gap below this terminates the episode with ``collision_penalty`` [m]
    min_gap_m: float = 0.5
    #: the safety penalty grows quadratically as the bumper gap falls below this [m]
    safety_gap_m: float = 3.0
    #: reward weights (each term is dimensionless after its scale, see the env docstring)
    w_spacing: float = 1.0
    w_relative_speed: float = 0.1
    w_jerk: float = 0.02
    w_energy: float = 0.01
    w_safety: float = 1.0
    #: weight of the overspeed term ``min((max(v - limit, 0) / overspeed_scale_mps)^2, 100)``: the
    #: speed above the lowest limit over the follower's extent
    w_overspeed: float = 1.0
    #: penalty of a follower whose gap fell below ``min_gap_m``; on top of it the collision costs
    #: every remaining step of the episode at :attr:`max_step_cost`, so crashing never pays
    collision_penalty: float = 100.0
    #: what a collision costs the colliding follower besides its step's terms: "remaining"
    #: (``collision_penalty`` plus every remaining step at :attr:`max_step_cost`, up to ~1e6 per
    #: episode) or "penalty" (``collision_penalty`` alone: a bounded value target for a learner;
    #: choose a penalty above the cost of driving the episode out, else crashing can pay)
    collision_cost: str = "remaining"
    #: observation scales (an observation entry is the physical value divided by its scale)
    position_scale_m: float = 10.0
    speed_scale_mps: float = 30.0
    relative_speed_scale_mps: float = 5.0
    accel_scale_mps2: float = 3.0
    distance_scale_m: float = 1000.0
    age_scale_s: float = 0.5
    jerk_scale_mps3: float = 2.0
    power_scale_w: float = 50e3
    overspeed_scale_mps: float = 1.0
    #: observations are clipped to [-obs_clip, obs_clip]
    obs_clip: float = 10.0
    # ---- domain randomisation (per episode, from the reset seed); ``randomize`` is the master switch
    randomize: bool = True
    #: random start position on the route (else the last vehicle starts 5 m (cars) / 10 m (trains) in)
    randomize_start: bool = True
    #: random initial speed (fraction of the limit), leader drive mode and speed-limit scaling
    randomize_speed_profile: bool = True
    initial_speed_fraction: Range = (0.0, 0.9)
    #: the leader's drive mode is drawn from these; each must be within the followers' ``drive_mode``
    #: limits (acceleration, deceleration, jerk), else the followers could not keep up
    leader_drive_modes: tuple = ("eco", "normal")
    speed_limit_scale: Range = (0.8, 1.0)
    #: initial spacing errors drawn uniformly from this range [m] (when ``randomize``; else zero).
    #: The adaptive-law baseline is a high-gain linear law (about 27 m/s^2 per metre at first):
    #: errors of a metre saturate every follower at once, and with the same limits ahead of it
    #: the last ones cannot catch up. Over three 60 s episodes (seeds 0-2) its worst |error| was
    #: 0.4-0.9 m (cars) and 0.2-0.4 m (trains) with this default, 0.8-3.8 m and 0.9-7.9 m with +-1 m
    initial_spacing_error_m: Range = (-0.25, 0.25)
    #: random vehicle masses: factor on each vehicle's (carbody) mass
    randomize_mass: bool = True
    mass_factor: Range = (0.9, 1.2)
    #: random surface: wet with probability ``wet_probability``
    randomize_friction: bool = True
    wet_probability: float = 0.3
    #: a new irregularity realisation per episode, drawn from a pool of this many
    randomize_irregularity: bool = True
    irregularity_pool: int = 4
    #: random V2V delay drawn from ``delay_range_s``
    randomize_delay: bool = True
    delay_range_s: Range = (0.0, 0.1)

    # ---------------------------------------------------------------------------------
    _ROAD = True

    def __post_init__(self) -> None:
        o = type(self).__name__
        if (
            isinstance(self.n_followers, bool)
            or not isinstance(self.n_followers, int)
            or not 1 <= self.n_followers <= 32
        ):
            raise ParameterError(
                f"{o}.n_followers = {self.n_followers!r} is outside the allowed range [1, 32] (integer)"
            )
        from ..control import Topology

        if isinstance(self.topology, Topology):
            if self.topology.n_followers != self.n_followers:
                raise ParameterError(
                    f"{o}.topology has {self.topology.n_followers} followers; n_followers = {self.n_followers}"
                )
        else:
            name = self.topology.upper() if isinstance(self.topology, str) else self.topology
            check_choice(o, "topology", name, TOPOLOGIES)
            object.__setattr__(self, "topology", name)
        check_choice(o, "spacing_policy", self.spacing_policy, SPACING_POLICIES)
        check_positive(o, "spacing_m", self.spacing_m, "m")
        check_positive(o, "standstill_m", self.standstill_m, "m")
        check_range(o, "headway_s", self.headway_s, 0.0, 5.0, unit="s")
        check_choice(o, "irregularity", self.irregularity, ROAD_IRREGULARITY if self._ROAD else TRACK_IRREGULARITY)
        if self.irregularity_seed is not None and (
            not isinstance(self.irregularity_seed, int) or self.irregularity_seed < 0
        ):
            raise ParameterError(f"{o}.irregularity_seed = {self.irregularity_seed!r} must be None or an integer >= 0")
        check_choice(o, "friction", self.friction, ("dry", "wet"))
        check_range(o, "delay_s", self.delay_s, 0.0, 2.0, unit="s")
        check_range(o, "packet_loss", self.packet_loss, 0.0, 1.0, hi_open=True)
        check_range(o, "beacon_period_s", self.beacon_period_s, 0.0, 2.0, unit="s")
        from ..dynamics.steps import resolve_step_s

        requested_dt = self.dt_s
        object.__setattr__(self, "dt_s", resolve_step_s(o, "dt_s", self.dt_s, "car" if self._ROAD else "train"))
        check_range(o, "dt_s", self.dt_s, 1e-6, self._max_step_s(), unit="s")
        from ..control.actuators import check_actuator_lag

        check_actuator_lag(o, self.actuator_lag_s)
        check_range(o, "control_period_s", self.control_period_s, 1e-3, 1.0, unit="s")
        if self.record_interval_s is not None:
            check_range(o, "record_interval_s", self.record_interval_s, self.dt_s, self.control_period_s, unit="s")
        n = round(self.control_period_s / self.dt_s)
        if abs(n * self.dt_s - self.control_period_s) > 1e-9 * self.control_period_s:
            raise ParameterError(
                f"{o}.control_period_s = {self.control_period_s:.6g} s must be a whole multiple of "
                f"dt_s = {self.dt_s:.6g} s"
            )
        check_range(o, "episode_length_s", self.episode_length_s, self.control_period_s, 3600.0, unit="s")
        check_choice(o, "action_mode", self.action_mode, ACTION_MODES)
        check_choice(o, "collision_cost", self.collision_cost, COLLISION_COSTS)
        check_range(o, "residual_scale_mps2", self.residual_scale_mps2, 0.0, 10.0, lo_open=True, unit="m/s^2")
        from ..control.cruise import CAR_DRIVE_MODES, TRAIN_DRIVE_MODES

        modes = tuple(CAR_DRIVE_MODES if self._ROAD else TRAIN_DRIVE_MODES)
        check_choice(o, "drive_mode", self.drive_mode, modes)
        lm = tuple(self.leader_drive_modes)
        if not lm:
            raise ParameterError(f"{o}.leader_drive_modes must name at least one of {modes}")
        follower = (CAR_DRIVE_MODES if self._ROAD else TRAIN_DRIVE_MODES)[self.drive_mode]
        within = tuple(
            name
            for name, m in (CAR_DRIVE_MODES if self._ROAD else TRAIN_DRIVE_MODES).items()
            if m.max_accel_mps2 <= follower.max_accel_mps2
            and m.max_decel_mps2 <= follower.max_decel_mps2
            and m.max_jerk_mps3 <= follower.max_jerk_mps3
        )
        for k, m in enumerate(lm):
            # a leader more aggressive than the followers' limits would leave them behind
            check_choice(o, f"leader_drive_modes[{k}]", m, within)
        object.__setattr__(self, "leader_drive_modes", lm)
        check_positive(o, "vehicle_length_m", self.vehicle_length_m, "m")
        check_nonnegative(o, "min_gap_m", self.min_gap_m, "m")
        check_range(o, "safety_gap_m", self.safety_gap_m, self.min_gap_m, None, lo_open=True, unit="m")
        # the desired spacing itself must not be penalised (nor start the platoon collided)
        for name in ("spacing_m", "standstill_m"):
            check_range(o, name, getattr(self, name), self.vehicle_length_m + self.safety_gap_m, None, unit="m")
        if self.leader_emergency_brake_s is not None:
            check_range(
                o, "leader_emergency_brake_s", self.leader_emergency_brake_s, 0.0, self.episode_length_s, unit="s"
            )
        check_range(o, "random_leave_probability", self.random_leave_probability, 0.0, 1.0)
        check_range(o, "random_join_probability", self.random_join_probability, 0.0, 1.0)
        object.__setattr__(
            self, "random_event_window", _check_pair(o, "random_event_window", self.random_event_window, 0.0, 1.0)
        )
        if self.random_membership:
            from ..control import Topology

            if self.membership_events:
                raise ParameterError(
                    f"{o}: random joins and leaves (random_leave_probability, random_join_probability) do "
                    "not combine with membership_events; use one or the other"
                )
            if self.n_followers < 2:
                raise ParameterError(
                    f"{o}.random_leave_probability / random_join_probability need n_followers >= 2 (got "
                    f"{self.n_followers}): one follower must stay in the platoon"
                )
            if isinstance(self.topology, Topology) and not self.topology.is_named:
                raise ParameterError(f"{o}: random joins and leaves need a named topology ({', '.join(TOPOLOGIES)})")
        if self.membership_events:
            from ..control import Topology
            from ..control.membership import check_events

            if isinstance(self.topology, Topology) and not self.topology.is_named:
                raise ParameterError(
                    f"{o}.membership_events need a named topology ({', '.join(TOPOLOGIES)}): a custom "
                    "topology has no rule for the links of a joining follower"
                )
            events = check_events(
                tuple(self.membership_events), self.n_followers + 1, f"{o}.membership_events", self.episode_length_s
            )
            # kept as plain tuples, sorted by time (TOML-writable, comparable with what was given)
            object.__setattr__(self, "membership_events", tuple(e.as_tuple() for e in events))
        else:
            object.__setattr__(self, "membership_events", ())
        for name in (
            "w_spacing",
            "w_relative_speed",
            "w_jerk",
            "w_energy",
            "w_safety",
            "w_overspeed",
            "collision_penalty",
        ):
            check_nonnegative(o, name, getattr(self, name))
        for name in (
            "position_scale_m",
            "speed_scale_mps",
            "relative_speed_scale_mps",
            "accel_scale_mps2",
            "distance_scale_m",
            "age_scale_s",
            "jerk_scale_mps3",
            "power_scale_w",
            "overspeed_scale_mps",
            "obs_clip",
        ):
            check_positive(o, name, getattr(self, name))
        object.__setattr__(
            self,
            "initial_speed_fraction",
            _check_pair(o, "initial_speed_fraction", self.initial_speed_fraction, 0.0, 1.0),
        )
        object.__setattr__(
            self, "speed_limit_scale", _check_pair(o, "speed_limit_scale", self.speed_limit_scale, 0.3, 1.0)
        )
        object.__setattr__(
            self,
            "initial_spacing_error_m",
            _check_pair(
                o,
                "initial_spacing_error_m",
                self.initial_spacing_error_m,
                -0.4 * self.spacing_m,
                0.4 * self.spacing_m,
                "m",
            ),
        )
        object.__setattr__(self, "mass_factor", _check_pair(o, "mass_factor", self.mass_factor, 0.8, 1.5))
        check_range(o, "wet_probability", self.wet_probability, 0.0, 1.0)
        if (
            isinstance(self.irregularity_pool, bool)
            or not isinstance(self.irregularity_pool, int)
            or not 1 <= self.irregularity_pool <= 64
        ):
            raise ParameterError(
                f"{o}.irregularity_pool = {self.irregularity_pool!r} is outside the allowed range [1, 64] (integer)"
            )
        object.__setattr__(self, "delay_range_s", _check_pair(o, "delay_range_s", self.delay_range_s, 0.0, 2.0, "s"))
        for name in (
            "randomize",
            "randomize_start",
            "randomize_speed_profile",
            "randomize_mass",
            "randomize_friction",
            "randomize_irregularity",
            "randomize_delay",
            "jerk_limit",
            "speed_supervision",
            "observe_emergency",
            "observe_actuator",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{o}.{name} = {getattr(self, name)!r} must be True or False")
        self._fit_step_to_masses(o, requested_dt)

    def _fit_step_to_masses(self, o: str, requested_dt) -> None:
        """The step must hold for every vehicle an episode can draw, not only the nominal one:
        the explicit-step bound moves with the mass (trains: a lighter carbody speeds up the
        coupler lock-up mode; cars: a heavier car stiffens the tyre carcass), so a step checked
        only when a light draw comes up would end some resets with an error. ``dt_s =
        "training"`` becomes the largest whole fraction of the control period (of the record
        interval, when one is set) within the bound of the worst mass of ``mass_factor`` when
        the validated step is above it (a smaller
        step is closer to the 0.1 ms reference, so the validation still holds); a number above
        it is refused here, naming the mass range."""
        factors = tuple(self.mass_factor) if self.rand("mass") else (1.0,)
        # each bound is monotonic in the mass: the ends of the range are the worst cases
        bound, mode, factor = min(self._step_bound_s(f) + (f,) for f in factors)
        if self.dt_s <= bound:
            return
        if isinstance(requested_dt, str) and requested_dt == "training":
            # a whole fraction of the record interval when there is one (it divides the period)
            base = self.control_period_s if self.record_interval_s is None else self.record_interval_s
            n = math.ceil(base / bound * (1.0 - 1e-12))
            object.__setattr__(self, "dt_s", base / n)
            return
        raise ParameterError(
            f"{o}.dt_s = {self.dt_s:.6g} s is above {bound:.6g} s, the explicit-step bound of the {mode} mode "
            f"at mass factor {factor:g} (mass_factor = {self.mass_factor}, drawn per episode): choose dt_s <= "
            f"{bound:.6g} s, dt_s = 'training' (fitted to the mass range), or a narrower mass_factor"
        )

    def _step_bound_s(self, mass_factor: float) -> tuple[float, str]:
        """(largest explicit step [s], limiting mode) of this family's vehicle at ``mass_factor``
        times its mass; the families override it."""
        return math.inf, ""

    def _max_step_s(self) -> float:
        """Upper end of the allowed ``dt_s`` [s]; each vehicle's own stability check follows."""
        return 1e-3

    @property
    def max_step_cost(self) -> float:
        """The largest cost one follower can get in one step: every term at its cap (100 after
        its scale; the safety term at 1)."""
        return (
            100.0 * (self.w_spacing + self.w_relative_speed + self.w_jerk + self.w_energy + self.w_overspeed)
            + self.w_safety
        )

    @property
    def collision_step_cost(self) -> float:
        """What a collision costs per remaining step of the episode: :attr:`max_step_cost` with
        ``collision_cost = "remaining"``, 0 with ``"penalty"``."""
        return self.max_step_cost if self.collision_cost == "remaining" else 0.0

    @property
    def random_membership(self) -> bool:
        """Are joins and leaves drawn per episode (``random_*_probability`` above 0)?"""
        return self.random_leave_probability > 0.0 or self.random_join_probability > 0.0

    def rand(self, name: str) -> bool:
        """Is the randomisation ``randomize_<name>`` on (and the master switch too)?"""
        return self.randomize and getattr(self, f"randomize_{name}")

    @classmethod
    def from_kwargs(cls, **kwargs):
        """Build from keyword arguments; an unknown name is an error listing the allowed fields."""
        names = {f.name for f in dataclasses.fields(cls)}
        for k in kwargs:
            if k not in names:
                raise ParameterError(f"{cls.__name__}: unknown argument {k!r}; allowed: {', '.join(sorted(names))}")
        return cls(**kwargs)


@dataclass(frozen=True)
class CarPlatoonConfig(PlatoonEnvConfig):
    """Car platoon (the paper's car case): identical cars (``car``, default
    :class:`~platoon_env.dynamics.CarParams`: 2.2 t sedan) 12 m apart centre to centre on the
    built-in 10 km road with ISO 8608 class B irregularity."""

    #: the car (None: CarParams())
    car: Any = None

    def _max_step_s(self) -> float:
        # the car's explicit stability bound (1.6 ms for the default car); a car that is not a
        # CarParams is reported when the env builds its plant
        from ..dynamics import CarParams

        car = self.car if isinstance(self.car, CarParams) else CarParams()
        return car.stability_step_bound_s()[0]

    def _step_bound_s(self, mass_factor: float) -> tuple[float, str]:
        from ..dynamics import CarParams

        car = self.car if isinstance(self.car, CarParams) else CarParams()
        if mass_factor != 1.0:  # as the plant scales a car at a reset
            car = dataclasses.replace(car, mass_kg=car.mass_kg * mass_factor)
        return car.stability_step_bound_s()


@dataclass(frozen=True)
class TrainPlatoonConfig(PlatoonEnvConfig):
    """Train platoon (virtual coupling, the paper's train case): metro trains of 6 carriages
    (``train``, default :class:`~platoon_env.dynamics.rail_params.TrainParams`), 49 m between
    the centres of the adjacent carriages of adjacent trains (a 30 m gap), on the built-in
    9 km metro line."""

    n_followers: int = 2
    spacing_m: float = 49.0
    standstill_m: float = 39.0
    headway_s: float = 1.0
    irregularity: str | None = "low"
    drive_mode: str = "normal"
    vehicle_length_m: float = 19.0
    min_gap_m: float = 2.0
    safety_gap_m: float = 15.0
    position_scale_m: float = 20.0
    speed_scale_mps: float = 25.0
    accel_scale_mps2: float = 1.0
    jerk_scale_mps3: float = 0.75
    power_scale_w: float = 2e6
    leader_drive_modes: tuple = ("normal",)
    #: trains: 0.3 m/s^2, about a third of the metro modes' 0.8-1.0 m/s^2
    residual_scale_mps2: float = 0.3
    #: the train (None: TrainParams(), T-M-M-M-M-T)
    train: Any = None
    _ROAD = False

    def _step_bound_s(self, mass_factor: float) -> tuple[float, str]:
        from ..dynamics.rail_params import TrainParams, carriage_step_bound_s

        train = self.train if isinstance(self.train, TrainParams) else TrainParams()
        carriage = train.carriage
        if mass_factor != 1.0:  # as the plant scales each carbody at a reset
            carriage = dataclasses.replace(carriage, carbody_mass_kg=carriage.carbody_mass_kg * mass_factor)
        return carriage_step_bound_s(carriage, train.coupler)


__all__ = [
    "ACTION_MODES",
    "COLLISION_COSTS",
    "SPACING_POLICIES",
    "TOPOLOGIES",
    "CarPlatoonConfig",
    "PlatoonEnvConfig",
    "TrainPlatoonConfig",
]
