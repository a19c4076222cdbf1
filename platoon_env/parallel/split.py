"""Trains split across MPI ranks: ghost carriages at every cut, exact by construction.

With ``MPIOptions(grouping="carriages")`` the ranks own contiguous blocks of carriages, and a
block boundary may fall inside a train (a *cut*). The coupler at a cut joins two carriages
that two ranks integrate, and its force at every 0.1 ms substep depends on both carriages'
states at the start of that substep (the polymer draft gear of :mod:`..dynamics.coupler` is
memoryless: its force is a function of the two carbody ends' relative position and speed
only, so the state vectors are all there is to exchange).

The scheme: each rank integrates its own carriages and, at each cut, the ``g`` carriages of the
neighbour nearest the cut (*ghosts*), with their own traction and brake demands, by calls of
the unchanged compiled kernel of ``g`` substeps; after each call the neighbours swap the states
of their ``g`` carriages nearest the cut, which overwrite the ghosts. The kernel couples a
carriage only to its immediate neighbours, so a wrong state (the outermost ghost, whose outer
coupler is missing) spreads inwards by one carriage per substep: after ``g`` substeps it has
reached the last ghost and not yet the first carriage the rank owns. Every owned carriage thus
sees exactly the states the single-process kernel would have given it, and since the kernel's
results do not depend on where a carriage sits in its arrays (see
:mod:`..dynamics.rail_kernel`), the split run is bit-identical to the single-process run
(``tests/parallel``), the coupler force at the cut included: the front rank computes it from
its last owned carriage and its first ghost, as the single process does.

Cost: ``100 / g`` exchanges of ``g`` carriages' states (42 numbers each) per cut and 10 ms
control period, and ``g`` ghost carriages integrated twice per cut side; ``g`` is
``exchange_every`` (default 1), clamped to the smallest block next to a cut (ghosts come from
the neighbour's own block). Each exchange is one kernel call and one neighbour message from
Python; ``bench/bench_mpi.py`` measures what that costs.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from .._validation import ParameterError, check_choice
from ..dynamics.car_platoon import StepRecords
from ..dynamics.platoon_base import checked_inputs, whole_multiple
from ..dynamics.train_platoon import TrainPlatoonDynamics

#: "whole": a rank owns whole cars or whole trains (no exchange between two control steps, the
#: default); "carriages": contiguous blocks of carriages, trains split at the blocks' boundaries.
GROUPINGS = ("whole", "carriages")
# message tag of the states swapped at a cut
TAG_CUT = 31
#: Seconds a rank polls without pause for its neighbours' states at a cut (a neighbour's call
#: of a few substeps takes tens of microseconds) before it yields the core between polls.
CUT_SPIN_S = 2e-4


def _oversubscribed() -> bool:
    """More ranks on this host (MPICH's Hydra tells each process) than cores for this process:
    then a rank that spins keeps its neighbour, whose states it waits for, off the core."""
    local = int(os.environ.get("MPI_LOCALNRANKS", "1"))
    return local > len(os.sched_getaffinity(0))


@dataclass(frozen=True)
class MPIOptions:
    """How the MPI backend groups the vehicles over the ranks (``parallel=MPIOptions(...)``).

    Args:
        grouping: "whole" (default: whole cars, whole trains per rank) or "carriages"
            (trains only: contiguous blocks of carriages, trains split across ranks, see
            :mod:`platoon_env.parallel.split`).
        exchange_every: with "carriages", substeps between two exchanges at a cut, which is
            also the number of ghost carriages per cut side (1 to 100).
    """

    grouping: str = "whole"
    exchange_every: int = 1

    def __post_init__(self) -> None:
        check_choice("MPIOptions", "grouping", self.grouping, GROUPINGS)
        if not isinstance(self.exchange_every, (int, np.integer)) or not 1 <= self.exchange_every <= 100:
            raise ParameterError(
                f"MPIOptions.exchange_every = {self.exchange_every!r} must be an integer "
                "in [1, 100] (substeps between two exchanges at a cut)"
            )


class CarriageGroupDynamics(TrainPlatoonDynamics):
    """Carriages ``first .. stop - 1`` of ``TrainPlatoonDynamics(train, **kwargs)``, every platoon.

    The same parameters, coupling flags, tracks and kernel call as the whole platoon; only the
    carriages outside the range are left out (the last one's rear coupler is open). Its train
    accessors (train speeds, centres of mass, ``distribute``) do not apply to a part of a train;
    :meth:`advance`, ``state``, ``status`` and ``time_s`` do.
    """

    def __init__(self, train=None, *, first: int, stop: int, **kwargs) -> None:
        super().__init__(train, **kwargs)
        total = self.n_carriages
        if not (
            isinstance(first, (int, np.integer)) and isinstance(stop, (int, np.integer)) and 0 <= first < stop <= total
        ):
            raise ParameterError(
                f"CarriageGroupDynamics: first = {first!r}, stop = {stop!r} must satisfy "
                f"0 <= first < stop <= n_carriages = {total}"
            )
        self.first_carriage = int(first)
        self.n_carriages = int(stop) - int(first)
        sl = slice(self.first_carriage, int(stop))
        self.params = self.params[:, :, sl].copy()
        self.coupled = self.coupled[:, sl].copy()
        self.state = self.state[:, :, sl].copy()


@dataclass(frozen=True)
class SplitLayout:
    """Where each rank's carriages are: ``owned[r]`` and ``extended[r]`` (owned plus ghosts)
    as ``(first, stop)`` carriage indices; ``front[r]`` / ``rear[r]`` the neighbour rank across
    a cut ahead of / behind rank r's block (None: no cut there); ``every`` the exchange
    interval in substeps, which is the ghost width."""

    owned: tuple[tuple[int, int], ...]
    extended: tuple[tuple[int, int], ...]
    front: tuple[int | None, ...]
    rear: tuple[int | None, ...]
    every: int

    @property
    def n_cuts(self) -> int:
        return sum(r is not None for r in self.rear)


def split_layout(owned, coupled: np.ndarray, exchange_every: int) -> SplitLayout:
    """The ghosts and links of contiguous carriage blocks ``owned`` [(first, stop)] per rank.

    ``coupled`` (B, N): carriage i coupled to i + 1 in platoon b. A block boundary is a cut if
    any platoon couples across it. The ghost width is ``exchange_every`` clamped to the smallest
    block next to a cut (the ghosts come from the neighbour's own block)."""
    owned = [tuple(map(int, b)) for b in owned]
    active = [r for r, (a, b) in enumerate(owned) if b > a]
    across = np.asarray(coupled, dtype=bool).any(axis=0)
    front: list[int | None] = [None] * len(owned)
    rear: list[int | None] = [None] * len(owned)
    for r, s in zip(active, active[1:], strict=False):
        if across[owned[r][1] - 1]:
            rear[r], front[s] = s, r
    linked = [r for r in active if front[r] is not None or rear[r] is not None]
    every = min([int(exchange_every)] + [owned[r][1] - owned[r][0] for r in linked])
    extended = []
    for r, (a, b) in enumerate(owned):
        extended.append((a - (every if front[r] is not None else 0), b + (every if rear[r] is not None else 0)))
    return SplitLayout(tuple(owned), tuple(extended), tuple(front), tuple(rear), every)


class CutExchangeTimeout(RuntimeError):
    """A neighbour across a cut did not send its states in time (dead, hung or failed)."""


class SplitCarriages:
    """One rank's share of split trains: its :class:`CarriageGroupDynamics` (owned carriages and
    ghosts) advanced in calls of ``layout.every`` substeps, with the ghosts' states swapped with
    the neighbours after each call.

    ``advance`` returns the records of the owned carriages; ``owned_state`` is their state;
    ``state`` is the whole part's (owned and ghosts), which ``reset`` expects to be written.
    Every rank of a split run must call :meth:`advance` for the same control steps (the
    neighbours wait for each other's states, up to ``timeout_s``).
    """

    def __init__(
        self, part: CarriageGroupDynamics, layout: SplitLayout, rank: int, comm, timeout_s: float, describe=str
    ) -> None:
        from mpi4py import MPI

        self._MPI = MPI
        self.part, self.layout, self.rank, self.comm = part, layout, rank, comm
        self.timeout_s = float(timeout_s)
        self._describe = describe
        e0, _ = layout.extended[rank]
        o0, o1 = layout.owned[rank]
        self.owned = slice(o0 - e0, o1 - e0)
        g, n_b, n_state = layout.every, part.n_platoons, part.state.shape[0]
        self._links = []  # (neighbour, slice of the owned carriages it needs, slice of its ghosts here)
        if layout.front[rank] is not None:
            self._links.append((layout.front[rank], slice(o0 - e0, o0 - e0 + g), slice(0, g)))
        if layout.rear[rank] is not None:
            self._links.append((layout.rear[rank], slice(o1 - e0 - g, o1 - e0), slice(o1 - e0, o1 - e0 + g)))
        self._recv = [np.empty((n_state, n_b, g)) for _ in self._links]
        self._spin_s = 0.0 if _oversubscribed() else CUT_SPIN_S
        self.exchange_s = 0.0  # wall time spent in exchanges (messages and waiting for the neighbours)
        self.exchanges = 0

    # the interface the MPI backend uses
    @property
    def status(self) -> np.ndarray:
        return self.part.status

    @property
    def state(self) -> np.ndarray:
        return self.part.state

    @property
    def owned_state(self) -> np.ndarray:
        return self.part.state[:, :, self.owned]

    @property
    def time_s(self) -> float:
        return self.part.time_s

    @property
    def n_platoons(self) -> int:
        return self.part.n_platoons

    @property
    def dt_s(self) -> float:
        return self.part.dt_s

    def reset(self) -> None:
        """Zero the clock; the caller writes :attr:`state` (owned and ghosts) next."""
        self.part.reset()

    def warm_up(self) -> None:
        """Compile (or load) the kernel with one substep of the part alone (no exchange)."""
        shape = (self.part.n_platoons, self.part.n_carriages)
        self.part.advance(np.zeros(shape), np.zeros(shape), self.part.dt_s)

    def advance(self, traction_force_n, brake_force_n, duration_s: float) -> StepRecords:
        """Hold the (B, owned + ghosts) demands for ``duration_s``: calls of ``every`` substeps,
        each followed by the exchange at the cuts. Returns the owned carriages' records."""
        part = self.part
        n = whole_multiple("SplitCarriages.advance", "duration_s", duration_s, part.dt_s)
        # checked once per control step here; the short calls below skip the checks
        trac, fric = checked_inputs(
            (part.n_platoons, part.n_carriages),
            traction_force_n,
            "traction_force_n",
            brake_force_n,
            "brake_force_n",
            "N",
        )
        times, pieces = [], []
        done = 0
        while done < n:
            # a block without a cut needs no exchange: one call, as in one process
            k = min(self.layout.every, n - done) if self._links else n
            rec = part.integrate_substeps(trac, fric, k)
            times.append(rec.time_s)
            pieces.append(rec.data[:, self.owned])
            self.exchange()
            done += k
        return StepRecords(time_s=np.concatenate(times), data=np.concatenate(pieces, axis=2), channels=rec.channels)

    def exchange(self) -> None:
        """Swap the states nearest the cuts with the neighbours (their ghosts, ours)."""
        if not self._links:
            return
        MPI = self._MPI
        t0 = time.perf_counter()
        state = self.part.state
        requests, sends = [], []
        for (peer, _, _), buf in zip(self._links, self._recv, strict=True):
            requests.append(self.comm.Irecv(buf, source=peer, tag=TAG_CUT))
        for peer, mine, _ in self._links:
            out = np.ascontiguousarray(state[:, :, mine])
            sends.append(out)
            requests.append(self.comm.Isend(out, dest=peer, tag=TAG_CUT))
        deadline = time.monotonic() + self.timeout_s
        spin_until = time.perf_counter() + self._spin_s
        yield_until = spin_until + 2e-3
        while not MPI.Request.Testall(requests):
            now = time.perf_counter()
            if now > spin_until:
                if now < yield_until:
                    os.sched_yield()  # let a neighbour on this core run its substeps
                    continue
                if time.monotonic() > deadline:
                    for req in requests:
                        req.Cancel()
                    peers = ", ".join(f"rank {p} ({self._describe(p)})" for p, _, _ in self._links)
                    raise CutExchangeTimeout(
                        f"MPI rank {self.rank}: no coupler-cut states from its neighbours ({peers}) within "
                        f"{self.timeout_s:g} s at t = {self.part.time_s:.4f} s (dead, hung or failed)"
                    )
                time.sleep(5e-5)
        for (_, _, ghosts), buf in zip(self._links, self._recv, strict=True):
            state[:, :, ghosts] = buf
        self.exchange_s += time.perf_counter() - t0
        self.exchanges += 1

    def measure_exchange(self, repeats: int) -> float:
        """Median wall time [s] of one exchange (no integration; the neighbours must run it too)."""
        spent, count = self.exchange_s, self.exchanges  # the run's own figures stay as they were
        samples = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            self.exchange()  # idempotent: the ghosts already hold the neighbours' states
            samples.append(time.perf_counter() - t0)
        self.exchange_s, self.exchanges = spent, count
        return float(np.median(samples)) if samples else 0.0


__all__ = [
    "GROUPINGS",
    "MPIOptions",
    "CarriageGroupDynamics",
    "SplitLayout",
    "split_layout",
    "SplitCarriages",
    "CutExchangeTimeout",
]
