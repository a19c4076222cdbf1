"""Joins and leaves (platoon_env.control.membership): event checks, the rank-space law of a
platoon with fewer members equals the law of that smaller platoon, gains move with the
followers, and the adjacent lane's speed loop."""

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.control import MULTIBODY_LAW_PARAMS, AdaptiveLawParams, AdaptiveSpacingLaw, Received, Topology
from platoon_env.control.membership import (
    JOIN_OFFSET_M,
    Membership,
    MembershipEvent,
    check_events,
    from_rank_space,
    lane_demand_kernel,
    start_positions,
    to_rank_space,
)
from platoon_env.control.topology import TOPOLOGY_NAMES

N, DT = 5, 0.1


@pytest.mark.parametrize("name", TOPOLOGY_NAMES)
def test_named_topology_of_fewer_followers_is_the_top_left_block(name):
    big = Topology.named(name, 6)
    for n in range(1, 7):
        small = Topology.named(name, n)
        assert np.array_equal(small.adjacency, big.adjacency[:n, :n])
        assert np.array_equal(small.pinning, big.pinning[:n])


def _inputs(rng, b, n):
    own = rng.normal(size=(b, n, 3)) * [3.0, 1.0, 0.5] + [[-12.0 * (k + 1), 20.0, 0.0] for k in range(n)]
    rx = np.empty((b, n, n + 1, 3))
    for i in range(n):
        rx[:, i, 0] = [0.0, 20.0, 0.1]
        rx[:, i, 1:] = own
    rx += rng.normal(size=rx.shape) * 0.05
    age = rng.uniform(0.0, 0.2, size=(b, n, n + 1))
    return own, rx, age


@pytest.mark.parametrize("name", TOPOLOGY_NAMES)
@pytest.mark.parametrize("params", [MULTIBODY_LAW_PARAMS, AdaptiveLawParams()], ids=["multibody", "lag"])
def test_batched_law_with_fewer_members_equals_the_smaller_platoons_law(name, params):
    """Platoon b with m members (rank space: rows 0..m-1) steps exactly as an unbatched law of
    the named topology of m followers; rows beyond give 0 and keep their gains."""
    rng = np.random.default_rng(1)
    counts = np.array([N, 3, 1, 4])
    batched = AdaptiveSpacingLaw(Topology.named(name, N), params=params, n_platoons=counts.size)
    batched.n_members[:] = counts
    singles = [AdaptiveSpacingLaw(Topology.named(name, int(m)), params=params) for m in counts]
    for _ in range(20):
        own, rx, age = _inputs(rng, counts.size, N)
        u = batched.step_arrays(own, rx, age, DT)
        for b, m in enumerate(counts):
            m = int(m)
            received = Received(
                own=own[b, :m],
                neighbours=rx[b, :m, 1 : m + 1],
                leader=rx[b, :m, 0],
                gap_m=np.full(m, 12.0),
                gap_rate_mps=np.zeros(m),
                age_s=age[b, :m, : m + 1],
            )
            want = singles[b].step(received, DT)
            np.testing.assert_allclose(u[b, :m], want, rtol=1e-12, atol=1e-12)
            assert (u[b, m:] == 0.0).all()
            np.testing.assert_allclose(batched.c[b, :m], singles[b].c, rtol=1e-12)
            assert (batched.c[b, m:] == params.c_initial).all()


def test_insert_and_remove_member_move_the_gains_as_the_unbatched_law():
    topo = Topology.named("PF", 4)
    batched = AdaptiveSpacingLaw(topo, n_platoons=1)
    single = AdaptiveSpacingLaw(Topology.named("PF", 3))
    batched.n_members[0] = 3
    batched.c[0, :3] = single.c[:] = [1.5, 2.5, 3.5]
    batched.insert_member(0, 1)
    single.insert_follower(1)
    np.testing.assert_array_equal(batched.c[0], single.c)
    assert batched.n_members[0] == 4
    batched.remove_member(0, 0)
    single.remove_follower(0)
    np.testing.assert_array_equal(batched.c[0, :3], single.c)
    assert batched.n_members[0] == 3
    with pytest.raises(ParameterError, match=r"index = 3 is outside the allowed range \[0, 2\]"):
        batched.remove_member(0, 3)


