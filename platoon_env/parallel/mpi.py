"""Master-worker vehicle dynamics on MPI (mpi4py): the paper's parallel scheme (its Fig. 4).

Rank 0 is the master. It runs the simulation driver: the controllers, the force distribution
and the records, exactly as in one process, around a :class:`MPIPlatoonDynamics` proxy that
has the public interface of :class:`~platoon_env.dynamics.CarPlatoonDynamics` or
:class:`~platoon_env.dynamics.train_platoon.TrainPlatoonDynamics`. Every other rank runs
:func:`serve`: it owns a contiguous block of vehicles in its own dynamics object and, once per
control period, receives their force package (car wheel torques; train traction/dynamic brake
and friction brake per carriage, and with split trains those of the ghost carriages that carry
the coupler at a cut, see :mod:`.split`), integrates them with the compiled kernel and returns
their state (positions, speeds and everything else) and records.

Grouping. The default, ``MPIOptions(grouping="whole")``, minimises the exchanges: cars are
independent between two control steps, so a rank owns a contiguous block of cars; carriages of a
train are coupled at every 0.1 ms substep, so a rank owns whole trains, and a control period
costs one exchange per rank. ``MPIOptions(grouping="carriages")`` splits trains: a rank owns a
contiguous block of carriages, and the neighbours across a cut inside a train swap the states
nearest the cut every ``exchange_every`` substeps (:mod:`.split`: ghost carriages, exact by
construction; it costs 100 / ``exchange_every`` messages per cut and control period, so it is
never chosen on its own, not even when there are more ranks than trains). The blocks are as
even as possible; the master, which also runs the controllers, integrates a block too (without
it, two ranks on two cores would leave one core to the controllers alone) and gets the smaller
one when they cannot be equal. Ranks beyond the number of blocks stay idle. A singleton run
(no ``mpiexec``) is the master alone and integrates everything.

Exactness: every rank runs the same compiled kernel on the same inputs (the workers rebuild
the route tables from the same seeds; the master checks their hash), and the master
overwrites its full copy of the state with what the ranks return, so the drivers compute
exactly what they compute in one process: both case studies, run to the route end on two
ranks, gave bit-identical records (``bench/mpi_exactness.py``); so do trains split across the
ranks, by construction (:mod:`.split`). The car kernel packs a last
block of at most two cars into a code path that may round a tyre force differently in the
last bit (see :mod:`platoon_env.dynamics.car_kernel`), so a car that changes blocks could
differ at that level; no such difference has appeared. One difference by design: a platoon
whose state blows up is frozen by the kernel from that substep, but only in the block that
failed; the other blocks finish that control period (the drivers stop after it). Its status
is the code of the lowest-ranked failed block.

Faults: a worker that raises ends the run on the master with a :class:`WorkerError` naming the
rank and its vehicles and carrying the worker's traceback; a worker that stays silent for
``reply_timeout_s`` (hung, or dead under ``mpiexec -disable-auto-cleanup``) does too. By
default MPICH's ``mpiexec`` tears the whole job down with SIGKILL when a process dies, before
the master can react (it prints the rank-to-vehicle map at the start), so the master streams the
records to ``records.partial.h5`` (:class:`~platoon_env.io.stream.RecordStream`) at most once
per second of wall time: what was written stays readable. The stream is removed once the
driver has written its own ``records.h5``.

numba cache: rank 0 compiles (or loads) the kernel first, then one rank per host, then the
others, so that no two ranks write one cache directory at once.
"""

from __future__ import annotations

import atexit
import faulthandler
import hashlib
import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import ParameterError
from ..dynamics import car_kernel, rail_kernel
from ..dynamics.car_platoon import CarPlatoonDynamics, StepRecords
from ..dynamics.platoon_base import checked_inputs, whole_multiple
from ..dynamics.train_platoon import TrainPlatoonDynamics
from .split import CarriageGroupDynamics, MPIOptions, SplitCarriages, split_layout

(TAG_BUILD, TAG_ACK, TAG_WARM, TAG_RESET, TAG_ADVANCE, TAG_REPLY, TAG_ERROR, TAG_PING, TAG_STOP, TAG_CUT_PING) = range(
    11, 21
)

