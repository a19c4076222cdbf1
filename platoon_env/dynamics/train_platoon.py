"""The stateful front of the compiled rail kernel: B independent platoons of trains on tracks.

A platoon is ``n_trains`` trains of ``TrainParams.n_carriages`` carriages each, in one row of
``n_trains * n_carriages`` simulated carriages (the paper's basic unit); carriages of a train are
coupled by draft gears, adjacent trains are not. :class:`TrainPlatoonDynamics` validates every
input once per call and advances everything with one call of
:func:`~platoon_env.dynamics.rail_kernel.advance_train_platoons` per control period.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from .._validation import ParameterError, check_positive, check_range
from ..route import Route, RouteSamples, default_metro_line
from . import rail_kernel as rk
from .car_platoon import StepRecords
from .platoon_base import TablePoolMixin, checked_inputs, masked_status, profile_height_m, route_tables, whole_multiple
from .rail_params import ForceSplit, TrainParams, check_rail_step, distribute_train_force, distribute_train_force_arrays


def track_table(samples: RouteSamples) -> np.ndarray:
    """Kernel track table ``(n_points, rail_kernel.N_TABLE)`` from a sampled route."""
    table = np.empty((len(samples.x_m), rk.N_TABLE))
    table[:, rk.T_Z] = samples.irregularity_m
    table[:, rk.T_SLOPE] = np.gradient(samples.irregularity_m, samples.dx_m)
    table[:, rk.T_SIN] = samples.sin_grade
    table[:, rk.T_COS] = samples.cos_grade
    table[:, rk.T_CURV] = samples.curvature_1pm
    return table


@njit(cache=True)
def train_centre_of_mass_kernel(state, body_mass, n_per, position_out, speed_out):
    """Each train's centre of mass (all bodies of its ``n_per`` carriages) and its speed, in
    place: ``state`` (N_STATE, B, n_carriages), ``body_mass`` (4, B, n_carriages) (carbody, one
    bogie, one wheelset, carriage) [kg], outputs (B, n_trains) [m], [m/s]: the mean over the
    train's carriages of each carriage's centre of mass (identical carriages)."""
    for b in range(position_out.shape[0]):
        for t in range(position_out.shape[1]):
            sum_x = 0.0
            sum_v = 0.0
            for q in range(n_per):
                c = t * n_per + q
                mc, mb, mw, m = body_mass[0, b, c], body_mass[1, b, c], body_mass[2, b, c], body_mass[3, b, c]
                x = mc * state[rk.S_XC, b, c]
                v = mc * state[rk.S_VXC, b, c]
                for k in range(2):
                    x = x + mb * state[rk.S_BOGIE + 6 * k, b, c]
                    v = v + mb * state[rk.S_BOGIE + 6 * k + 3, b, c]
                for j in range(4):
                    x = x + mw * state[rk.S_WHEELSET + 5 * j, b, c]
                    v = v + mw * state[rk.S_WHEELSET + 5 * j + 2, b, c]
                sum_x += x / m
                sum_v += v / m
            position_out[b, t] = sum_x / n_per
            speed_out[b, t] = sum_v / n_per


class TrainPlatoonDynamics(TablePoolMixin):
    """``n_platoons`` platoons of ``n_trains`` identical trains on tracks.

    Args:
        train: the consist (default: 6-carriage metro T-M-M-M-M-T).
        n_trains: trains per platoon (>= 1).
        n_platoons: independent platoons advanced together (B).
        routes: one track for all platoons or one per platoon (default: the built-in metro line).
        dt_s: integration step [s] (default 1e-4), checked against the stiffest explicit mode.
        record_interval_s: record sampling interval [s], a whole multiple of ``dt_s``.
        track_grid_m: spacing of the track tables [m].
        irregularity_seeds: per-platoon irregularity seeds (None: the route's own).
        rail: "dry" or "wet" Polach set; default: the route's friction.
        implicit_creep: linearly implicit creep (default); False gives the explicit law (tests).
    """

    _table_attrs = ("track", "track_dx", "track_index")
    _table_of = staticmethod(track_table)

    def __init__(
        self,
        train: TrainParams | None = None,
        *,
        n_trains: int = 3,
        n_platoons: int = 1,
        routes: Route | Sequence[Route] | None = None,
        dt_s: float = 1e-4,
        record_interval_s: float = 0.01,
        track_grid_m: float = 0.1,
        irregularity_seeds: int | Sequence[int | None] | None = None,
        rail: str | None = None,
        implicit_creep: bool = True,
    ) -> None:
        self.train = train or TrainParams()
        if not isinstance(self.train, TrainParams):
            raise ParameterError(f"TrainPlatoonDynamics.train must be a TrainParams, got {type(train).__name__}")
        for name, value in (("n_trains", n_trains), ("n_platoons", n_platoons)):
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ParameterError(f"TrainPlatoonDynamics.{name} = {value!r} must be an integer >= 1")
        self.n_trains, self.n_platoons = int(n_trains), int(n_platoons)
        self.n_carriages = self.n_trains * self.train.n_carriages
        self.dt_s = check_positive("TrainPlatoonDynamics", "dt_s", dt_s, "s")
        # the suspension, contact and coupler modes bound the step with either creep treatment
        check_rail_step(self.train, self.dt_s)
        self.implicit_creep = bool(implicit_creep)
        self.record_every = whole_multiple("TrainPlatoonDynamics", "record_interval_s", record_interval_s, dt_s)
        self.record_interval_s = self.record_every * self.dt_s
        if routes is None:
            routes = default_metro_line()
        self.routes = [routes] * self.n_platoons if isinstance(routes, Route) else list(routes)
        if len(self.routes) != self.n_platoons or not all(isinstance(r, Route) for r in self.routes):
            raise ParameterError(f"TrainPlatoonDynamics.routes must be a Route or {self.n_platoons} Routes")
        if rail is not None and rail not in ("dry", "wet"):
            raise ParameterError(
                f"TrainPlatoonDynamics.rail = {rail!r} is not one of the allowed values ('dry', 'wet')"
            )
        for k, r in enumerate(self.routes):
            # a road route (or snow/ice) must not silently run as dry rail
            if r.kind != "track" or r.friction not in ("dry", "wet"):
                raise ParameterError(
                    f"TrainPlatoonDynamics.routes[{k}] = {r.name!r} (kind {r.kind!r}, friction {r.friction!r}) "
                    f"is not a track with dry or wet rail; allowed: kind 'track', friction 'dry' or 'wet'"
                )
        self.rail = [rail or r.friction for r in self.routes]
        self.track_grid_m = check_range("TrainPlatoonDynamics", "track_grid_m", track_grid_m, 0.01, 1.0, unit="m")
        n_per = self.train.n_carriages
        self.params = np.zeros((rk.N_PARAM, self.n_platoons, self.n_carriages))
        self.coupled = np.zeros((self.n_platoons, self.n_carriages), dtype=np.bool_)
        #: the parameters of every train (platoon b, train t): :meth:`set_train` changes one
        self.trains = [[self.train] * self.n_trains for _ in range(self.n_platoons)]
        # body masses of every carriage (carbody, bogie, wheelset, total), for the centres of mass
        self._body_mass = np.zeros((4, self.n_platoons, self.n_carriages))
        for b in range(self.n_platoons):
            for t in range(self.n_trains):
                self._write_train_params(b, t)
            self.coupled[b] = np.arange(self.n_carriages) % n_per < n_per - 1
        self.set_irregularity_seeds(irregularity_seeds)
        self.state = np.zeros((rk.N_STATE, self.n_platoons, self.n_carriages))
        self._substeps_of: dict = {}  # (duration, step) [s] -> its whole number of steps
        self.status = np.zeros(self.n_platoons, dtype=np.int64)
        self.time_s = 0.0
        self._substeps = 0
        self.reset()

    def _write_train_params(self, b: int, t: int) -> None:
        train = self.trains[b][t]
        n_per = train.n_carriages
        c = train.carriage
        self._body_mass[:, b, t * n_per : (t + 1) * n_per] = np.array(
            [c.carbody_mass_kg, c.bogie_mass_kg, c.wheelset_mass_kg, c.mass_kg]
        )[:, None]
        for q in range(n_per):
            self.params[:, b, t * n_per + q] = rk.rail_param_vector(
                train.carriage, train.layout[q] == "M", q == 0, train, rail=self.rail[b]
            )

    def set_train(self, b: int, t: int, train: TrainParams) -> None:
        """Give train ``t`` of platoon ``b`` the parameters ``train`` (the same layout and
        carriage geometry: masses, suspension, equipment may differ), checked against the step;
        the kernel uses them from the next :meth:`advance`."""
        if not isinstance(train, TrainParams):
            raise ParameterError(
                f"TrainPlatoonDynamics.set_train: train must be a TrainParams, got {type(train).__name__}"
            )
        if train.layout != self.train.layout or train.carriage.length_m != self.train.carriage.length_m:
            raise ParameterError(
                "TrainPlatoonDynamics.set_train: the layout and carriage length must stay "
                f"{self.train.layout!r} / {self.train.carriage.length_m} m"
            )
        check_rail_step(train, self.dt_s)
        self.trains[b][t] = train
        self._write_train_params(b, t)

    def set_rail(self, b: int, rail: str) -> None:
        """Platoon ``b`` runs on ``"dry"`` or ``"wet"`` rail (Polach's parameter set) from the next advance."""
        if rail not in ("dry", "wet"):
            raise ParameterError(
                f"TrainPlatoonDynamics.set_rail: rail = {rail!r} is not one of the allowed values ('dry', 'wet')"
            )
        self.rail[b] = rail
        for t in range(self.n_trains):
            self._write_train_params(b, t)

    def set_irregularity_seeds(self, seeds) -> None:
        """(Re)build the track tables with new irregularity realisations (one seed per platoon)."""
        self.track, self.track_dx, self.track_index, self.samples = route_tables(
            self.routes, seeds, self.track_grid_m, track_table
        )

    def default_positions(self, gap_m: float = 30.0) -> np.ndarray:
        """Carbody centres (n_carriages,): trains ``gap_m`` apart, the last carriage 10 m into the track."""
        length = self.train.carriage.length_m
        n_per = self.train.n_carriages
        x = np.empty(self.n_carriages)
        pos = 10.0 + 0.5 * length
        for i in reversed(range(self.n_carriages)):
            x[i] = pos
            pos += length + (gap_m if i % n_per == 0 else 0.0)
        return x

    def reset(self, x_m=None, v_mps=0.0, gap_m: float = 30.0) -> None:
        """Carriages at static equilibrium on the track at carbody centres ``x_m`` (B, N), speeds ``v_mps``."""
        if x_m is None:
            x_m = self.default_positions(gap_m)[None, :]
        x_m = np.broadcast_to(np.asarray(x_m, dtype=float), (self.n_platoons, self.n_carriages))
        v_mps = np.broadcast_to(np.asarray(v_mps, dtype=float), (self.n_platoons, self.n_carriages))
        if not (np.all(np.isfinite(x_m)) and np.all(np.isfinite(v_mps))):
            raise ParameterError("TrainPlatoonDynamics.reset: x_m and v_mps must be finite")
        for b in range(self.n_platoons):
            self._settle(b, x_m[b], v_mps[b])
        self.status[:] = rk.STATUS_OK
        self.time_s = 0.0
        self._substeps = 0

    def reset_platoon(self, b: int, x_m, v_mps=0.0) -> None:
        """Put the carriages of platoon ``b`` alone at static equilibrium on its track (carbody
        centres ``x_m`` (n_carriages,), speeds ``v_mps``); the other platoons and the clock are
        untouched."""
        x = np.broadcast_to(np.asarray(x_m, dtype=float), (self.n_carriages,))
        v = np.broadcast_to(np.asarray(v_mps, dtype=float), (self.n_carriages,))
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise ParameterError("TrainPlatoonDynamics.reset_platoon: x_m and v_mps must be finite")
        self._settle(b, x, v)
        self.status[b] = rk.STATUS_OK

    def _settle(self, b: int, x_m: np.ndarray, v_mps: np.ndarray) -> None:
        c = self.train.carriage  # the geometry (the same for every train)
        hb, hw = 0.5 * c.bogie_centre_spacing_m, 0.5 * c.wheelset_spacing_m
        table, dx = self.track[self.track_index[b]], float(self.track_dx[self.track_index[b]])
        for i in range(self.n_carriages):
            s = rk.carriage_rest_state(c, x_m=x_m[i], v_mps=v_mps[i])
            # settle the carriage on the irregular track: wheelsets on the rail profile, each
            # bogie and the carbody on the line through what carries them (a rigid-body
            # displacement of the static equilibrium). At level-track heights an 80 MN/m
            # contact turns a millimetre of irregularity into a 300 kN wheel-load spike
            z_w = profile_height_m(table, dx, [s[rk.S_WHEELSET + 5 * j + rk.W_X] for j in range(4)], rk.T_Z)
            z_b = []
            for k in range(2):
                o = rk.S_BOGIE + 6 * k
                zf, zr = z_w[2 * k], z_w[2 * k + 1]
                s[o + rk.B_Z] = 0.5 * (zf + zr)
                s[o + rk.B_TH] = -(zf - zr) / (2.0 * hw)  # pitch is positive nose-down
                z_b.append(s[o + rk.B_Z])
            for j in range(4):
                s[rk.S_WHEELSET + 5 * j + rk.W_Z] = z_w[j]
            s[rk.S_ZC] = 0.5 * (z_b[0] + z_b[1])
            s[rk.S_THC] = -(z_b[0] - z_b[1]) / (2.0 * hb)
            self.state[:, b, i] = s

    @property
    def positions_m(self) -> np.ndarray:
        return self.state[rk.S_XC].copy()

    @property
    def speeds_mps(self) -> np.ndarray:
        return self.state[rk.S_VXC].copy()

    def train_speeds_mps(self) -> np.ndarray:
        """(B, n_trains) mean carbody speed of each train."""
        return self.state[rk.S_VXC].reshape(self.n_platoons, self.n_trains, -1).mean(axis=2)

    def _train_centres(self) -> tuple[np.ndarray, np.ndarray]:
        position, speed = np.empty((2, self.n_platoons, self.n_trains))
        train_centre_of_mass_kernel(self.state, self._body_mass, self.train.n_carriages, position, speed)
        return position, speed

    def train_centre_of_mass_m(self) -> np.ndarray:
        """(B, n_trains) position of each train's centre of mass (all bodies) [m].

        The rigid-body coordinate a spacing controller should feed back: a single carriage's
        position carries the coupler and suspension modes of the train, and feeding it back
        to traction applied on other carriages (non-collocated) drives those modes."""
        return self._train_centres()[0]

    def train_centre_of_mass_speed_mps(self) -> np.ndarray:
        """(B, n_trains) speed of each train's centre of mass [m/s]."""
        return self._train_centres()[1]

    @property
    def body_mass(self) -> np.ndarray:
        """(4, B, n_carriages) masses (carbody, one bogie, one wheelset, carriage) [kg], read-only:
        the weights of :func:`train_centre_of_mass_kernel`."""
        view = self._body_mass.view()
        view.flags.writeable = False
        return view

    def kernel_args(self) -> tuple:
        """``(state, params, track, track_dx, track_index, coupled)``: the live arrays that
        :func:`~platoon_env.dynamics.rail_kernel.advance_train_platoons` takes first, for a
        compiled caller that runs the kernel itself through :meth:`run_kernel`."""
        return self.state, self.params, self.track, self.track_dx, self.track_index, self.coupled

    def failure_message(self, b: int) -> str:
        return rk.STATUS_MESSAGES.get(int(self.status[b]), "unknown status")

    def carriage_masses_kg(self) -> np.ndarray:
        """(B, n_trains) mass of one carriage of each train [kg] (its friction brake's load)."""
        return np.array([[train.carriage.mass_kg for train in row] for row in self.trains])

    def carriage_forces(self, demand_n, speed_mps=None, carriage_mass_kg=None) -> tuple[np.ndarray, np.ndarray]:
        """Per-carriage (traction - dynamic brake, friction brake) forces (B, n_carriages) [N]
        from train demands (B, n_trains) [N], in one array operation
        (:func:`~platoon_env.dynamics.rail_params.distribute_train_force_arrays`); ``speed_mps``
        (default: each train's centre-of-mass speed) and ``carriage_mass_kg`` (default:
        :meth:`carriage_masses_kg`) may be given by a caller that has them."""
        demand = np.broadcast_to(np.asarray(demand_n, dtype=float), (self.n_platoons, self.n_trains))
        speeds = self.train_speeds_mps() if speed_mps is None else speed_mps
        mass = self.carriage_masses_kg() if carriage_mass_kg is None else carriage_mass_kg
        traction, dynamic, friction = distribute_train_force_arrays(self.train, demand, speeds, mass)
        shape = (self.n_platoons, self.n_carriages)
        return (traction - dynamic).reshape(shape), np.ascontiguousarray(friction).reshape(shape)

    def distribute(self, demand_n) -> tuple[np.ndarray, np.ndarray, list[list[ForceSplit]]]:
        """:meth:`carriage_forces` at the trains' speeds, with each train's
        :class:`~platoon_env.dynamics.rail_params.ForceSplit` (B x n_trains; for inspection and
        tests: a loop over the trains)."""
        demand = np.broadcast_to(np.asarray(demand_n, dtype=float), (self.n_platoons, self.n_trains))
        speeds = self.train_speeds_mps()
        trac, fric = self.carriage_forces(demand, speeds)
        splits = [
            [
                distribute_train_force(self.trains[b][t], float(demand[b, t]), float(speeds[b, t]))
                for t in range(self.n_trains)
            ]
            for b in range(self.n_platoons)
        ]
        return trac, fric, splits

    def advance(self, traction_force_n, brake_force_n, duration_s: float, active=None) -> StepRecords:
        """Hold per-carriage forces at the rail for ``duration_s`` and integrate.

        ``traction_force_n`` (B, N): traction (> 0) or dynamic brake (< 0) of motor carriages
        (ignored on trailers); ``brake_force_n`` (B, N, >= 0): friction brake. ``active`` (B,)
        bool: only these platoons advance (the others are skipped inside the compiled call).
        """
        trac, fric = checked_inputs(
            (self.n_platoons, self.n_carriages),
            traction_force_n,
            "traction_force_n",
            brake_force_n,
            "brake_force_n",
            "N",
        )
        n = whole_multiple("TrainPlatoonDynamics.advance", "duration_s", duration_s, self.dt_s)
        return self.integrate_substeps(trac, fric, n, active)

    def integrate_substeps(
        self, traction_force_n: np.ndarray, brake_force_n: np.ndarray, n_substeps: int, active=None
    ) -> StepRecords:
        """:meth:`advance` for ``n_substeps`` steps of ``dt_s`` without its input checks: the
        forces must be finite float64 arrays (B, N), the brake forces >= 0 (as :meth:`advance`
        leaves them). For callers that advance checked inputs in many short calls (a train
        split across MPI ranks, :mod:`platoon_env.parallel.split`), where the checks would cost
        more than the integration."""
        return self._run(self.kernel_call(traction_force_n, brake_force_n), int(n_substeps), active)

    def kernel_call(self, traction_force_n: np.ndarray, brake_force_n: np.ndarray):
        """``call(n_substeps, dt, record_every, phase, implicit, records, status) -> records
        written``: :func:`~platoon_env.dynamics.rail_kernel.advance_train_platoons` on this
        front's :meth:`kernel_args` with these carriage forces (finite float64 (B, N), brakes
        >= 0), for :meth:`run_kernel` (the plant computes the forces in its own compiled call
        and runs the kernel on its own through this)."""
        state, params, track, track_dx, track_index, coupled = self.kernel_args()
        trac, fric = traction_force_n, brake_force_n

        def call(n, dt, record_every, phase, implicit, records, status):
            return rk.advance_train_platoons(
                state,
                params,
                track,
                track_dx,
                track_index,
                coupled,
                trac,
                fric,
                n,
                dt,
                record_every,
                phase,
                implicit,
                records,
                status,
            )

        return call

    def run_kernel(self, call, duration_s: float, active=None) -> StepRecords:
        """Advance by ``duration_s`` (a whole number of steps) through ``call(n_substeps, dt,
        record_every, phase, implicit, records, status) -> records written``, a caller of
        :func:`~platoon_env.dynamics.rail_kernel.advance_train_platoons` on :meth:`kernel_args`
        with these arguments (the plant distributes the forces and runs the kernel in one
        compiled call). The clock, the records and the skipped platoons as :meth:`advance`."""
        key = (duration_s, self.dt_s)
        n = self._substeps_of.get(key)
        if n is None:  # checked once per duration (an env advances by one control period)
            n = self._substeps_of[key] = whole_multiple(
                "TrainPlatoonDynamics.advance", "duration_s", duration_s, self.dt_s
            )
        return self._run(call, n, active)

    def _run(self, call, n: int, active) -> StepRecords:
        phase = self._substeps % self.record_every
        n_rec = (phase + n) // self.record_every
        records = np.zeros((self.n_platoons, self.n_carriages, n_rec, rk.N_REC))
        status, restore = masked_status(self.status, active)
        written = call(n, self.dt_s, self.record_every, phase, 1 if self.implicit_creep else 0, records, status)
        restore(status)
        first = self._substeps // self.record_every + 1
        time_s = (first + np.arange(n_rec)) * self.record_interval_s
        self._substeps += n
        self.time_s = self._substeps * self.dt_s
        assert written == n_rec
        return StepRecords(time_s=time_s, data=records, channels=rk.RECORD_NAMES)
