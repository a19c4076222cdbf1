"""ChannelBatch equals B independent CommunicationChannels called at the same times."""

import numpy as np
import pytest

from platoon_env.control import Topology, platoon_links
from platoon_env.control.communication import ChannelBatch, CommunicationChannel


@pytest.mark.parametrize("period_s, loss", [(0.0, 0.0), (0.0, 0.3), (0.25, 0.2), (0.05, 0.1)])
def test_batch_equals_independent_channels(period_s, loss):
    topo = Topology.named("BDL", 4)
    links = platoon_links(topo)
    delays = [0.0, 0.1, 0.25, 0.3]
    seeds = [1, 2, 3, 4]
    dt = 0.1
    batch = ChannelBatch(
        4, links, sample_period_s=period_s, packet_loss=loss, max_delay_s=0.3, min_call_interval_s=dt, draw_block=7
    )  # refills within the run
    singles = []
    for b, (d, s) in enumerate(zip(delays, seeds, strict=True)):
        batch.reset_platoon(b, d, s)
        singles.append(CommunicationChannel(sample_period_s=period_s, delay_s=d, packet_loss=loss, seed=s))
    rng = np.random.default_rng(0)
    steps = np.zeros(4, dtype=int)
    for _ in range(60):
        active = rng.random(4) < 0.8  # platoons that skip a call keep their state
        t = steps * dt
        payload = rng.normal(size=(4, 5, 3))
        states, age = batch.transmit(t, payload, active)
        for b in np.flatnonzero(active):
            out = singles[b].transmit(float(t[b]), payload[b], links)
            np.testing.assert_array_equal(states[b], out.states)
            np.testing.assert_allclose(age[b], out.age_s, rtol=0, atol=1e-12)
        steps += active
    # delayed, lossy links really held old values at some point (the test is not trivial)
    assert loss == 0.0 and period_s == 0.0 or np.nanmax(age) > 0.0


def test_reset_platoon_restarts_its_stream_only():
    links = platoon_links(Topology.named("PF", 2))
    batch = ChannelBatch(2, links, packet_loss=0.5, max_delay_s=0.2, min_call_interval_s=0.1)
    for b in range(2):
        batch.reset_platoon(b, 0.2, 7)
    pay = np.arange(2 * 3 * 3, dtype=float).reshape(2, 3, 3)
    first = [batch.transmit(np.full(2, 0.1 * k), pay + k)[1].copy() for k in range(10)]
    batch.reset_platoon(0, 0.2, 7)
    again = [batch.transmit(np.array([0.1 * k, 0.1 * (k + 10)]), pay + k)[1].copy() for k in range(10)]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a[0], b[0])  # platoon 0 replays its stream