#: Seconds the master waits for a worker's reply to a control step before it declares the
#: worker dead (override with the environment variable PLATOON_MPI_REPLY_TIMEOUT_S).
REPLY_TIMEOUT_S = 120.0
#: The same for building and compiling (a first compile of a kernel takes about a minute).
BUILD_TIMEOUT_S = 900.0
# a waiting rank polls without sleeping this long, then sleeps between polls (so that ranks
# that oversubscribe the cores leave them to those that compute)
_SPIN_S = 2e-3
#: Wall time [s] between two appends of the record stream (0: every control step).
STREAM_FLUSH_S = 1.0
_SLEEP_S = 5e-5


class WorkerError(RuntimeError):
    """A worker rank raised or stopped answering; the message names its vehicles."""


def _mpi():
    try:
        from mpi4py import MPI
    except ImportError as exc:
        raise ImportError(
            "parallel='mpi' needs mpi4py: install the extra, pip install -e '.[mpi]' "
            "(mpi4py and the MPICH wheel, which brings mpiexec)"
        ) from exc
    if _MASTER.comm is None and MPI.COMM_WORLD.Get_rank() == 0:
        # from the first contact on, rank 0 releases the workers however it exits (an error
        # before any proxy is built would otherwise leave them, and the job, waiting for ever)
        _MASTER.comm = MPI.COMM_WORLD
        atexit.register(shutdown)
    return MPI


def rank(comm=None) -> int:
    """This process's rank in ``comm`` (default COMM_WORLD); 0 is the master."""
    return (comm or _mpi().COMM_WORLD).Get_rank()


def size(comm=None) -> int:
    """Number of ranks in ``comm`` (default COMM_WORLD); 1 in a run without mpiexec."""
    return (comm or _mpi().COMM_WORLD).Get_size()


def is_worker(comm=None) -> bool:
    """True on the ranks that should run :func:`serve` (all but rank 0)."""
    return rank(comm) != 0


# ---------------------------------------------------------------------------------------------
# What differs between cars and trains
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Kind:
    cls: type
    unit: str  # what a rank owns whole: a car or a train
    inputs: tuple[str, str, str]  # names of advance's two inputs and their unit
    channels: tuple[str, ...]  # record channels

    def n_units(self, sim) -> int:
        return sim.n_cars if self.cls is CarPlatoonDynamics else sim.n_trains

    def per_unit(self, sim) -> int:
        """Simulated vehicles (cars or carriages) per unit."""
        return 1 if self.cls is CarPlatoonDynamics else sim.train.n_carriages

    def n_vehicles(self, sim) -> int:
        return sim.n_cars if self.cls is CarPlatoonDynamics else sim.n_carriages

    def block_args(self, sim, kwargs: dict, u0: int, u1: int) -> tuple[tuple, dict]:
        """Constructor arguments of the dynamics of units ``u0 .. u1 - 1`` (all platoons)."""
        if self.cls is CarPlatoonDynamics:
            grid = [row[u0:u1] for row in sim.cars]
            return (grid,), {**kwargs, "n_cars": u1 - u0}
        return (sim.train,), {**kwargs, "n_trains": u1 - u0}

    def table(self, sim) -> np.ndarray:
        return sim.road if self.cls is CarPlatoonDynamics else sim.track

    def describe(self, sim, u0: int, u1: int) -> str:
        if u1 <= u0:
            return "no vehicles"
        if self.cls is CarPlatoonDynamics:
            what = f"car {u0}" if u1 == u0 + 1 else f"cars {u0}-{u1 - 1}"
            return what + (" of every platoon" if sim.n_platoons > 1 else "")
        n = sim.train.n_carriages
        what = f"train {u0}" if u1 == u0 + 1 else f"trains {u0}-{u1 - 1}"
        return f"{what} (carriages {u0 * n}-{u1 * n - 1}" + (" of every platoon)" if sim.n_platoons > 1 else ")")


class _CarriageKind(_Kind):
    """Trains split into blocks of carriages (``MPIOptions(grouping="carriages")``)."""

    def n_units(self, sim) -> int:
        return sim.n_carriages

    def per_unit(self, sim) -> int:
        return 1

    def block_args(self, sim, kwargs: dict, u0: int, u1: int) -> tuple[tuple, dict]:
        return (sim.train,), {**kwargs, "n_trains": sim.n_trains, "first": u0, "stop": u1}

    def describe(self, sim, u0: int, u1: int) -> str:
        if u1 <= u0:
            return "no vehicles"
        n = sim.train.n_carriages
        what = f"carriage {u0}" if u1 == u0 + 1 else f"carriages {u0}-{u1 - 1}"
        trains = f"train {u0 // n}" if (u1 - 1) // n == u0 // n else f"trains {u0 // n}-{(u1 - 1) // n}"
        return f"{what} ({trains}" + (", every platoon)" if sim.n_platoons > 1 else ")")


