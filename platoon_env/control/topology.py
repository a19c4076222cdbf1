"""Information-flow topologies of a platoon (who receives from whom).

Indexing: the leader is outside the arrays; followers are indexed ``0 .. N-1`` and named
``follower_1 .. follower_N`` (``follower_1`` = index 0 is directly behind the leader).

* ``adjacency[i, j] = 1`` when follower ``i`` receives from follower ``j``;
* ``pinning[i] = 1`` when follower ``i`` receives from the leader.

The six named topologies are those of Zheng, Li, Wang, Cao and Li, "Stability margin
improvement of vehicular platoon considering undirected topology and asymmetric control",
IEEE Trans. Control Systems Technology 24(4), 2016 (their Fig. 2), with the links of the
table in ``docs/models/control.md#topologies`` (``k`` = platoon rank ``1..N``; a link to rank 0 is a
link to the leader):

======  ======================  ==========================
name    follower links          leader links
======  ======================  ==========================
PF      k-1                     follower_1
PLF     k-1                     every follower
BD      k-1, k+1                follower_1
BDL     k-1, k+1                every follower
TPF     k-1, k-2                follower_1, follower_2
TPLF    k-1, k-2                every follower
======  ======================  ==========================

A topology is valid only when every follower can receive, directly or through others, from
the leader (a spanning tree rooted at the leader in the graph ``leader -> pinned followers``,
``j -> i`` when ``a[i, j] = 1``): otherwise the leader's motion can never reach that follower
and no distributed law can make it track.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import ParameterError

#: the named topologies of Zheng et al. (2016), in the order of their paper
TOPOLOGY_NAMES: tuple[str, ...] = ("PF", "PLF", "BD", "BDL", "TPF", "TPLF")
CUSTOM = "custom"


def follower_name(index: int) -> str:
    """``follower_<index + 1>``: the name of the follower at array index ``index``."""
    return f"follower_{int(index) + 1}"


def _named_arrays(name: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.zeros((n, n), dtype=np.int8)
    g = np.zeros(n, dtype=np.int8)
    idx = np.arange(n)
    a[idx[1:], idx[1:] - 1] = 1  # every topology has the predecessor link k-1
    if name in ("BD", "BDL"):
        a[idx[:-1], idx[:-1] + 1] = 1  # and the follower behind, k+1
    if name in ("TPF", "TPLF"):
        a[idx[2:], idx[2:] - 2] = 1  # and the one before the predecessor, k-2
    if name in ("PLF", "BDL", "TPLF"):
        g[:] = 1
    elif name == "TPF":
        g[: min(n, 2)] = 1  # for follower_2, "k-2" is the leader
    else:  # PF, BD
        g[0] = 1
    return a, g


def _check_n(owner: str, n_followers: object) -> int:
    try:
        n = int(n_followers)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.n_followers must be an integer >= 1, got {n_followers!r}") from None
    if n != n_followers or n < 1:
        raise ParameterError(f"{owner}.n_followers = {n_followers!r} is outside the allowed range [1, inf)")
    return n


@dataclass(frozen=True, eq=False)
class Topology:
    """Who receives from whom: ``adjacency`` (N x N) and ``pinning`` (N,), both 0/1.

    Build it with :meth:`named` or :meth:`custom`; the constructor validates the arrays
    (square 0/1 matrix, zero diagonal, matching shapes, every follower reachable from the
    leader). Arrays are stored read-only as ``int8``.
    """

    adjacency: np.ndarray
    pinning: np.ndarray
    name: str = CUSTOM

    def __post_init__(self) -> None:
        o = "Topology"
        a = np.asarray(self.adjacency)
        g = np.asarray(self.pinning)
        if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
            raise ParameterError(
                f"{o}.adjacency must be a square N x N matrix with N >= 1 followers, got shape {a.shape}"
            )
        n = a.shape[0]
        if g.shape != (n,):
            raise ParameterError(f"{o}.pinning must have shape ({n},) to match adjacency {a.shape}, got {g.shape}")
        for field, arr in (("adjacency", a), ("pinning", g)):
            if arr.dtype == object or not np.all(np.isin(arr, (0, 1))):
                bad = arr[~np.isin(arr, (0, 1))] if arr.dtype != object else arr.ravel()
                raise ParameterError(
                    f"{o}.{field} must contain only 0 and 1 (allowed values (0, 1)), got {bad.ravel()[:5]!r}"
                )
        a = a.astype(np.int8)
        g = g.astype(np.int8)
        diag = np.flatnonzero(np.diag(a))
        if diag.size:
            raise ParameterError(
                f"{o}.adjacency must have a zero diagonal (a follower does not receive from itself): "
                f"a[{diag[0]}, {diag[0]}] = 1 ({follower_name(diag[0])})"
            )
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"{o}.name must be a non-empty string, got {self.name!r}")
        unreached = np.flatnonzero(~self._reachable(a, g))
        if unreached.size:
            names = ", ".join(follower_name(i) for i in unreached)
            raise ParameterError(
                f"{o} ({self.name}): {names} cannot receive, directly or through others, from the leader; "
                "every follower needs a chain of received links (pinning, then adjacency a[i, j] = 1) "
                "starting at the leader"
            )
        a.setflags(write=False)
        g.setflags(write=False)
        object.__setattr__(self, "adjacency", a)
        object.__setattr__(self, "pinning", g)

    @staticmethod
    def _reachable(a: np.ndarray, g: np.ndarray) -> np.ndarray:
        reached = g.astype(bool)
        while True:
            new = reached | (a.astype(bool) & reached[None, :]).any(axis=1)
            if (new == reached).all():
                return reached
            reached = new

    # ---------------------------------------------------------------- factories
    @classmethod
    def named(cls, name: str, n_followers: int) -> Topology:
        """One of :data:`TOPOLOGY_NAMES` (case-insensitive) for ``n_followers`` followers."""
        key = str(name).upper() if isinstance(name, str) else name
        if key not in TOPOLOGY_NAMES:
            raise ParameterError(f"Topology.name = {name!r} is not one of the allowed values {TOPOLOGY_NAMES}")
        n = _check_n("Topology", n_followers)
        a, g = _named_arrays(key, n)
        return cls(a, g, key)

    @classmethod
    def custom(cls, adjacency, pinning, name: str = CUSTOM) -> Topology:
        """Any valid 0/1 ``adjacency`` (N x N) and ``pinning`` (N,)."""
        return cls(np.asarray(adjacency), np.asarray(pinning), name)

    # ---------------------------------------------------------------- queries
    @property
    def n_followers(self) -> int:
        return int(self.adjacency.shape[0])

    @property
    def is_named(self) -> bool:
        return self.name in TOPOLOGY_NAMES

    def neighbours(self, i: int) -> tuple[int, ...]:
        """Indices ``j`` of the followers that follower ``i`` receives from (``a[i, j] = 1``)."""
        i = self.check_index("i", i, self.n_followers - 1)
        return tuple(int(j) for j in np.flatnonzero(self.adjacency[i]))

    def receives_from_leader(self, i: int) -> bool:
        """``pinning[i] == 1``."""
        i = self.check_index("i", i, self.n_followers - 1)
        return bool(self.pinning[i])

    def laplacian(self) -> np.ndarray:
        """``L = D - A`` with ``D = diag(row sums of A)`` (in-degree Laplacian), float."""
        a = self.adjacency.astype(float)
        return np.diag(a.sum(axis=1)) - a

    def lambda_min_l_plus_g(self) -> float:
        """Smallest real part of the eigenvalues of ``L + G`` (``G = diag(pinning)``).

        Positive for every valid topology. For BD with only follower_1 pinned it is
        ``2 - 2 cos(pi / (2N + 1))`` (0.058 for N = 6): a fixed-gain law would need a gain
        growing like ``N^2``; the adaptive law does not need this number at all.
        """
        m = self.laplacian() + np.diag(self.pinning.astype(float))
        return float(np.min(np.linalg.eigvals(m).real))

    # ---------------------------------------------------------------- joining / leaving
    def with_follower_inserted(self, index: int, name: str | None = None) -> Topology:
        """The topology after a follower joins at ``index`` (``0 .. N``; followers at
        ``index`` and behind move back one rank).

        A named topology is rebuilt for ``N + 1`` followers. A custom topology has no rule
        for the new follower's links: pass ``name`` (one of :data:`TOPOLOGY_NAMES`) to switch
        to that named topology, or build the new matrix with :meth:`custom`.
        """
        self.check_index("index", index, self.n_followers)
        if name is None:
            if not self.is_named:
                raise ParameterError(
                    "Topology.with_follower_inserted: a custom topology has no rule for the links of a "
                    f"joining follower; pass name= one of the allowed values {TOPOLOGY_NAMES}, "
                    "or build the new topology with Topology.custom"
                )
            name = self.name
        return Topology.named(name, self.n_followers + 1)

    def with_follower_removed(self, index: int) -> Topology:
        """The topology after the follower at ``index`` leaves (followers behind move up one
        rank). Named: rebuilt for ``N - 1``; custom: row and column ``index`` deleted (which
        can leave a follower unreachable: that is an error naming it)."""
        index = self.check_index("index", index, self.n_followers - 1)
        if self.n_followers == 1:
            raise ParameterError("Topology.with_follower_removed: the last follower cannot leave (N would be 0)")
        if self.is_named:
            return Topology.named(self.name, self.n_followers - 1)
        a = np.delete(np.delete(self.adjacency, index, axis=0), index, axis=1)
        g = np.delete(self.pinning, index)
        return Topology(a, g, self.name)

    # ---------------------------------------------------------------- misc
    @staticmethod
    def check_index(field: str, index: int, hi: int) -> int:
        """``index`` as an int in ``[0, hi]``, or a :class:`ParameterError` naming ``field`` and
        the allowed range (the check of every follower index given to a topology, a law or a
        channel)."""
        try:
            k = int(index)
        except (TypeError, ValueError):
            raise ParameterError(f"Topology.{field} must be an integer in [0, {hi}], got {index!r}") from None
        if k != index or not 0 <= k <= hi:
            raise ParameterError(f"Topology.{field} = {index!r} is outside the allowed range [0, {hi}]")
        return k

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Topology):
            return NotImplemented
        return (
            self.name == other.name
            and np.array_equal(self.adjacency, other.adjacency)
            and np.array_equal(self.pinning, other.pinning)
        )

    def __hash__(self) -> int:
        return hash((self.name, self.adjacency.tobytes(), self.pinning.tobytes(), self.n_followers))

    def __repr__(self) -> str:
        return f"Topology(name={self.name!r}, n_followers={self.n_followers})"
