"""The channel kernel (``channel_transmit``) against the NumPy ``ChannelBatch`` it replaced.

``NumpyChannelBatch`` below is that previous implementation, kept here as the oracle: the kernel
must give the same outputs on random call patterns (skipped platoons, restarts, irregular call
intervals, refills of the loss draws), leave skipped platoons untouched, keep non-finite inputs
in their platoon and be callable from another compiled function.
"""

import math

import numpy as np
import pytest
from numba import njit

from platoon_env import ParameterError
from platoon_env.control import Topology, platoon_links
from platoon_env.control.communication import ChannelBatch, channel_transmit

_T_EPS = 1e-9


class NumpyChannelBatch:
    """The NumPy ChannelBatch before the kernel (oracle; same arguments and calls)."""

    def __init__(self, n_platoons, links, n_fields=3, *, sample_period_s, packet_loss, max_delay_s,
                 min_call_interval_s, draw_block):  # fmt: skip
        self.draw_block = int(draw_block)
        self.sample_period_s = sample_period_s
        self.packet_loss = packet_loss
        self.links = np.asarray(links, dtype=bool)
        b, (r, s_), f = int(n_platoons), self.links.shape, int(n_fields)
        self.capacity = int(math.ceil(max_delay_s / min_call_interval_s + _T_EPS)) + 2
        h = self.capacity
        self.delay_s = np.zeros(b)
        self.held = np.full((b, r, s_, f), np.nan)
        self.held_t = np.full((b, r, s_), -np.inf)
        self._t0 = np.full(b, np.nan)
        self._next_k = np.zeros(b, dtype=np.int64)
        self._ring_t = np.full((b, h), np.inf)
        self._ring_payload = np.zeros((b, h, s_, f))
        self._ring_mask = np.zeros((b, h, r, s_), dtype=bool)
        self._head = np.zeros(b, dtype=np.int64)
        self._count = np.zeros(b, dtype=np.int64)
        self._rngs = [None] * b
        self._draws = np.zeros((b, self.draw_block, r, s_))
        self._draw_pos = np.full(b, self.draw_block, dtype=np.int64)
        self._rows = np.arange(b)

    def reset_platoon(self, b, delay_s, seed):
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

    def _loss_draws(self, due):
        empty = due & (self._draw_pos >= self.draw_block)
        for b in np.flatnonzero(empty):
            self._draws[b] = self._rngs[b].random(self._draws.shape[1:])
            self._draw_pos[b] = 0
        out = self._draws[self._rows, np.minimum(self._draw_pos, self.draw_block - 1)]
        self._draw_pos += due
        return out

    def transmit(self, t_s, payload, active=None):
        t = np.asarray(t_s, dtype=float)
        act = np.ones(t.shape, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        links = self.links
        fresh = links & ~np.isfinite(self.held_t) & act[:, None, None]
        self._deliver(fresh, payload[:, None, :, :], t[:, None, None])
        first = act & np.isnan(self._t0)
        self._t0[first] = t[first]
        if self.sample_period_s > 0.0:
            due = act & (t >= self._t0 + self._next_k * self.sample_period_s - _T_EPS)
            with np.errstate(invalid="ignore"):  # NaN t0 of platoons that never called
                k = np.floor((t - self._t0) / self.sample_period_s + _T_EPS).astype(np.int64) + 1
            self._next_k = np.where(due, k, self._next_k)
        else:
            due = act
        if due.any():
            draw = self._loss_draws(due) if self.packet_loss > 0.0 else None
            delivered = links if draw is None else links & (draw >= self.packet_loss)
            slot = (self._head + self._count) % self.capacity
            b = np.flatnonzero(due)
            self._ring_t[b, slot[b]] = t[b]
            self._ring_payload[b, slot[b]] = payload[b]
            self._ring_mask[b, slot[b]] = np.broadcast_to(delivered, (len(self.delay_s),) + links.shape)[b]
            self._count += due
        for _ in range(self.capacity):
            head_t = self._ring_t[self._rows, self._head]
            arrive = act & (self._count > 0) & (head_t + self.delay_s <= t + _T_EPS)
            if not arrive.any():
                break
            mask = self._ring_mask[self._rows, self._head] & links & arrive[:, None, None]
            self._deliver(mask, self._ring_payload[self._rows, self._head][:, None, :, :], head_t[:, None, None])
            self._ring_t[self._rows[arrive], self._head[arrive]] = np.inf
            self._head = np.where(arrive, (self._head + 1) % self.capacity, self._head)
            self._count -= arrive
        states = np.where(links[None, :, :, None], self.held, np.nan)
        age = np.where(links[None], t[:, None, None] - self.held_t, np.nan)
        return states, age

    def _deliver(self, mask, payload, t_send):
        if mask.any():
            self.held = np.where(mask[..., None], payload, self.held)
            self.held_t = np.where(mask, t_send, self.held_t)


def _pair(n_platoons, topology, period_s, loss, max_delay_s, dt, draw_block):
    links = platoon_links(Topology.named(topology, 4))
    kw = dict(sample_period_s=period_s, packet_loss=loss, max_delay_s=max_delay_s, min_call_interval_s=dt)
    return ChannelBatch(n_platoons, links, draw_block=draw_block, **kw), NumpyChannelBatch(
        n_platoons, links, draw_block=draw_block, **kw
    )


@pytest.mark.parametrize(
    "topology, period_s, loss, max_delay_s",
    [("PF", 0.0, 0.0, 0.0), ("BDL", 0.0, 0.3, 0.25), ("TPLF", 0.25, 0.2, 0.3), ("PLF", 0.05, 0.5, 0.12)],
)
def test_kernel_equals_numpy_batch_on_random_calls(topology, period_s, loss, max_delay_s):
    n_b, dt = 5, 0.1
    new, old = _pair(n_b, topology, period_s, loss, max_delay_s, dt, draw_block=3)  # refills within the run
    rng = np.random.default_rng(11)

    def restart(b):
        delay, seed = float(rng.uniform(0.0, max_delay_s)), int(rng.integers(1000))
        new.reset_platoon(b, delay, seed)
        old.reset_platoon(b, delay, seed)

    for b in range(n_b):
        restart(b)
    t = np.zeros(n_b)
    max_age = 0.0
    for _ in range(120):
        active = rng.random(n_b) < 0.8
        payload = rng.normal(size=(n_b, 5, 3))
        states, age = new.transmit(t, payload, active)
        ref_states, ref_age = old.transmit(t, payload, active)
        np.testing.assert_array_equal(states[active], ref_states[active])
        np.testing.assert_array_equal(age[active], ref_age[active])
        max_age = max(max_age, float(np.nanmax(age[active], initial=0.0)))
        # irregular call intervals, never shorter than the control period
        t = t + np.where(active, dt * rng.choice([1.0, 1.0, 1.5, 2.0], size=n_b), 0.0)
        for b in np.flatnonzero(rng.random(n_b) < 0.02):  # an episode restarts
            restart(b)
            t[b] = 0.0
    # delays, losses or sampling really held old values (the comparison is not trivial)
    assert (period_s == 0.0 and loss == 0.0 and max_delay_s == 0.0) or max_age > dt


def test_skipped_platoons_are_untouched():
    new, _ = _pair(3, "BDL", 0.1, 0.3, 0.2, 0.1, draw_block=4)
    rng = np.random.default_rng(3)
    for b in range(3):
        new.reset_platoon(b, 0.2, b)
    for k in range(6):
        new.transmit(np.full(3, 0.1 * k), rng.normal(size=(3, 5, 3)))
    # the per-platoon arrays (B first): everything after the links and the two scalar parameters
    per_platoon = new.kernel_args()[4:]
    before = [np.copy(a) for a in per_platoon]
    active = np.array([True, False, True])
    new.transmit(np.full(3, 0.6), rng.normal(size=(3, 5, 3)), active)
    after = new.kernel_args()[4:]
    changed = 0
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a[1], b[1])  # platoon 1: state and outputs as they were
        changed += not np.array_equal(a[[0, 2]], b[[0, 2]])
    assert changed > 3  # the calling platoons did advance