_KINDS = {
    CarPlatoonDynamics: _Kind(
        CarPlatoonDynamics, "car", ("drive_torque_nm", "brake_torque_nm", "N m"), car_kernel.RECORD_NAMES
    ),
    TrainPlatoonDynamics: _Kind(
        TrainPlatoonDynamics, "train", ("traction_force_n", "brake_force_n", "N"), rail_kernel.RECORD_NAMES
    ),
}
_CARRIAGES = _CarriageKind(
    TrainPlatoonDynamics, "carriage", ("traction_force_n", "brake_force_n", "N"), rail_kernel.RECORD_NAMES
)


def assign_blocks(n_units: int, n_ranks: int) -> list[tuple[int, int]]:
    """Contiguous, as even as possible blocks ``(u0, u1)`` of ``n_units`` over ``n_ranks``; the
    larger blocks go to the last ranks (the master, rank 0, also runs the controllers); ranks
    beyond ``n_units`` get empty blocks."""
    active = min(n_ranks, n_units)
    base, extra = divmod(n_units, active)
    blocks, u = [], 0
    for r in range(n_ranks):
        size = 0 if r >= active else base + (1 if r >= active - extra else 0)
        blocks.append((u, u + size))
        u += size
    return blocks


def _owned_state(sim) -> np.ndarray:
    """The state of the carriages (cars) a rank owns: a split block's ghosts are left out."""
    return sim.owned_state if isinstance(sim, SplitCarriages) else sim.state


def _table_hash(table: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(table).tobytes()).hexdigest()


def _warm_up(sim) -> None:
    """Compile (or load from the cache) the kernel with one substep; :meth:`reset` follows."""
    if isinstance(sim, SplitCarriages):
        sim.warm_up()  # without the exchange: the ranks compile in turns
        return
    shape = (sim.n_platoons, sim.state.shape[2])
    sim.advance(np.zeros(shape), np.zeros(shape), sim.dt_s)


def _wait_for(comm, source: int, tag: int, status, deadline: float | None) -> bool:
    """Poll until a message from ``source`` (ANY_SOURCE allowed) with ``tag`` is there; False
    on the deadline (``time.monotonic``)."""
    t0 = time.monotonic()
    while not comm.Iprobe(source=source, tag=tag, status=status):
        now = time.monotonic()
        if deadline is not None and now > deadline:
            return False
        if now - t0 > _SPIN_S:
            time.sleep(_SLEEP_S)
    return True


# ---------------------------------------------------------------------------------------------
# Master side
# ---------------------------------------------------------------------------------------------


class _Master:
    """Rank 0's bookkeeping across proxies: live proxies, dead ranks, shutdown at exit."""

    def __init__(self) -> None:
        self.proxies: list[MPIPlatoonDynamics] = []
        self.dead: set[int] = set()
        self.comm = None
        self.stopped = False

    def register(self, proxy: MPIPlatoonDynamics) -> None:
        self.comm = proxy._comm
        for old in self.proxies:
            old._discard_stream()
        self.proxies = [proxy]


_MASTER = _Master()


def active_dynamics() -> MPIPlatoonDynamics | None:
    """The proxy built last on this rank 0 (for benchmarks and diagnostics: ``timings``,
    ``assignment``, ``measure_exchange``), or None."""
    return _MASTER.proxies[-1] if _MASTER.proxies else None


def shutdown() -> None:
    """Release the workers (they return from :func:`serve`); runs at exit on rank 0 anyway."""
    m = _MASTER
    if m.stopped or m.comm is None:
        return
    m.stopped = True
    for p in m.proxies:
        p._discard_stream()
    comm = m.comm
    for r in range(1, comm.Get_size()):
        if r not in m.dead:
            comm.send(None, dest=r, tag=TAG_STOP)
    if m.dead:
        # MPI_Finalize would wait for the dead rank for ever
        comm.Abort(1)


