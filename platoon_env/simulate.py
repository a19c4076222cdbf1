"""Simulation drivers behind the ``platoon simulate`` command.

Each driver closes the control loop once per control period (default 10 ms) around one call of
the compiled dynamics, records at 100 Hz to an HDF5 file and writes ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._validation import ParameterError, check_choice, check_nonnegative, check_positive, check_range
from .control.actuators import actuate_acceleration, car_actuation, check_actuator_lag
from .control.cruise import CAR_DRIVE_MODES, LeaderCruiseControl
from .control.membership import (  # noqa: F401 (JOIN_OFFSET_M: the driver's public name)
    JOIN_OFFSET_M,
    Membership,
    MembershipEvent,
    check_events,
    joiners_of,
    lane_demand_kernel,
    start_positions,
)
from .control.supervision import SpeedSupervision, overspeed_mps, violation_stats
from .dynamics.car_params import CarParams
from .dynamics.car_platoon import CarPlatoonDynamics
from .dynamics.feasibility import check_route_feasible
from .io.records import software_versions, write_run_hdf5
from .parallel import platoon_dynamics
from .plant import CarPlant, TrainPlant
from .route import Route, default_metro_line, default_road
from .route.io import route_to_dict


def simulate_single_car(
    out_dir: str | Path = "runs/car",
    *,
    route: Route | None = None,
    car: CarParams | None = None,
    duration_s: float | None = None,
    seed: int = 2022,
    irregularity: bool = True,
    dt_s: float = 1e-4,
    control_period_s: float = 0.01,
    drive_mode: str = "normal",
    car_length_m: float = 4.9,
    progress: bool = True,
) -> dict:
    """One car on ``route`` (default: the built-in 10 km road) under the leader cruise control.

    Runs until the car reaches the route end, or for ``duration_s``. Writes
    ``out_dir/records.h5`` and ``out_dir/summary.json``; returns the summary.
    """
    route, car, plant, cruise = _car_run_setup(
        route, car, 1, irregularity, seed, dt_s, drive_mode, car_length_m, control_period_s
    )
    sim = plant.sim
    plant.reset()
    front_offset = car_length_m / 2.0  # the records' x is the CG: the front bumper is ahead of it
    n_steps = _n_control_steps(duration_s, control_period_s)
    chunks = []
    t_wall = time.perf_counter()
    bar = _progress(n_steps, progress)
    for _ in range(n_steps):
        x, v = sim.positions_m[0, 0], sim.speeds_mps[0, 0]
        if duration_s is None and x >= route.length_m:
            break
        act = car_actuation(car, cruise.force_demand(x + front_offset, v, control_period_s), v)
        chunks.append(sim.advance(act.drive_torque_nm, act.brake_torque_nm, control_period_s))
        if sim.status[0] != 0:
            break
        bar.update(1)
    bar.close()
    wall = time.perf_counter() - t_wall
    time_s = np.concatenate([c.time_s for c in chunks])
    data = np.concatenate([c.data[0, 0] for c in chunks], axis=0)
    channels = {name: data[:, k] for k, name in enumerate(chunks[0].channels)}
    x = channels["x_m"]
    # a limit holds from where the front reaches it until the rear has cleared it
    limit = np.minimum(
        np.asarray(route.speed_limit_at(x + front_offset)),
        np.asarray(route.speed_limit_at(x + front_offset - car_length_m)),
    )
    over = channels["v_mps"] > limit
    summary = {
        "case": "single car, leader cruise control",
        "drive_mode": drive_mode,
        "route": route.name,
        "seed": seed,
        "irregularity": irregularity,
        "sim_time_s": float(time_s[-1]),
        "wall_time_s": wall,
        "real_time_factor": float(time_s[-1] / wall),
        "distance_m": float(x[-1] - x[0]),
        "max_speed_mps": float(channels["v_mps"].max()),
        "speed_limit_violation_time_s": float(over.sum() * 0.01),
        "max_abs_ax_mps2": float(np.abs(channels["ax_mps2"]).max()),
        "rms_az_mps2": float(np.sqrt(np.mean(channels["az_mps2"] ** 2))),
        "max_tyre_fz_front_n": float(channels["tyre_fz_front_n"].max()),
        "min_tyre_fz_front_n": float(channels["tyre_fz_front_n"].min()),
        "max_abs_tyre_fx_front_n": float(np.abs(channels["tyre_fx_front_n"]).max()),
        "status": sim.failure_message(0),
        "numerical_failure": bool(sim.status[0] != 0),
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metadata = {
        "summary": summary,
        "car": car,
        "dt_s": dt_s,
        "control_period_s": control_period_s,
        "versions": software_versions(),
        "route_length_m": route.length_m,
    }
    write_run_hdf5(out / "records.h5", time_s, {"car_0": channels}, metadata)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _car_run_setup(
    route,
    car,
    n_cars,
    irregularity,
    seed,
    dt_s,
    drive_mode,
    car_length_m,
    control_period_s,
    parallel=None,
    out_dir=None,
):
    """Route (smoothed if asked), car, the plant over the dynamics (``parallel``: backend, see
    :func:`platoon_env.parallel.platoon_dynamics`) and the leader's cruise control of a car run."""
    route = route or default_road()
    if not irregularity:
        route = route.with_irregularity(None)
    car = car or CarParams()
    if route.friction != "dry":  # a wet (snowy, icy) road: the tyres on that surface
        car = car.on_surface(route.friction)
    check_choice("simulate", "drive_mode", drive_mode, tuple(CAR_DRIVE_MODES))
    check_route_feasible(route, car, traction_fraction=LeaderCruiseControl.DEFAULT_TRACTION_RESERVE, owner="simulate")
    sim = platoon_dynamics(
        parallel,
        CarPlatoonDynamics,
        car,
        n_cars=n_cars,
        routes=route,
        dt_s=dt_s,
        record_interval_s=0.01,
        irregularity_seeds=seed if irregularity else None,
        out_dir=out_dir,
    )
    plant = CarPlant(sim, car, control_period_s, car_length_m)
    return route, car, plant, plant.leader_cruise(route, CAR_DRIVE_MODES[drive_mode])