def test_non_finite_payload_stays_in_its_platoon():
    runs = []
    for poison in (False, True):
        new, _ = _pair(3, "BDL", 0.0, 0.2, 0.2, 0.1, draw_block=5)
        for b in range(3):
            new.reset_platoon(b, 0.1 * b, 7 + b)
        rng = np.random.default_rng(5)
        out = []
        for k in range(12):
            payload = rng.normal(size=(3, 5, 3))
            if poison and k == 4:
                payload[1, 2] = [np.nan, np.inf, -np.inf]
            states, age = new.transmit(np.full(3, 0.1 * k), payload)
            out.append((states.copy(), age.copy()))
        runs.append(out)
    for (s_clean, a_clean), (s_bad, a_bad) in zip(*runs, strict=True):
        np.testing.assert_array_equal(s_clean[[0, 2]], s_bad[[0, 2]])
        np.testing.assert_array_equal(a_clean, a_bad)  # ages do not depend on the payload
    assert any(not np.isfinite(s[1][~np.isnan(s[1])]).all() for s, _ in runs[1])  # it did reach platoon 1


@njit
def _fused_step(t_s, payload, active, channel_args):
    """A stand-in for the env's compiled control step: the channel inside another njit function."""
    refill = channel_transmit(t_s, payload, active, *channel_args)
    return refill


