"""Information-flow topologies: the Zheng et al. (2016) tables, validation, spectra, joining."""

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.control.topology import TOPOLOGY_NAMES, Topology, follower_name

# links per topology for N = 6 as (receiver rank, sender rank), rank 0 = the leader (docs/models/control.md#topologies)
N6 = 6


def _expected(name: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    offsets = {"PF": (1,), "PLF": (1,), "BD": (1, -1), "BDL": (1, -1), "TPF": (1, 2), "TPLF": (1, 2)}[name]
    a = np.zeros((n, n), int)
    g = np.zeros(n, int)
    for k in range(1, n + 1):  # rank
        for off in offsets:
            src = k - off
            if src == 0:
                g[k - 1] = 1
            elif 1 <= src <= n:
                a[k - 1, src - 1] = 1
    if name in ("PLF", "BDL", "TPLF"):
        g[:] = 1
    return a, g


@pytest.mark.parametrize("name", TOPOLOGY_NAMES)
@pytest.mark.parametrize("n", [1, 2, 3, 6, 9])
def test_named_tables_follow_zheng_2016(name, n):
    t = Topology.named(name, n)
    a, g = _expected(name, n)
    np.testing.assert_array_equal(t.adjacency, a)
    np.testing.assert_array_equal(t.pinning, g)
    assert t.name == name and t.n_followers == n and t.is_named


def test_explicit_n6_rows():
    pf = Topology.named("PF", N6)
    assert pf.neighbours(0) == () and pf.receives_from_leader(0)
    assert pf.neighbours(3) == (2,) and not pf.receives_from_leader(3)
    bd = Topology.named("bd", N6)  # case-insensitive
    assert bd.name == "BD" and bd.neighbours(0) == (1,) and bd.neighbours(5) == (4,) and bd.neighbours(2) == (1, 3)
    tpf = Topology.named("TPF", N6)
    assert tpf.neighbours(1) == (0,) and tpf.receives_from_leader(1)  # follower_2: k-2 is the leader
    assert tpf.neighbours(4) == (2, 3) and not tpf.receives_from_leader(4)
    assert Topology.named("TPLF", N6).pinning.tolist() == [1] * 6
    assert Topology.named("BDL", N6).neighbours(5) == (4,)


def test_lambda_min_bd_single_pinned():
    for n in range(1, 12):
        lam = Topology.named("BD", n).lambda_min_l_plus_g()
        assert lam == pytest.approx(2 - 2 * np.cos(np.pi / (2 * n + 1)), rel=1e-9)
    assert Topology.named("BD", 6).lambda_min_l_plus_g() == pytest.approx(0.058, abs=5e-4)


def test_lambda_min_other_topologies_and_laplacian():
    for name in ("PF", "PLF", "TPF", "TPLF", "BDL"):
        assert Topology.named(name, 6).lambda_min_l_plus_g() == pytest.approx(1.0)
    for name in TOPOLOGY_NAMES:
        lap = Topology.named(name, 6).laplacian()
        np.testing.assert_allclose(lap.sum(axis=1), 0.0)
        assert (np.diag(lap) >= 0).all()


def test_unreachable_follower_is_named():
    a = np.zeros((5, 5), int)
    a[1, 0] = a[2, 1] = 1
    a[4, 3] = 1  # follower_4 hears nobody; follower_5 hears only follower_4
    with pytest.raises(
        ParameterError, match=r"follower_4, follower_5 cannot receive, directly or through others, from the leader"
    ):
        Topology.custom(a, [1, 0, 0, 0, 0])
    a[3, 2] = 1
    t = Topology.custom(a, [1, 0, 0, 0, 0])
    assert t.name == "custom" and not t.is_named
    # a follower reachable only through a follower behind it is fine (BD-like chain)
    b = np.array([[0, 1], [0, 0]])
    Topology.custom(b, [0, 1])


def test_single_unreachable_follower_message():
    a = np.zeros((4, 4), int)
    a[1, 0] = a[2, 1] = 1
    with pytest.raises(
        ParameterError, match=r"\bfollower_4 cannot receive, directly or through others, from the leader"
    ):
        Topology.custom(a, [1, 0, 0, 0])


@pytest.mark.parametrize(
    "adj, pin, match",
    [
        (np.zeros((2, 3)), [1, 0], r"adjacency must be a square N x N"),
        (np.zeros((2, 2)), [1, 0, 0], r"pinning must have shape \(2,\)"),
        ([[0, 2], [1, 0]], [1, 0], r"adjacency must contain only 0 and 1 \(allowed values \(0, 1\)\)"),
        ([[0, 0], [1, 0]], [0.5, 0], r"pinning must contain only 0 and 1"),
        ([[1, 0], [1, 0]], [1, 0], r"zero diagonal.*follower_1"),
        (np.zeros((0, 0)), [], r"N >= 1"),
    ],
)
def test_bad_arrays_are_named(adj, pin, match):
    with pytest.raises(ParameterError, match=match):
        Topology.custom(adj, pin)


def test_bad_name_and_size():
    with pytest.raises(
        ParameterError,
        match=r"Topology.name = 'XYZ' is not one of the allowed values \('PF', 'PLF', 'BD', 'BDL', 'TPF', 'TPLF'\)",
    ):
        Topology.named("XYZ", 3)
    with pytest.raises(ParameterError, match=r"n_followers = 0 is outside the allowed range \[1, inf\)"):
        Topology.named("PF", 0)
    with pytest.raises(ParameterError, match=r"n_followers"):
        Topology.named("PF", 2.5)
    with pytest.raises(ParameterError, match=r"Topology.i = 6 is outside the allowed range \[0, 5\]"):
        Topology.named("PF", 6).neighbours(6)


def test_insert_and_remove_named():
    t = Topology.named("TPF", 6)
    assert t.with_follower_inserted(3) == Topology.named("TPF", 7)
    assert t.with_follower_inserted(6) == Topology.named("TPF", 7)
    assert t.with_follower_removed(0) == Topology.named("TPF", 5)
    with pytest.raises(ParameterError, match=r"index = 7 is outside the allowed range \[0, 6\]"):
        t.with_follower_inserted(7)
    with pytest.raises(ParameterError, match=r"last follower cannot leave"):
        Topology.named("PF", 1).with_follower_removed(0)


def test_insert_and_remove_custom():
    a = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0]])
    t = Topology.custom(a, [1, 0, 0])
    r = t.with_follower_removed(1)
    np.testing.assert_array_equal(r.adjacency, [[0, 0], [1, 0]])
    np.testing.assert_array_equal(r.pinning, [1, 0])
    assert r.name == "custom"
    with pytest.raises(ParameterError, match=r"follower_2 cannot receive"):
        t.with_follower_removed(0)  # the only pinned follower leaves: the others hear nobody
    with pytest.raises(ParameterError, match=r"custom topology has no rule.*allowed values \('PF'"):
        t.with_follower_inserted(1)
    assert t.with_follower_inserted(1, name="PLF") == Topology.named("PLF", 4)


def test_immutable_and_hashable():
    t = Topology.named("PF", 4)
    with pytest.raises(ValueError):
        t.adjacency[1, 0] = 0
    assert hash(t) == hash(Topology.named("PF", 4))
    assert t != Topology.named("PLF", 4)
    assert follower_name(0) == "follower_1"
