"""The plant layer: B platoons of V vehicles as a controller sees them, over a dynamics front.

One layer between the control (leader cruise control, spacing laws, supervision) and the
multibody dynamics (:class:`~platoon_env.dynamics.CarPlatoonDynamics`,
:class:`~platoon_env.dynamics.train_platoon.TrainPlatoonDynamics`, or their MPI proxy), used by
the simulation drivers (:mod:`platoon_env.simulate`) and by the environments
(:mod:`platoon_env.envs.core`) alike, so that every formula between a controller's
acceleration demand and the kernel's inputs exists once:

* the controller coordinate of a vehicle (:meth:`~CarPlant.ref_positions`: a car's centre of
  mass; a train's centre of mass plus 2.5 carriage lengths, its front carriage's nominal centre)
  and its speed, and the extent (rear, front) that a speed limit binds;
* the loads: running resistance, grade force at the centre of mass, traction envelope within
  adhesion, full brake (all ``(B, V)`` arrays, one array operation each);
* the feed-forward force ``m_eq a + resistance(v) + m g sin(grade)`` of an acceleration demand
  (:meth:`~CarPlant.feedforward_force_n`);
* the platoon-wide acceleration ceiling the leader may ask for (:meth:`~CarPlant.accel_ceiling_mps2`);
* the actuation (cars: wheel torques through the brake blending; trains: per-carriage traction,
  dynamic and friction brake), one kernel call for all platoons, skipped platoons masked inside
  it, and the period-mean acceleration of each centre of mass (what a vehicle broadcasts: the
  carbody's instantaneous one carries the suspension vibrations); on the in-process kernel a
  period is three compiled calls (cars: :func:`car_wheel_torques_kernel`, the multibody kernel
  on its own, :func:`car_coordinates_kernel` with the next period's loads; trains:
  :func:`train_carriage_forces_kernel`, the kernel, :func:`train_coordinates_kernel`), so that
  Python runs once per control period;
* per-platoon episode setup for the environments (:meth:`~CarPlant.reset_platoon`: masses,
  surface, irregularity realisation from a pool, positions at static equilibrium).

The kernels' conventions (forces at the wheels / rail, positions of the carbody CG / carriage
centres) stay inside; the documentation of the models is in ``docs/models/``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from ._arrays import flat_float
from ._validation import ParameterError
from .control.actuators import actuation_kernel_args, car_actuation_kernel
from .control.cruise import DEFAULT_TRACTION_RESERVE, LeaderCruiseBatch, LeaderCruiseControl
from .control.supervision import feedforward_force_n, grade_force_n, platoon_accel_ceiling_kernel
from .dynamics.car_kernel import S_X, advance_car_platoons, centre_of_mass_kernel
from .dynamics.car_params import car_envelope_kernel
from .dynamics.rail_params import distribute_train_force_kernel
from .dynamics.train_platoon import train_centre_of_mass_kernel
from .route.kernels import grade_at_kernel, unpack_tables


def finite(a, nan: float = 0.0, posinf: float | None = None, neginf: float | None = None):
    """``np.nan_to_num`` without its cost on the usual all-finite array (returned as is)."""
    a = np.asarray(a)
    if np.isfinite(a).all():
        return a
    return np.nan_to_num(a, nan=nan, posinf=posinf, neginf=neginf)


def _zero_nonfinite(a):
    return finite(a, nan=0.0, posinf=0.0, neginf=0.0)


@njit(cache=True, error_model="numpy")
def period_mean_accel_kernel(speed_mps, speed_before_mps, period_s, rows, accel_out):
    """Period-mean acceleration ``(v - v_before) / period`` of the vehicles of the platoons
    ``rows`` (B,) bool, in place (what a vehicle broadcasts); NaN read as 0 and infinities as
    the largest floats, as :func:`finite`."""
    big = 1.7976931348623157e308
    for b in range(speed_mps.shape[0]):
        if rows[b]:
            for i in range(speed_mps.shape[1]):
                a = (speed_mps[b, i] - speed_before_mps[b, i]) / period_s
                if math.isnan(a):
                    a = 0.0
                elif math.isinf(a):
                    a = big if a > 0.0 else -big
                accel_out[b, i] = a


@njit(cache=True, error_model="numpy")
def train_carriage_forces_kernel(
    force_n, speed_mps, every, carriage_mass_kg, distribution_args, n_per, work, traction_out, friction_out
):
    """The trains' T/B forces ``force_n`` (B, T) (already within the full brake) distributed over
    their carriages at ``speed_mps`` (:func:`~platoon_env.dynamics.rail_params.distribute_train_force_kernel`
    with ``distribution_args`` = ``TrainParams.distribution_kernel_args()``), in place: the
    kernel's inputs (B, T n_per) ``traction_out`` (traction - dynamic brake) and
    ``friction_out``; a non-finite force (a platoon whose state blew up) is read as 0, so that
    the kernel freezes and flags it."""
    traction, dynamic, friction = work[0], work[1], work[2]
    distribute_train_force_kernel(
        force_n, speed_mps, carriage_mass_kg, every, *distribution_args, traction, dynamic, friction
    )
    for b in range(force_n.shape[0]):
        for t in range(force_n.shape[1]):
            for q in range(n_per):
                c = t * n_per + q
                f = traction[b, t, q] - dynamic[b, t, q]
                traction_out[b, c] = f if math.isfinite(f) else 0.0
                g = friction[b, t, q]
                friction_out[b, c] = g if math.isfinite(g) else 0.0


@njit(cache=True, error_model="numpy")
def train_coordinates_kernel(
    state, body_mass, n_per, ref_offset_m, speed_before_mps, period_s, accel_rows, ref_out, speed_out, accel_out
):
    """After a period: each train's centre of mass plus ``ref_offset_m`` (the controller
    coordinate) and its speed, and the period-mean accelerations of the platoons ``accel_rows``,
    in place."""
    train_centre_of_mass_kernel(state, body_mass, n_per, ref_out, speed_out)
    for b in range(ref_out.shape[0]):
        for t in range(ref_out.shape[1]):
            ref_out[b, t] = ref_out[b, t] + ref_offset_m
    period_mean_accel_kernel(speed_out, speed_before_mps, period_s, accel_rows, accel_out)


@njit(cache=True, error_model="numpy")
def car_resistance_kernel(roll_n, aero_n_per_mps2, speed_mps, out):
    """Running resistance [N] of (B, V) cars, in place: rolling ``roll_n`` (B, V) plus
    aerodynamic ``aero_n_per_mps2 v |v|`` (:meth:`CarPlant.resistance_n`)."""
    for b in range(speed_mps.shape[0]):
        for i in range(speed_mps.shape[1]):
            v = speed_mps[b, i]
            out[b, i] = roll_n[b, i] + aero_n_per_mps2 * v * abs(v)


@njit(cache=True, error_model="numpy")
def car_wheel_torques_kernel(force_n, speed_mps, every, actuation_args, work, traction_power_out):
    """The brake blending of the T/B forces ``force_n`` (B, V) at ``speed_mps`` (B, V)
    (:func:`~platoon_env.control.actuators.car_actuation_kernel` with ``actuation_args`` =
    ``actuation_kernel_args(car)``) into ``work`` (5, B, V): drive and brake torques (the
    kernel's inputs), traction, regenerative and friction brake forces; the traction power. A
    non-finite torque (a platoon whose state blew up) is read as 0, so that the kernel freezes and
    flags it."""
    drive, brake, traction, regen, friction = work[0], work[1], work[2], work[3], work[4]
    car_actuation_kernel(force_n, speed_mps, every, *actuation_args, drive, brake, traction, regen, friction)
    for b in range(force_n.shape[0]):
        for i in range(force_n.shape[1]):
            traction_power_out[b, i] = traction[b, i] * abs(speed_mps[b, i])
            if not math.isfinite(drive[b, i]):
                drive[b, i] = 0.0
            if not math.isfinite(brake[b, i]):
                brake[b, i] = 0.0


#: the rows of :func:`car_coordinates_kernel`'s output block, in order
CAR_PERIOD_OUTPUTS = (
    "centre_of_mass_m",
    "speed_mps",
    "body_m",
    "rear_m",
    "front_m",
    "traction_limit_n",
    "resistance_n",
    "gravity_n",
    "brake_n",
)
(OUT_REF, OUT_SPEED, OUT_BODY, OUT_REAR, OUT_FRONT, OUT_TRACTION, OUT_RESISTANCE, OUT_GRAVITY, OUT_BRAKE) = range(9)


@njit(cache=True, error_model="numpy")
def car_coordinates_kernel(
    state,
    mass_fraction,
    speed_before_mps,
    period_s,
    accel_rows,
    every,
    adhesion_n,
    envelope_args,
    roll_n,
    aero_n_per_mps2,
    mass_kg,
    gravity_mps2,
    route_packed,
    grade_work,
    half_length_m,
    accel_out,
    out,
):
    """After a period, into ``out`` (:data:`CAR_PERIOD_OUTPUTS`, B, V): each car's centre of mass
    and its speed, its carbody's position and its rear and front bumpers (``half_length_m``
    behind and ahead of it), and the loads at the new state for the next period: traction and
    full-brake envelopes, running resistance, grade force at the centre of mass; into
    ``accel_out`` the period-mean accelerations of the platoons ``accel_rows``. The component
    kernels that :class:`CarPlant` calls one by one (each formula once)."""
    ref_out, speed_out = out[OUT_REF], out[OUT_SPEED]
    centre_of_mass_kernel(state, mass_fraction, ref_out, speed_out)
    period_mean_accel_kernel(speed_out, speed_before_mps, period_s, accel_rows, accel_out)
    car_envelope_kernel(speed_out, adhesion_n, every, *envelope_args, out[OUT_TRACTION], out[OUT_BRAKE])
    car_resistance_kernel(roll_n, aero_n_per_mps2, speed_out, out[OUT_RESISTANCE])
    grade_at_kernel(*unpack_tables(route_packed), ref_out, every, grade_work)
    for b in range(ref_out.shape[0]):
        for i in range(ref_out.shape[1]):
            out[OUT_GRAVITY, b, i] = grade_force_n(mass_kg[b, i], gravity_mps2, grade_work[b, i])
            body = state[S_X, b, i]
            out[OUT_BODY, b, i] = body
            out[OUT_REAR, b, i] = body - half_length_m
            out[OUT_FRONT, b, i] = body + half_length_m


class _Plant:
    """What the car and train plants share."""

    #: the rear reference body is the front one (a car: one carbody, a symmetric extent)
    rear_is_body = False

    road: bool
    sim: object
    B: int
    n_veh: int
    dt: float
    m_eq: np.ndarray
    mass: np.ndarray
    g: float
    length_m: float
    front_offset_m: float

    def _init_outputs(self) -> None:
        self._coords = None  # the cached (ref, speed, body, rear) of the current state
        self._extent = None  # the cached (coordinates it was computed of, rear, front)
        self._loads = None  # cars: (speeds, traction, resistance, gravity, brake) at the current state
        self._every = np.ones(self.B, dtype=np.bool_)
        shape = (self.B, self.n_veh)
        self.accel = np.zeros(shape)  #: period-mean acceleration of each centre of mass [m/s^2]
        self.traction_power = np.zeros(shape)  #: traction power of the last period [W]
        self.force = np.zeros(shape)  #: the T/B force demands of the last period [N]
        self.last_records = None  #: the dynamics records of the last period

    @property
    def status(self) -> np.ndarray:
        return self.sim.status

    # ------------------------------------------------------------------ coordinates (cached)
    def _coordinates(self) -> tuple:
        """(reference positions, speeds, body positions, rear positions), each (B, V), of the
        current state: computed once after each change of the state (a step, a reset) and shared,
        read-only, by every caller until the next one."""
        if self._coords is None:
            body = self._compute_body_positions()
            coords = (
                self._compute_ref_positions(),
                self._compute_speeds(),
                body,
                body if self.rear_is_body else self._compute_rear_positions(),
            )
            for a in coords:
                a.flags.writeable = False
            self._coords = coords
        return self._coords

    def coordinates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(:meth:`ref_positions`, :meth:`speeds`, :meth:`body_positions`, :meth:`rear_positions`)
        in one call (read-only; what a control step reads of every vehicle)."""
        return self._coordinates()

    def state_changed(self) -> None:
        """The dynamics' state changed outside this plant (a driver reset the front itself)."""
        self._coords = None
        self._loads = None

    def reset(self, **kwargs) -> None:
        """Reset every platoon of the dynamics front (``sim.reset(**kwargs)``)."""
        self.sim.reset(**kwargs)
        self.state_changed()

    def ref_positions(self) -> np.ndarray:
        """(B, V) controller coordinate of each vehicle (read-only)."""
        return self._coordinates()[0]

    def speeds(self) -> np.ndarray:
        """(B, V) speed of each vehicle's centre of mass (read-only)."""
        return self._coordinates()[1]

    def body_positions(self) -> np.ndarray:
        """(B, V) the front reference body of each vehicle (read-only; the front bumper or
        coupler is ``front_offset_m`` ahead)."""
        return self._coordinates()[2]

    def rear_positions(self) -> np.ndarray:
        """(B, V) the rear reference body of each vehicle (read-only)."""
        return self._coordinates()[3]

    def failure_message(self, b: int) -> str:
        return self.sim.failure_message(b)

    def _grades_at(self, x_m: np.ndarray) -> np.ndarray:
        """(B, V) route grade at the positions ``x_m`` (B, V): one compiled route query."""
        out = np.empty(x_m.shape)
        grade_at_kernel(*self.route.kernel_tables(), np.ascontiguousarray(x_m, dtype=float), self._every, out)
        return out

    def extent_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(rear, front) positions [m] of every vehicle, each (B, V), read-only: what a speed
        limit binds. Computed once per state, with the coordinates."""
        coords = self._coordinates()
        if self._extent is None or self._extent[0] is not coords:
            rear, front = coords[3] - self.front_offset_m, coords[2] + self.front_offset_m
            rear.flags.writeable = front.flags.writeable = False
            self._extent = (coords, rear, front)
        return self._extent[1], self._extent[2]

    def feedforward_force_n(self, accel_mps2, v_mps=None, vehicles=slice(None)) -> np.ndarray:
        """T/B force [N] that gives the vehicles ``vehicles`` (a column selection of (B, V)) the
        acceleration ``accel_mps2``: ``m_eq a + resistance(v) + m g sin(grade)``."""
        v = self.speeds() if v_mps is None else v_mps
        return feedforward_force_n(
            self.m_eq[:, vehicles], accel_mps2, self.resistance_n(v)[:, vehicles], self.gravity_n()[:, vehicles]
        )

    def accel_ceiling_mps2(
        self, route, rear_m, front_m, lookahead_m, v_mps, reserve=DEFAULT_TRACTION_RESERVE, vehicles=None
    ) -> np.ndarray:
        """(B,) acceleration every vehicle of each platoon can follow with ``reserve`` of its
        traction on the steepest grade between ``rear_m`` and ``lookahead_m`` ahead of
        ``front_m`` (each (B,)): the platoon-aware leader's ceiling. ``vehicles`` (B, V) bool:
        the members (default: all)."""
        grade = route.max_grade_over(rear_m, np.asarray(front_m) + lookahead_m)
        shape = (self.B, self.n_veh)
        members = (
            np.ones(shape, dtype=np.bool_)
            if vehicles is None
            else np.array(np.broadcast_to(vehicles, shape), dtype=np.bool_)
        )
        ceiling = np.empty(self.B)
        platoon_accel_ceiling_kernel(
            np.ascontiguousarray(self.traction_limit_n(v_mps), dtype=float),
            np.ascontiguousarray(self.resistance_n(v_mps), dtype=float),
            self.mass,
            self.m_eq,
            float(self.g),
            flat_float(grade, (self.B,)),
            flat_float(reserve, (self.B,)),
            members,
            np.ones(self.B, dtype=np.bool_),
            ceiling,
        )
        return ceiling

    def leader_cruise_batch(self, route) -> LeaderCruiseBatch:
        """The cruise control of the B leaders (:meth:`reset_leader` sets each platoon's)."""
        return LeaderCruiseBatch(route, self.B, self.length_m, gravity_mps2=self.g)

    def reset_leader(self, cruise: LeaderCruiseBatch, b: int, mode, limit_scale: float = 1.0) -> None:
        """Platoon ``b``'s leader in ``cruise`` starts an episode in ``mode``, with its masses."""
        cruise.reset_platoon(
            b, mode, equivalent_mass_kg=float(self.m_eq[b, 0]), mass_kg=float(self.mass[b, 0]), limit_scale=limit_scale
        )

    def _finish_advance(self, v_before: np.ndarray, records, active) -> None:
        self.last_records = records
        # acceleration (observed, broadcast): the centre of mass's mean over the period
        accel = (self.speeds() - v_before) / self.dt
        if not math.isfinite(float(accel.sum())):
            accel = finite(accel)
        if active is None:
            self.accel = accel
        else:
            self.accel[active] = accel[active]

    def advance(self, leader_force_n, follower_accel_mps2, active=None) -> None:
        """One control period: the leaders' T/B forces (B,), the followers' delivered
        accelerations (B, V - 1) through :meth:`feedforward_force_n`, actuation, one kernel call
        (``active`` (B,) bool: the platoons that advance; None: all)."""
        v = self.speeds()
        forces = np.empty_like(v)
        forces[:, 0] = leader_force_n
        forces[:, 1:] = self.feedforward_force_n(follower_accel_mps2, v, slice(1, None))
        # a platoon whose state blew up gets zero forces (it is frozen and flagged by the kernel)
        self.advance_forces(finite(forces, nan=0.0, posinf=0.0, neginf=0.0), active)

    def advance_forces(self, forces_n, active=None) -> None:
        """One control period from every vehicle's T/B force (B, V) [N] (finite): actuation,
        one kernel call (``active`` (B,) bool: the platoons that advance; None: all), the
        period-mean accelerations."""
        v = self.speeds()
        self._actuate(forces_n, v, active)
        self.state_changed()
        self._finish_advance(v, self.last_records, active)

    def loads_n(self, v_mps) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(traction limit, running resistance, grade force at the centre of mass, full brake),
        each (B, V) [N], at the speeds ``v_mps`` (B, V) and the current positions: what the
        control step's compiled call needs of the vehicles."""
        return self.traction_limit_n(v_mps), self.resistance_n(v_mps), self.gravity_n(), self.max_brake_force_n(v_mps)


class CarPlant(_Plant):
    """B platoons of V cars over a car dynamics front; the controller coordinate of a car is its
    centre of mass.

    Args:
        sim: a :class:`~platoon_env.dynamics.CarPlatoonDynamics` (or its MPI proxy).
        base: the cars' :class:`~platoon_env.dynamics.CarParams` (per-car masses and surfaces
            come from :meth:`reset_platoon`).
        control_period_s: the period of :meth:`advance`.
        vehicle_length_m: bumper to bumper [m].
    """

    road = True
    rear_is_body = True

    def __init__(self, sim, base, control_period_s: float, vehicle_length_m: float) -> None:
        from .dynamics import CarParams, CarPlatoonDynamics

        if not isinstance(base, CarParams):
            raise ParameterError(f"CarPlant.base must be a CarParams, got {type(base).__name__}")
        self.sim, self.base = sim, base
        self.B, self.n_veh = sim.n_platoons, sim.n_cars
        self.dt = control_period_s
        self.length_m = vehicle_length_m
        self.front_offset_m = 0.5 * vehicle_length_m
        self.L = vehicle_length_m
        shape = (self.B, self.n_veh)
        p = base
        self.m_eq = np.full(shape, p.equivalent_mass_kg)
        self.mass = np.full(shape, p.mass_kg)
        self.roll = np.full(shape, p.rolling_resistance_coeff * p.mass_kg * p.gravity_mps2)
        self.aero = 0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2
        self.g = p.gravity_mps2
        self.adhesion_n = np.full(shape, p.adhesion_force_limit_n())
        self._wet = None  # the wet-road tyre (:meth:`_wet_tyres`)
        self._actuation_args = actuation_kernel_args(p)
        self._envelope_args = p.envelope_kernel_args()
        self.route = sim.routes[0]
        self.pool_seeds: list = [None]
        self._filled = [True]
        self._init_outputs()
        # the blending and the coordinates compiled around the kernel's call where the front is
        # the in-process kernel; a proxy (MPI) goes through its advance()
        self._compiled_period = isinstance(sim, CarPlatoonDynamics)
        if self._compiled_period:
            self._mass_fraction = sim.mass_fraction
            self._work = np.empty((5, self.B, self.n_veh))
            self._grade_work = np.empty((self.B, self.n_veh))
            self._route_tables = self.route.packed_kernel_tables()  # one array (kernels.unpack_tables)

    # ------------------------------------------------------------------ episodes (environments)
    def use_irregularity_pool(self, seeds) -> None:
        """Keep one road table per seed of ``seeds`` (filled on first use) for
        :meth:`reset_platoon` to choose from; table 0 is the front's current one."""
        self.pool_seeds = list(seeds)
        self._filled = [True] + [False] * (len(self.pool_seeds) - 1)
        self.sim.reserve_tables(len(self.pool_seeds))

    def _use_table(self, b: int, k: int) -> None:
        if not self._filled[k]:
            self.sim.set_table(k, self.route.sample(self.sim.road_grid_m, seed=self.pool_seeds[k]))
            self._filled[k] = True
        self.sim.use_table(b, k)

    def reset_platoon(self, b: int, x_ref, v0: float, mass_factor, wet: bool, pool_k: int) -> None:
        """Platoon ``b`` starts an episode: cars ``mass_factor`` (V,) times the base mass, on a wet
        or dry road, on irregularity realisation ``pool_k``, at rest on the road at CG positions
        ``x_ref`` (V,) with speed ``v0``."""
        self._use_table(b, pool_k)
        for i in range(self.n_veh):
            p = self.base
            if mass_factor[i] != 1.0 or wet:
                p = p.with_mass(p.mass_kg * float(mass_factor[i]), tyre=self._wet_tyres() if wet else None)
            self.sim.set_car(b, i, p)
            self.m_eq[b, i] = p.equivalent_mass_kg
            self.mass[b, i] = p.mass_kg
            self.roll[b, i] = p.rolling_resistance_coeff * p.mass_kg * p.gravity_mps2
            self.adhesion_n[b, i] = p.adhesion_force_limit_n()
        self.sim.reset_platoon(b, x_ref, v0)
        self.state_changed()
        self.accel[b] = 0.0
        self.traction_power[b] = 0.0
        self.force[b] = 0.0

    def _wet_tyres(self):
        """The base tyre on a wet road: its friction scaled by the wet/dry peak ratio, as
        :meth:`CarParams.on_surface <platoon_env.dynamics.CarParams.on_surface>` (built once)."""
        if self._wet is None:
            from .dynamics.tyre import SIMPLE_SURFACE_BCDE

            ratio = SIMPLE_SURFACE_BCDE["wet"][2] / SIMPLE_SURFACE_BCDE["dry"][2]
            tyre = self.base.tyre
            self._wet = dataclasses.replace(tyre, friction_scale=tyre.friction_scale * ratio)
        return self._wet

    def comfort_bodies(self) -> np.ndarray:
        """Record index of each follower's carbody for ride comfort (cars: the car itself)."""
        return np.arange(1, self.n_veh)

    # ------------------------------------------------------------------ what controllers see
    def _compute_ref_positions(self) -> np.ndarray:
        """(B, V) controller coordinate: each car's centre of mass (carbody and axles); the
        carbody alone carries the ~20 Hz fore-aft suspension mode."""
        return self.sim.centre_of_mass_m()

    def _compute_speeds(self) -> np.ndarray:
        """(B, V) speed of each car's centre of mass."""
        return self.sim.centre_of_mass_speed_mps()

    def _compute_body_positions(self) -> np.ndarray:
        """(B, V) carbody CG positions (the records' x; the front bumper is ``front_offset_m`` ahead)."""
        return self.sim.positions_m

    def resistance_n(self, v) -> np.ndarray:
        """(B, V) running resistance [N] at the speeds ``v`` (B, V): rolling plus aerodynamic
        (:meth:`CarParams.running_resistance_n <platoon_env.dynamics.CarParams.running_resistance_n>`
        with each car's mass)."""
        v = np.ascontiguousarray(np.broadcast_to(v, self.roll.shape), dtype=float)
        out = np.empty_like(v)
        car_resistance_kernel(self.roll, self.aero, v, out)
        return out

    def gravity_n(self) -> np.ndarray:
        """(B, V) grade force [N] at each car's centre of mass (positive uphill)."""
        if self._loads is not None:
            return self._loads[3]
        return grade_force_n(self.mass, self.g, self._grades_at(self.ref_positions()))

    def envelopes_n(self, v) -> tuple[np.ndarray, np.ndarray]:
        """(B, V) largest traction (within the driven axles' adhesion) and full brake [N] at the
        speeds ``v`` (B, V), in one :func:`~platoon_env.dynamics.car_params.car_envelope_kernel` call."""
        v = np.ascontiguousarray(v, dtype=float)
        traction, brake = np.empty_like(v), np.empty_like(v)
        every = np.ones(v.shape[0], dtype=np.bool_)
        car_envelope_kernel(v, self.adhesion_n, every, *self.base.envelope_kernel_args(), traction, brake)
        return traction, brake

    def traction_limit_n(self, v) -> np.ndarray:
        """(B, V) largest traction [N]: the powertrain envelope within the driven axles' adhesion."""
        return self.envelopes_n(v)[0]

    def loads_n(self, v_mps) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self._loads is not None and v_mps is self._loads[0]:
            # at the current speeds: computed by the period's compiled call (shared: do not write)
            return self._loads[1:]
        traction, brake = self.envelopes_n(v_mps)  # both envelopes in one kernel call
        return traction, self.resistance_n(v_mps), self.gravity_n(), brake

    def max_brake_force_n(self, v) -> np.ndarray:
        """(B, V) full brake [N] (magnitude)."""
        return self.envelopes_n(v)[1]

    def leader_cruise(self, route, mode, b: int = 0) -> LeaderCruiseControl:
        """The cruise control of platoon ``b``'s leader alone (the simulation driver's)."""
        p = self.base
        return LeaderCruiseControl(
            route,
            mode,
            float(self.m_eq[b, 0]),
            self.length_m,
            p.running_resistance_n,
            mass_kg=float(self.mass[b, 0]),
            gravity_mps2=self.g,
            traction_force_n=p.traction_limit_n,
        )

    # ------------------------------------------------------------------ actuation
    def advance_forces(self, forces_n, active=None) -> None:
        if not self._compiled_period:
            return super().advance_forces(forces_n, active)
        v = self.speeds()
        forces = np.ascontiguousarray(forces_n, dtype=float)
        shape = forces.shape
        # every output of the period in one block, read-only once the kernels wrote it (the
        # state's coordinates, shared by every caller until the next state)
        out = np.empty((len(CAR_PERIOD_OUTPUTS),) + shape)
        power = np.empty(shape)
        accel = np.empty(shape) if active is None else self.accel
        rows = self._every if active is None else np.asarray(active, dtype=np.bool_)
        state, params, road, road_dx, road_index = self.sim.kernel_args()
        car_wheel_torques_kernel(forces, v, self._every, self._actuation_args, self._work, power)
        drive, brake = self._work[0], self._work[1]

        # the multibody kernel is called on its own, not from inside another compiled function:
        # there its fast-math code could be optimised differently, and the in-process run must
        # equal the MPI ranks' bit for bit (tests/parallel)
        def call(n, dt, record_every, phase, records, status):
            return advance_car_platoons(
                state, params, road, road_dx, road_index, drive, brake, n, dt, record_every, phase, records, status
            )

        self.last_records = self.sim.run_kernel(call, self.dt, active)
        car_coordinates_kernel(
            state,
            self._mass_fraction,
            v,
            self.dt,
            rows,
            self._every,
            self.adhesion_n,
            self._envelope_args,
            self.roll,
            self.aero,
            self.mass,
            float(self.g),
            self._route_tables,
            self._grade_work,
            self.front_offset_m,
            accel,
            out,
        )
        out.setflags(write=False)
        ref, speed, body, rear, front, traction, resistance, gravity, brake_n = out
        self.force, self.traction_power, self.accel = forces, power, accel
        self._coords = (ref, speed, body, body)
        self._extent = (self._coords, rear, front)
        self._loads = (speed, traction, resistance, gravity, brake_n)

    def _actuate(self, forces: np.ndarray, v: np.ndarray, active) -> None:
        forces = np.ascontiguousarray(forces, dtype=float)
        drive, brake, traction, regen, friction = np.empty((5,) + forces.shape)
        car_actuation_kernel(forces, v, self._every, *self._actuation_args, drive, brake, traction, regen, friction)
        self.force = forces
        self.traction_power = traction * np.abs(v)
        kw = {} if active is None else {"active": active}
        # a platoon whose state blew up (NaN speeds) gets zero torques: frozen and flagged by the kernel
        if not math.isfinite(float(drive.sum()) + float(brake.sum())):
            drive, brake = _zero_nonfinite(drive), _zero_nonfinite(brake)
        self.last_records = self.sim.advance(drive, brake, self.dt, **kw)


class TrainPlant(_Plant):
    """B platoons of V trains over a train dynamics front; the controller coordinate of a train
    is its centre of mass plus 2.5 carriage lengths (its front carriage's nominal centre).

    Args:
        sim: a :class:`~platoon_env.dynamics.train_platoon.TrainPlatoonDynamics` (or its MPI proxy).
        control_period_s: the period of :meth:`advance`.
    """

    road = False

    def __init__(self, sim, control_period_s: float) -> None:
        self.sim = sim
        self.base = sim.train
        self.B, self.n_veh = sim.n_platoons, sim.n_trains
        self.dt = control_period_s
        self.n_per = self.base.n_carriages
        self.L = self.base.carriage.length_m
        self.length_m = self.n_per * self.L
        self.front_offset_m = 0.5 * self.L
        self.fronts = np.arange(self.n_veh) * self.n_per
        self.rears = self.fronts + self.n_per - 1
        shape = (self.B, self.n_veh)
        c = self.base.carriage
        self.m_eq = np.full(shape, self.n_per * c.equivalent_mass_kg)
        self.mass = np.full(shape, self.base.mass_kg)
        self.carriage_mass = np.full(shape, c.mass_kg)
        self.g = c.gravity_mps2
        self.route = sim.routes[0]
        # the motor wheelsets' adhesion falls with speed (Polach): per unit of train weight, on a
        # speed grid, for each rail condition (tabulated once)
        top = 1.2 * max(float(np.max(self.route.speed_limit_mps)), self.base.max_speed_mps)
        self.adhesion_v = np.linspace(0.0, top, 13)
        weight = self.base.mass_kg * c.gravity_mps2
        self.adhesion_per_weight = {
            r: np.array([self.base.adhesion_force_limit_n(r, False, float(s)) / weight for s in self.adhesion_v])
            for r in ("dry", "wet")
        }
        self.wet = np.array([r == "wet" for r in sim.rail])
        self.pool_seeds: list = [None]
        self._filled = [True]
        self._init_outputs()
        # the distribution and the centres of mass compiled around the kernel's call where the
        # front is the in-process kernel; a proxy goes through advance()
        from .dynamics.train_platoon import TrainPlatoonDynamics

        self._compiled_period = isinstance(sim, TrainPlatoonDynamics)
        if self._compiled_period:
            self._body_mass = sim.body_mass
            self._distribution_args = self.base.distribution_kernel_args()
            self._work = np.empty((3, self.B, self.n_veh, self.n_per))
            self._carriage_work = np.empty((2, self.B, self.n_veh * self.n_per))
            self._ref_offset_m = 0.5 * (self.n_per - 1) * self.L

    # ------------------------------------------------------------------ episodes (environments)
    def use_irregularity_pool(self, seeds) -> None:
        """As :meth:`CarPlant.use_irregularity_pool`."""
        self.pool_seeds = list(seeds)
        self._filled = [True] + [False] * (len(self.pool_seeds) - 1)
        self.sim.reserve_tables(len(self.pool_seeds))

    def _use_table(self, b: int, k: int) -> None:
        if not self._filled[k]:
            self.sim.set_table(k, self.route.sample(self.sim.track_grid_m, seed=self.pool_seeds[k]))
            self._filled[k] = True
        self.sim.use_table(b, k)

    def reset_platoon(self, b: int, x_ref, v0: float, mass_factor, wet: bool, pool_k: int) -> None:
        """Platoon ``b`` starts an episode: each train's carbodies ``mass_factor`` (V,) times the
        base mass, on wet or dry rail, on irregularity realisation ``pool_k``, at rest on the
        track with front carriages at ``x_ref`` (V,), speed ``v0``."""
        self._use_table(b, pool_k)
        self.sim.set_rail(b, "wet" if wet else "dry")
        self.wet[b] = wet
        for t in range(self.n_veh):
            train = self.base
            if mass_factor[t] != 1.0:
                c = train.carriage
                c = dataclasses.replace(c, carbody_mass_kg=c.carbody_mass_kg * float(mass_factor[t]))
                train = dataclasses.replace(train, carriage=c)
            self.sim.set_train(b, t, train)
            c = train.carriage
            self.m_eq[b, t] = self.n_per * c.equivalent_mass_kg
            self.mass[b, t] = train.mass_kg
            self.carriage_mass[b, t] = c.mass_kg
        # carriage centres: the front carriage at x_ref, the others one carriage length apart behind it
        # (the carriage geometry does not depend on the randomised masses)
        x_carr = (np.asarray(x_ref, dtype=float)[:, None] - self.L * np.arange(self.n_per)[None, :]).reshape(-1)
        self.sim.reset_platoon(b, x_carr, v0)
        self.state_changed()
        self.accel[b] = 0.0
        self.traction_power[b] = 0.0
        self.force[b] = 0.0

    def comfort_bodies(self) -> np.ndarray:
        """Record index of each follower train's carbody for ride comfort: its carriage 3, as
        the simulation driver's comfort figures."""
        return self.fronts[1:] + min(2, self.n_per - 1)

    # ------------------------------------------------------------------ what controllers see
    def _compute_ref_positions(self) -> np.ndarray:
        """(B, V) controller coordinate: each train's centre of mass (all bodies) plus 2.5 carriage
        lengths, i.e. its front carriage's nominal centre."""
        return self.sim.train_centre_of_mass_m() + 0.5 * (self.n_per - 1) * self.L

    def advance_forces(self, forces_n, active=None) -> None:
        if not self._compiled_period:
            return super().advance_forces(forces_n, active)
        v = self.speeds()
        # the blending caps a demand beyond the brakes at their maximum
        forces = np.maximum(forces_n, -self.max_brake_force_n(v))
        motor_traction = np.maximum(forces, 0.0)  # within the envelope: what distribute gives the motors
        power = np.minimum(motor_traction, self.base.traction_limit_n(v)) * np.abs(v)
        shape = forces.shape
        ref, speed = np.empty((2,) + shape)
        accel = np.empty(shape) if active is None else self.accel
        rows = self._every if active is None else np.asarray(active, dtype=np.bool_)
        trac, fric = self._carriage_work[0], self._carriage_work[1]
        train_carriage_forces_kernel(
            forces, v, self._every, self.carriage_mass, self._distribution_args, self.n_per, self._work, trac, fric
        )

        # the multibody kernel is called on its own, not from inside another compiled function:
        # there its fast-math code could be optimised differently, and the in-process run must
        # equal the MPI ranks' bit for bit (tests/parallel)
        self.last_records = self.sim.run_kernel(self.sim.kernel_call(trac, fric), self.dt, active)
        state = self.sim.state
        train_coordinates_kernel(
            state, self._body_mass, self.n_per, self._ref_offset_m, v, self.dt, rows, ref, speed, accel
        )
        self.force, self.traction_power, self.accel = forces, power, accel
        body, rear = self._compute_body_positions(), self._compute_rear_positions()
        for a in (ref, speed, body, rear):
            a.flags.writeable = False
        self._coords = (ref, speed, body, rear)

    def _compute_speeds(self) -> np.ndarray:
        """(B, V) speed of each train's centre of mass."""
        return self.sim.train_centre_of_mass_speed_mps()

    def _compute_body_positions(self) -> np.ndarray:
        """(B, V) carbody centre of each train's front carriage."""
        return self.sim.state[0][:, self.fronts]

    def _compute_rear_positions(self) -> np.ndarray:
        """(B, V) carbody centre of each train's rear carriage."""
        return self.sim.state[0][:, self.rears]

    def resistance_n(self, v) -> np.ndarray:
        """(B, V) Davis resistance [N] of each train at the speeds ``v`` (B, V)."""
        return self.base.running_resistance_n(v)

    def gravity_n(self) -> np.ndarray:
        """(B, V) grade force [N] at each train's centre of mass (positive uphill)."""
        grade = self._grades_at(self.ref_positions() - 0.5 * (self.n_per - 1) * self.L)
        return grade_force_n(self.mass, self.g, grade)

    def traction_limit_n(self, v) -> np.ndarray:
        """(B, V) largest traction [N]: the motors' envelope within their wheelsets' adhesion."""
        speed = np.abs(v)
        per_weight = np.where(
            self.wet[:, None],
            np.interp(speed, self.adhesion_v, self.adhesion_per_weight["wet"]),
            np.interp(speed, self.adhesion_v, self.adhesion_per_weight["dry"]),
        )
        return np.minimum(self.base.traction_limit_n(v), per_weight * self.mass * self.g)

    def max_brake_force_n(self, v) -> np.ndarray:
        """(B, V) full brake [N] (magnitude) of each train."""
        return self.base.max_brake_force_n(v, self.carriage_mass)

    def leader_cruise(self, route, mode, b: int = 0) -> LeaderCruiseControl:
        """The cruise control of platoon ``b``'s leader alone (the simulation driver's)."""
        train = self.base
        return LeaderCruiseControl(
            route,
            mode,
            float(self.m_eq[b, 0]),
            self.length_m,
            train.running_resistance_n,
            mass_kg=float(self.mass[b, 0]),
            gravity_mps2=self.g,
            traction_force_n=train.traction_limit_n,
        )

    # ------------------------------------------------------------------ actuation
    def _actuate(self, forces: np.ndarray, v: np.ndarray, active) -> None:
        # the blending caps a demand beyond the brakes at their maximum
        forces = np.maximum(forces, -self.max_brake_force_n(v))
        trac, fric = self.sim.carriage_forces(forces, v, self.carriage_mass)
        motor_traction = np.maximum(forces, 0.0)  # within the envelope: what distribute gives the motors
        self.force = forces
        self.traction_power = np.minimum(motor_traction, self.base.traction_limit_n(v)) * np.abs(v)
        kw = {} if active is None else {"active": active}
        # a platoon whose state blew up (NaN speeds) gets zero forces: frozen and flagged by the kernel
        self.last_records = self.sim.advance(_zero_nonfinite(trac), _zero_nonfinite(fric), self.dt, **kw)


__all__ = ["CarPlant", "TrainPlant", "finite"]