def _check_events(events, n_cars: int) -> tuple[MembershipEvent, ...]:
    return check_events(events, n_cars, "simulate_car_platoon.events")


LEADER_EVENTS = ("emergency-brake",)


@dataclasses.dataclass
class EmergencyBrake:
    """The leader's emergency brake during a run: from ``time_s`` or, with ``time_s`` None, from
    the first moment the leader runs within 0.5 m/s of its top speed on the route (the highest
    limit less the drive mode's margin). ``kind`` None: no event."""

    kind: str | None
    time_s: float | None
    top_speed_mps: float
    triggered_at_s: float | None = None
    trigger_speed_mps: float | None = None
    active: bool = False

    @classmethod
    def checked(cls, kind: str | None, time_s: float | None, route: Route, margin_mps: float):
        if kind is not None:
            check_choice("simulate", "leader_event", kind, LEADER_EVENTS)
        if time_s is not None:
            check_nonnegative("simulate", "leader_event_time_s", time_s, "s")
            if kind is None:
                raise ParameterError(
                    "simulate: leader_event_time_s is given but leader_event is None; "
                    f"allowed leader_event values: {', '.join(LEADER_EVENTS)}"
                )
        return cls(kind, time_s, float(np.max(route.speed_limit_mps)) - margin_mps)

    def update(self, t_s: float, leader_speed_mps: float) -> None:
        if self.kind is None or self.active:
            return
        due = (t_s >= self.time_s - 1e-9) if self.time_s is not None else leader_speed_mps >= self.top_speed_mps - 0.5
        if due:
            self.active, self.triggered_at_s, self.trigger_speed_mps = True, t_s, float(leader_speed_mps)

    #: a vehicle below this speed [m/s] is at rest (the carbody rocks on its suspension after a
    #: stop, a few cm/s either way)
    STANDSTILL_MPS = 0.05

    def all_stopped(self, speeds_mps) -> bool:
        """Every vehicle at rest after the emergency brake (the run can end)."""
        return self.active and float(np.max(np.abs(speeds_mps))) < self.STANDSTILL_MPS

    def summary(self, time_s: np.ndarray, leader_x_m: np.ndarray, leader_v_mps: np.ndarray) -> dict:
        """Trigger time and speed; the leader's stopping time and distance (to the first sample
        below :attr:`STANDSTILL_MPS`) and its mean deceleration ``v0^2 / (2 d)``."""
        if self.kind is None:
            return {}
        out = {"kind": self.kind, "requested_time_s": self.time_s, "triggered": self.active}
        if self.active:
            k = min(int(np.searchsorted(time_s, self.triggered_at_s + 1e-9)), time_s.size - 1)
            stopped = np.flatnonzero(leader_v_mps[k:] < self.STANDSTILL_MPS)
            out.update(triggered_at_s=self.triggered_at_s, trigger_speed_mps=self.trigger_speed_mps)
            if stopped.size:
                j = k + int(stopped[0])
                distance = float(leader_x_m[j] - leader_x_m[k])
                out.update(
                    leader_stopping_distance_m=distance,
                    leader_stopping_time_s=float(time_s[j] - time_s[k]),
                    leader_mean_decel_mps2=float(leader_v_mps[k] ** 2 / (2.0 * max(distance, 1e-9))),
                )
        return out


