"""The stateful front of the compiled rail kernel: B independent platoons of trains on tracks.

A platoon is ``n_trains`` trains of ``TrainParams.n_carriages`` carriages each, in one row of
``n_trains * n_carriages`` simulated carriages (the paper's basic unit); carriages of a train are
coupled by draft gears, adjacent trains are not. :class:`TrainPlatoonDynamics` validates every
input once per call and advances everything with one call of
:func:`~platoon_env.dynamics.rail_kernel.advance_train_platoons` per control period.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .._validation import ParameterError, check_positive, check_range
from ..route import Route, RouteSamples, default_metro_line
from . import rail_kernel as rk
from .car_platoon import StepRecords
from .platoon_base import checked_inputs, profile_height_m, route_tables, whole_multiple
from .rail_params import ForceSplit, TrainParams, check_rail_step, distribute_train_force


def track_table(samples: RouteSamples) -> np.ndarray:
    """Kernel track table ``(n_points, rail_kernel.N_TABLE)`` from a sampled route."""
    table = np.empty((len(samples.x_m), rk.N_TABLE))
    table[:, rk.T_Z] = samples.irregularity_m
    table[:, rk.T_SLOPE] = np.gradient(samples.irregularity_m, samples.dx_m)
    table[:, rk.T_SIN] = samples.sin_grade
    table[:, rk.T_COS] = samples.cos_grade
    table[:, rk.T_CURV] = samples.curvature_1pm
    return table


class TrainPlatoonDynamics:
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
            raise ParameterError(f"TrainPlatoonDynamics.rail = {rail!r} is not one of the allowed values ('dry', 'wet')")
        for k, r in enumerate(self.routes):
            # a road route (or snow/ice) must not silently run as dry rail
            if r.kind != "track" or r.friction not in ("dry", "wet"):
                raise ParameterError(
                    f"TrainPlatoonDynamics.routes[{k}] = {r.name!r} (kind {r.kind!r}, friction {r.friction!r}) "
                    f"is not a track with dry or wet rail; allowed: kind 'track', friction 'dry' or 'wet'")
        self.rail = [rail or r.friction for r in self.routes]
        self.track_grid_m = check_range("TrainPlatoonDynamics", "track_grid_m", track_grid_m, 0.01, 1.0, unit="m")
        n_per = self.train.n_carriages
        self.params = np.zeros((rk.N_PARAM, self.n_platoons, self.n_carriages))
        self.coupled = np.zeros((self.n_platoons, self.n_carriages), dtype=np.bool_)
        for b in range(self.n_platoons):
            for i in range(self.n_carriages):
                pos = i % n_per
                self.params[:, b, i] = rk.rail_param_vector(self.train.carriage, self.train.layout[pos] == "M",
                                                            pos == 0, self.train, rail=self.rail[b])
                self.coupled[b, i] = pos < n_per - 1
        self.set_irregularity_seeds(irregularity_seeds)
        self.state = np.zeros((rk.N_STATE, self.n_platoons, self.n_carriages))
        self.status = np.zeros(self.n_platoons, dtype=np.int64)
        self.time_s = 0.0
        self._substeps = 0
        self.reset()

    def set_irregularity_seeds(self, seeds) -> None:
        """(Re)build the track tables with new irregularity realisations (one seed per platoon)."""
        self.track, self.track_dx, self.track_index, self.samples = route_tables(
            self.routes, seeds, self.track_grid_m, track_table)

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
        c = self.train.carriage
        hb, hw = 0.5 * c.bogie_centre_spacing_m, 0.5 * c.wheelset_spacing_m
        for b in range(self.n_platoons):
            table, dx = self.track[self.track_index[b]], float(self.track_dx[self.track_index[b]])
            for i in range(self.n_carriages):
                s = rk.carriage_rest_state(c, x_m=x_m[b, i], v_mps=v_mps[b, i])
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
        self.status[:] = rk.STATUS_OK
        self.time_s = 0.0
        self._substeps = 0

    @property
    def positions_m(self) -> np.ndarray:
        return self.state[rk.S_XC].copy()

    @property
    def speeds_mps(self) -> np.ndarray:
        return self.state[rk.S_VXC].copy()

    def train_speeds_mps(self) -> np.ndarray:
        """(B, n_trains) mean carbody speed of each train."""
        return self.state[rk.S_VXC].reshape(self.n_platoons, self.n_trains, -1).mean(axis=2)

    def _train_mean(self, carbody: int, bogie: int, wheelset: int) -> np.ndarray:
        c = self.train.carriage
        m = c.mass_kg
        total = c.carbody_mass_kg * self.state[carbody]
        for k in range(2):
            total = total + c.bogie_mass_kg * self.state[rk.S_BOGIE + 6 * k + bogie]
        for j in range(4):
            total = total + c.wheelset_mass_kg * self.state[rk.S_WHEELSET + 5 * j + wheelset]
        return (total / m).reshape(self.n_platoons, self.n_trains, -1).mean(axis=2)

    def train_centre_of_mass_m(self) -> np.ndarray:
        """(B, n_trains) position of each train's centre of mass (all bodies) [m].

        The rigid-body coordinate a spacing controller should feed back: a single carriage's
        position carries the coupler and suspension modes of the train, and feeding it back
        to traction applied on other carriages (non-collocated) drives those modes."""
        return self._train_mean(rk.S_XC, 0, 0)

    def train_centre_of_mass_speed_mps(self) -> np.ndarray:
        """(B, n_trains) speed of each train's centre of mass [m/s]."""
        return self._train_mean(rk.S_VXC, 3, 2)

    def failure_message(self, b: int) -> str:
        return rk.STATUS_MESSAGES.get(int(self.status[b]), "unknown status")

    def distribute(self, demand_n) -> tuple[np.ndarray, np.ndarray, list[list[ForceSplit]]]:
        """Per-carriage (traction - dynamic brake, friction brake) forces from train demands (B, n_trains) [N]."""
        demand = np.broadcast_to(np.asarray(demand_n, dtype=float), (self.n_platoons, self.n_trains))
        speeds = self.train_speeds_mps()
        n_per = self.train.n_carriages
        trac = np.zeros((self.n_platoons, self.n_carriages))
        fric = np.zeros((self.n_platoons, self.n_carriages))
        splits = []
        for b in range(self.n_platoons):
            row = []
            for t in range(self.n_trains):
                s = distribute_train_force(self.train, float(demand[b, t]), float(speeds[b, t]))
                sl = slice(t * n_per, (t + 1) * n_per)
                trac[b, sl] = np.asarray(s.traction_n) - np.asarray(s.dynamic_brake_n)
                fric[b, sl] = s.friction_brake_n
                row.append(s)
            splits.append(row)
        return trac, fric, splits

    def advance(self, traction_force_n, brake_force_n, duration_s: float) -> StepRecords:
        """Hold per-carriage forces at the rail for ``duration_s`` and integrate.

        ``traction_force_n`` (B, N): traction (> 0) or dynamic brake (< 0) of motor carriages
        (ignored on trailers); ``brake_force_n`` (B, N, >= 0): friction brake.
        """
        trac, fric = checked_inputs((self.n_platoons, self.n_carriages), traction_force_n, "traction_force_n",
                                    brake_force_n, "brake_force_n", "N")
        n = whole_multiple("TrainPlatoonDynamics.advance", "duration_s", duration_s, self.dt_s)
        return self.integrate_substeps(trac, fric, n)

    def integrate_substeps(self, traction_force_n: np.ndarray, brake_force_n: np.ndarray,
                           n_substeps: int) -> StepRecords:
        """:meth:`advance` for ``n_substeps`` steps of ``dt_s`` without its input checks: the
        forces must be finite float64 arrays (B, N), the brake forces >= 0 (as :meth:`advance`
        leaves them). For callers that advance checked inputs in many short calls (a train
        split across MPI ranks, :mod:`platoon_env.parallel.split`), where the checks would cost
        more than the integration."""
        trac, fric, n = traction_force_n, brake_force_n, int(n_substeps)
        phase = self._substeps % self.record_every
        n_rec = (phase + n) // self.record_every
        records = np.zeros((self.n_platoons, self.n_carriages, n_rec, rk.N_REC))
        written = rk.advance_train_platoons(self.state, self.params, self.track, self.track_dx, self.track_index,
                                            self.coupled, trac, fric, n, self.dt_s, self.record_every, phase,
                                            1 if self.implicit_creep else 0, records, self.status)
        first = self._substeps // self.record_every + 1
        time_s = (first + np.arange(n_rec)) * self.record_interval_s
        self._substeps += n
        self.time_s = self._substeps * self.dt_s
        assert written == n_rec
        return StepRecords(time_s=time_s, data=records, channels=rk.RECORD_NAMES)
