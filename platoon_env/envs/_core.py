"""Batched platoon core shared by the PettingZoo, Gymnasium and vector environments.

:class:`PlatoonCore` holds ``B`` independent platoons (one leader under the cruise control plus
``N`` followers) of one vehicle family and advances all of them with ONE compiled dynamics call
per control period. The physics pipeline per period is the one of
:func:`platoon_env.simulate.simulate_car_platoon` / :func:`~platoon_env.simulate.simulate_train_platoon`:

1. the leader's cruise control gives its T/B force from the route limits, platoon-aware (the
   limits from its front back to the last vehicle's rear, the traction reserve of every vehicle
   on the worst grade along the platoon), or its full brake during an emergency brake;
2. each follower's acceleration demand (from its action, or from the adaptive law for the
   non-learning followers) is clipped to the drive mode's limits (in an emergency: down to the
   full brake; the speed supervision caps it below the vehicle's permitted speed first) and, if
   ``jerk_limit``, rate limited at the mode's jerk, then delayed by the first-order
   ``actuator_lag_s`` (:func:`~platoon_env.control.actuators.actuate_acceleration`, as the
   simulation driver); the delivered acceleration becomes a force
   ``m_eq a + resistance(v) + m g sin(grade)``;
3. forces become wheel torques (cars: :func:`~platoon_env.control.actuators.car_actuation_arrays`,
   regenerative first, friction rest) or per-carriage traction and brake forces (trains:
   :func:`~platoon_env.dynamics.rail_params.distribute_train_force`);
4. the multibody dynamics of all ``B`` platoons advance by one control period in one call.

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
  default, so that the layout, and every policy trained on it, stays as it was.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import ParameterError
from ..control import MULTIBODY_LAW_PARAMS, Received
from ..control.actuators import actuate_acceleration, car_actuation_arrays
from ..control.supervision import SpeedSupervision, grade_force_n, overspeed_mps, sustainable_accel_mps2
from ..dynamics import car_kernel as ck
from ..dynamics.rail_params import distribute_train_force
from .config import PlatoonEnvConfig, TrainPlatoonConfig

OWN_NAMES = ("speed", "accel", "spacing_error", "gap_rate", "prev_action", "rank")
LEADER_NAMES = ("leader_mask", "leader_position_error", "leader_relative_speed", "leader_accel", "leader_age")
PREVIEW_NAMES = ("preview_mask", "limit_now", "limit_next", "distance_to_next_limit")
SLOT_FIELDS = ("mask", "position_error", "relative_speed", "accel", "age")


def _finite(a, nan: float = 0.0, posinf: float | None = None, neginf: float | None = None):
    """``np.nan_to_num`` without its cost on the usual all-finite array (returned as is)."""
    a = np.asarray(a)
    if np.isfinite(a).all():
        return a
    return np.nan_to_num(a, nan=nan, posinf=posinf, neginf=neginf)


def _resolve_route(cfg: PlatoonEnvConfig, road: bool):
    from ..route import IrregularitySpec, Route, default_metro_line, default_road, load_route

    route = cfg.route
    if route is None:
        route = default_road() if road else default_metro_line()
    elif isinstance(route, str) or hasattr(route, "__fspath__"):
        route = load_route(route)
    elif not isinstance(route, Route):
        raise ParameterError(f"{type(cfg).__name__}.route must be None, a Route or a file path, got {type(route).__name__}")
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
        if not (isinstance(old, IrregularitySpec) and old.kind == spec.kind
                and old.road_class == spec.road_class and old.level == spec.level):
            route = route.with_irregularity(spec)
    return route.with_friction("dry")  # friction is set per platoon (tyre / Polach parameters)


def _reset_one(sim, b: int, x_m, v_mps: float) -> None:
    """Reset platoon ``b`` of a dynamics front with the front's own ``reset`` (static equilibrium
    settled on the road or track profile), leaving the other platoons untouched.

    The front is pointed, for the call, at views of platoon ``b``'s rows (state, status, table
    index, cars), so its reset writes into them in place at O(N) cost instead of O(B N).
    """
    index = "road_index" if hasattr(sim, "road_index") else "track_index"
    names = ["n_platoons", "state", "status", index] + (["cars"] if hasattr(sim, "cars") else [])
    saved = {k: getattr(sim, k) for k in names}
    saved_time = (sim.time_s, sim._substeps)
    try:
        sim.n_platoons = 1
        sim.state = saved["state"][:, b:b + 1]
        sim.status = saved["status"][b:b + 1]
        setattr(sim, index, saved[index][b:b + 1])
        if "cars" in saved:
            sim.cars = [saved["cars"][b]]
        sim.reset(x_m=np.asarray(x_m, dtype=float)[None, :], v_mps=v_mps)
    finally:
        for k, val in saved.items():
            setattr(sim, k, val)
        sim.time_s, sim._substeps = saved_time


# ------------------------------------------------------------------------------------------
# plants: the vehicle-specific part
# ------------------------------------------------------------------------------------------

class _PlantBase:
    """What the car and train plants share: status and the per-platoon state snapshot."""

    @property
    def status(self) -> np.ndarray:
        return self.sim.status

    def failure_message(self, b: int) -> str:
        return self.sim.failure_message(b)

    def state_columns(self, b: int):
        return (self.sim.state[:, b].copy(), int(self.sim.status[b]))

    def restore_columns(self, b: int, saved) -> None:
        self.sim.state[:, b] = saved[0]
        self.sim.status[b] = saved[1]

    def extent_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(rear, front) positions [m] of every vehicle, each (B, V): what a speed limit binds."""
        half = 0.5 * self.L if hasattr(self, "n_per") else self.front_offset_m
        return self.rear_positions() - half, self.body_positions() + half


