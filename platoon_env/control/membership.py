"""Followers joining and leaving a running platoon: the one implementation that the simulation
driver (:func:`platoon_env.simulate.simulate_car_platoon`) and the environments
(:class:`platoon_env.envs.core.PlatoonCore`, config field ``membership_events``) share.

**Semantics.** A follower that *leaves* moves to the adjacent lane: from then on it is no
member of the platoon (no rank, no link, no collision partner), and it slows down by the event's
``speed_drop_mps`` under a speed loop of gain :data:`LANE_SPEED_GAIN_PER_S`; the follower behind
it now follows the member ahead of it. A follower that *joins* later starts in the adjacent lane
:data:`JOIN_OFFSET_M` behind its slot (the desired gap behind the member ahead of it) and, until
it joins, tracks the lower of the leader's speed and that member's plus :data:`SLOT_GAIN_PER_S`
times its distance to that slot (within +-:data:`SLOT_APPROACH_MAX_MPS`; not above the member's,
so that it does not pass a member that lags behind the leader; not above the leader's, so that
it does not rush into a member that is closing a gap ahead); at its event it joins at the rank its position gives
(behind every member ahead of it). The spacing law adds the joiner with fresh gains and drops
the leaver; every other follower keeps its gains
(:meth:`AdaptiveSpacingLaw.insert_follower <platoon_env.control.AdaptiveSpacingLaw.insert_follower>`,
:meth:`~platoon_env.control.AdaptiveSpacingLaw.insert_member` for a batched law). A follower
joining mid-platoon needs a gap: join where a follower has left, or at the tail (nothing here
opens one).

**Rank space.** Platoon ``b``'s members in platoon order are ``order[b, :n_members[b] + 1]``
(vehicle indices, the leader first); the vehicles outside follow in index order. The topology
among the members is the top-left ``n x n`` block of the full topology's matrices, which for
every named topology is the named topology of ``n`` followers (tested): a compiled kernel masks
the links to ranks beyond ``n_members[b]`` instead of rebuilding anything.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from .._validation import ParameterError, check_choice, check_nonnegative

#: A follower that will join starts this far behind its slot [m], so that the join is a transient.
JOIN_OFFSET_M = 2.0
#: Gain [1/s] of the speed loop of a vehicle in the adjacent lane.
LANE_SPEED_GAIN_PER_S = 0.5
#: Gain [1/s] from a joiner's distance to its slot to its target speed above the leader's.
SLOT_GAIN_PER_S = 0.2
#: Largest speed [m/s] above or below the leader's at which a joiner approaches its slot.
SLOT_APPROACH_MAX_MPS = 2.0

EVENT_KINDS = ("join", "leave")


@dataclasses.dataclass(frozen=True)
class MembershipEvent:
    """Follower ``vehicle`` (1 .. n_vehicles - 1, the vehicle index: ``follower_<vehicle>``)
    joins or leaves the platoon at ``time_s`` [s]."""

    time_s: float
    kind: str  #: "join" or "leave"
    vehicle: int
    speed_drop_mps: float = 3.0  #: a vehicle that leaves slows down by this much in the adjacent lane [m/s]

    def as_tuple(self) -> tuple:
        """``(time_s, kind, vehicle)``, with ``speed_drop_mps`` last if it is not the default."""
        out = (float(self.time_s), self.kind, int(self.vehicle))
        return out if self.speed_drop_mps == 3.0 else out + (float(self.speed_drop_mps),)


def check_events(events, n_vehicles: int, owner: str, horizon_s: float | None = None) -> tuple[MembershipEvent, ...]:
    """The events sorted by time, each a :class:`MembershipEvent` (or a ``(time_s, kind,
    vehicle)`` tuple when ``horizon_s`` is given: the env's config form), checked: kind, vehicle
    in ``[1, n_vehicles - 1]``, time in ``[0, horizon_s]``, a vehicle joins at most once and
    before it leaves, leaves at most once, and at least one follower is a member at every
    instant. Errors name ``owner[k]`` and the field."""
    out = []
    for k, e in enumerate(events):
        where = f"{owner}[{k}]"
        if not isinstance(e, MembershipEvent):
            if horizon_s is None or not (isinstance(e, (tuple, list)) and len(e) in (3, 4)):
                want = "a MembershipEvent" if horizon_s is None else "a (time_s, kind, follower) tuple"
                raise ParameterError(f"{where} must be {want}, got {e!r}")
            e = MembershipEvent(*e)
        out.append((e, where))
    out.sort(key=lambda p: p[0].time_s)
    seen_join, seen_leave = set(), set()
    for e, where in out:
        check_choice(where, "kind", e.kind, EVENT_KINDS)
        if not (isinstance(e.vehicle, (int, np.integer)) and not isinstance(e.vehicle, bool)) or not (
            1 <= e.vehicle <= n_vehicles - 1
        ):
            raise ParameterError(f"{where}.vehicle = {e.vehicle!r} is outside the followers [1, {n_vehicles - 1}]")
        check_nonnegative(where, "time_s", e.time_s, "s")
        if horizon_s is not None and e.time_s > horizon_s:
            raise ParameterError(f"{where}.time_s = {e.time_s!r} s is outside the episode [0, {horizon_s}] s")
        check_nonnegative(where, "speed_drop_mps", e.speed_drop_mps, "m/s")
        if e.kind == "join":
            if e.vehicle in seen_join or e.vehicle in seen_leave:
                raise ParameterError(f"{where}: follower {e.vehicle} may join once, before it leaves")
            seen_join.add(e.vehicle)
        else:
            if e.vehicle in seen_leave:
                raise ParameterError(f"{where}: follower {e.vehicle} leaves twice")
            seen_leave.add(e.vehicle)
    events = tuple(e for e, _ in out)
    n_members = n_vehicles - 1 - len(seen_join)
    if n_members < 1:
        raise ParameterError(f"{owner}: every follower joins later; at least one must start in the platoon")
    for e, where in out:
        n_members += 1 if e.kind == "join" else -1
        if n_members < 1:
            raise ParameterError(f"{where}: no follower would be left in the platoon; at least one must stay")
    return events


def joiners_of(events) -> set[int]:
    """The vehicles outside the platoon at the start: those that join later."""
    return {e.vehicle for e in events if e.kind == "join"}


def start_positions(gaps_m, joiners, x_last_m: float) -> np.ndarray:
    """Start positions (V,) [m] of the vehicles (leader first) when ``joiners`` start outside:
    each member ``gaps_m[k - 1]`` behind the member ahead, a joiner :data:`JOIN_OFFSET_M`
    behind the slot behind the member ahead (it takes no slot), and the rearmost vehicle at
    ``x_last_m``."""
    gaps = np.asarray(gaps_m, dtype=float)
    x = np.empty(gaps.size + 1)
    x[0] = 0.0
    last_member = 0.0
    for k in range(1, x.size):
        slot = last_member - gaps[k - 1]
        if k in joiners:
            x[k] = slot - JOIN_OFFSET_M
        else:
            x[k] = slot
            last_member = slot
    return x - x.min() + x_last_m


class Membership:
    """Who is in which of B platoons of V vehicles, as arrays the compiled kernels read, and the
    pending events (Python, touched only at an event).

    Arrays (updated in place): ``member`` (B, V) bool; ``order`` (B, V) int64 (the members in
    platoon order, leader first, then the vehicles outside); ``rank`` (B, V) int64 (0 the
    leader, -1 outside); ``n_members`` (B,) int64 member followers; ``lane_target_mps`` (B, V)
    the target speed of a vehicle in the adjacent lane (NaN: a joiner approaching its slot);
    ``next_event_s`` (B,) the time of each platoon's next event (inf: none)."""

    def __init__(self, n_platoons: int, n_vehicles: int) -> None:
        b, v = int(n_platoons), int(n_vehicles)
        self.member = np.ones((b, v), dtype=bool)
        self.order = np.tile(np.arange(v, dtype=np.int64), (b, 1))
        self.rank = self.order.copy()
        self.n_members = np.full(b, v - 1, dtype=np.int64)
        self.lane_target_mps = np.full((b, v), np.nan)
        self.next_event_s = np.full(b, np.inf)
        self._members: list[list[int]] = [list(range(v)) for _ in range(b)]
        self._pending: list[list[MembershipEvent]] = [[] for _ in range(b)]

    def reset_platoon(self, b: int, events) -> None:
        """Platoon ``b`` starts with every vehicle but the joiners of ``events`` (checked, sorted)."""
        joiners = joiners_of(events)
        self._members[b] = [k for k in range(self.member.shape[1]) if k not in joiners]
        self._pending[b] = list(events)
        self.lane_target_mps[b] = np.nan
        self._publish(b)

    def members(self, b: int) -> list[int]:
        """Platoon ``b``'s members in platoon order (vehicle indices, leader first)."""
        return list(self._members[b])

    def apply_due(self, b: int, t_s: float, x_m, v_mps) -> list[tuple[MembershipEvent, int]]:
        """Apply platoon ``b``'s events due at ``t_s`` (positions ``x_m``, speeds ``v_mps`` (V,)
        now): returns ``(event, follower index in rank space)`` for each, in order, for the
        caller's spacing law (insert at / remove at that index)."""
        done = []
        pending, members = self._pending[b], self._members[b]
        while pending and pending[0].time_s <= t_s + 1e-9:
            ev = pending.pop(0)
            if ev.kind == "join":
                # its rank is where it is: behind the members that are ahead of it
                rank = sum(1 for m in members if x_m[m] > x_m[ev.vehicle])
                members.insert(rank, ev.vehicle)
            else:
                rank = members.index(ev.vehicle)
                members.remove(ev.vehicle)
                self.lane_target_mps[b, ev.vehicle] = max(float(v_mps[ev.vehicle]) - ev.speed_drop_mps, 0.0)
            done.append((ev, rank - 1))
        if done:
            self._publish(b)
        return done

    def _publish(self, b: int) -> None:
        members = self._members[b]
        n_veh = self.member.shape[1]
        outside = [k for k in range(n_veh) if k not in members]
        self.order[b] = members + outside
        self.member[b] = False
        self.member[b, members] = True
        self.rank[b] = -1
        self.rank[b, members] = np.arange(len(members))
        self.n_members[b] = len(members) - 1
        self.next_event_s[b] = self._pending[b][0].time_s if self._pending[b] else np.inf

    def kernel_args(self) -> tuple:
        """``(order, rank, n_members, member)``: what the compiled observation and control steps read."""
        return (self.order, self.rank, self.n_members, self.member)


@njit(cache=True)
def lane_demand_kernel(x_m, v_mps, member, lane_target_mps, slot_standstill_m, slot_headway_s, active, demand_out):
    """Acceleration demands of the followers outside the platoon (adjacent lane), written into
    ``demand_out`` (B, N) at their rows (members' rows untouched), for the ``active`` (B,)
    platoons: ``LANE_SPEED_GAIN_PER_S (target - v)`` with a leaver's fixed target speed, or for
    a joiner (target NaN) the lower of the leader's and the member ahead's speed plus
    ``SLOT_GAIN_PER_S`` times its distance to the slot ``standstill + headway v`` behind the
    nearest member ahead of it (the leader if none),
    within +-``SLOT_APPROACH_MAX_MPS``. ``x_m``, ``v_mps``, ``member``, ``lane_target_mps``
    (B, V), leader first."""
    n_platoons, n_vehicles = x_m.shape
    for b in range(n_platoons):
        if not active[b]:
            continue
        for k in range(1, n_vehicles):
            if member[b, k]:
                continue
            target = lane_target_mps[b, k]
            if math.isnan(target):
                ahead = 0
                best = math.inf
                for m in range(n_vehicles):
                    if member[b, m] and x_m[b, m] > x_m[b, k] and x_m[b, m] < best:
                        best = x_m[b, m]
                        ahead = m
                slot_error = x_m[b, ahead] - (slot_standstill_m + slot_headway_s * v_mps[b, k]) - x_m[b, k]
                approach = min(max(SLOT_GAIN_PER_S * slot_error, -SLOT_APPROACH_MAX_MPS), SLOT_APPROACH_MAX_MPS)
                target = min(v_mps[b, 0], v_mps[b, ahead]) + approach
            demand_out[b, k - 1] = LANE_SPEED_GAIN_PER_S * (target - v_mps[b, k])


@njit(cache=True)
def to_rank_space(order, n_members, active, own, received, age_s, own_r, received_r, age_r):
    """Gather the followers' own states (B, N, F), what they hold (B, N, V, F) and its ages
    (B, N, V), all in vehicle order, into rank order for the member followers (rows
    ``0 .. n_members[b] - 1`` of ``own_r``, ``received_r``, ``age_r``; senders in rank order
    too). Rows beyond are zeroed (the law kernels do not read them)."""
    n_platoons, n_followers, n_vehicles = age_s.shape
    n_fields = own.shape[2]
    for b in range(n_platoons):
        if not active[b]:
            continue
        for fi in range(n_followers):
            if fi >= n_members[b]:
                for f in range(n_fields):
                    own_r[b, fi, f] = 0.0
                for rj in range(n_vehicles):
                    age_r[b, fi, rj] = 0.0
                    for f in range(received.shape[3]):
                        received_r[b, fi, rj, f] = 0.0
                continue
            row = order[b, fi + 1] - 1
            for f in range(n_fields):
                own_r[b, fi, f] = own[b, row, f]
            for rj in range(n_vehicles):
                j = order[b, rj]
                age_r[b, fi, rj] = age_s[b, row, j]
                for f in range(received.shape[3]):
                    received_r[b, fi, rj, f] = received[b, row, j, f]


@njit(cache=True)
def from_rank_space(order, n_members, active, values_r, out):
    """Scatter per-follower values (B, N) in rank order back to vehicle order: members get
    theirs, the followers outside 0 (active platoons only)."""
    n_platoons, n_followers = out.shape
    for b in range(n_platoons):
        if not active[b]:
            continue
        for i in range(n_followers):
            out[b, i] = 0.0
        for fi in range(n_members[b]):
            out[b, order[b, fi + 1] - 1] = values_r[b, fi]


__all__ = [
    "EVENT_KINDS",
    "JOIN_OFFSET_M",
    "LANE_SPEED_GAIN_PER_S",
    "SLOT_APPROACH_MAX_MPS",
    "SLOT_GAIN_PER_S",
    "Membership",
    "MembershipEvent",
    "check_events",
    "from_rank_space",
    "joiners_of",
    "lane_demand_kernel",
    "start_positions",
    "to_rank_space",
]