class MPIPlatoonDynamics:
    """The dynamics of ``cls(*args, **kwargs)`` integrated by the ranks of ``comm``.

    Construct on rank 0 only, while every other rank runs :func:`serve`. The proxy keeps a full
    ``cls`` object whose state it overwrites with what the ranks return after every
    :meth:`advance`; every read-only accessor of ``cls`` (positions, speeds, centres of mass,
    ``distribute``, ``status``, ``failure_message`` ...) is that object's. Its ``state`` is for
    reading: writing into it does not reach the ranks (``reset`` does). Setters such as
    ``set_car`` are not offered.

    Args:
        cls: :class:`CarPlatoonDynamics` or :class:`TrainPlatoonDynamics`.
        comm: the communicator (default COMM_WORLD).
        stream_path: where to stream the records during the run (None: no stream).
        reply_timeout_s: how long to wait for a worker's reply to a control step before
            declaring it dead (default :data:`REPLY_TIMEOUT_S`, or PLATOON_MPI_REPLY_TIMEOUT_S);
            with split trains also how long a rank waits for its neighbour's states at a cut.
        options: the grouping (:class:`~platoon_env.parallel.split.MPIOptions`; default whole
            cars or trains per rank).
    """

    # the accessors of the wrapped class that only read its state
    _READ = frozenset(
        {
            "n_platoons",
            "n_cars",
            "n_trains",
            "n_carriages",
            "dt_s",
            "record_interval_s",
            "record_every",
            "cars",
            "train",
            "params",
            "routes",
            "samples",
            "road",
            "road_dx",
            "road_index",
            "road_grid_m",
            "track",
            "track_dx",
            "track_index",
            "track_grid_m",
            "coupled",
            "rail",
            "implicit_creep",
            "state",
            "status",
            "positions_m",
            "speeds_mps",
            "centre_of_mass_m",
            "centre_of_mass_speed_mps",
            "train_speeds_mps",
            "train_centre_of_mass_m",
            "train_centre_of_mass_speed_mps",
            "default_positions",
            "distribute",
            "carriage_forces",
            "carriage_masses_kg",
            "failure_message",
        }
    )

    def __init__(
        self,
        cls,
        *args,
        comm=None,
        stream_path: str | Path | None = None,
        reply_timeout_s: float | None = None,
        options: MPIOptions | None = None,
        **kwargs,
    ) -> None:
        if cls not in _KINDS:
            raise ParameterError(
                f"MPIPlatoonDynamics.cls = {cls!r} is not one of the allowed values "
                f"(CarPlatoonDynamics, TrainPlatoonDynamics)"
            )
        self.options = options = options or MPIOptions()
        if not isinstance(options, MPIOptions):
            raise ParameterError(f"MPIPlatoonDynamics.options must be an MPIOptions, got {type(options).__name__}")
        split = options.grouping == "carriages"
        if split and cls is not TrainPlatoonDynamics:
            raise ParameterError(
                f"MPIOptions.grouping = 'carriages' applies to trains; for {cls.__name__} the allowed value is 'whole'"
            )
        MPI = _mpi()
        self._MPI = MPI
        self._comm = comm or MPI.COMM_WORLD
        if self._comm.Get_rank() != 0:
            raise RuntimeError(
                f"MPIPlatoonDynamics is built on rank 0; rank {self._comm.Get_rank()} "
                "must run platoon_env.parallel.mpi.serve()"
            )
        if _MASTER.stopped:
            raise RuntimeError("the MPI workers were shut down; no new parallel dynamics in this job")
        self._kind = kind = _CARRIAGES if split else _KINDS[cls]
        if reply_timeout_s is None:
            reply_timeout_s = float(os.environ.get("PLATOON_MPI_REPLY_TIMEOUT_S", REPLY_TIMEOUT_S))
        self.reply_timeout_s = float(reply_timeout_s)
        # the master's full copy: every accessor reads it, reset lays the state out on it
        self._shadow = cls(*args, **kwargs)
        sim = self._shadow
        n_ranks = self._comm.Get_size()
        self.blocks = assign_blocks(kind.n_units(sim), n_ranks)
        per = kind.per_unit(sim)
        self._slices = [slice(u0 * per, u1 * per) for u0, u1 in self.blocks]
        self._workers = [r for r in range(1, n_ranks) if self.blocks[r][1] > self.blocks[r][0]]
        self.assignment = {r: kind.describe(sim, *self.blocks[r]) for r in range(n_ranks)}
        # what each rank integrates: its own block, and with split trains the ghosts at its cuts
        self.layout = split_layout(self.blocks, sim.coupled, options.exchange_every) if split else None
        ext = self.layout.extended if split else [(s.start, s.stop) for s in self._slices]
        self._ext = [slice(a, b) for a, b in ext]
        built = self.layout.extended if split else self.blocks  # the blocks' ranges in the kind's units
        self._failure: str | None = None
        self._stream = None
        self.timings = {
            "steps": 0,
            "advance_s": 0.0,
            "master_compute_s": 0.0,
            "master_wait_s": 0.0,
            "master_exchange_s": 0.0,
            "master_exchanges": 0,
            "worker_compute_s": {r: 0.0 for r in self._workers},
            "worker_exchange_s": {r: 0.0 for r in self._workers},
        }
        _MASTER.register(self)
        if n_ranks > 1:
            # the map from rank to vehicles (MPICH's message on a dead process names the rank)
            print(
                "platoon_env MPI: " + "; ".join(f"rank {r}: {a}" for r, a in self.assignment.items()),
                file=sys.stderr,
                flush=True,
            )

        # build the blocks: every worker gets its constructor arguments (or None: idle)
        for r in range(1, n_ranks):
            spec = None
            if r in self._workers:
                build = CarriageGroupDynamics if split else cls
                split_spec = (self.layout, self.reply_timeout_s, self.assignment) if split else None
                spec = (build, *kind.block_args(sim, kwargs, *built[r]), split_spec)
            self._comm.send(spec, dest=r, tag=TAG_BUILD)
        b_args, b_kwargs = kind.block_args(sim, kwargs, *built[0])
        if split:
            self._local = SplitCarriages(
                CarriageGroupDynamics(*b_args, **b_kwargs),
                self.layout,
                0,
                self._comm,
                self.reply_timeout_s,
                describe=self.assignment.get,
            )
        else:
            self._local = cls(*b_args, **b_kwargs)
        acks = self._acks(range(1, n_ranks), "building its vehicles")
        reference = _table_hash(kind.table(sim))
        for r in self._workers:
            if acks[r][1] != reference:
                self._fail(
                    f"MPI rank {r} ({self.assignment[r]}) on host {acks[r][0]} built a different "
                    "route table than rank 0 (different numpy or platoon_env version?)",
                    dead=(),
                )
        # compile in turns: rank 0, then the first rank on every other host, then the rest
        _warm_up(self._local)
        hosts = {acks[r][0]: r for r in reversed(self._workers)}
        first = [r for h, r in hosts.items() if h != socket.gethostname()]
        for group in (first, [r for r in self._workers if r not in first]):
            for r in group:
                self._comm.send(None, dest=r, tag=TAG_WARM)
            self._acks(group, "compiling the kernel")

        self._stream_started = time.time()
        if stream_path is not None:
            from ..io.stream import RecordStream

            self._stream = RecordStream(
                stream_path,
                kind.channels,
                (sim.n_platoons, kind.n_vehicles(sim)),
                {
                    "backend": "mpi",
                    "kind": kind.unit,
                    "ranks": n_ranks,
                    "assignment": {str(r): a for r, a in self.assignment.items()},
                    "dt_s": sim.dt_s,
                    "record_interval_s": sim.record_interval_s,
                },
                flush_interval_s=STREAM_FLUSH_S,
            )
        self._scatter_state()

    # ---- read-only interface of the wrapped class ----
    def __getattr__(self, name: str) -> Any:
        if name in MPIPlatoonDynamics._READ:
            return getattr(self._shadow, name)
        if name.startswith("_"):
            raise AttributeError(name)
        raise AttributeError(
            f"MPIPlatoonDynamics has no {name!r}: it offers reset, advance and the read-only "
            f"accessors of {self._kind.cls.__name__} ({', '.join(sorted(self._READ))})"
        )

    @property
    def time_s(self) -> float:
        return self._local.time_s

    @property
    def n_ranks(self) -> int:
        return self._comm.Get_size()

    # ---- state ----
    def reset(self, *args, **kwargs) -> None:
        """As the wrapped class's ``reset``; the state is laid out on rank 0 and sent to the ranks."""
        self._check_usable()
        self._shadow.reset(*args, **kwargs)
        self._scatter_state()

    def _scatter_state(self) -> None:
        state = self._shadow.state
        for r in self._workers:
            self._comm.Send(np.ascontiguousarray(state[:, :, self._ext[r]]), dest=r, tag=TAG_RESET)
        self._local.reset()
        self._local.state[...] = state[:, :, self._ext[0]]

    # ---- stepping ----
    def advance(self, a, b, duration_s: float) -> StepRecords:
        """As the wrapped class's ``advance``: ``a``, ``b`` are (B, N) inputs (car drive and brake
        torques, or train traction and friction brake forces), held for ``duration_s``."""
        self._check_usable()
        t_start = time.perf_counter()
        sim, kind = self._shadow, self._kind
        shape = (sim.n_platoons, kind.n_vehicles(sim))
        fa, fb = checked_inputs(shape, a, kind.inputs[0], b, kind.inputs[1], kind.inputs[2])
        whole_multiple(f"{kind.cls.__name__}.advance", "duration_s", duration_s, sim.dt_s)
        sends = []
        for r in self._workers:
            sl = self._ext[r]  # a split block's ghosts integrate with their own demands
            buf = np.concatenate(([float(duration_s)], fa[:, sl].ravel(), fb[:, sl].ravel()))
            sends.append((self._comm.Isend(buf, dest=r, tag=TAG_ADVANCE), buf))
        t_end = self.time_s + float(duration_s)  # for the messages
        t0 = time.perf_counter()
        try:
            local = self._local.advance(fa[:, self._ext[0]], fb[:, self._ext[0]], duration_s)
            local_error = None
        except Exception:
            # the workers' replies are still collected, so that the messages stay in step
            local, local_error = None, traceback.format_exc()
        t1 = time.perf_counter()
        replies, errors, dead = self._replies(self._workers, TAG_REPLY, self.reply_timeout_s)
        t2 = time.perf_counter()
        if not dead:
            self._MPI.Request.Waitall([req for req, _ in sends])
        if local_error is not None:
            errors = {0: local_error, **errors}
        if errors or dead:
            parts = [
                f"MPI rank {r} ({self.assignment[r]}) raised in the control step to t = {t_end:.2f} s:\n{text}"
                for r, text in errors.items()
            ]
            parts += [
                f"MPI rank {r} ({self.assignment[r]}) gave no reply within {self.reply_timeout_s:g} s "
                f"in the control step to t = {t_end:.2f} s (dead or hung)"
                for r in dead
            ]
            self._fail("\n".join(parts), dead=dead, step_to_s=t_end)

        n_b, n_v = shape
        n_rec = local.data.shape[2]
        n_state = sim.state.shape[0]
        data = np.empty((n_b, n_v, n_rec, local.data.shape[3]))
        data[:, self._slices[0]] = local.data
        status = self._local.status.copy()
        state = sim.state
        state[:, :, self._slices[0]] = _owned_state(self._local)
        for r in self._workers:
            sl = self._slices[r]
            n = sl.stop - sl.start
            reply = replies[r]
            self.timings["worker_compute_s"][r] += reply[1]
            self.timings["worker_exchange_s"][r] += reply[2]
            o = 3
            worker_status = reply[o : o + n_b].astype(np.int64)
            o += n_b
            state[:, :, sl] = reply[o : o + n_state * n_b * n].reshape(n_state, n_b, n)
            o += n_state * n_b * n
            data[:, sl] = reply[o:].reshape(n_b, n, n_rec, data.shape[3])
            # a platoon's status: the code of its lowest-ranked failed block
            status = np.where(status != 0, status, worker_status)
        sim.status[:] = status
        rec = StepRecords(time_s=local.time_s, data=data, channels=local.channels)
        if self._stream is not None:
            self._stream.append(rec.time_s, rec.data)
        t = self.timings
        t["steps"] += 1
        t["master_compute_s"] += t1 - t0
        # with split trains: the master's exchanges at its cuts so far, and their wall time
        t["master_exchange_s"] = getattr(self._local, "exchange_s", 0.0)
        t["master_exchanges"] = getattr(self._local, "exchanges", 0)
        t["master_wait_s"] += t2 - t1
        t["advance_s"] += time.perf_counter() - t_start
        return rec

    def measure_exchange(self, repeats: int = 200, n_records: int = 1) -> float:
        """Median round trip [s] of one control step's messages with no integration: the force
        packages out, every block's status, state and ``n_records`` records back; 0 without
        workers."""
        self._check_usable()
        if not self._workers:
            return 0.0
        sim = self._shadow
        n_b, n_state, n_ch = sim.n_platoons, sim.state.shape[0], len(self._kind.channels)
        samples = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            sends = []
            for r in self._workers:
                n = self._slices[r].stop - self._slices[r].start
                buf = np.zeros(1 + 2 * n_b * n)
                buf[0] = 3 + n_b + n_state * n_b * n + n_b * n * n_records * n_ch  # the reply's length
                sends.append((self._comm.Isend(buf, dest=r, tag=TAG_PING), buf))
            replies, errors, dead = self._replies(self._workers, TAG_PING, self.reply_timeout_s)
            if errors or dead:
                self._fail(f"MPI ranks {sorted(set(errors) | set(dead))} failed the exchange measurement", dead=dead)
            self._MPI.Request.Waitall([req for req, _ in sends])
            samples.append(time.perf_counter() - t0)
        return float(np.median(samples))

    def measure_cut_exchange(self, repeats: int = 200) -> dict[int, float]:
        """With split trains: median wall time [s] of one exchange at the cuts (every rank swaps
        its states nearest the cuts with its neighbours, no integration), per rank with a cut;
        {} without cuts."""
        self._check_usable()
        if self.layout is None or self.layout.n_cuts == 0:
            return {}
        linked = [r for r in range(self.n_ranks) if self.layout.front[r] is not None or self.layout.rear[r] is not None]
        sends = [(self._comm.Isend(np.array([float(repeats)]), dest=r, tag=TAG_CUT_PING), r) for r in linked if r != 0]
        result = {0: self._local.measure_exchange(repeats)} if 0 in linked else {}
        replies, errors, dead = self._replies([r for r in linked if r != 0], TAG_CUT_PING, self.reply_timeout_s)
        if errors or dead:
            self._fail(f"MPI ranks {sorted(set(errors) | set(dead))} failed the cut exchange measurement", dead=dead)
        self._MPI.Request.Waitall([req for req, _ in sends])
        result.update({r: float(buf[1]) for r, buf in replies.items()})
        return dict(sorted(result.items()))

    # ---- messages and failures ----
    def _replies(self, ranks, tag: int, timeout_s: float):
        """Buffers of ``ranks``' replies; ``(replies, errors {rank: text}, dead [ranks])``."""
        MPI = self._MPI
        status = MPI.Status()
        pending = list(ranks)
        replies, errors = {}, {}
        deadline = time.monotonic() + timeout_s
        t_poll = time.monotonic()
        while pending:
            got = False
            for r in list(pending):
                if self._comm.Iprobe(source=r, tag=tag, status=status):
                    buf = np.empty(status.Get_count(MPI.DOUBLE))
                    self._comm.Recv(buf, source=r, tag=tag)
                    if buf[0] != 0.0:
                        errors[r] = self._comm.recv(source=r, tag=TAG_ERROR)
                    else:
                        replies[r] = buf
                    pending.remove(r)
                    got = True
            if pending and not got:
                now = time.monotonic()
                if now > deadline:
                    break
                if now - t_poll > _SPIN_S:
                    time.sleep(_SLEEP_S)
        return replies, errors, pending

    def _acks(self, ranks, what: str) -> dict:
        """Pickled acknowledgements ``(host, payload)`` of ``ranks``; a failure raises."""
        status = self._MPI.Status()
        deadline = time.monotonic() + BUILD_TIMEOUT_S
        acks, errors, dead = {}, {}, []
        for r in ranks:
            if not _wait_for(self._comm, r, TAG_ACK, status, deadline):
                dead.append(r)
                continue
            ok, host, payload = self._comm.recv(source=r, tag=TAG_ACK)
            if ok:
                acks[r] = (host, payload)
            else:
                errors[r] = payload
        if errors or dead:
            parts = [f"MPI rank {r} ({self.assignment[r]}) raised while {what}:\n{text}" for r, text in errors.items()]
            parts += [f"MPI rank {r} ({self.assignment[r]}) gave no reply while {what}" for r in dead]
            self._fail("\n".join(parts), dead=dead)
        return acks

    def _fail(self, message: str, dead, step_to_s: float | None = None) -> None:
        """Record the failure (in the stream too, with what it holds so far) and raise it."""
        self._failure = message
        _MASTER.dead.update(dead)
        if self._stream is not None:
            self._stream.flush(failure={"message": message, "control_step_to_s": step_to_s})
        raise WorkerError(message + (f"\nrecords up to the failure: {self._stream.path}" if self._stream else ""))

    def _check_usable(self) -> None:
        if self._failure is not None:
            raise WorkerError("the parallel dynamics failed earlier:\n" + self._failure)

    def _discard_stream(self) -> None:
        """Drop the record stream once the driver has written its own records after it."""
        s = self._stream
        if s is None or self._failure is not None:
            return
        final = s.path.parent / "records.h5"
        if final.exists() and final.stat().st_mtime >= self._stream_started:
            s.path.unlink(missing_ok=True)
            self._stream = None
        else:
            s.flush()


