"""Vehicle-to-vehicle communication and what each follower receives.

Three pieces:

* :class:`CommunicationChannel`: a per-link sampled, delayed, lossy broadcast channel working
  on all links at once.
* :class:`ChannelBatch`: B such channels (one per platoon) stepped by one compiled call,
  :func:`channel_transmit`, whose state arrays :meth:`ChannelBatch.kernel_args` hands to a
  compiled caller (the env's control step). Every vehicle broadcasts ``(position, speed, acceleration)``
  (:data:`N_FIELDS` = 3, columns :data:`POS`, :data:`VEL`, :data:`ACC`); the leader may add
  one extra payload (e.g. its speed-limit preview) which travels in the leader's packets.
  Ideal by default: it then returns the current values.
* :class:`Received`: the per-follower data a distributed controller may use: its own sensors,
  the neighbours' broadcasts masked by the topology, the leader's broadcast masked by the
  pinning, and its own range sensor (gap and gap rate to the vehicle directly ahead).
  Entries a follower is not allowed to use are NaN, so a controller that reads them fails
  loudly. :meth:`Received.from_platoon` builds it from the true states, a topology and
  (optionally) a channel.

Layout of the channel's arrays (platoon use): senders ``S = N + 1`` in the order
``[leader, follower_1, ..., follower_N]``; receivers ``R = N`` followers; ``links[r, s]``
True when follower ``r`` receives from sender ``s``, i.e. ``links = [pinning | adjacency]``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numba import njit

from .._validation import ParameterError, check_nonnegative, check_positive, check_range
from .topology import Topology

POS, VEL, ACC = 0, 1, 2
#: fields of a broadcast state: position [m], speed [m/s], acceleration [m/s^2]
N_FIELDS = 3
FIELD_NAMES = ("position", "speed", "acceleration")
_T_EPS = 1e-9  # time tolerance [s] for sampling instants and arrivals


@dataclass(frozen=True)
class ChannelOutput:
    """What :meth:`CommunicationChannel.transmit` returns.

    ``states[r, s, :]``: last value of sender ``s`` received by ``r`` (NaN where no link);
    ``age_s[r, s]``: its age, now minus its sending time (NaN where no link);
    ``extra[r, ...]``: the leader's extra payload as last received by ``r`` (NaN where
    ``r`` has no link to sender 0), or None when no extra payload is sent.
    """

    states: np.ndarray
    age_s: np.ndarray
    extra: np.ndarray | None = None


class CommunicationChannel:
    """Sampled, delayed, lossy broadcast channel, one independent packet per link.

    Args:
        sample_period_s: broadcast period [s]; 0 (default) broadcasts at every call
            (every control step). Broadcast instants are ``t0 + k * period`` with ``t0`` the
            time of the first call (a call at or after an instant sends one packet).
        delay_s: transport delay [s] >= 0: a packet sent at ``t`` is usable from ``t + delay``.
        packet_loss: probability in ``[0, 1)`` that a packet is lost on a link,
            independently per link and packet.
        seed: seed of the ``numpy.random.Generator`` drawing the losses; the same seed and the
            same calls give the same losses. A loss draw of shape ``(R, S)`` is made at every
            broadcast instant whatever the links, so the stream does not depend on them.

    Hold: a receiver keeps the last packet it received on a link (a lost or not yet arrived
    packet changes nothing). Priming: a link that has never delivered anything (every link at
    the first call, a link created by a topology change) starts with the sender's current
    value, as if the platoon had been exchanging packets in a steady state before (the
    handshake of joining); its age is then 0.
    """

    def __init__(
        self,
        sample_period_s: float = 0.0,
        delay_s: float = 0.0,
        packet_loss: float = 0.0,
        seed: int | None = None,
    ) -> None:
        o = type(self).__name__
        self.sample_period_s = check_nonnegative(o, "sample_period_s", sample_period_s, "s")
        self.delay_s = check_nonnegative(o, "delay_s", delay_s, "s")
        self.packet_loss = check_range(o, "packet_loss", packet_loss, 0.0, 1.0, hi_open=True)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ParameterError(f"{o}.seed = {seed!r} must be None or an integer >= 0")
        self.seed = seed
        self.reset()

    @property
    def is_ideal(self) -> bool:
        """No sampling, delay or loss: :meth:`transmit` returns the current values."""
        return self.sample_period_s == 0.0 and self.delay_s == 0.0 and self.packet_loss == 0.0

    def reset(self) -> None:
        """Forget every held value and pending packet; restart the loss stream from the seed."""
        self._rng = np.random.default_rng(self.seed)
        self._held: np.ndarray | None = None  # (R, S, F)
        self._held_t: np.ndarray | None = None  # (R, S) sending time of the held value
        self._held_extra: np.ndarray | None = None  # (R, *E)
        self._pending: deque = deque()  # (t_send, payload (S, F), delivered (R, S), extra)
        self._t_last: float | None = None
        self._t0: float | None = None
        self._next_k = 0

    # ---------------------------------------------------------------- main call
    def transmit(
        self,
        t_s: float,
        payload: np.ndarray,
        links: np.ndarray,
        extra: np.ndarray | None = None,
    ) -> ChannelOutput:
        """Broadcast ``payload`` (S, F) at time ``t_s`` over ``links`` (R, S) and return what
        every receiver holds now. ``extra``: optional leader payload (any shape), carried by
        sender 0's packets. ``t_s`` must not decrease between calls."""
        o = type(self).__name__
        t = float(t_s)
        if not math.isfinite(t):
            raise ParameterError(f"{o}.transmit: t_s = {t_s!r} is not finite")
        if self._t_last is not None and t < self._t_last - _T_EPS:
            raise ParameterError(
                f"{o}.transmit: t_s = {t:.6g} s is earlier than the previous call ({self._t_last:.6g} s); "
                "time must not decrease (call reset() to start again)"
            )
        payload = np.asarray(payload, dtype=float)
        links = np.asarray(links, dtype=bool)
        if payload.ndim != 2 or links.ndim != 2 or links.shape[1] != payload.shape[0]:
            raise ParameterError(
                f"{o}.transmit: payload must be (S, F) and links (R, S), got {payload.shape} and {links.shape}"
            )
        ex = None if extra is None else np.asarray(extra, dtype=float)
        self._ensure_state(payload, links, ex)
        assert self._held is not None and self._held_t is not None

        # priming of links that never delivered anything
        fresh = links & ~np.isfinite(self._held_t)
        if fresh.any():
            self._deliver(t, payload, fresh, ex)

        # broadcast instant?
        if self._t0 is None:
            self._t0 = t
        due = True
        if self.sample_period_s > 0.0:
            due = t >= self._t0 + self._next_k * self.sample_period_s - _T_EPS
            if due:
                self._next_k = int(math.floor((t - self._t0) / self.sample_period_s + _T_EPS)) + 1
        if due:
            draw = self._rng.random(links.shape)
            delivered = links & (draw >= self.packet_loss)
            self._pending.append((t, payload.copy(), delivered, None if ex is None else ex.copy()))

        # arrivals (constant delay: arrival order = sending order)
        while self._pending and self._pending[0][0] + self.delay_s <= t + _T_EPS:
            t_send, pl, delivered, pex = self._pending.popleft()
            m = delivered & links
            if m.any():
                self._deliver(t_send, pl, m, pex)
        self._t_last = t

        states = np.where(links[:, :, None], self._held, np.nan)
        age = np.where(links, t - self._held_t, np.nan)
        out_extra = None
        if self._held_extra is not None:
            lead = links[:, 0].reshape((-1,) + (1,) * (self._held_extra.ndim - 1))
            out_extra = np.where(lead, self._held_extra, np.nan)
        return ChannelOutput(states, age, out_extra)

    def _deliver(self, t_send: float, payload: np.ndarray, mask: np.ndarray, extra: np.ndarray | None) -> None:
        self._held = np.where(mask[:, :, None], payload[None, :, :], self._held)
        self._held_t = np.where(mask, t_send, self._held_t)
        if extra is not None and self._held_extra is not None:
            lead = mask[:, 0].reshape((-1,) + (1,) * extra.ndim)
            self._held_extra = np.where(lead, extra[None, ...], self._held_extra)

    def _ensure_state(self, payload: np.ndarray, links: np.ndarray, extra: np.ndarray | None) -> None:
        o = type(self).__name__
        r, s = links.shape
        f = payload.shape[1]
        if self._held is None:
            self._held = np.full((r, s, f), np.nan)
            self._held_t = np.full((r, s), -np.inf)
        elif self._held.shape != (r, s, f):
            raise ParameterError(
                f"{o}.transmit: links/payload shape {(r, s, f)} differs from the held state {self._held.shape}; "
                "call insert_follower()/remove_follower() when the platoon changes, or reset()"
            )
        if extra is not None:
            if self._held_extra is None:
                self._held_extra = np.full((r,) + extra.shape, np.nan)
            elif self._held_extra.shape[1:] != extra.shape:
                raise ParameterError(
                    f"{o}.transmit: extra payload shape {extra.shape} differs from the previous one "
                    f"{self._held_extra.shape[1:]}"
                )

    # ---------------------------------------------------------------- platoon changes
    def insert_follower(self, index: int) -> None:
        """A follower joins at ``index``: a new receiver row ``index`` and sender column
        ``index + 1`` (nothing held: its links are primed at the next call). Every other
        link keeps its held value and pending packets."""
        if self._held is None:
            return
        r = self._held.shape[0]
        if not 0 <= int(index) <= r:
            raise ParameterError(f"{type(self).__name__}.insert_follower: index = {index!r} is outside [0, {r}]")
        i = int(index)
        self._held = np.insert(np.insert(self._held, i, np.nan, axis=0), i + 1, np.nan, axis=1)
        self._held_t = np.insert(np.insert(self._held_t, i, -np.inf, axis=0), i + 1, -np.inf, axis=1)
        if self._held_extra is not None:
            self._held_extra = np.insert(self._held_extra, i, np.nan, axis=0)
        self._pending = deque(
            (
                t,
                np.insert(pl, i + 1, np.nan, axis=0),
                np.insert(np.insert(dv, i, False, axis=0), i + 1, False, axis=1),
                pex,
            )
            for t, pl, dv, pex in self._pending
        )

    def remove_follower(self, index: int) -> None:
        """The follower at ``index`` leaves: receiver row ``index`` and sender column
        ``index + 1`` are dropped; every other link is kept."""
        if self._held is None:
            return
        r = self._held.shape[0]
        if not 0 <= int(index) < r:
            raise ParameterError(f"{type(self).__name__}.remove_follower: index = {index!r} is outside [0, {r - 1}]")
        i = int(index)
        self._held = np.delete(np.delete(self._held, i, axis=0), i + 1, axis=1)
        self._held_t = np.delete(np.delete(self._held_t, i, axis=0), i + 1, axis=1)
        if self._held_extra is not None:
            self._held_extra = np.delete(self._held_extra, i, axis=0)
        self._pending = deque(
            (t, np.delete(pl, i + 1, axis=0), np.delete(np.delete(dv, i, axis=0), i + 1, axis=1), pex)
            for t, pl, dv, pex in self._pending
        )

    def __repr__(self) -> str:
        return (
            f"CommunicationChannel(sample_period_s={self.sample_period_s}, delay_s={self.delay_s}, "
            f"packet_loss={self.packet_loss}, seed={self.seed})"
        )