def _supervision(supervision, mode):
    """The run's speed supervision: "default" (the drive mode's), None (off) or a SpeedSupervision."""
    if isinstance(supervision, str):
        check_choice("simulate", "supervision", supervision, ("default",))
        return SpeedSupervision.for_mode(mode)
    if supervision is not None and not isinstance(supervision, SpeedSupervision):
        raise ParameterError(
            f"simulate: supervision must be 'default', None or a SpeedSupervision, got {type(supervision).__name__}"
        )
    return supervision


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def _progress(total: int, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="step", mininterval=1.0, desc="simulating")


# ---------------------------------------------------------------------------------------------
# Platoon of cars: the paper's Fig. 4 master loop
# ---------------------------------------------------------------------------------------------

#: Time headway [s] of the controllers that are defined only with one (ACC, Ploeg's CACC), used
#: when the run asks for constant spacing: their published defaults (Plexe's ACC, Ploeg 2011).
CONTROLLER_HEADWAY_S = {"acc": 1.2, "ploeg": 0.7}


def _run_headway(controller: str, headway_s: float) -> float:
    """The headway the run uses: the one asked for, or the controller's own if it needs one."""
    check_nonnegative("simulate", "headway_s", headway_s, "s")
    return headway_s if headway_s > 0.0 else CONTROLLER_HEADWAY_S.get(controller, 0.0)


def _spacing_policy(spacing_m: float, headway_s: float):
    """Constant spacing ``spacing_m``, or with ``headway_s > 0`` a constant time headway whose
    standstill distance is ``spacing_m`` (desired distance ``spacing_m + headway_s v``)."""
    from .control import ConstantSpacing, ConstantTimeHeadway

    check_nonnegative("simulate", "headway_s", headway_s, "s")
    if headway_s > 0.0:
        return ConstantTimeHeadway(standstill_m=spacing_m, headway_s=headway_s)
    return ConstantSpacing(spacing_m)


def _follower_control(
    controller: str, topology, spacing_m: float, headway_s: float, delay_s: float, packet_loss: float, seed: int
):
    """The followers' side of a run: the headway it uses (errors are measured against it), the
    spacing controller and the V2V channel (None: ideal)."""
    from .control import CommunicationChannel

    # checked here, not only by the channel: an ideal run builds none, and a negative delay
    # must not pass as an ideal channel
    check_range("simulate", "delay_s", delay_s, 0.0, 2.0, unit="s")
    check_range("simulate", "packet_loss", packet_loss, 0.0, 1.0, hi_open=True)
    headway_s = _run_headway(controller, headway_s)
    law = make_spacing_controller(controller, topology, _spacing_policy(spacing_m, headway_s))
    channel = None
    if delay_s > 0.0 or packet_loss > 0.0:
        channel = CommunicationChannel(delay_s=delay_s, packet_loss=packet_loss, seed=seed)
    return headway_s, law, channel


def _n_control_steps(duration_s: float | None, control_period_s: float) -> int:
    """Control steps of a run: ``duration_s``, or at most an hour when it runs to the route end;
    at least one (a period and a duration that are not positive are errors naming them)."""
    check_range("simulate", "control_period_s", control_period_s, 0.0, 1.0, lo_open=True, unit="s")
    if duration_s is not None:
        check_positive("simulate", "duration_s", duration_s, "s")
    return max(1, int(round((duration_s if duration_s is not None else 3600.0) / control_period_s)))


def make_spacing_controller(name: str, topology, policy):
    """The follower controller by name: 'adaptive' (the paper's law), 'acc', 'path', 'ploeg'."""
    from .control import ACC, MULTIBODY_LAW_PARAMS, AdaptiveSpacingLaw, PathCACC, PloegCACC

    check_choice("simulate", "controller", name, ("adaptive", "acc", "path", "ploeg"))
    if name == "adaptive":
        return AdaptiveSpacingLaw(topology, policy, MULTIBODY_LAW_PARAMS)
    if name == "acc":
        return ACC(topology, policy)
    if name == "path":
        return PathCACC(topology, policy)
    return PloegCACC(topology, policy)


def _follower_demands(
    law, channel, x, v, accel, membership: Membership, spacing_m: float, t: float, control_period_s: float
) -> np.ndarray:
    """Acceleration demands (V - 1,) of the car driver's followers: the spacing law for the
    members (what they receive through the channel), the adjacent lane's speed loop
    (:func:`~platoon_env.control.membership.lane_demand_kernel`) for the cars outside."""
    from .control import Received

    m = np.asarray(membership.members(0))
    states = np.stack([x[m], v[m], accel[m]], axis=1)
    received = Received.from_platoon(states[0], states[1:], law.topology, channel=channel, t_s=t)
    a_demand = np.empty((1, len(x) - 1))
    a_demand[0, m[1:] - 1] = law.step(received, control_period_s)
    lane_demand_kernel(
        x[None, :], v[None, :], membership.member, membership.lane_target_mps, spacing_m, 0.0, _ONE, a_demand
    )
    return a_demand[0]


_ONE = np.ones(1, dtype=bool)


