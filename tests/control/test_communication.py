"""The V2V channel (delay, loss, sampling, hold, determinism) and the per-follower Received data."""

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.control.communication import (
    ACC,
    POS,
    VEL,
    CommunicationChannel,
    Received,
    platoon_links,
)
from platoon_env.control.topology import Topology

DT = 0.01


def _payload(t, n_senders=4):
    """Sender s broadcasts [t + 100 s, 10 + s, s] so that values identify time and sender."""
    s = np.arange(n_senders, dtype=float)
    return np.stack([t + 100.0 * s, 10.0 + s, s], axis=1)


def _links(n_r=3, n_s=4):
    return platoon_links(Topology.named("PLF", n_r)) if n_s == n_r + 1 else np.ones((n_r, n_s), bool)


def test_ideal_channel_returns_current_values_and_nan_elsewhere():
    ch = CommunicationChannel()
    assert ch.is_ideal
    links = _links()
    for k in range(5):
        t = k * DT
        out = ch.transmit(t, _payload(t), links)
        expected = np.where(links[:, :, None], _payload(t)[None], np.nan)
        np.testing.assert_array_equal(out.states, expected)
        np.testing.assert_array_equal(out.age_s, np.where(links, 0.0, np.nan))


def test_delay_shifts_by_delay_and_is_primed_at_start():
    ch = CommunicationChannel(delay_s=0.1)
    links = np.ones((2, 3), bool)
    for k in range(40):
        t = k * DT
        out = ch.transmit(t, _payload(t, 3), links)
        if t < 0.1 - 1e-9:  # primed with the first value, nothing arrived yet
            np.testing.assert_allclose(out.states[:, 0, POS], 0.0)
            np.testing.assert_allclose(out.age_s, t)
        else:
            np.testing.assert_allclose(out.states[:, 0, POS], t - 0.1, atol=1e-12)
            np.testing.assert_allclose(out.age_s, 0.1, atol=1e-12)


def test_sampling_holds_between_broadcasts():
    ch = CommunicationChannel(sample_period_s=0.05)
    links = np.ones((1, 2), bool)
    got = [ch.transmit(k * DT, _payload(k * DT, 2), links).states[0, 1, POS] - 100.0 for k in range(21)]
    expected = [np.floor(k / 5 + 1e-9) * 0.05 for k in range(21)]
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_loss_rate_hold_and_age():
    ch = CommunicationChannel(packet_loss=0.3, seed=7)
    links = np.ones((5, 6), bool)
    lost = 0
    total = 0
    prev = None
    for k in range(2000):
        t = k * DT
        out = ch.transmit(t, _payload(t, 6), links)
        fresh = np.isclose(out.age_s, 0.0)
        if prev is not None:
            lost += int((~fresh).sum())
            total += fresh.size
            # a lost packet leaves the previous value in place
            held = ~fresh
            np.testing.assert_array_equal(out.states[held], prev[held])
        assert np.all(out.age_s >= -1e-12)
        prev = out.states.copy()
    assert lost / total == pytest.approx(0.3, abs=0.02)


def test_deterministic_under_seed():
    def run(seed):
        ch = CommunicationChannel(delay_s=0.03, packet_loss=0.2, sample_period_s=0.02, seed=seed)
        return np.stack([ch.transmit(k * DT, _payload(k * DT), _links()).states for k in range(300)])

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    ch = CommunicationChannel(packet_loss=0.2, seed=3)
    first = [ch.transmit(k * DT, _payload(k * DT), _links()).states for k in range(50)]
    ch.reset()
    again = [ch.transmit(k * DT, _payload(k * DT), _links()).states for k in range(50)]
    np.testing.assert_array_equal(np.stack(first), np.stack(again))