@njit(cache=True)
def channel_transmit(
    t_s,
    payload,
    active,
    link_receiver,
    link_sender,
    sample_period_s,
    packet_loss,
    delay_s,
    held,
    held_t,
    t0,
    next_k,
    ring_t,
    ring_payload,
    ring_delivered,
    head,
    count,
    draws,
    draw_pos,
    states_out,
    age_out,
):
    """One call of B platoons' channels (the kernel of :meth:`ChannelBatch.transmit`).

    ``channel_transmit(t_s, payload, active, *batch.kernel_args())``; B platoons, R receivers,
    S senders, F fields, L links, H ring slots, D rows per block of loss draws. Platoon ``b``
    with ``active[b]`` False is skipped: none of its state or outputs is read or written. Only
    the L links are visited: entries without a link keep the NaN they were created with.

    Per-call inputs:
        t_s: ``(B,)`` float, the platoons' times [s] (not decreasing between a platoon's calls).
        payload: ``(B, S, F)`` float, what every sender broadcasts now.
        active: ``(B,)`` bool, the platoons that call now.

    Parameters (read only):
        link_receiver, link_sender: ``(L,)`` int64, link ``l`` goes from sender
            ``link_sender[l]`` to receiver ``link_receiver[l]`` (the True entries of ``links``).
        sample_period_s: broadcast period [s] (0: every call).
        packet_loss: loss probability per link and packet (0: no draw is read).
        delay_s: ``(B,)`` float, each platoon's transport delay [s].

    State (read and written in place):
        held: ``(B, R, S, F)`` last value received on each link (NaN before any).
        held_t: ``(B, R, S)`` its sending time [s] (-inf before any: the link is primed).
        t0: ``(B,)`` time of the first call (NaN before it) [s].
        next_k: ``(B,)`` int64, index of the next broadcast instant ``t0 + k * period``.
        ring_t, ring_payload, ring_delivered: ``(B, H)``, ``(B, H, S, F)``, ``(B, H, L)`` bool,
            the pending packets' sending times (inf when free), payloads and delivered links.
        head, count: ``(B,)`` int64, the oldest pending slot and the number of pending packets.
        draws: ``(B, D, R, S)`` uniform loss draws, drawn ahead from each platoon's stream (one
            ``(R, S)`` row per broadcast, whatever the links).
        draw_pos: ``(B,)`` int64, the next unused row of ``draws``.

    Outputs (written for the active platoons, on the links):
        states_out: ``(B, R, S, F)`` what every receiver holds now (NaN where no link).
        age_out: ``(B, R, S)`` its age, now minus its sending time [s] (NaN where no link).

    Returns True when some platoon has used up its block of loss draws: the caller refills it
    (:meth:`ChannelBatch.refill_draws`) before the next call. Raises ValueError when a
    broadcasting platoon finds no unused draw row or a full ring (calls closer than the
    ``min_call_interval_s`` the batch was sized for).
    """
    n_b = t_s.shape[0]
    n_links = link_receiver.shape[0]
    n_s, n_f = payload.shape[1], payload.shape[2]
    capacity = ring_t.shape[1]
    draw_block = draws.shape[1]
    refill = False
    for b in range(n_b):
        if not active[b]:
            continue
        t = t_s[b]
        # priming of links that never delivered anything
        for k in range(n_links):
            r, s = link_receiver[k], link_sender[k]
            if not math.isfinite(held_t[b, r, s]):
                for f in range(n_f):
                    held[b, r, s, f] = payload[b, s, f]
                held_t[b, r, s] = t
        # broadcast instant?
        if math.isnan(t0[b]):
            t0[b] = t
        due = True
        if sample_period_s > 0.0:
            due = t >= t0[b] + next_k[b] * sample_period_s - _T_EPS
            if due:
                next_k[b] = np.int64(math.floor((t - t0[b]) / sample_period_s + _T_EPS)) + 1
        if due:
            if count[b] >= capacity:
                raise ValueError("ChannelBatch: ring buffer full (calls closer than min_call_interval_s)")
            slot = (head[b] + count[b]) % capacity
            ring_t[b, slot] = t
            for s in range(n_s):
                for f in range(n_f):
                    ring_payload[b, slot, s, f] = payload[b, s, f]
            if packet_loss > 0.0:
                row = draw_pos[b]
                if row >= draw_block:
                    raise ValueError("ChannelBatch: no loss draws left (reset_platoon, then refill_draws)")
                for k in range(n_links):
                    ring_delivered[b, slot, k] = draws[b, row, link_receiver[k], link_sender[k]] >= packet_loss
                draw_pos[b] = row + 1
                refill = refill or row + 1 >= draw_block
            else:
                for k in range(n_links):
                    ring_delivered[b, slot, k] = True
            count[b] += 1
        # arrivals, oldest first (constant delay: arrival order = sending order)
        while count[b] > 0:
            h = head[b]
            t_send = ring_t[b, h]
            if not t_send + delay_s[b] <= t + _T_EPS:
                break
            for k in range(n_links):
                if ring_delivered[b, h, k]:
                    r, s = link_receiver[k], link_sender[k]
                    for f in range(n_f):
                        held[b, r, s, f] = ring_payload[b, h, s, f]
                    held_t[b, r, s] = t_send
            ring_t[b, h] = np.inf
            head[b] = (h + 1) % capacity
            count[b] -= 1
        # what every receiver holds on its links
        for k in range(n_links):
            r, s = link_receiver[k], link_sender[k]
            for f in range(n_f):
                states_out[b, r, s, f] = held[b, r, s, f]
            age_out[b, r, s] = t - held_t[b, r, s]
    return refill