# ---------------------------------------------------------------------------------------------
# Worker side
# ---------------------------------------------------------------------------------------------


def serve(comm=None) -> None:
    """Run a worker rank (rank >= 1) until rank 0 shuts the workers down.

    Serves any number of successive :class:`MPIPlatoonDynamics` built on rank 0 (the command
    line's car case runs the irregular and the smooth road one after the other).
    """
    MPI = _mpi()
    comm = comm or MPI.COMM_WORLD
    me = comm.Get_rank()
    if me == 0:
        raise RuntimeError("serve() runs on the worker ranks; rank 0 is the master and builds MPIPlatoonDynamics")
    host = socket.gethostname()
    # a worker killed by a fatal signal (a crash in compiled code) prints its Python traceback
    faulthandler.enable()
    sim = None
    status = MPI.Status()
    while True:
        _wait_for(comm, 0, MPI.ANY_TAG, status, None)
        tag = status.Get_tag()
        if tag == TAG_STOP:
            comm.recv(source=0, tag=TAG_STOP)
            return
        if tag in (TAG_BUILD, TAG_WARM):
            spec = comm.recv(source=0, tag=tag)
            try:
                if tag == TAG_BUILD:
                    sim = None
                    table = None
                    if spec is not None:
                        cls, args, kwargs, split = spec
                        sim = cls(*args, **kwargs)
                        table = _table_hash(sim.track if isinstance(sim, TrainPlatoonDynamics) else sim.road)
                        if split is not None:
                            layout, timeout_s, assignment = split
                            sim = SplitCarriages(sim, layout, me, comm, timeout_s, describe=assignment.get)
                    ack = (True, host, table)
                else:
                    _warm_up(sim)
                    ack = (True, host, None)
            except Exception:
                ack = (False, host, traceback.format_exc())
            comm.send(ack, dest=0, tag=TAG_ACK)
            continue
        buf = np.empty(status.Get_count(MPI.DOUBLE))
        comm.Recv(buf, source=0, tag=tag)
        if tag == TAG_RESET:
            sim.reset()
            sim.state[...] = buf.reshape(sim.state.shape)
        elif tag == TAG_PING:
            comm.Send(np.zeros(int(buf[0])), dest=0, tag=TAG_PING)
        elif tag == TAG_CUT_PING:
            try:
                median = sim.measure_exchange(int(buf[0]))
                comm.Send(np.array([0.0, median]), dest=0, tag=TAG_CUT_PING)
            except Exception:
                comm.Send(np.array([1.0, 0.0]), dest=0, tag=TAG_CUT_PING)
                comm.send(traceback.format_exc(), dest=0, tag=TAG_ERROR)
        elif tag == TAG_ADVANCE:
            try:
                shape = (sim.n_platoons, sim.state.shape[2])
                n = shape[0] * shape[1]
                t0 = time.perf_counter()
                exchanged = getattr(sim, "exchange_s", 0.0)
                rec = sim.advance(buf[1 : 1 + n].reshape(shape), buf[1 + n :].reshape(shape), float(buf[0]))
                compute = time.perf_counter() - t0
                exchange = getattr(sim, "exchange_s", 0.0) - exchanged
                reply = np.concatenate(
                    ([0.0, compute, exchange], sim.status.astype(float), _owned_state(sim).ravel(), rec.data.ravel())
                )
            except Exception:
                comm.Send(np.array([1.0, 0.0, 0.0]), dest=0, tag=TAG_REPLY)
                comm.send(traceback.format_exc(), dest=0, tag=TAG_ERROR)
                continue
            comm.Send(reply, dest=0, tag=TAG_REPLY)
