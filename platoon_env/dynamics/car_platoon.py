"""The stateful front of the compiled car kernel: B independent platoons of N cars on routes.

:class:`CarPlatoonDynamics` owns the structure-of-arrays state, the parameter block and the
road tables, validates every input once per call, and advances everything with one call of
:func:`~platoon_env.dynamics.car_kernel.advance_car_platoons` per control period. Python runs
once per call, never per substep.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .._validation import ParameterError, check_positive, check_range
from ..route import Route, RouteSamples, default_road
from . import car_kernel as ck
from .car_params import CarParams
from .platoon_base import TablePoolMixin, checked_inputs, masked_status, profile_height_m, route_tables, whole_multiple


def road_table(samples: RouteSamples) -> np.ndarray:
    """Kernel road table ``(n_points, N_TABLE)`` from a sampled route."""
    table = np.empty((len(samples.x_m), ck.N_TABLE))
    table[:, ck.T_Z] = samples.irregularity_m
    table[:, ck.T_SLOPE] = np.gradient(samples.irregularity_m, samples.dx_m)  # informative; the kernel differences z
    table[:, ck.T_SIN] = samples.sin_grade
    table[:, ck.T_COS] = samples.cos_grade
    return table


class StepRecords(NamedTuple):
    """Records of one :meth:`CarPlatoonDynamics.advance` call.

    ``data[b, i, k, c]``: platoon b, car i, sample k, channel c (see ``channels``);
    ``time_s[k]``: simulation time of sample k [s]. Axle quantities are per axle (two tyres).
    Immutable (a named tuple: an env builds one per control step, in a fifth of a frozen
    dataclass's time).
    """

    time_s: np.ndarray
    data: np.ndarray
    channels: tuple[str, ...] = ck.RECORD_NAMES

    def channel(self, name: str) -> np.ndarray:
        """``(B, N, n_samples)`` view of one channel."""
        try:
            return self.data[..., self.channels.index(name)]
        except ValueError:
            raise KeyError(f"unknown record channel {name!r}; channels: {self.channels}") from None


class CarPlatoonDynamics(TablePoolMixin):
    """``n_platoons`` independent platoons of ``n_cars`` 2D cars, each platoon on its own route.

    Args:
        cars: one :class:`CarParams` for every car, a sequence of ``n_cars`` (the same for every
            platoon), or a nested ``n_platoons x n_cars`` sequence.
        n_cars: cars per platoon (>= 1).
        n_platoons: independent platoons advanced together (B, >= 1).
        routes: one :class:`Route` for all platoons or one per platoon (default: the built-in
            10 km road).
        dt_s: integration step [s] (default 1e-4, the paper's); checked against every car's
            stability bound.
        record_interval_s: record sampling interval [s] (default 0.01, the paper's), a whole
            multiple of ``dt_s``.
        road_grid_m: spacing of the road tables [m].
        irregularity_seeds: seed of each platoon's irregularity realisation (None: the
            route's own seed); an int gives platoon b the seed ``seed + b``.
    """

    _table_attrs = ("road", "road_dx", "road_index")
    _table_of = staticmethod(road_table)

    def __init__(
        self,
        cars: CarParams | Sequence[CarParams] | Sequence[Sequence[CarParams]] | None = None,
        *,
        n_cars: int = 6,
        n_platoons: int = 1,
        routes: Route | Sequence[Route] | None = None,
        dt_s: float = 1e-4,
        record_interval_s: float = 0.01,
        road_grid_m: float = 0.05,
        irregularity_seeds: int | Sequence[int | None] | None = None,
    ) -> None:
        if not isinstance(n_cars, (int, np.integer)) or n_cars < 1:
            raise ParameterError(f"CarPlatoonDynamics.n_cars = {n_cars!r} must be an integer >= 1")
        if not isinstance(n_platoons, (int, np.integer)) or n_platoons < 1:
            raise ParameterError(f"CarPlatoonDynamics.n_platoons = {n_platoons!r} must be an integer >= 1")
        self.n_cars, self.n_platoons = int(n_cars), int(n_platoons)
        self.dt_s = check_positive("CarPlatoonDynamics", "dt_s", dt_s, "s")
        self.record_interval_s = check_positive("CarPlatoonDynamics", "record_interval_s", record_interval_s, "s")
        self.record_every = whole_multiple("CarPlatoonDynamics", "record_interval_s", record_interval_s, dt_s)
        self.cars = self._car_grid(cars)
        self.params = np.zeros((ck.N_PARAM, self.n_platoons, self.n_cars))
        # mass fractions (carbody, front axle, rear axle) of each car, for its centre of mass
        self._mass_fraction = np.zeros((3, self.n_platoons, self.n_cars))
        for b, row in enumerate(self.cars):
            for i, p in enumerate(row):
                self.set_car(b, i, p)
        self.routes = self._route_list(routes)
        self.road_grid_m = check_range("CarPlatoonDynamics", "road_grid_m", road_grid_m, 0.001, 1.0, unit="m")
        self.set_irregularity_seeds(irregularity_seeds)
        self.state = np.zeros((ck.N_STATE, self.n_platoons, self.n_cars))
        self.status = np.zeros(self.n_platoons, dtype=np.int64)
        self.time_s = 0.0
        self._substeps = 0
        self._substeps_of: dict = {}  # (duration, step) [s] -> its whole number of steps
        self.reset()

    def set_car(self, b: int, i: int, p: CarParams) -> None:
        """Give car ``i`` of platoon ``b`` the parameters ``p`` (checked against the step); the
        kernel uses them from the next :meth:`advance`, the centre of mass at once."""
        p.check_step(self.dt_s)
        self.cars[b][i] = p
        self.params[:, b, i] = ck.car_param_vector(p)
        self._mass_fraction[:, b, i] = (
            p.sprung_mass_kg / p.mass_kg,
            p.unsprung_mass_front_kg / p.mass_kg,
            p.unsprung_mass_rear_kg / p.mass_kg,
        )

    # ---- construction helpers ----
    def _car_grid(self, cars) -> list[list[CarParams]]:
        if cars is None:
            cars = CarParams()
        if isinstance(cars, CarParams):
            return [[cars] * self.n_cars for _ in range(self.n_platoons)]
        cars = list(cars)
        if all(isinstance(c, CarParams) for c in cars):
            if len(cars) != self.n_cars:
                raise ParameterError(
                    f"CarPlatoonDynamics.cars has {len(cars)} entries; expected n_cars = {self.n_cars}"
                )
            return [list(cars) for _ in range(self.n_platoons)]
        grid = [list(row) for row in cars]
        if len(grid) != self.n_platoons or any(len(r) != self.n_cars for r in grid):
            raise ParameterError(
                f"CarPlatoonDynamics.cars must be a CarParams, {self.n_cars} of them, or "
                f"{self.n_platoons} x {self.n_cars} of them"
            )
        for row in grid:
            for c in row:
                if not isinstance(c, CarParams):
                    raise ParameterError(f"CarPlatoonDynamics.cars contains {type(c).__name__}, expected CarParams")
        return grid

    def _route_list(self, routes) -> list[Route]:
        if routes is None:
            routes = default_road()
        if isinstance(routes, Route):
            return [routes] * self.n_platoons
        routes = list(routes)
        if len(routes) != self.n_platoons or not all(isinstance(r, Route) for r in routes):
            raise ParameterError(
                f"CarPlatoonDynamics.routes must be a Route or {self.n_platoons} Routes, got {len(routes)} items"
            )
        return routes

    def set_irregularity_seeds(self, seeds: int | Sequence[int | None] | None) -> None:
        """(Re)build the road tables with new irregularity realisations (one seed per platoon)."""
        self.road, self.road_dx, self.road_index, self.samples = route_tables(
            self.routes, seeds, self.road_grid_m, road_table
        )

    # ---- state ----
    def reset(self, x_m=None, v_mps=0.0, spacing_m: float = 12.0) -> None:
        """Put every car at static equilibrium on its road: CG positions ``x_m`` (B, N), speeds ``v_mps``.

        Default positions: the last car's rear axle 5 m into the route, cars ``spacing_m`` apart
        (centre to centre).
        """
        if x_m is None:
            rear = max(p.cg_to_rear_axle_m for row in self.cars for p in row)
            x_last = 5.0 + rear
            x_m = x_last + spacing_m * (self.n_cars - 1 - np.arange(self.n_cars))[None, :] * np.ones(
                (self.n_platoons, 1)
            )
        x_m = np.broadcast_to(np.asarray(x_m, dtype=float), (self.n_platoons, self.n_cars))
        v_mps = np.broadcast_to(np.asarray(v_mps, dtype=float), (self.n_platoons, self.n_cars))
        if not (np.all(np.isfinite(x_m)) and np.all(np.isfinite(v_mps))):
            raise ParameterError("CarPlatoonDynamics.reset: x_m and v_mps must be finite")
        for b in range(self.n_platoons):
            self._settle(b, x_m[b], v_mps[b])
        self.status[:] = ck.STATUS_OK
        self.time_s = 0.0
        self._substeps = 0

    def reset_platoon(self, b: int, x_m, v_mps=0.0) -> None:
        """Put the cars of platoon ``b`` alone at static equilibrium on its road (CG positions
        ``x_m`` (N,), speeds ``v_mps``); the other platoons and the clock are untouched."""
        x = np.broadcast_to(np.asarray(x_m, dtype=float), (self.n_cars,))
        v = np.broadcast_to(np.asarray(v_mps, dtype=float), (self.n_cars,))
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise ParameterError("CarPlatoonDynamics.reset_platoon: x_m and v_mps must be finite")
        self._settle(b, x, v)
        self.status[b] = ck.STATUS_OK

    def _settle(self, b: int, x_m: np.ndarray, v_mps: np.ndarray) -> None:
        table, dx = self.road[self.road_index[b]], float(self.road_dx[self.road_index[b]])
        rest = [ck.car_rest_state(p, x_m=x_m[i], v_mps=v_mps[i]) for i, p in enumerate(self.cars[b])]
        # the road under every wheel of the platoon in one query: (front, rear) per car
        wheels = profile_height_m(table, dx, [w for s in rest for w in (s[ck.S_XWF], s[ck.S_XWR])], ck.T_Z)
        for i, p in enumerate(self.cars[b]):
            s = rest[i]
            # settle the car on the irregular road: wheels on the profile, the carbody on the
            # line through them (a rigid-body displacement of the static equilibrium); at
            # level-road heights the first substeps would bounce every car
            z_f, z_r = wheels[2 * i], wheels[2 * i + 1]
            pitch = -(z_f - z_r) / p.wheelbase_m  # pitch is positive nose-down
            s[ck.S_ZWF], s[ck.S_ZWR] = z_f, z_r
            s[ck.S_PITCH] = pitch
            s[ck.S_Z] = z_f + p.sprung_cg_to_front_axle_m * pitch
            self.state[:, b, i] = s
            self.state[ck.S_DEFL_F, b, i], self.state[ck.S_DEFL_R, b, i] = p.free_rolling_deflection_m()

    @property
    def positions_m(self) -> np.ndarray:
        return self.state[ck.S_X].copy()

    @property
    def speeds_mps(self) -> np.ndarray:
        return self.state[ck.S_VX].copy()

    def centre_of_mass_m(self) -> np.ndarray:
        """(B, N) position of each car's centre of mass (carbody and axles) along the route [m].

        The rigid-body coordinate a controller should feed back: the carbody alone carries the
        fore-aft suspension mode (about 20 Hz), which speed feedback at a 10 ms period excites."""
        position, speed = np.empty((2, self.n_platoons, self.n_cars))
        ck.centre_of_mass_kernel(self.state, self._mass_fraction, position, speed)
        return position

    def centre_of_mass_speed_mps(self) -> np.ndarray:
        """(B, N) speed of each car's centre of mass [m/s] (see :meth:`centre_of_mass_m`)."""
        position, speed = np.empty((2, self.n_platoons, self.n_cars))
        ck.centre_of_mass_kernel(self.state, self._mass_fraction, position, speed)
        return speed

    @property
    def mass_fraction(self) -> np.ndarray:
        """(3, B, N) mass fractions (carbody, front axle, rear axle) of each car, read-only: the
        weights of :func:`~platoon_env.dynamics.car_kernel.centre_of_mass_kernel`."""
        view = self._mass_fraction.view()
        view.flags.writeable = False
        return view

    def kernel_args(self) -> tuple:
        """``(state, params, road, road_dx, road_index)``: the live arrays that
        :func:`~platoon_env.dynamics.car_kernel.advance_car_platoons` takes first, for a compiled
        caller that runs the kernel itself through :meth:`run_kernel` (it may write ``state``
        only through the kernel)."""
        return self.state, self.params, self.road, self.road_dx, self.road_index

    def failure_message(self, b: int) -> str:
        return ck.STATUS_MESSAGES.get(int(self.status[b]), "unknown status")

    # ---- stepping ----
    def advance(self, drive_torque_nm, brake_torque_nm, duration_s: float, active=None) -> StepRecords:
        """Hold the wheel torques for ``duration_s`` (a whole number of steps) and integrate.

        ``drive_torque_nm`` (any sign: negative drives backwards) and ``brake_torque_nm`` (>= 0)
        are totals at the wheels per car, broadcastable to (B, N); they are split over the axles
        by ``front_drive_share`` and ``front_brake_share``. Returns the records of the call.
        A platoon whose state blows up is frozen and flagged in :attr:`status`. ``active``
        (B,) bool: only these platoons advance (the others are skipped inside the compiled
        call: their state does not change, their records repeat it).
        """
        drive, brake = checked_inputs(
            (self.n_platoons, self.n_cars),
            drive_torque_nm,
            "drive_torque_nm",
            brake_torque_nm,
            "brake_torque_nm",
            "N m",
        )
        state, params, road, road_dx, road_index = self.kernel_args()

        def call(n, dt, record_every, phase, records, status):
            return ck.advance_car_platoons(
                state, params, road, road_dx, road_index, drive, brake, n, dt, record_every, phase, records, status
            )

        return self.run_kernel(call, duration_s, active)

    def run_kernel(self, call, duration_s: float, active=None) -> StepRecords:
        """Advance by ``duration_s`` (a whole number of steps) through ``call(n_substeps, dt,
        record_every, phase, records, status) -> records written``, a caller of
        :func:`~platoon_env.dynamics.car_kernel.advance_car_platoons` on :meth:`kernel_args` with
        these arguments (:meth:`advance` calls it with checked torques; the plant computes the
        torques and runs the kernel in one compiled call). The clock, the records and the
        skipped platoons (``active``) as :meth:`advance`."""
        key = (duration_s, self.dt_s)
        n = self._substeps_of.get(key)
        if n is None:  # checked once per duration (an env advances by one control period)
            n = self._substeps_of[key] = whole_multiple(
                "CarPlatoonDynamics.advance", "duration_s", duration_s, self.dt_s
            )
        phase = self._substeps % self.record_every
        n_rec = (phase + n) // self.record_every
        records = np.zeros((self.n_platoons, self.n_cars, n_rec, ck.N_REC))
        status, restore = masked_status(self.status, active)
        written = call(n, self.dt_s, self.record_every, phase, records, status)
        restore(status)
        first = self._substeps // self.record_every + 1
        # sample k at step (first + k) * record_every: exact integers, then one product each (the
        # few samples of a control period in Python floats, which NumPy's array operations cost more than)
        step_s = self.dt_s
        if n_rec == 1:  # an env's control period at its record interval
            time_s = np.array([first * self.record_every * step_s])
        elif n_rec <= 8:
            time_s = np.array([(first + k) * self.record_every * step_s for k in range(n_rec)])
        else:
            time_s = np.arange(first, first + n_rec) * self.record_every * step_s
        self._substeps += n
        self.time_s = self._substeps * self.dt_s
        assert written == n_rec
        return StepRecords(time_s=time_s, data=records)