class ChannelBatch:
    """B independent :class:`CommunicationChannel` s of one link pattern, one compiled call
    (:func:`channel_transmit`) for all of them.

    Platoon ``b``'s channel behaves exactly as ``CommunicationChannel(sample_period_s,
    delay_s[b], packet_loss, seed[b])`` called at the same times (tested): the same priming, the
    same broadcast instants, the same loss draws from the same per-platoon stream (drawn ahead in
    blocks, which reads the stream in the same order), the same
    hold. Pending packets sit in a ring buffer per platoon: with a constant delay and at most
    one broadcast per call, at most one packet arrives per call, so the buffer never holds more
    than ``ceil(max_delay_s / min_call_interval_s) + 2`` packets.

    All state lives in arrays (:meth:`kernel_args`), so a compiled caller can run the channel
    inside its own step; the outputs ``states`` ``(B, R, S, F)`` and ``age_s`` ``(B, R, S)``
    are arrays of the batch, overwritten by every call for the platoons that call.

    Args:
        n_platoons: B.
        links: ``(R, S)`` bool, the same for every platoon.
        n_fields: F, fields per sender (position, speed, acceleration).
        sample_period_s, packet_loss: as :class:`CommunicationChannel`.
        max_delay_s: the largest delay any platoon will get [s].
        min_call_interval_s: the shortest time between two calls [s] (the control period).
    """

    DRAW_BLOCK = 256

    def __init__(
        self,
        n_platoons: int,
        links: np.ndarray,
        n_fields: int = N_FIELDS,
        *,
        sample_period_s: float = 0.0,
        packet_loss: float = 0.0,
        max_delay_s: float = 0.0,
        min_call_interval_s: float,
        draw_block: int = DRAW_BLOCK,
    ) -> None:
        o = type(self).__name__
        self.draw_block = int(draw_block)
        self.sample_period_s = check_nonnegative(o, "sample_period_s", sample_period_s, "s")
        self.packet_loss = check_range(o, "packet_loss", packet_loss, 0.0, 1.0, hi_open=True)
        self.max_delay_s = check_nonnegative(o, "max_delay_s", max_delay_s, "s")
        self.links = np.ascontiguousarray(links, dtype=bool)
        b, (r, s_), f = int(n_platoons), self.links.shape, int(n_fields)
        self.shape = (b, r, s_, f)
        interval = check_positive(o, "min_call_interval_s", min_call_interval_s, "s")
        self.capacity = int(math.ceil(self.max_delay_s / interval + _T_EPS)) + 2
        h = self.capacity
        self.delay_s = np.zeros(b)
        self.held = np.full((b, r, s_, f), np.nan)
        self.held_t = np.full((b, r, s_), -np.inf)
        self._t0 = np.full(b, np.nan)
        self._next_k = np.zeros(b, dtype=np.int64)
        self._ring_t = np.full((b, h), np.inf)
        self._ring_payload = np.zeros((b, h, s_, f))
        self._link_receiver, self._link_sender = (
            np.ascontiguousarray(i, dtype=np.int64) for i in np.nonzero(self.links)
        )
        self._ring_delivered = np.zeros((b, h, len(self._link_receiver)), dtype=bool)
        self._head = np.zeros(b, dtype=np.int64)
        self._count = np.zeros(b, dtype=np.int64)
        self._rngs: list = [None] * b
        # rows drawn only when losses are drawn at all (one dummy row otherwise)
        self._draws = np.zeros((b, self.draw_block if self.packet_loss > 0.0 else 1, r, s_))
        self._draw_pos = np.full(b, self.draw_block, dtype=np.int64)
        self.states = np.full((b, r, s_, f), np.nan)
        self.age_s = np.full((b, r, s_), np.nan)
        self._all_active = np.ones(b, dtype=bool)
        self._kernel_args = (
            self._link_receiver,
            self._link_sender,
            self.sample_period_s,
            self.packet_loss,
            self.delay_s,
            self.held,
            self.held_t,
            self._t0,
            self._next_k,
            self._ring_t,
            self._ring_payload,
            self._ring_delivered,
            self._head,
            self._count,
            self._draws,
            self._draw_pos,
            self.states,
            self.age_s,
        )

    def reset_platoon(self, b: int, delay_s: float, seed: int | None) -> None:
        """Platoon ``b``'s channel starts afresh with ``delay_s`` and the loss stream of ``seed``."""
        o = type(self).__name__
        check_range(o, "delay_s", delay_s, 0.0, self.max_delay_s, unit="s")
        self.delay_s[b] = delay_s
        self.held[b] = np.nan
        self.held_t[b] = -np.inf
        self._t0[b] = np.nan
        self._next_k[b] = 0
        self._ring_t[b] = np.inf
        self._head[b] = 0
        self._count[b] = 0
        self._rngs[b] = np.random.default_rng(seed)
        self._draw_pos[b] = self.draw_block
        self._refill(b)

    def kernel_args(self) -> tuple:
        """The parameters and state arrays :func:`channel_transmit` takes after its per-call
        inputs ``(t_s, payload, active)``, in its argument order: ``(link_receiver, link_sender,
        sample_period_s, packet_loss, delay_s, held, held_t, t0, next_k, ring_t, ring_payload,
        ring_delivered, head, count, draws, draw_pos, states, age_s)``. The arrays are the batch's own (updated in
        place; :meth:`reset_platoon` writes into them too), so the tuple stays valid for the
        batch's life. After a call that returned True, call :meth:`refill_draws`."""
        return self._kernel_args

    def refill_draws(self) -> None:
        """Draw the next block of loss draws for the platoons that used theirs up (a Generator
        call per platoon, once every ``draw_block`` broadcasts): the stream is read in the same
        order as one ``(R, S)`` draw per broadcast."""
        if self.packet_loss > 0.0:
            for b in np.flatnonzero(self._draw_pos >= self.draw_block):
                self._refill(b)

    def _refill(self, b: int) -> None:
        if self.packet_loss > 0.0 and self._rngs[b] is not None:
            self._draws[b] = self._rngs[b].random(self._draws.shape[1:])
            self._draw_pos[b] = 0

    def transmit(self, t_s: np.ndarray, payload: np.ndarray, active: np.ndarray | None = None):
        """Broadcast ``payload`` (B, S, F) at the platoons' times ``t_s`` (B,) and return what
        every receiver holds now: ``(states (B, R, S, F), age_s (B, R, S))``, NaN where there is
        no link. ``active`` (B,) bool: the platoons that call now (the others keep their state;
        their outputs are meaningless). The returned arrays are the batch's :attr:`states` and
        :attr:`age_s`, overwritten by the next call (copy them to keep them)."""
        o = type(self).__name__
        b, r, s, f = self.shape
        t = np.asarray(t_s, dtype=float)
        pay = np.asarray(payload, dtype=float)
        act = self._all_active if active is None else np.asarray(active, dtype=bool)
        if t.shape != (b,) or pay.shape != (b, s, f) or act.shape != (b,):
            raise ParameterError(
                f"{o}.transmit: t_s, payload and active must have shapes {(b,)}, {(b, s, f)} and {(b,)}, "
                f"got {t.shape}, {pay.shape} and {act.shape}"
            )
        if channel_transmit(t, pay, act, *self._kernel_args):
            self.refill_draws()
        return self.states, self.age_s