def _leader_force(
    plant,
    cruise,
    route,
    emergency,
    rear_m: float,
    front_m: float,
    v_all: np.ndarray,
    control_period_s: float,
    members=None,
) -> float:
    """The leader's T/B force [N] of one control period (both drivers): its full brake during an
    emergency brake, else the platoon-aware cruise control (the limits from its front back to the
    platoon's rear ``rear_m``, the acceleration every member can follow with its traction reserve
    on the worst grade along the platoon; ``members`` (V,) bool, default all)."""
    v0 = float(v_all[0, 0])
    if emergency.active:
        return -float(plant.max_brake_force_n(v_all)[0, 0])
    ceiling = float(
        plant.accel_ceiling_mps2(
            route,
            [rear_m],
            [front_m],
            [max(v0, 0.0) * cruise.mode.preview_s],
            v_all,
            cruise.traction_reserve,
            vehicles=None if members is None else members[None, :],
        )[0]
    )
    return cruise.force_demand(front_m, v0, control_period_s, rear_m=rear_m, accel_ceiling_mps2=ceiling)


def _supervised_actuation(
    plant,
    supervision,
    route,
    emergency,
    mode,
    leader_force: float,
    a_demand,
    rear_m,
    front_m,
    v_all,
    actuator,
    control_period_s: float,
    jerk_limit: bool,
    actuator_lag_s: float,
):
    """Speed supervision of every vehicle, then the followers' actuators (both drivers): caps the
    followers' demands and the leader's force below each vehicle's permitted speed, rate limits
    (``jerk_limit``) and lags (``actuator_lag_s``) the followers' commands (``actuator``: their
    ``[command, lag state]``, updated in place). Returns ``(leader_force, delivered (V - 1,))``.
    In an emergency the followers may brake as hard as their brakes allow, with no jerk limit."""
    if supervision is not None:
        cap = supervision.accel_cap_mps2(route, rear_m, front_m, v_all[0])
        a_demand = np.minimum(a_demand, cap[1:])
        if not emergency.active:
            leader_force = min(leader_force, float(plant.feedforward_force_n(cap[None, :1], v_all, slice(0, 1))[0, 0]))
    actuator[0], delivered, actuator[1] = actuate_acceleration(
        a_demand,
        actuator[0],
        actuator[1],
        max_accel_mps2=mode.max_accel_mps2,
        max_decel_mps2=np.inf if emergency.active else mode.max_decel_mps2,
        period_s=control_period_s,
        max_jerk_mps3=mode.max_jerk_mps3 if jerk_limit and not emergency.active else None,
        lag_s=actuator_lag_s,
    )
    return leader_force, delivered