def test_kernel_is_callable_from_a_compiled_function():
    direct, _ = _pair(2, "TPLF", 0.0, 0.4, 0.2, 0.1, draw_block=2)
    fused, _ = _pair(2, "TPLF", 0.0, 0.4, 0.2, 0.1, draw_block=2)
    for batch in (direct, fused):
        for b in range(2):
            batch.reset_platoon(b, 0.2, 40 + b)
    rng = np.random.default_rng(8)
    active = np.ones(2, dtype=bool)
    refills = 0
    for k in range(9):
        t, payload = np.full(2, 0.1 * k), rng.normal(size=(2, 5, 3))
        states, age = direct.transmit(t, payload)
        if _fused_step(t, payload, active, fused.kernel_args()):
            fused.refill_draws()
            refills += 1
        np.testing.assert_array_equal(fused.states, states)
        np.testing.assert_array_equal(fused.age_s, age)
    assert refills == 4  # a block of two draws is used up every second broadcast


def test_bad_calls_raise_clear_errors():
    links = platoon_links(Topology.named("PF", 2))
    batch = ChannelBatch(2, links, packet_loss=0.1, max_delay_s=0.2, min_call_interval_s=0.1)
    with pytest.raises(ParameterError, match="delay_s"):
        batch.reset_platoon(0, 0.5, 1)  # beyond max_delay_s: the ring would be too short
    with pytest.raises(ParameterError, match="payload"):
        batch.transmit(np.zeros(2), np.zeros((2, 2, 3)))
    with pytest.raises(ParameterError, match="min_call_interval_s"):
        ChannelBatch(2, links, min_call_interval_s=0.0)
    with pytest.raises(ValueError, match="no loss draws"):  # a platoon never reset has no loss stream
        batch.transmit(np.zeros(2), np.zeros((2, 3, 3)))
    for b in range(2):
        batch.reset_platoon(b, 0.2, b)
    with pytest.raises(ValueError, match="ring buffer full"):  # calls far closer than min_call_interval_s
        for k in range(10):
            batch.transmit(np.full(2, 0.001 * k), np.zeros((2, 3, 3)))