def platoon_links(topology: Topology) -> np.ndarray:
    """``(N, N + 1)`` link mask ``[pinning | adjacency]`` for senders ``[leader, followers]``."""
    return np.concatenate([topology.pinning[:, None], topology.adjacency], axis=1).astype(bool)


@dataclass(frozen=True, eq=False)
class Received:
    """Everything the N followers may use at one control step.

    Attributes (all float arrays; "state" = ``[position, speed, acceleration]``):
        own: ``(N, 3)`` each follower's own sensors (its position along the route, speed,
            acceleration; no communication involved).
        neighbours: ``(N, N, 3)``; ``neighbours[i, j]`` is follower ``j``'s state as received by
            follower ``i``; NaN where ``adjacency[i, j] = 0``.
        leader: ``(N, 3)``; the leader's state as received by follower ``i``; NaN where
            ``pinning[i] = 0``.
        gap_m: ``(N,)`` own range sensor: reference-point distance to the vehicle directly
            ahead (the leader for follower_1).
        gap_rate_mps: ``(N,)`` own range-rate sensor: speed of the vehicle ahead minus own speed.
        leader_extra: ``(N, ...)`` the leader's extra payload as received (NaN where not
            pinned), or None.
        age_s: optional ``(N, N + 1)`` age of each held packet (column 0: the leader).

    Controllers must only use the entries the topology allows; the others may be anything
    (NaN by convention).
    """

    own: np.ndarray
    neighbours: np.ndarray
    leader: np.ndarray
    gap_m: np.ndarray
    gap_rate_mps: np.ndarray
    leader_extra: np.ndarray | None = None
    age_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        o = "Received"
        own = np.asarray(self.own, dtype=float)
        if own.ndim != 2 or own.shape[1] != N_FIELDS:
            raise ParameterError(f"{o}.own must have shape (N, {N_FIELDS}), got {own.shape}")
        n = own.shape[0]
        shapes = {
            "neighbours": (n, n, N_FIELDS),
            "leader": (n, N_FIELDS),
            "gap_m": (n,),
            "gap_rate_mps": (n,),
        }
        for field, shape in shapes.items():
            arr = np.asarray(getattr(self, field), dtype=float)
            if arr.shape != shape:
                raise ParameterError(f"{o}.{field} must have shape {shape} for N = {n} followers, got {arr.shape}")
            object.__setattr__(self, field, arr)
        object.__setattr__(self, "own", own)
        if self.leader_extra is not None:
            ex = np.asarray(self.leader_extra, dtype=float)
            if ex.ndim < 1 or ex.shape[0] != n:
                raise ParameterError(f"{o}.leader_extra must have shape (N, ...) with N = {n}, got {ex.shape}")
            object.__setattr__(self, "leader_extra", ex)
        if self.age_s is not None:
            ag = np.asarray(self.age_s, dtype=float)
            if ag.shape != (n, n + 1):
                raise ParameterError(f"{o}.age_s must have shape {(n, n + 1)}, got {ag.shape}")
            object.__setattr__(self, "age_s", ag)

    @property
    def n_followers(self) -> int:
        return int(self.own.shape[0])

    @classmethod
    def from_platoon(
        cls,
        leader_state,
        follower_states,
        topology: Topology,
        *,
        channel: CommunicationChannel | None = None,
        t_s: float | None = None,
        leader_extra=None,
        gap_m=None,
        gap_rate_mps=None,
    ) -> Received:
        """Build what each follower receives from the true states.

        Args:
            leader_state: ``(3,)`` leader ``[p, v, a]`` (p: its reference coordinate).
            follower_states: ``(N, 3)`` followers' ``[p, v, a]``, index 0 = follower_1.
            topology: who receives from whom (N followers).
            channel: the V2V channel (None: ideal). With a channel, ``t_s`` is required.
            leader_extra: optional leader payload (speed-limit preview), sent on the leader links.
            gap_m, gap_rate_mps: range-sensor readings; default: exact, from the states
                (``p_ahead - p_i`` and ``v_ahead - v_i``).
        """
        lead = np.asarray(leader_state, dtype=float).reshape(-1)
        fol = np.asarray(follower_states, dtype=float)
        if lead.shape != (N_FIELDS,) or fol.ndim != 2 or fol.shape[1] != N_FIELDS:
            raise ParameterError(
                f"Received.from_platoon: leader_state must be ({N_FIELDS},) and follower_states (N, {N_FIELDS}), "
                f"got {lead.shape} and {fol.shape}"
            )
        n = fol.shape[0]
        if topology.n_followers != n:
            raise ParameterError(
                f"Received.from_platoon: topology has {topology.n_followers} followers, the states have {n}"
            )
        payload = np.vstack([lead[None, :], fol])
        links = platoon_links(topology)
        ex = None if leader_extra is None else np.asarray(leader_extra, dtype=float)
        if channel is None:
            states = np.where(links[:, :, None], payload[None, :, :], np.nan)
            age = np.where(links, 0.0, np.nan)
            rx_extra = None
            if ex is not None:
                lk = links[:, 0].reshape((-1,) + (1,) * ex.ndim)
                rx_extra = np.where(lk, np.broadcast_to(ex, (n,) + ex.shape), np.nan)
        else:
            if t_s is None:
                raise ParameterError("Received.from_platoon: t_s is required with a channel")
            out = channel.transmit(t_s, payload, links, ex)
            states, age, rx_extra = out.states, out.age_s, out.extra
        ahead = payload[:-1]  # the vehicle directly ahead of follower i is payload row i
        if gap_m is None:
            gap_m = ahead[:, POS] - fol[:, POS]
        if gap_rate_mps is None:
            gap_rate_mps = ahead[:, VEL] - fol[:, VEL]
        return cls(
            own=fol.copy(),
            neighbours=states[:, 1:, :],
            leader=states[:, 0, :],
            gap_m=gap_m,
            gap_rate_mps=gap_rate_mps,
            leader_extra=rx_extra,
            age_s=age,
        )