class _CarPlant(_PlantBase):
    """B platoons of N + 1 cars; the controller coordinate of a car is its CG."""

    road = True

    def __init__(self, cfg, n_platoons: int, route, pool_seeds) -> None:
        from ..dynamics import CarParams, CarPlatoonDynamics

        self.base = cfg.car if cfg.car is not None else CarParams()
        if not isinstance(self.base, CarParams):
            raise ParameterError(f"CarPlatoonConfig.car must be a CarParams, got {type(self.base).__name__}")
        self.n_veh = cfg.n_followers + 1
        self.B = n_platoons
        self.route = route
        self.sim = CarPlatoonDynamics(self.base, n_cars=self.n_veh, n_platoons=n_platoons, routes=route,
                                      dt_s=cfg.dt_s, record_interval_s=cfg.record_interval_s or cfg.control_period_s,
                                      irregularity_seeds=[pool_seeds[0]] * n_platoons)
        self.grid_m = self.sim.road_grid_m
        k = len(pool_seeds)
        tab = self.sim.road
        self.sim.road = np.empty((k,) + tab.shape[1:])
        self.sim.road[0] = tab[0]
        self.sim.road_dx = np.full(k, self.grid_m)
        self.sim.road_index = np.zeros(n_platoons, dtype=np.int64)
        self.filled = [True] + [False] * (k - 1)
        self.pool_seeds = list(pool_seeds)
        self.front_offset_m = 0.5 * cfg.vehicle_length_m
        self.length_m = cfg.vehicle_length_m
        self.dt = cfg.control_period_s
        shape = (n_platoons, self.n_veh)
        self.m_eq = np.full(shape, self.base.equivalent_mass_kg)
        self.mass = np.full(shape, self.base.mass_kg)
        p = self.base
        self.roll = np.full(shape, p.rolling_resistance_coeff * p.mass_kg * p.gravity_mps2)
        self.aero = 0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2
        self.g = p.gravity_mps2
        self.accel = np.zeros(shape)
        self.traction_power = np.zeros(shape)
        self.force = np.zeros(shape)
        self.adhesion_n = np.full(shape, p.adhesion_force_limit_n())
        self.last_records = None  # the dynamics records of the last step

    def _table(self, k: int) -> None:
        if not self.filled[k]:
            from ..dynamics.car_platoon import road_table

            self.sim.road[k] = road_table(self.route.sample(self.grid_m, seed=self.pool_seeds[k]))
            self.filled[k] = True

    def reset_platoon(self, b: int, x_ref, v0: float, mass_factor, wet: bool, pool_k: int) -> None:
        from ..dynamics.tyre import SIMPLE_SURFACE_BCDE

        self._table(pool_k)
        self.sim.road_index[b] = pool_k
        # wet road: the tyre's friction scaled by the wet/dry peak ratio (0.82), as MagicFormulaParams.mf52("wet")
        ratio = SIMPLE_SURFACE_BCDE["wet"][2] / SIMPLE_SURFACE_BCDE["dry"][2]
        tyre = dataclasses.replace(self.base.tyre, friction_scale=self.base.tyre.friction_scale * ratio)
        for i in range(self.n_veh):
            p = self.base
            if mass_factor[i] != 1.0 or wet:
                p = dataclasses.replace(p, mass_kg=p.mass_kg * float(mass_factor[i]), tyre=tyre if wet else p.tyre)
            self.sim.set_car(b, i, p)
            self.m_eq[b, i] = p.equivalent_mass_kg
            self.mass[b, i] = p.mass_kg
            self.roll[b, i] = p.rolling_resistance_coeff * p.mass_kg * p.gravity_mps2
            self.adhesion_n[b, i] = p.adhesion_force_limit_n()
        _reset_one(self.sim, b, x_ref, v0)
        self.accel[b] = 0.0
        self.traction_power[b] = 0.0
        self.force[b] = 0.0

    def comfort_bodies(self) -> np.ndarray:
        """Record index of each follower's carbody for ride comfort (cars: the car itself)."""
        return np.arange(1, self.n_veh)

    def leader_cruise(self, b: int, route, mode):
        from ..control.cruise import LeaderCruiseControl

        p = self.sim.cars[b][0]
        return LeaderCruiseControl(route, mode, p.equivalent_mass_kg, self.length_m, p.running_resistance_n,
                                   mass_kg=p.mass_kg, gravity_mps2=p.gravity_mps2,
                                   traction_force_n=p.traction_limit_n)

    def ref_positions(self) -> np.ndarray:
        """(B, V) controller coordinate: each car's centre of mass (carbody and axles), as the
        simulation driver feeds back (the carbody alone carries the ~20 Hz fore-aft suspension mode)."""
        return self.sim.centre_of_mass_m()

    def speeds(self) -> np.ndarray:
        """(B, V) speed of each car's centre of mass."""
        return self.sim.centre_of_mass_speed_mps()

    def body_positions(self) -> np.ndarray:
        """(B, V) carbody CG positions (the records' x; the front bumper is ``front_offset_m`` ahead)."""
        return self.sim.state[ck.S_X].copy()

    rear_positions = body_positions

    def resistance_n(self, v) -> np.ndarray:
        """(B, V) running resistance [N] at the speeds ``v`` (B, V)."""
        return self.roll + self.aero * v * np.abs(v)

    def gravity_n(self) -> np.ndarray:
        """(B, V) grade force [N] at each car's centre of mass (positive uphill)."""
        return grade_force_n(self.mass, self.g, np.asarray(self.route.grade_at(self.ref_positions())))

    def traction_limit_n(self, v) -> np.ndarray:
        """(B, V) largest traction [N]: the powertrain envelope within the driven axles' adhesion."""
        return np.minimum(self.base.traction_limit_n(v), self.adhesion_n)

    def max_brake_force_n(self, v) -> np.ndarray:
        """(B, V) full brake [N] (magnitude)."""
        return np.broadcast_to(self.base.max_brake_force_n(v), v.shape)

    def advance(self, leader_force, follower_accel) -> None:
        v = self.speeds()
        forces = np.empty_like(v)
        forces[:, 0] = leader_force
        forces[:, 1:] = self.m_eq[:, 1:] * follower_accel + self.resistance_n(v)[:, 1:] + self.gravity_n()[:, 1:]
        drive, brake, traction, _, _ = car_actuation_arrays(self.base, forces, v)
        self.force = forces
        self.traction_power = traction * np.abs(v)
        # a platoon whose state blew up gets zero torques (it is frozen and flagged by the kernel)
        self.last_records = self.sim.advance(_finite(drive, nan=0.0, posinf=0.0, neginf=0.0),
                         _finite(brake, nan=0.0, posinf=0.0, neginf=0.0), self.dt)
        # acceleration (observed, broadcast): the centre of mass's mean over the period, as in
        # the simulation driver (the carbody's instantaneous one carries the suspension vibrations)
        self.accel = _finite((self.speeds() - v) / self.dt)