def test_extra_payload_travels_with_leader_packets():
    ch = CommunicationChannel(delay_s=0.05)
    links = platoon_links(Topology.named("PF", 3))  # only follower_1 hears the leader
    for k in range(20):
        t = k * DT
        preview = np.array([[1000.0 + t, 25.0], [2000.0, 20.0]])
        out = ch.transmit(t, _payload(t), links, extra=preview)
    assert out.extra.shape == (3, 2, 2)
    np.testing.assert_allclose(out.extra[0, 0, 0], 1000.0 + 19 * DT - 0.05)
    assert np.isnan(out.extra[1:]).all()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(delay_s=-0.1), r"CommunicationChannel.delay_s = -0.1 s is outside the allowed range \[0, inf\) s"),
        (dict(packet_loss=1.0), r"CommunicationChannel.packet_loss = 1 is outside the allowed range \[0, 1\)"),
        (dict(packet_loss=-0.1), r"packet_loss = -0.1 is outside"),
        (dict(sample_period_s=-1.0), r"sample_period_s = -1 s is outside"),
        (dict(seed=-3), r"seed = -3 must be None or an integer >= 0"),
        (dict(seed=1.5), r"seed = 1.5"),
    ],
)
def test_bad_configuration_is_named(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        CommunicationChannel(**kwargs)


def test_time_must_not_go_back_and_shapes_must_match():
    ch = CommunicationChannel()
    ch.transmit(1.0, _payload(1.0), _links())
    with pytest.raises(ParameterError, match=r"earlier than the previous call"):
        ch.transmit(0.5, _payload(0.5), _links())
    with pytest.raises(ParameterError, match=r"insert_follower\(\)/remove_follower\(\)"):
        ch.transmit(2.0, _payload(2.0, 5), np.ones((4, 5), bool))


def test_insert_and_remove_keep_other_links():
    ch = CommunicationChannel(delay_s=0.05)
    top = Topology.named("PLF", 3)
    for k in range(10):
        ch.transmit(k * DT, _payload(k * DT), platoon_links(top))
    before = ch.transmit(0.1, _payload(0.1), platoon_links(top)).states
    ch.insert_follower(1)
    top4 = top.with_follower_inserted(1)
    after = ch.transmit(0.1, _payload(0.1, 5), platoon_links(top4)).states
    # old follower_1 (row 0) keeps what it held from the leader; the joiner is primed now
    np.testing.assert_array_equal(after[0, 0], before[0, 0])
    np.testing.assert_array_equal(after[2, 0], before[1, 0])  # old follower_2 is now row 2
    np.testing.assert_array_equal(after[1, 0], _payload(0.1, 5)[0])
    ch.remove_follower(1)
    again = ch.transmit(0.1, _payload(0.1), platoon_links(top)).states
    np.testing.assert_array_equal(again[1, 0], before[1, 0])


def test_received_from_platoon_masks_and_sensors():
    top = Topology.named("PF", 4)
    lead = np.array([100.0, 20.0, 0.5])
    fol = np.array([[88.0, 19.0, 0.1], [76.5, 19.5, 0.2], [64.0, 20.0, 0.3], [52.0, 20.5, 0.4]])
    rx = Received.from_platoon(lead, fol, top)
    np.testing.assert_allclose(rx.gap_m, [12.0, 11.5, 12.5, 12.0])
    np.testing.assert_allclose(rx.gap_rate_mps, [1.0, -0.5, -0.5, -0.5])
    np.testing.assert_array_equal(rx.own, fol)
    assert np.isfinite(rx.leader[0]).all() and np.isnan(rx.leader[1:]).all()
    mask = top.adjacency.astype(bool)
    assert np.isfinite(rx.neighbours[mask]).all() and np.isnan(rx.neighbours[~mask]).all()
    np.testing.assert_array_equal(rx.neighbours[2, 1], fol[1])
    assert rx.leader[0, ACC] == 0.5 and rx.neighbours[3, 2, VEL] == 20.0
    with pytest.raises(ParameterError, match=r"t_s is required"):
        Received.from_platoon(lead, fol, top, channel=CommunicationChannel())
    with pytest.raises(ParameterError, match=r"topology has 4 followers, the states have 3"):
        Received.from_platoon(lead, fol[:3], top)
    with pytest.raises(ParameterError, match=r"Received.gap_m must have shape \(4,\)"):
        Received(rx.own, rx.neighbours, rx.leader, np.zeros(3), rx.gap_rate_mps)