def simulate_car_platoon(
    out_dir: str | Path | None = "runs/car_platoon",
    *,
    n_cars: int = 6,
    topology: str = "PF",
    controller: str = "adaptive",
    route: Route | None = None,
    car: CarParams | None = None,
    duration_s: float | None = None,
    seed: int = 2022,
    irregularity: bool = True,
    dt_s: float = 1e-4,
    control_period_s: float = 0.01,
    spacing_m: float = 12.0,
    headway_s: float = 0.0,
    delay_s: float = 0.0,
    packet_loss: float = 0.0,
    drive_mode: str = "normal",
    car_length_m: float = 4.9,
    events: Sequence[MembershipEvent] = (),
    leader_event: str | None = None,
    leader_event_time_s: float | None = None,
    supervision: SpeedSupervision | None | str = "default",
    actuator_lag_s: float = 0.0,
    jerk_limit: bool = False,
    progress: bool = True,
    parallel: str | None = None,
) -> dict:
    """The paper's car case: ``n_cars`` identical cars, the leader under cruise control, the
    followers under the spacing controller on ``topology``, centre-to-centre spacing ``spacing_m``.

    Every control period (default 10 ms) the master (1) runs the leader's cruise control,
    (2) builds what each follower receives through the V2V channel and runs its spacing law,
    (3) turns accelerations into wheel torques through the brake blending, (4) advances all
    cars' multibody dynamics in one compiled call. Returns the summary (and writes
    ``records.h5`` and ``summary.json`` into ``out_dir`` unless it is None).

    ``events`` let cars join and leave mid-run (:class:`MembershipEvent`), with the semantics
    of :mod:`platoon_env.control.membership` (the environments' ``membership_events`` share
    them): a car that joins later starts in the adjacent lane ``JOIN_OFFSET_M`` behind the slot
    ``spacing_m`` behind the member ahead of it (the rearmost car's rear axle 5 m into the
    route, as without events) and approaches that slot; it joins at the rank its position gives;
    a car that leaves moves to the adjacent lane and slows down by the event's
    ``speed_drop_mps``, and the car behind it closes up. (A car joining mid-platoon needs a gap:
    join where a car has left, or at the tail; nothing here opens one.) The
    followers' laws do not change: the law adds or drops one follower
    (:meth:`AdaptiveSpacingLaw.insert_follower <platoon_env.control.AdaptiveSpacingLaw.insert_follower>`).
    The spacing error of a car outside the platoon is NaN.

    The leader is platoon-aware (it takes a higher limit only once the last car has cleared the
    lower one, and its traction reserve holds for every car on the worst grade along the
    platoon), and ``supervision`` (default: :meth:`SpeedSupervision.for_mode` of the drive mode;
    None turns it off) caps every car's demand below its permitted speed. ``leader_event =
    "emergency-brake"``: the leader brakes at its maximum from ``leader_event_time_s`` (default:
    when it first reaches the top speed of the route), the followers may then brake beyond the
    mode's service deceleration, and a run to the route end stops once every car is at rest.

    ``parallel="mpi"`` integrates the cars on the MPI ranks (:mod:`platoon_env.parallel.mpi`).

    ``actuator_lag_s`` (first-order lag from the acceleration command to what the powertrain
    and brakes deliver; 0: none) and ``jerk_limit`` (rate limit of the command at the drive
    mode's jerk) act on every follower through
    :func:`~platoon_env.control.actuators.actuate_acceleration`, as in the environments.
    """
    from .control import Topology

    route, car, plant, cruise = _car_run_setup(
        route, car, n_cars, irregularity, seed, dt_s, drive_mode, car_length_m, control_period_s, parallel, out_dir
    )
    sim = plant.sim
    events = _check_events(events, n_cars)
    emergency = EmergencyBrake.checked(leader_event, leader_event_time_s, route, cruise.mode.margin_mps)
    supervision = _supervision(supervision, cruise.mode)
    check_actuator_lag("simulate_car_platoon", actuator_lag_s)
    joiners = joiners_of(events)
    membership = Membership(1, n_cars)
    membership.reset_platoon(0, events)
    members = membership.members(0)  # platoon order, leader first
    x_start = None
    if joiners:  # the rearmost car's rear axle 5 m into the route, as without events
        x_start = start_positions(np.full(n_cars - 1, spacing_m), joiners, 5.0 + car.cg_to_rear_axle_m)
    plant.reset(x_m=x_start, spacing_m=spacing_m)
    mode = cruise.mode
    topo = Topology.named(topology, len(members) - 1)
    headway_s, law, channel = _follower_control(controller, topo, spacing_m, headway_s, delay_s, packet_loss, seed)
    front = car_length_m / 2.0
    n_steps = _n_control_steps(duration_s, control_period_s)
    chunks, predecessors = [], []
    actuator = [np.zeros(n_cars - 1), np.zeros(n_cars - 1)]  # the followers' command and lag state
    t_wall = time.perf_counter()
    bar = _progress(n_steps, progress)
    t = 0.0
    for _ in range(n_steps):
        # the controllers feed back each car's centre of mass (its rigid-body mode: the carbody
        # alone carries the ~20 Hz fore-aft suspension mode); offset by a constant, the same
        # for identical cars, it stands for the carbody centre
        body = plant.body_positions()[0]
        x = plant.ref_positions()[0]
        v_all = plant.speeds()
        v = v_all[0]
        accel = plant.accel[0]  # what each car broadcasts: its centre of mass's mean over the last period
        if duration_s is None and (body[-1] >= route.length_m or emergency.all_stopped(v)):
            break
        for ev, index in membership.apply_due(0, t, x, v):
            # the law and the V2V channel both work in rank space: a joiner gets a fresh row (its
            # links primed at their first use), a leaver's row and column go; every other
            # follower keeps its gains, held packets and packets in flight
            if ev.kind == "join":
                law.insert_follower(index)
                if channel is not None:
                    channel.insert_follower(index)
            else:
                law.remove_follower(index)
                if channel is not None:
                    channel.remove_follower(index)
        m = np.asarray(membership.members(0))
        emergency.update(t, v[0])
        is_member = membership.member[0]
        leader_force = _leader_force(
            plant, cruise, route, emergency, body[m[-1]] - front, body[0] + front, v_all, control_period_s, is_member
        )
        a_demand = _follower_demands(law, channel, x, v, accel, membership, spacing_m, t, control_period_s)
        leader_force, a_demand = _supervised_actuation(
            plant,
            supervision,
            route,
            emergency,
            mode,
            leader_force,
            a_demand,
            body - front,
            body + front,
            v_all,
            actuator,
            control_period_s,
            jerk_limit,
            actuator_lag_s,
        )
        plant.advance(np.array([leader_force]), a_demand[None, :])
        rec = plant.last_records
        chunks.append(rec)
        pred = np.full(n_cars, -1)
        pred[m[1:]] = m[:-1]
        predecessors.append(np.broadcast_to(pred, (rec.time_s.size, n_cars)))
        t += control_period_s
        bar.update(1)
        if sim.status[0] != 0:
            break
    bar.close()
    wall = time.perf_counter() - t_wall
    time_s, ch = _stack_records(chunks)
    pred = np.concatenate(predecessors)[:, 1:].T  # (followers, n): the car each one follows, -1 outside
    cols = np.arange(time_s.size)
    x_ahead = ch["x_m"][np.maximum(pred, 0), cols[None, :]]
    # positive: the gap is larger than desired; NaN while a car is outside the platoon
    desired = spacing_m + headway_s * ch["v_mps"][1:]  # constant spacing, or constant time headway
    err = np.where(pred >= 0, x_ahead - ch["x_m"][1:] - desired, np.nan)
    bumper_gap = np.where(pred >= 0, x_ahead - ch["x_m"][1:] - car_length_m, np.nan)
    overspeed = overspeed_mps(route, ch["x_m"] - front, ch["x_m"] + front, ch["v_mps"])
    return _platoon_summary(
        time_s,
        ch,
        err,
        ch["x_m"][0] + front,
        ch["v_mps"][0],
        sim,
        route,
        wall,
        out_dir,
        case="car platoon",
        topology=topology,
        controller=controller,
        seed=seed,
        irregularity=irregularity,
        vehicle_length_m=car_length_m,
        comfort_vehicle=min(3, n_cars - 1),
        overspeed=overspeed,
        bumper_gap=bumper_gap,
        emergency=emergency,
        supervision=supervision,
        extra={
            "spacing_m": spacing_m,
            "headway_s": headway_s,
            "model_natural_frequencies_hz": car.vertical_mode_frequencies_hz(),
            **({"events": [dataclasses.asdict(e) for e in events]} if events else {}),
        },
        metadata={
            "car": car,
            "dt_s": dt_s,
            "control_period_s": control_period_s,
            "spacing_m": spacing_m,
            "headway_s": headway_s,
            "delay_s": delay_s,
            "packet_loss": packet_loss,
            "drive_mode": drive_mode,
            "actuator_lag_s": actuator_lag_s,
            "jerk_limit": jerk_limit,
        },
    )