class _TrainPlant(_PlantBase):
    """B platoons of N + 1 trains; the controller coordinate of a train is its front carriage's centre."""

    road = False

    def __init__(self, cfg, n_platoons: int, route, pool_seeds) -> None:
        from ..dynamics.rail_params import TrainParams
        from ..dynamics.train_platoon import TrainPlatoonDynamics

        self.base = cfg.train if cfg.train is not None else TrainParams()
        if not isinstance(self.base, TrainParams):
            raise ParameterError(f"TrainPlatoonConfig.train must be a TrainParams, got {type(self.base).__name__}")
        self.n_veh = cfg.n_followers + 1
        self.B = n_platoons
        self.route = route
        self.sim = TrainPlatoonDynamics(self.base, n_trains=self.n_veh, n_platoons=n_platoons, routes=route,
                                        dt_s=cfg.dt_s, record_interval_s=cfg.record_interval_s or cfg.control_period_s,
                                        irregularity_seeds=[pool_seeds[0]] * n_platoons, rail="dry")
        self.grid_m = self.sim.track_grid_m
        k = len(pool_seeds)
        tab = self.sim.track
        self.sim.track = np.empty((k,) + tab.shape[1:])
        self.sim.track[0] = tab[0]
        self.sim.track_dx = np.full(k, self.grid_m)
        self.sim.track_index = np.zeros(n_platoons, dtype=np.int64)
        self.filled = [True] + [False] * (k - 1)
        self.pool_seeds = list(pool_seeds)
        self.n_per = self.base.n_carriages
        self.L = self.base.carriage.length_m
        self.length_m = self.n_per * self.L
        self.front_offset_m = 0.5 * self.L
        self.fronts = np.arange(self.n_veh) * self.n_per
        self.rears = self.fronts + self.n_per - 1
        self.dt = cfg.control_period_s
        self.trains = [[self.base] * self.n_veh for _ in range(n_platoons)]
        self.davis = self.base.running_resistance_n  # the whole train's Davis resistance
        shape = (n_platoons, self.n_veh)
        c = self.base.carriage
        self.m_eq = np.full(shape, self.n_per * c.equivalent_mass_kg)
        self.mass = np.full(shape, self.base.mass_kg)
        self.g = c.gravity_mps2
        cshape = (n_platoons, self.n_veh * self.n_per)
        self.mc = np.full(cshape, c.carbody_mass_kg)
        self.mb = np.full(cshape, c.bogie_mass_kg)
        self.mw = np.full(cshape, c.wheelset_mass_kg)
        self.mcar = np.full(cshape, c.mass_kg)
        self.accel = np.zeros(shape)
        self.traction_power = np.zeros(shape)
        self.force = np.zeros(shape)
        # the motor wheelsets' adhesion falls with speed (Polach): per unit of train weight, on a speed grid
        top = 1.2 * max(float(np.max(route.speed_limit_mps)), self.base.max_speed_mps)
        self.adhesion_v = np.linspace(0.0, top, 13)
        weight = self.base.mass_kg * c.gravity_mps2
        self.adhesion_per_weight = {r: np.array([self.base.adhesion_force_limit_n(r, False, float(s)) / weight
                                                 for s in self.adhesion_v]) for r in ("dry", "wet")}
        self.last_records = None  # the dynamics records of the last step

    def _table(self, k: int) -> None:
        if not self.filled[k]:
            from ..dynamics.train_platoon import track_table

            self.sim.track[k] = track_table(self.route.sample(self.grid_m, seed=self.pool_seeds[k]))
            self.filled[k] = True

    def reset_platoon(self, b: int, x_ref, v0: float, mass_factor, wet: bool, pool_k: int) -> None:
        from ..dynamics import rail_kernel as rk
        from ..dynamics.rail_params import check_rail_step

        self._table(pool_k)
        self.sim.track_index[b] = pool_k
        rail = "wet" if wet else "dry"
        self.sim.rail[b] = rail
        n_per = self.n_per
        for t in range(self.n_veh):
            train = self.base
            if mass_factor[t] != 1.0:
                c = train.carriage
                c = dataclasses.replace(c, carbody_mass_kg=c.carbody_mass_kg * float(mass_factor[t]))
                train = dataclasses.replace(train, carriage=c)
                check_rail_step(train, self.sim.dt_s)
            self.trains[b][t] = train
            c = train.carriage
            self.m_eq[b, t] = n_per * c.equivalent_mass_kg
            self.mass[b, t] = train.mass_kg
            sl = slice(t * n_per, (t + 1) * n_per)
            self.mc[b, sl], self.mb[b, sl], self.mw[b, sl], self.mcar[b, sl] = (
                c.carbody_mass_kg, c.bogie_mass_kg, c.wheelset_mass_kg, c.mass_kg)
            for q in range(n_per):
                i = t * n_per + q
                self.sim.params[:, b, i] = rk.rail_param_vector(c, train.layout[q] == "M", q == 0, train, rail=rail)
        # carriage centres: the front carriage at x_ref, the others one carriage length apart behind it
        # (the carriage geometry does not depend on the randomised masses)
        x_carr = (np.asarray(x_ref, dtype=float)[:, None] - self.L * np.arange(n_per)[None, :]).reshape(-1)
        _reset_one(self.sim, b, x_carr, v0)
        self.accel[b] = 0.0
        self.traction_power[b] = 0.0
        self.force[b] = 0.0

    def comfort_bodies(self) -> np.ndarray:
        """Record index of each follower train's carbody for ride comfort: its carriage 3, as
        the simulation driver's comfort figures."""
        return self.fronts[1:] + min(2, self.n_per - 1)

    def leader_cruise(self, b: int, route, mode):
        from ..control.cruise import LeaderCruiseControl

        train = self.trains[b][0]
        c = train.carriage
        return LeaderCruiseControl(route, mode, self.n_per * c.equivalent_mass_kg, self.length_m, self.davis,
                                   mass_kg=train.mass_kg, gravity_mps2=c.gravity_mps2,
                                   traction_force_n=train.traction_limit_n)

    def _train_mean(self, carbody: int, bogie: int, wheelset: int) -> np.ndarray:
        from ..dynamics import rail_kernel as rk

        st = self.sim.state
        total = self.mc * st[carbody]
        for k in range(2):
            total = total + self.mb * st[rk.S_BOGIE + 6 * k + bogie]
        for j in range(4):
            total = total + self.mw * st[rk.S_WHEELSET + 5 * j + wheelset]
        return (total / self.mcar).reshape(self.B, self.n_veh, -1).mean(axis=2)

    def ref_positions(self) -> np.ndarray:
        """(B, V) controller coordinate: each train's centre of mass (all bodies) plus 2.5 carriage
        lengths, i.e. its front carriage's nominal centre (the simulation driver's coordinate)."""
        return self._train_mean(0, 0, 0) + 0.5 * (self.n_per - 1) * self.L

    def speeds(self) -> np.ndarray:
        """(B, V) speed of each train's centre of mass."""
        from ..dynamics import rail_kernel as rk

        return self._train_mean(rk.S_VXC, 3, 2)

    def body_positions(self) -> np.ndarray:
        """(B, V) carbody centre of each train's front carriage."""
        return self.sim.state[0][:, self.fronts]

    def rear_positions(self) -> np.ndarray:
        """(B, V) carbody centre of each train's rear carriage."""
        return self.sim.state[0][:, self.rears]

    def resistance_n(self, v) -> np.ndarray:
        """(B, V) Davis resistance [N] of each train at the speeds ``v`` (B, V)."""
        return np.array([[self.davis(float(s)) for s in row] for row in v]).reshape(v.shape)

    def gravity_n(self) -> np.ndarray:
        """(B, V) grade force [N] at each train's centre of mass (positive uphill)."""
        grade = np.asarray(self.route.grade_at(self.ref_positions() - 0.5 * (self.n_per - 1) * self.L))
        return grade_force_n(self.mass, self.g, grade)

    def traction_limit_n(self, v) -> np.ndarray:
        """(B, V) largest traction [N]: the motors' envelope within their wheelsets' adhesion."""
        envelope = np.array([[self.base.traction_limit_n(float(s)) for s in row] for row in v]).reshape(v.shape)
        weight = self.mass * self.g
        adhesion = np.stack([np.interp(np.abs(v[b]), self.adhesion_v, self.adhesion_per_weight[self.sim.rail[b]])
                             for b in range(self.B)]) * weight
        return np.minimum(envelope, adhesion)

    def max_brake_force_n(self, v) -> np.ndarray:
        """(B, V) full brake [N] (magnitude) of each train."""
        return np.array([[self.trains[b][t].max_brake_force_n(float(v[b, t])) for t in range(self.n_veh)]
                         for b in range(self.B)])

    def advance(self, leader_force, follower_accel) -> None:
        v = self.speeds()
        demand = np.empty_like(v)
        demand[:, 0] = leader_force
        demand[:, 1:] = self.m_eq[:, 1:] * follower_accel + self.resistance_n(v)[:, 1:] + self.gravity_n()[:, 1:]
        demand = _finite(demand, nan=0.0, posinf=0.0, neginf=0.0)  # a blown-up platoon: zero demand
        n_per = self.n_per
        trac = np.zeros((self.B, self.n_veh * n_per))
        fric = np.zeros_like(trac)
        power = np.zeros_like(v)
        for b in range(self.B):
            for t in range(self.n_veh):
                s = distribute_train_force(self.trains[b][t], float(demand[b, t]), float(v[b, t]))
                sl = slice(t * n_per, (t + 1) * n_per)
                trac[b, sl] = np.asarray(s.traction_n) - np.asarray(s.dynamic_brake_n)
                fric[b, sl] = s.friction_brake_n
                power[b, t] = sum(s.traction_n) * abs(v[b, t])
        self.force = demand
        self.traction_power = power
        self.last_records = self.sim.advance(trac, fric, self.dt)
        self.accel = _finite((self.speeds() - v) / self.dt)  # the centre of mass's mean over the period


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
        from ..control import ConstantSpacing, ConstantTimeHeadway, Topology, platoon_links
        from ..control.cruise import CAR_DRIVE_MODES, TRAIN_DRIVE_MODES

        if isinstance(n_platoons, bool) or not isinstance(n_platoons, (int, np.integer)) or n_platoons < 1:
            raise ParameterError(f"PlatoonCore.n_platoons = {n_platoons!r} must be an integer >= 1")
        self.cfg = cfg = config
        self.train = isinstance(config, TrainPlatoonConfig)
        self.B = int(n_platoons)
        self.N = cfg.n_followers
        self.V = self.N + 1
        self.topology = cfg.topology if isinstance(cfg.topology, Topology) else Topology.named(cfg.topology, self.N)
        self.links = platoon_links(self.topology)  # (N, N + 1) [leader | followers]
        self.modes = TRAIN_DRIVE_MODES if self.train else CAR_DRIVE_MODES
        self.mode = self.modes[cfg.drive_mode]
        self.dt = cfg.control_period_s
        self.max_steps = int(round(cfg.episode_length_s / self.dt))
        self.route = _resolve_route(cfg, road=not self.train)
        pool = self._pool_seeds()
        self.plant = (_TrainPlant if self.train else _CarPlant)(cfg, self.B, self.route, pool)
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
        self.slot_offsets = tuple(sorted({int(c - r) for r, c in zip(rows, cols)}))
        self.obs_dim = (len(OWN_NAMES) + len(LEADER_NAMES) + len(PREVIEW_NAMES) + len(SLOT_FIELDS) * len(self.slot_offsets)
                        + int(cfg.observe_emergency))
        self.state_dim = 4 * self.V + 3
        # per-platoon episode state
        self.rngs: list = [None] * self.B
        self.cruise: list = [None] * self.B
        self.leader_routes: list = [self.route] * self.B
        self.channels: list = [None] * self.B
        self.laws: list = [None] * self.B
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
        self.overspeed = np.zeros((self.B, self.V))  # speed above the lowest limit over each vehicle [m/s]
        self.limit_scale = np.ones(self.B)  # the speed-limit scaling of each platoon's episode
        self.terms = {k: np.zeros((self.B, self.N))
                      for k in ("spacing", "relative_speed", "jerk", "energy", "safety", "overspeed")}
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
        self._precompute_slots()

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
        check_route_feasible(self.route, vehicle, surface="wet" if can_be_wet else "dry",
                             traction_fraction=LeaderCruiseControl.DEFAULT_TRACTION_RESERVE,
                             owner=type(cfg).__name__ + ".route")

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

    @property
    def max_accel(self) -> float:
        return self.mode.max_accel_mps2

    @property
    def max_decel(self) -> float:
        return self.mode.max_decel_mps2

    #: deceleration [m/s^2] that action -1 stands for while the leader's emergency brake is on:
    #: beyond every vehicle's brake, which caps it (the full brake)
    EMERGENCY_DECEL_MPS2 = 50.0

    def _decel_scale(self, shape) -> np.ndarray:
        """Deceleration of action -1 per platoon, broadcast to an action array of ``shape``
        ((B, N) or (B,) for the platoons, (N,) for the single platoon of B = 1)."""
        scale = np.where(self.emergency, self.EMERGENCY_DECEL_MPS2, self.max_decel)
        if len(shape) == 2 or (len(shape) == 1 and self.B > 1 and shape[0] == self.B):
            return scale.reshape((self.B,) + (1,) * (len(shape) - 1))
        return np.full(shape, scale[0]) if len(shape) else scale[0]

    def action_to_accel(self, action) -> np.ndarray:
        """Normalised action in [-1, 1] -> acceleration demand [m/s^2] (clipped first): +1 the drive
        mode's acceleration, -1 its deceleration (the full brake during an emergency brake)."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return np.where(a >= 0.0, a * self.max_accel, a * self._decel_scale(a.shape))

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
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return np.asarray(law_accel, dtype=float) + self.cfg.residual_scale_mps2 * a

    def accel_to_action(self, accel) -> np.ndarray:
        a = np.asarray(accel, dtype=float)
        return np.clip(np.where(a >= 0.0, a / self.max_accel, a / self._decel_scale(a.shape)), -1.0, 1.0)

    # ------------------------------------------------------------------ reset
    def reset_platoon(self, b: int, rng: np.random.Generator) -> None:
        """Start a new episode in platoon ``b`` with the randomisation drawn from ``rng``."""
        from ..control import AdaptiveSpacingLaw, CommunicationChannel

        cfg, N, V = self.cfg, self.N, self.V
        self.rngs[b] = rng
        plant = self.plant
        L = self.route.length_m
        rear_margin = 10.0 if self.train else 5.0
        # default start as the simulation driver: the last car's rear axle 5 m / the last train's
        # rear carriage centre 10 m + half a carriage into the route
        start_default = rear_margin + (0.5 * plant.L + self.span_m if self.train else self.plant.base.cg_to_rear_axle_m)
        # Every factor is drawn, always in this order, and the switches only decide whether the
        # draw is used: turning one randomisation off leaves every other draw of a seed unchanged
        # (ablations compare like with like).
        reserve = float(np.max(self.route.speed_limit_mps)) * cfg.episode_length_s + V * (self.policy.desired_gap(30.0)) + 50.0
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
        route_l = self.route
        if scale != 1.0:
            route_l = dataclasses.replace(self.route, speed_limit_mps=self.route.speed_limit_mps * scale)
        self.leader_routes[b] = route_l
        self.limit_scale[b] = scale
        # initial speed: a fraction of the lower of the limit at the last vehicle and the next one
        k_seg = int(np.searchsorted(route_l.speed_limit_start_m, x_last, "right")) - 1
        v0 = frac * float(np.min(route_l.speed_limit_mps[k_seg:k_seg + 2]))
        # carbody positions (trains: front carriages), the last vehicle first, then forwards
        x = np.empty(V)
        x[-1] = x_last
        for i in range(N - 1, -1, -1):  # follower index i has the vehicle ahead at reference index i
            gap = float(self.policy.desired_gap(v0)) + float(err0[i])
            x[i] = x[i + 1] + gap
        plant.reset_platoon(b, x, v0, mass_f, wet, k_pool)
        self.cruise[b] = plant.leader_cruise(b, route_l, self.modes[mode_name])
        if delay > 0.0 or cfg.packet_loss > 0.0 or cfg.beacon_period_s > 0.0:
            self.channels[b] = CommunicationChannel(sample_period_s=cfg.beacon_period_s, delay_s=delay,
                                                    packet_loss=cfg.packet_loss, seed=channel_seed)
        else:
            self.channels[b] = None
        if self.laws[b] is None:
            self.laws[b] = AdaptiveSpacingLaw(self.topology, self.policy, MULTIBODY_LAW_PARAMS)
        else:
            self.laws[b].reset()
        self.episode[b] = {"start_m": x_last, "leader_drive_mode": mode_name, "speed_limit_scale": scale,
                           "initial_speed_mps": v0, "mass_factor": mass_f.tolist(), "friction": "wet" if wet else "dry",
                           "irregularity_seed": plant.pool_seeds[k_pool], "delay_s": delay}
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
        self.emergency[b] = False
        self._update_emergency(np.array([b]))
        for v in self.terms.values():
            v[b] = 0.0
        self._observe(np.array([b]))

    # ------------------------------------------------------------------ observation
    def _observe(self, which: np.ndarray) -> None:
        """Update observations, spacing errors and gaps of the platoons ``which``."""
        cfg = self.cfg
        plant = self.plant
        x = plant.ref_positions()[which]
        body = plant.body_positions()[which]
        rear = plant.rear_positions()[which]
        v = plant.speeds()[which]
        a = plant.accel[which]
        states = np.stack([x, v, a], axis=2)  # (b, V, 3)
        nb = len(which)
        rx = np.broadcast_to(states[:, None, :, :], (nb, self.N, self.V, 3)).copy()
        age = np.zeros((nb, self.N, self.V))
        for k, b in enumerate(which):
            ch = self.channels[b]
            if ch is not None:
                out = ch.transmit(float(self.t[b]), states[k], self.links)
                rx[k] = np.where(self.links[:, :, None], out.states, rx[k])
                age[k] = np.where(self.links, out.age_s, 0.0)
        self._rx[which] = rx
        self._age[which] = age
        own_x, own_v, own_a = x[:, 1:], v[:, 1:], a[:, 1:]
        ahead_rear, ahead_v = rear[:, :-1], v[:, :-1]
        own_body = body[:, 1:]
        err = ahead_rear - own_body - self.gap_policy.desired_gap(own_v)
        gap_rate = ahead_v - own_v
        self.spacing_error[which] = err
        self.bumper_gap[which] = ahead_rear - own_body - (plant.L if self.train else cfg.vehicle_length_m)
        rear_m, front_m = (e[which] for e in plant.extent_m())
        self.overspeed[which] = overspeed_mps(self.route, rear_m, front_m, v, self.limit_scale[which, None])
        self.gap_rate[which] = gap_rate
        ps, vs, rvs, acs, ags = (cfg.position_scale_m, cfg.speed_scale_mps, cfg.relative_speed_scale_mps,
                                 cfg.accel_scale_mps2, cfg.age_scale_s)
        o = np.zeros((nb, self.N, self.obs_dim))
        o[:, :, 0] = own_v / vs
        o[:, :, 1] = own_a / acs
        o[:, :, 2] = err / ps
        o[:, :, 3] = gap_rate / rvs
        o[:, :, 4] = self.prev_action[which]
        o[:, :, 5] = self.rank / self.N
        if cfg.observe_emergency:
            o[:, :, -1] = self.emergency[which, None]
        c = len(OWN_NAMES)
        pin = self.pinned
        lead = rx[:, :, 0, :]  # (b, N, 3) leader as received by each follower
        lead_age = age[:, :, 0]
        off = self.policy.offset_behind_leader(np.broadcast_to(self.rank, own_v.shape), own_v)
        o[:, :, c] = pin
        o[:, :, c + 1] = np.where(pin, (lead[..., 0] - own_x - off) / ps, 0.0)
        o[:, :, c + 2] = np.where(pin, (lead[..., 1] - own_v) / rvs, 0.0)
        o[:, :, c + 3] = np.where(pin, lead[..., 2] / acs, 0.0)
        o[:, :, c + 4] = np.where(pin, lead_age / ags, 0.0)
        c += len(LEADER_NAMES)
        if pin.any():
            for k, b in enumerate(which):
                r = self.leader_routes[b]
                front = lead[k, pin, 0] + plant.front_offset_m
                start, nxt = r.next_limit_change(front)
                now = np.asarray(r.speed_limit_at(front))
                dist = np.minimum(np.asarray(start) - front, cfg.obs_clip * cfg.distance_scale_m)
                o[k, pin, c] = 1.0
                o[k, pin, c + 1] = now / vs
                o[k, pin, c + 2] = np.asarray(nxt) / vs
                o[k, pin, c + 3] = dist / cfg.distance_scale_m
        c += len(PREVIEW_NAMES)
        for s, off_rank in enumerate(self.slot_offsets):
            j = self.slot_sender[s]
            ok = self.slot_valid[s]
            snd = rx[:, np.arange(self.N), j + 1, :]  # (b, N, 3)
            sage = age[:, np.arange(self.N), j + 1]
            n_gaps = -float(off_rank)
            v_rear = own_v if off_rank < 0 else snd[..., 1]
            d = self.policy.pair_offset(np.full(own_v.shape, n_gaps), v_rear)
            o[:, :, c] = ok
            o[:, :, c + 1] = np.where(ok, (snd[..., 0] - own_x - d) / ps, 0.0)
            o[:, :, c + 2] = np.where(ok, (snd[..., 1] - own_v) / rvs, 0.0)
            o[:, :, c + 3] = np.where(ok, snd[..., 2] / acs, 0.0)
            o[:, :, c + 4] = np.where(ok, sage / ags, 0.0)
            c += len(SLOT_FIELDS)
        o = _finite(o, nan=0.0, posinf=cfg.obs_clip, neginf=-cfg.obs_clip)
        self.obs[which] = np.clip(o, -cfg.obs_clip, cfg.obs_clip).astype(np.float32)

    def observation_names(self) -> list[str]:
        names = list(OWN_NAMES) + list(LEADER_NAMES) + list(PREVIEW_NAMES)
        for o in self.slot_offsets:
            names += [f"rank{o:+d}_{f}" for f in SLOT_FIELDS]
        return names + (["emergency"] if self.cfg.observe_emergency else [])

    # ------------------------------------------------------------------ law followers
    def law_accel(self, which=None) -> np.ndarray:
        """Acceleration demands (B, N) [m/s^2] of the adaptive law (the simulation driver's
        follower controller) from what each follower receives now; the law's gains advance."""
        out = np.zeros((self.B, self.N))
        which = range(self.B) if which is None else which
        links = self.links
        x = self.plant.ref_positions()
        v = self.plant.speeds()
        a = self.plant.accel
        for b in which:
            own = np.stack([x[b, 1:], v[b, 1:], a[b, 1:]], axis=1)
            rx = np.where(links[:, :, None], self._rx[b], np.nan)
            age = np.where(links, self._age[b], np.nan)
            rec = Received(own=own, neighbours=rx[:, 1:], leader=rx[:, 0], gap_m=x[b, :-1] - x[b, 1:],
                           gap_rate_mps=v[b, :-1] - v[b, 1:], age_s=age)
            out[b] = self.laws[b].step(rec, self.dt)
        return out

    # ------------------------------------------------------------------ step
    def step(self, accel_demand, actions=None, skip=None) -> None:
        """Advance every platoon by one control period.

        ``accel_demand`` (B, N) [m/s^2]: the followers' acceleration demands (finite);
        ``actions``: the normalised actions (B, N) to record as "previous action" (default:
        derived from the demands); ``skip`` (B,) bool: platoons whose state must not change
        (they are advanced and restored: the compiled call covers all B).
        """
        cfg = self.cfg
        dt = self.dt
        demand = np.asarray(accel_demand, dtype=float).reshape(self.B, self.N)
        emergency = self.emergency[:, None]
        plant = self.plant
        rear_m, front_m = plant.extent_m()
        v = plant.speeds()
        leader_force = self._leader_forces(rear_m, front_m, v, skip)
        if self.supervision is not None:
            # every platoon's route is the env's with its limits scaled (``leader_routes``)
            cap = self.supervision.accel_cap_mps2(self.route, rear_m, front_m, v, self.limit_scale[:, None])
            demand = np.minimum(demand, cap[:, 1:])
            lead_cap = plant.m_eq[:, 0] * cap[:, 0] + plant.resistance_n(v)[:, 0] + plant.gravity_n()[:, 0]
            leader_force = np.where(self.emergency, leader_force, np.minimum(leader_force, lead_cap))
        # in an emergency brake the followers may brake as hard as their brakes allow, with no jerk limit
        jerk = np.where(emergency, np.inf, self.mode.max_jerk_mps3) if cfg.jerk_limit else None
        cmd, delivered, lag_state = actuate_acceleration(
            demand, self.prev_cmd, self.lag_state, max_accel_mps2=self.max_accel,
            max_decel_mps2=np.where(emergency, np.inf, self.max_decel), period_s=dt, max_jerk_mps3=jerk,
            lag_s=cfg.actuator_lag_s)
        saved = {}
        for b in range(self.B):
            if skip is not None and skip[b]:
                saved[b] = (plant.state_columns(b), plant.accel[b].copy())
        v_old = v.copy()
        plant.advance(leader_force, delivered)
        active = np.ones(self.B, dtype=bool)
        for b, (cols, acc) in saved.items():
            plant.restore_columns(b, cols)
            plant.accel[b] = acc
            active[b] = False
        which = np.flatnonzero(active)
        if which.size == 0:
            return
        self.cmd[which] = cmd[which]
        self.prev_cmd[which] = cmd[which]
        self.delivered[which] = delivered[which]
        self.lag_state[which] = lag_state[which]
        act = self.accel_to_action(demand) if actions is None else np.asarray(actions, dtype=float).reshape(self.B, self.N)
        self.prev_action[which] = np.clip(act[which], -1.0, 1.0)
        self.t[which] = self.steps[which] * dt + dt
        self.steps[which] += 1
        self._update_emergency(which)
        self._observe(which)
        # jerk of the period-mean acceleration of the centre of mass: the longitudinal motion the
        # controller makes, without the suspension vibration that an instantaneous sample aliases
        a_mean = (plant.speeds()[which, 1:] - v_old[which, 1:]) / dt
        self.jerk[which] = (a_mean - self.mean_accel[which]) / dt
        self.mean_accel[which] = a_mean
        self._rewards(which)

    def _update_emergency(self, which: np.ndarray) -> None:
        """The leader's emergency brake is on from ``leader_emergency_brake_s`` on: set before the
        observation of that time, so that the step starting then brakes (as the driver does)."""
        if self.cfg.leader_emergency_brake_s is not None:
            self.emergency[which] |= self.t[which] >= self.cfg.leader_emergency_brake_s - 1e-9

    def _leader_forces(self, rear_m, front_m, v, skip) -> np.ndarray:
        """(B,) leader T/B forces [N]: the full brake in an emergency brake, else the platoon-aware
        cruise control (the limits back to the last vehicle's rear; the acceleration every vehicle
        can follow with the reserve of its traction on the worst grade along the platoon)."""
        cfg, plant, dt = self.cfg, self.plant, self.dt
        lookahead = np.maximum(v[:, 0], 0.0) * np.array([c.mode.preview_s if c is not None else 0.0
                                                          for c in self.cruise])
        grade = np.asarray(self.route.max_grade_over(rear_m[:, -1], front_m[:, 0] + lookahead))
        reserve = np.array([c.traction_reserve if c is not None else 1.0 for c in self.cruise])
        ceiling = sustainable_accel_mps2(plant.traction_limit_n(v), plant.resistance_n(v),
                                         grade_force_n(plant.mass, plant.g, grade[:, None]), plant.m_eq,
                                         reserve[:, None]).min(axis=1)
        full_brake = -plant.max_brake_force_n(v)[:, 0]
        forces = np.zeros(self.B)
        for b in range(self.B):
            if skip is not None and skip[b]:
                continue
            if self.emergency[b]:
                forces[b] = full_brake[b]
            else:
                forces[b] = self.cruise[b].force_demand(float(front_m[b, 0]), float(v[b, 0]), dt,
                                                        rear_m=float(rear_m[b, -1]),
                                                        accel_ceiling_mps2=float(ceiling[b]))
        return forces

    def _rewards(self, which: np.ndarray) -> None:
        cfg = self.cfg
        err = _finite(self.spacing_error[which])
        gap = _finite(self.bumper_gap[which], nan=-1.0)
        rel = _finite(self.gap_rate[which])
        jerk = _finite(self.jerk[which])
        power = _finite(self.plant.traction_power[which, 1:])
        terms = {
            "spacing": cfg.w_spacing * np.minimum((err / cfg.position_scale_m) ** 2, 100.0),
            "relative_speed": cfg.w_relative_speed * np.minimum((rel / cfg.relative_speed_scale_mps) ** 2, 100.0),
            "jerk": cfg.w_jerk * np.minimum((jerk / cfg.jerk_scale_mps3) ** 2, 100.0),
            "energy": cfg.w_energy * np.minimum(power / cfg.power_scale_w, 100.0),
            "safety": cfg.w_safety * (np.clip((cfg.safety_gap_m - gap) / cfg.safety_gap_m, 0.0, 1.0) ** 2),
            "overspeed": cfg.w_overspeed * np.minimum(
                (np.maximum(_finite(self.overspeed[which, 1:]), 0.0) / cfg.overspeed_scale_mps) ** 2, 100.0),
        }
        reward = -sum(terms.values())
        failed = self.plant.status[which] != 0
        # a failed platoon's gaps are not physical (NaN reads as -1): no collision there
        collided = (gap < cfg.min_gap_m) & ~failed[:, None]
        # a collision costs its penalty plus every remaining step at the largest per-step cost,
        # so that ending an episode by crashing never pays more than driving it to its end
        remaining = np.maximum(self.max_steps - self.steps[which], 0)[:, None]
        reward = reward - (cfg.collision_penalty + remaining * cfg.max_step_cost) * collided
        reward = np.where(failed[:, None], 0.0, reward)
        for k, val in terms.items():
            self.terms[k][which] = val
        self.rewards[which] = reward
        self.collided[which] = collided
        lead_front = self.plant.body_positions()[which, 0] + self.plant.front_offset_m
        at_end = lead_front >= self.route.length_m - 1.0
        # a solver failure is not an end of the task: the episode is truncated (flagged in infos)
        term = collided.any(axis=1)
        self.terminated[which] = term
        self.truncated[which] = ~term & ((self.steps[which] >= self.max_steps) | at_end | failed)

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
            time_s=float(self.t[b]), rear_m=_finite(rear[b]).copy(), front_m=_finite(front[b]).copy(),
            speed_mps=_finite(self.plant.speeds()[b]).copy(), spacing_error_m=_finite(self.spacing_error[b]).copy(),
            gap_m=_finite(self.bumper_gap[b]).copy(), collided=self.collided[b].copy(), route=self.route,
            leader_route=self.leader_routes[b], vehicle_height_m=3.5 if self.train else 1.5,
            numerical_failure=bool(self.plant.status[b] != 0))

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
        r = self.leader_routes[b]
        _, nxt = r.next_limit_change(front)
        s = np.concatenate([(x - x[0]) / (10.0 * cfg.position_scale_m), v / cfg.speed_scale_mps,
                            a / cfg.accel_scale_mps2, err / cfg.position_scale_m,
                            [self.t[b] / cfg.episode_length_s, float(r.speed_limit_at(front)) / cfg.speed_scale_mps,
                             float(nxt) / cfg.speed_scale_mps]])
        s = _finite(s, nan=0.0, posinf=cfg.obs_clip, neginf=-cfg.obs_clip)
        return np.clip(s, -cfg.obs_clip, cfg.obs_clip).astype(np.float32)

    def agent_infos(self, b: int) -> list[dict]:
        """Physical quantities of every follower of platoon ``b`` (SI units), one dict each."""
        failed = bool(self.plant.status[b] != 0)
        cols = {
            "spacing_error_m": self.spacing_error[b],
            "gap_m": self.bumper_gap[b],
            "relative_speed_mps": self.gap_rate[b],
            "speed_mps": self.plant.speeds()[b, 1:],
            "accel_mps2": self.plant.accel[b, 1:],
            "accel_command_mps2": self.cmd[b],
            "accel_delivered_mps2": self.delivered[b],
            "force_demand_n": self.plant.force[b, 1:],
            "traction_power_w": self.plant.traction_power[b, 1:],
            "jerk_mps3": self.jerk[b],
            "overspeed_mps": self.overspeed[b, 1:],
        }
        lists = {k: _finite(v).tolist() for k, v in cols.items()}
        terms = {k: (-v[b]).tolist() for k, v in self.terms.items()}
        coll = self.collided[b].tolist()
        t = float(self.t[b])
        out = []
        for i in range(self.N):
            info = {k: v[i] for k, v in lists.items()}
            info["reward_terms"] = {k: v[i] for k, v in terms.items()}
            info["collision"] = coll[i]
            info["emergency"] = bool(self.emergency[b])
            info["numerical_failure"] = failed
            info["time_s"] = t
            if failed:
                info["failure_message"] = self.plant.failure_message(b)
            out.append(info)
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


def check_actions(actions, names) -> np.ndarray:
    """Finite check with the agent named; returns float array (clipping happens later)."""
    a = np.asarray(actions, dtype=float)
    if not np.isfinite(a).all():
        flat = a.reshape(len(names), -1)
        k = int(np.flatnonzero(~np.isfinite(flat).all(axis=1))[0])
        raise ValueError(f"action of {names[k]} is not finite ({flat[k].tolist()}); actions must be finite "
                         "numbers in [-1, 1] (values outside are clipped)")
    return a


__all__ = ["PlatoonCore", "check_actions"]