def test_rank_space_gather_and_scatter_follow_the_order():
    order = np.array([[0, 1, 3, 4, 2]])  # vehicle 2 outside: 3 member followers
    n_members = np.array([3])
    active = np.ones(1, dtype=bool)
    n, v = 4, 5
    own = np.arange(n * 3, dtype=float).reshape(1, n, 3)
    rx = np.arange(n * v * 3, dtype=float).reshape(1, n, v, 3)
    age = np.arange(n * v, dtype=float).reshape(1, n, v)
    own_r, rx_r, age_r = np.full_like(own, 7.0), np.full_like(rx, 7.0), np.full_like(age, 7.0)
    to_rank_space(order, n_members, active, own, rx, age, own_r, rx_r, age_r)
    np.testing.assert_array_equal(own_r[0, :3], own[0, [0, 2, 3]])  # vehicles 1, 3, 4
    np.testing.assert_array_equal(rx_r[0, 1], rx[0, 2][order[0]])  # vehicle 3's data, senders by rank
    np.testing.assert_array_equal(age_r[0, 2], age[0, 3][order[0]])
    assert (own_r[0, 3] == 0.0).all() and (rx_r[0, 3] == 0.0).all()
    out = np.full((1, n), 9.0)
    from_rank_space(order, n_members, active, np.array([[1.0, 3.0, 4.0, 99.0]]), out)
    np.testing.assert_array_equal(out[0], [1.0, 0.0, 3.0, 4.0])


def test_membership_applies_joins_at_the_rank_their_position_gives():
    events = check_events([MembershipEvent(1.0, "leave", 2), MembershipEvent(2.0, "join", 4)], 5, "t")
    m = Membership(1, 5)
    m.reset_platoon(0, events)
    assert m.members(0) == [0, 1, 2, 3] and m.n_members[0] == 3 and m.next_event_s[0] == 1.0
    v = np.full(5, 20.0)
    assert m.apply_due(0, 0.5, np.zeros(5), v) == []
    ((ev, index),) = m.apply_due(0, 1.0, np.zeros(5), v)
    assert ev.kind == "leave" and index == 1 and m.lane_target_mps[0, 2] == 17.0
    assert m.members(0) == [0, 1, 3] and m.rank[0].tolist() == [0, 1, -1, 2, -1]
    x = np.array([50.0, 38.0, 10.0, 26.0, 30.0])  # vehicle 4 now ahead of vehicle 3
    ((ev, index),) = m.apply_due(0, 2.0, x, v)
    assert index == 1 and m.members(0) == [0, 1, 4, 3] and m.order[0].tolist() == [0, 1, 4, 3, 2]
    assert m.next_event_s[0] == np.inf


def test_events_are_checked_with_the_field_named():
    with pytest.raises(ParameterError, match=r"ev\[0\]\.vehicle = 5 is outside the followers \[1, 4\]"):
        check_events([(1.0, "leave", 5)], 5, "ev", 10.0)
    with pytest.raises(ParameterError, match=r"ev\[0\]\.time_s = 11.0 s is outside the episode \[0, 10.0\] s"):
        check_events([(11.0, "leave", 1)], 5, "ev", 10.0)
    with pytest.raises(ParameterError, match=r"ev\[0\]\.kind"):
        check_events([(1.0, "merge", 1)], 5, "ev", 10.0)
    with pytest.raises(ParameterError, match="no follower would be left"):
        check_events([(1.0, "leave", 1), (2.0, "leave", 2)], 3, "ev", 10.0)
    with pytest.raises(ParameterError, match="at least one must start in the platoon"):
        check_events([(1.0, "join", 1)], 2, "ev", 10.0)
    with pytest.raises(ParameterError, match=r"ev\[0\] must be a \(time_s, kind, follower\) tuple"):
        check_events(["leave"], 5, "ev", 10.0)


def test_start_positions_put_a_joiner_behind_its_slot():
    x = start_positions([12.0, 12.0, 12.0], {2}, 5.0)
    # vehicle 2 takes no slot: vehicle 3 sits 12 m behind vehicle 1, vehicle 2 2 m behind that slot
    np.testing.assert_allclose(np.diff(x[[0, 1, 3]]), [-12.0, -12.0])
    assert x[2] == pytest.approx(x[3] - JOIN_OFFSET_M) and x.min() == 5.0


def test_lane_speed_loop_of_a_leaver_and_a_joiner():
    x = np.array([[100.0, 88.0, 70.0, 60.0]])
    v = np.array([[20.0, 19.5, 18.0, 21.0]])
    member = np.array([[True, True, False, False]])
    target = np.array([[np.nan, np.nan, 17.0, np.nan]])  # vehicle 2 left (target 17), vehicle 3 joins
    demand = np.full((1, 3), 5.0)
    lane_demand_kernel(x, v, member, target, 12.0, 0.0, np.ones(1, dtype=bool), demand)
    assert demand[0, 0] == 5.0  # a member's row is untouched
    assert demand[0, 1] == pytest.approx(0.5 * (17.0 - 18.0))
    # the joiner's slot is 12 m behind vehicle 1: 16 m away, approach capped at +2 m/s over the
    # slower of the leader and vehicle 1
    assert demand[0, 2] == pytest.approx(0.5 * (19.5 + 2.0 - 21.0))