def _nanmax_rows(a: np.ndarray) -> list:
    """Row maxima ignoring NaN (a car outside the platoon); None for a row with no value (JSON null)."""
    return [float(np.nanmax(r)) if np.isfinite(r).any() else None for r in a]


def _stack_records(chunks):
    time_s = np.concatenate([c.time_s for c in chunks])
    data = np.concatenate([c.data[0] for c in chunks], axis=1)  # (vehicles, n, channels)
    return time_s, {name: data[:, :, k] for k, name in enumerate(chunks[0].channels)}


def _platoon_summary(
    time_s,
    ch,
    err,
    lead_front,
    lead_v,
    sim,
    route,
    wall,
    out_dir,
    *,
    case,
    topology,
    controller,
    seed,
    irregularity,
    vehicle_length_m,
    comfort_vehicle,
    metadata,
    overspeed,
    bumper_gap,
    emergency,
    supervision,
    extra=None,
) -> dict:
    """Summary metrics of a platoon run. ``err``: (followers, n) spacing errors [m]; the leader's
    front position and speed decide the speed-limit check (a limit holds until its rear has
    cleared it); ``comfort_vehicle`` is the vehicle whose carbody vertical acceleration gives the
    PSD peaks and the comfort figures. ``overspeed`` (vehicles, n) [m/s]: each vehicle's speed
    above the lowest limit over its extent; ``bumper_gap`` (followers, n) [m]: the free gap to the
    vehicle ahead (below 0: a collision)."""
    from .metrics import (
        iso2631_weighted_rms,
        psd_peaks,
        psd_welch,
        sperling_index,
        steady_speed_mask,
        string_stability_ratios,
    )

    x = ch["x_m"]
    names = tuple(ch)
    fs = 100.0
    fixed = bool(np.isfinite(err).all())
    steady = steady_speed_mask(lead_v, fs)
    steady_err = err[:, steady] if steady.any() else np.zeros((err.shape[0], 0))
    limit = np.minimum(
        np.asarray(route.speed_limit_at(lead_front)), np.asarray(route.speed_limit_at(lead_front - vehicle_length_m))
    )
    violations = lead_v > limit
    k3 = comfort_vehicle
    f, pzz = psd_welch(ch["az_mps2"][k3], fs)
    summary = {
        "case": case,
        "topology": topology,
        "controller": controller,
        "seed": seed,
        "irregularity": irregularity,
        "n_vehicles": int(x.shape[0]),
        "n_followers": int(err.shape[0]),
        "sim_time_s": float(time_s[-1]),
        "wall_time_s": wall,
        "real_time_factor": float(time_s[-1] / wall),
        "max_abs_spacing_error_m": _nanmax_rows(np.abs(err)),
        "steady_abs_spacing_error_m": (
            _nanmax_rows(np.abs(steady_err)) if steady_err.shape[1] else [None] * err.shape[0]
        ),
        "steady_fraction_of_time": float(steady.mean()),
        "leader_speed_violations": int(np.count_nonzero(np.diff(violations.astype(int)) == 1) + int(violations[0])),
        "leader_speed_violation_time_s": float(violations.sum() / fs),
        # successive-follower ratios need a fixed membership; with joins and leaves they are empty
        "string_stability_l2": string_stability_ratios(err, "l2").tolist() if fixed and err.shape[0] > 1 else [],
        "string_stability_linf": string_stability_ratios(err, "linf").tolist() if fixed and err.shape[0] > 1 else [],
        "comfort_vehicle": int(k3),
        "vertical_accel_psd_peaks_hz": [float(p) for p in psd_peaks(f, pzz, n=3)],
        "iso2631_wk_rms_mps2": float(iso2631_weighted_rms(ch["az_mps2"][k3], fs, "Wk")),
        "sperling_wz": float(sperling_index(ch["az_mps2"][k3], fs)),
        **violation_stats(overspeed, 1.0 / fs),
        "supervision": None if supervision is None else dataclasses.asdict(supervision),
        "min_gap_m": [float(np.nanmin(g)) if np.isfinite(g).any() else None for g in bumper_gap],
        "collision": [bool(np.nanmin(g) < 0.0) if np.isfinite(g).any() else False for g in bumper_gap],
        "numerical_failure": bool(sim.status[0] != 0),
        "status": sim.failure_message(0),
        **({"leader_event": emergency.summary(time_s, ch["x_m"][0], lead_v)} if emergency.kind else {}),
        **(extra or {}),
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        groups = {f"vehicle_{i}": {name: ch[name][i] for name in names} for i in range(x.shape[0])}
        groups["platoon"] = {f"spacing_error_{i + 1}_m": err[i] for i in range(err.shape[0])}
        write_run_hdf5(
            out / "records.h5",
            time_s,
            groups,
            {"summary": summary, **metadata, "route": route_to_dict(route), "versions": software_versions()},
        )
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


# ---------------------------------------------------------------------------------------------
# Platoon of trains
# ---------------------------------------------------------------------------------------------


def simulate_train_platoon(
    out_dir: str | Path | None = "runs/train_platoon",
    *,
    n_trains: int = 3,
    train=None,
    topology: str = "PF",
    controller: str = "adaptive",
    route: Route | None = None,
    duration_s: float | None = None,
    seed: int = 2022,
    irregularity: bool = True,
    dt_s: float = 1e-4,
    control_period_s: float = 0.01,
    spacing_m: float = 49.0,
    headway_s: float = 0.0,
    drive_mode: str = "normal",
    delay_s: float = 0.0,
    packet_loss: float = 0.0,
    leader_event: str | None = None,
    leader_event_time_s: float | None = None,
    supervision: SpeedSupervision | None | str = "default",
    actuator_lag_s: float = 0.0,
    jerk_limit: bool = False,
    progress: bool = True,
    parallel: str | None = None,
) -> dict:
    """The paper's train case: ``n_trains`` metro trains, the leader under cruise control, the
    followers under the spacing controller; ``spacing_m`` between the centres of the adjacent
    carriages of adjacent trains (49 m: a 30 m gap). Whole-train T/B forces are split over the
    carriages by :func:`distribute_train_force`; each carriage is simulated. The platoon-aware
    leader, ``supervision``, ``leader_event``, ``actuator_lag_s`` and ``jerk_limit`` are those of
    :func:`simulate_car_platoon`. ``parallel="mpi"`` integrates whole trains on the MPI ranks
    (:mod:`platoon_env.parallel.mpi`)."""
    from .control import Received, Topology
    from .control.cruise import TRAIN_DRIVE_MODES
    from .dynamics.rail_params import TrainParams
    from .dynamics.train_platoon import TrainPlatoonDynamics

    check_actuator_lag("simulate_train_platoon", actuator_lag_s)
    train = train or TrainParams()
    route = route or default_metro_line()
    if not irregularity:
        route = route.with_irregularity(None)
    check_route_feasible(route, train, traction_fraction=LeaderCruiseControl.DEFAULT_TRACTION_RESERVE, owner="simulate")
    sim = platoon_dynamics(
        parallel,
        TrainPlatoonDynamics,
        train,
        n_trains=n_trains,
        routes=route,
        dt_s=dt_s,
        record_interval_s=0.01,
        irregularity_seeds=seed if irregularity else None,
        out_dir=out_dir,
    )
    plant = TrainPlant(sim, control_period_s)
    gap = spacing_m - train.carriage.length_m
    plant.reset(gap_m=gap)
    n_per = train.n_carriages
    c = train.carriage
    check_choice("simulate", "drive_mode", drive_mode, tuple(TRAIN_DRIVE_MODES))
    mode = TRAIN_DRIVE_MODES[drive_mode]
    length = n_per * c.length_m
    cruise = plant.leader_cruise(route, mode)
    emergency = EmergencyBrake.checked(leader_event, leader_event_time_s, route, mode.margin_mps)
    supervision = _supervision(supervision, mode)
    topo = Topology.named(topology, n_trains - 1)
    # the controller's coordinate of a train is its front carriage's centre: front centres are
    # (n_per - 1) carriage lengths plus the carriage-centre spacing apart
    front_spacing = (n_per - 1) * c.length_m + spacing_m
    headway_s, law, channel = _follower_control(controller, topo, front_spacing, headway_s, delay_s, packet_loss, seed)
    n_steps = _n_control_steps(duration_s, control_period_s)
    fronts = np.arange(n_trains) * n_per
    rears = fronts + n_per - 1
    half = 0.5 * c.length_m
    actuator = [np.zeros(n_trains - 1), np.zeros(n_trains - 1)]  # the followers' command and lag state
    chunks = []
    t = 0.0
    t_wall = time.perf_counter()
    bar = _progress(n_steps, progress)
    for _ in range(n_steps):
        # the controllers feed back each train's centre of mass (its rigid-body mode); offset
        # by the constant 2.5 carriage lengths it is the front carriage's nominal position
        x = plant.ref_positions()[0]
        v_all = plant.speeds()
        v = v_all[0]
        accel = plant.accel[0]  # the centre of mass's mean over the last period
        rear_all, front_all = plant.extent_m()
        train_front, train_rear = front_all[0], rear_all[0]
        if duration_s is None and (train_rear[-1] + half >= route.length_m or emergency.all_stopped(v)):
            break
        emergency.update(t, v[0])
        leader_force = _leader_force(
            plant, cruise, route, emergency, train_rear[-1], train_front[0], v_all, control_period_s
        )
        states = np.stack([x, v, accel], axis=1)
        received = Received.from_platoon(states[0], states[1:], topo, channel=channel, t_s=t)
        a_demand = law.step(received, control_period_s)
        leader_force, a_demand = _supervised_actuation(
            plant,
            supervision,
            route,
            emergency,
            mode,
            leader_force,
            a_demand,
            train_rear,
            train_front,
            v_all,
            actuator,
            control_period_s,
            jerk_limit,
            actuator_lag_s,
        )
        plant.advance(np.array([leader_force]), a_demand[None, :])
        chunks.append(plant.last_records)
        t += control_period_s
        bar.update(1)
        if sim.status[0] != 0:
            break
    bar.close()
    wall = time.perf_counter() - t_wall
    time_s, ch = _stack_records(chunks)
    v_follow = ch["v_mps"][fronts[1:]]
    err = (ch["x_m"][rears[:-1]] - ch["x_m"][fronts[1:]]) - (spacing_m + headway_s * v_follow)
    bumper_gap = ch["x_m"][rears[:-1]] - ch["x_m"][fronts[1:]] - c.length_m
    # a train's speed against the lowest limit over the whole train; its fastest carriage counts
    v_train = ch["v_mps"].reshape(n_trains, n_per, -1).max(axis=1)
    overspeed = overspeed_mps(route, ch["x_m"][rears] - half, ch["x_m"][fronts] + half, v_train)
    lead_v = ch["v_mps"][:n_per].mean(axis=0)
    from .metrics import psd_peaks, psd_welch

    k3 = min(n_per + 2, ch["x_m"].shape[0] - 1)  # carriage 3 of the first follower train
    f_wr, p_wr = psd_welch(ch["wr_fz_1_n"][k3], 100.0)
    return _platoon_summary(
        time_s,
        ch,
        err,
        ch["x_m"][0] + 0.5 * c.length_m,
        lead_v,
        sim,
        route,
        wall,
        out_dir,
        case="train platoon",
        topology=topology,
        controller=controller,
        seed=seed,
        irregularity=irregularity,
        vehicle_length_m=length,
        comfort_vehicle=k3,
        overspeed=overspeed,
        bumper_gap=bumper_gap,
        emergency=emergency,
        supervision=supervision,
        extra={
            "spacing_m": spacing_m,
            "headway_s": headway_s,
            "model_natural_frequencies_hz": c.vertical_mode_frequencies_hz(),
            "wheel_rail_fz_psd_peaks_hz": [float(f) for f in psd_peaks(f_wr, p_wr, n=3)],
            "wheel_rail_fz_psd_vehicle": int(k3),
        },
        metadata={
            "train": train,
            "dt_s": dt_s,
            "control_period_s": control_period_s,
            "spacing_m": spacing_m,
            "headway_s": headway_s,
            "delay_s": delay_s,
            "packet_loss": packet_loss,
            "drive_mode": drive_mode,
            "actuator_lag_s": actuator_lag_s,
            "jerk_limit": jerk_limit,
        },
    )
