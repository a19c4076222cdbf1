"""Baseline follower controllers with the same ``step(received, dt)`` API as the adaptive law.

* :class:`ACC`: no communication; constant time headway; PD on the gap and its rate from
  the follower's own range sensor (Rajamani 2012, ch. 6).
* :class:`PathCACC`: California PATH CACC (Rajamani 2012, ch. 7): constant spacing,
  predecessor and leader accelerations fed forward, leader speed.
* :class:`PloegCACC`: Ploeg et al. (2011, 2014): time headway, PD, predecessor acceleration
  fed forward through the controller's own first-order state.

Every controller returns an acceleration demand (N,) [m/s^2] that the caller clips to the
vehicle's limits, reads only what its follower is allowed to (own sensors, and the received
entries its links allow), raises :class:`~platoon_env._validation.ParameterError` naming the
follower when an entry it reads is not finite, and supports ``insert_follower`` /
``remove_follower`` without touching the other followers' state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validation import ParameterError, check_nonnegative, check_positive, check_range
from .communication import ACC as ACC_FIELD
from .communication import VEL, Received
from .spacing_policy import ConstantSpacing, ConstantTimeHeadway
from .topology import Topology, follower_name


def _check(values: np.ndarray, what: str, owner: str) -> None:
    """``values`` (N,) read for follower i (index = follower); raise naming the first bad one."""
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(f"{owner}: {follower_name(i)}: {what} is not finite ({values[i]!r})")


def _check_dt(owner: str, dt: float) -> float:
    if isinstance(dt, (int, float)) and 0.0 < dt < math.inf:
        return float(dt)
    return check_positive(f"{owner}.step", "dt", dt, "s")


def _time_headway_policy(owner: str, policy, default_headway_s: float) -> ConstantTimeHeadway:
    """The policy of a controller defined only with a time headway: the given one (which must be
    a ConstantTimeHeadway with h > 0) or 7 m + ``default_headway_s`` v between car centres."""
    policy = policy if policy is not None else ConstantTimeHeadway(standstill_m=7.0, headway_s=default_headway_s)
    if not isinstance(policy, ConstantTimeHeadway):
        raise ParameterError(f"{owner}.policy must be a ConstantTimeHeadway, got {type(policy).__name__}")
    check_positive("ConstantTimeHeadway", f"headway_s (for {owner})", policy.headway_s, "s")
    return policy


class _Follower:
    """Shared bookkeeping: topology, N, joining / leaving."""

    name = "controller"

    def __init__(self, topology: Topology) -> None:
        if not isinstance(topology, Topology):
            raise ParameterError(f"{self.name}.topology must be a Topology, got {type(topology).__name__}")
        self._set_topology(topology)

    @property
    def n_followers(self) -> int:
        return self.topology.n_followers

    def _set_topology(self, topology: Topology) -> None:
        self._require(topology)
        self.topology = topology
        n = topology.n_followers
        self._idx = np.arange(n)

    def _require(self, topology: Topology) -> None:  # links the controller needs
        return None

    def _received(self, received: Received) -> Received:
        if not isinstance(received, Received):
            raise ParameterError(f"{self.name}: received must be a Received, got {type(received).__name__}")
        if received.n_followers != self.n_followers:
            raise ParameterError(
                f"{self.name}: received data for {received.n_followers} followers, "
                f"the controller has {self.n_followers}"
            )
        return received

    def _predecessor(self, received: Received, field: int) -> np.ndarray:
        """Field of the vehicle directly ahead as received (the leader for follower_1)."""
        out = np.empty(self.n_followers)
        out[0] = received.leader[0, field]
        if self.n_followers > 1:
            out[1:] = received.neighbours[self._idx[1:], self._idx[1:] - 1, field]
        return out

    def _require_predecessor(self, topology: Topology, why: str) -> None:
        a, g = topology.adjacency, topology.pinning
        if not g[0]:
            raise ParameterError(
                f"{self.name}: follower_1 must receive from the leader (its predecessor) {why}; "
                f"topology {topology.name!r} does not provide it"
            )
        for i in range(1, topology.n_followers):
            if not a[i, i - 1]:
                raise ParameterError(
                    f"{self.name}: {follower_name(i)} must receive from its predecessor {follower_name(i - 1)} "
                    f"{why}; topology {topology.name!r} does not provide it (use PF, PLF, BD, BDL, TPF or TPLF)"
                )

    def insert_follower(self, index: int, topology: Topology | None = None) -> None:
        """A follower joins at ``index``; the topology becomes ``topology`` or, by default,
        ``self.topology.with_follower_inserted(index)``."""
        i = Topology.check_index("index", index, self.n_followers)
        new = topology if topology is not None else self.topology.with_follower_inserted(i)
        if new.n_followers != self.n_followers + 1:
            raise ParameterError(
                f"{self.name}.insert_follower: the new topology must have {self.n_followers + 1} followers"
            )
        self._set_topology(new)
        self._insert_state(i)

    def remove_follower(self, index: int, topology: Topology | None = None) -> None:
        """The follower at ``index`` leaves."""
        i = Topology.check_index("index", index, self.n_followers - 1)
        new = topology if topology is not None else self.topology.with_follower_removed(i)
        if new.n_followers != self.n_followers - 1:
            raise ParameterError(
                f"{self.name}.remove_follower: the new topology must have {self.n_followers - 1} followers"
            )
        self._set_topology(new)
        self._remove_state(i)

    def _insert_state(self, i: int) -> None:
        return None

    def _remove_state(self, i: int) -> None:
        return None


# ---------------------------------------------------------------------------------------- ACC
class ACC(_Follower):
    """Adaptive cruise control without communication (constant time headway).

    Rajamani, *Vehicle Dynamics and Control*, 2nd ed., Springer 2012, ch. 6 (the CTH ACC,
    eq. 6.18 as implemented in Plexe/SUMO ``MSCFModel_CC::_acc``)::

        a_des = -(1/h) (eps_dot + lambda delta),   delta = -(gap - r - h v),  eps_dot = v - v_ahead

    i.e. a PD law on the own range sensor, ``a_des = (lambda/h)(gap - r - h v) + (1/h) gap_rate``.
    The spacing error ``delta`` obeys ``delta' = -lambda delta`` for an ideal actuator, and the
    string is stable for a first-order actuator lag ``tau`` when ``h >= 2 tau`` (Rajamani
    ch. 6; Xiao & Darbha, ITSC 2008: ``h > 2 (delay + tau)``).

    Defaults: ``h = 1.2 s`` (Plexe's ACC default, ISO 15622 asks at least 0.8 s),
    ``r = 7 m`` between car centres, ``lambda = 0.4 1/s`` (Plexe uses 0.1; 0.4 settles a speed
    change in about 10 s instead of 40 s and keeps ``h >= 2 tau`` for ``tau <= 0.6 s``).

    Reads ``received.own[:, VEL]``, ``received.gap_m`` and ``received.gap_rate_mps`` only:
    nothing received over the air.
    """

    name = "ACC"

    def __init__(
        self,
        topology: Topology,
        policy: ConstantTimeHeadway | None = None,
        lambda_per_s: float = 0.4,
    ) -> None:
        self.policy = _time_headway_policy("ACC", policy, default_headway_s=1.2)
        self.lambda_per_s = check_positive("ACC", "lambda_per_s", lambda_per_s, "1/s")
        super().__init__(topology)

    def step(self, received: Received, dt: float) -> np.ndarray:
        _check_dt(self.name, dt)
        rx = self._received(received)
        v = rx.own[:, VEL]
        _check(v, "own speed", self.name)
        _check(rx.gap_m, "range-sensor gap", self.name)
        _check(rx.gap_rate_mps, "range-sensor gap rate", self.name)
        h = self.policy.headway_s
        spacing_err = rx.gap_m - self.policy.desired_gap(v)
        return (rx.gap_rate_mps + self.lambda_per_s * spacing_err) / h


# ---------------------------------------------------------------------------------------- PATH
@dataclass(frozen=True)
class PathCACCParams:
    """Gains of Rajamani's CACC (``C1`` weight of the leader, ``xi`` damping, ``omega_n``
    bandwidth [rad/s]). Defaults: ``C1 = 0.5, xi = 1`` (Rajamani's example, also Plexe's
    defaults) and ``omega_n = 1.0 rad/s`` instead of Plexe's 0.2, because with a 0.3 s
    actuator lag (Plexe: 0.5 s) the slower loop leaves spacing errors of about a metre after
    a 5 m/s speed change."""

    c1: float = 0.5
    xi: float = 1.0
    omega_n_rad_s: float = 1.0

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_range(o, "c1", self.c1, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range(o, "xi", self.xi, 1.0, None)
        check_positive(o, "omega_n_rad_s", self.omega_n_rad_s, "rad/s")

    def alphas(self) -> tuple[float, float, float, float, float]:
        """``alpha_1 .. alpha_5`` of the control law."""
        c1, xi, w = self.c1, self.xi, self.omega_n_rad_s
        r = xi + math.sqrt(xi * xi - 1.0)
        return 1.0 - c1, c1, -(2.0 * xi - c1 * r) * w, -c1 * r * w, -w * w


class PathCACC(_Follower):
    """California PATH CACC with constant spacing (Rajamani 2012, ch. 7; Rajamani, Tan, Law
    and Zhang, "Demonstration of integrated longitudinal and lateral control for the
    operation of automated vehicles in platoons", IEEE TCST 8(4), 2000)::

        a_des = a1 a_ahead + a2 a_lead + a3 eps_dot + a4 (v - v_lead) + a5 eps
        eps = -(gap - d),  eps_dot = v - v_ahead = -gap_rate
        a1 = 1 - C1, a2 = C1, a3 = -(2 xi - C1 (xi + sqrt(xi^2 - 1))) w,
        a4 = -C1 (xi + sqrt(xi^2 - 1)) w, a5 = -w^2

    (eq. 7.39 of the book as implemented in Plexe/SUMO ``MSCFModel_CC::_cacc``). It needs the
    predecessor's acceleration and the leader's speed and acceleration: every follower must
    receive from its predecessor and from the leader (PLF, BDL, TPLF). Gap and gap rate come
    from the own range sensor. Reads ``own[:, VEL]``, ``gap_m``, ``gap_rate_mps``, the
    predecessor's broadcast acceleration and the leader's broadcast speed and acceleration.
    """

    name = "PathCACC"

    def __init__(
        self,
        topology: Topology,
        policy: ConstantSpacing | None = None,
        params: PathCACCParams | None = None,
    ) -> None:
        self.policy = policy if policy is not None else ConstantSpacing()
        if not isinstance(self.policy, ConstantSpacing):
            raise ParameterError(f"PathCACC.policy must be a ConstantSpacing, got {type(self.policy).__name__}")
        self.params = params if params is not None else PathCACCParams()
        self._alphas = self.params.alphas()
        super().__init__(topology)

    def _require(self, topology: Topology) -> None:
        self._require_predecessor(topology, "(PathCACC feeds its acceleration forward)")
        missing = np.flatnonzero(topology.pinning == 0)
        if missing.size:
            raise ParameterError(
                f"PathCACC: {follower_name(missing[0])} must receive from the leader (PathCACC feeds the leader's "
                f"speed and acceleration forward); topology {topology.name!r} does not provide it "
                "(use PLF, BDL or TPLF)"
            )

    def step(self, received: Received, dt: float) -> np.ndarray:
        _check_dt(self.name, dt)
        rx = self._received(received)
        v = rx.own[:, VEL]
        _check(v, "own speed", self.name)
        _check(rx.gap_m, "range-sensor gap", self.name)
        _check(rx.gap_rate_mps, "range-sensor gap rate", self.name)
        a_ahead = self._predecessor(rx, ACC_FIELD)
        _check(a_ahead, "acceleration received from the vehicle ahead", self.name)
        v_lead = rx.leader[:, VEL]
        a_lead = rx.leader[:, ACC_FIELD]
        _check(v_lead, "speed received from the leader", self.name)
        _check(a_lead, "acceleration received from the leader", self.name)
        a1, a2, a3, a4, a5 = self._alphas
        eps = -(rx.gap_m - self.policy.spacing_m)
        eps_dot = -rx.gap_rate_mps
        return a1 * a_ahead + a2 * a_lead + a3 * eps_dot + a4 * (v - v_lead) + a5 * eps


# ---------------------------------------------------------------------------------------- Ploeg
class PloegCACC(_Follower):
    """Ploeg's CACC: time headway, PD and the predecessor's acceleration fed forward through
    the controller's first-order state ``u_i`` (the acceleration demand).

    Ploeg, Scheepers, van Nunen, van de Wouw, Nijmeijer, "Design and experimental evaluation
    of cooperative adaptive cruise control", IEEE ITSC 2011; Ploeg, van de Wouw, Nijmeijer,
    "Lp string stability of cascaded systems: application to vehicle platooning", IEEE TCST
    22(2), 2014::

        h u_i' = -u_i + kp e_i + kd e_i' + u_ahead
        e_i = gap - (r + h v_i),   e_i' = gap_rate - h a_i

    ``u_ahead``: the predecessor's broadcast acceleration (Ploeg sends the predecessor's
    demand ``u_{i-1}``; the broadcast here carries the acceleration, which the caller may
    fill with the demand). The state is integrated exactly over ``dt`` (zero-order hold) and
    starts, for every follower and for a joining one, at its own measured acceleration.

    Defaults: ``h = 0.7 s``, ``kp = 0.2 1/s^2``, ``kd = 0.7 1/s`` (Ploeg et al. 2011, their
    experiments; Plexe uses the same gains with h = 0.5 s), ``r = 7 m`` between car centres.
    Needs the predecessor link (every named topology has it). Reads ``own[:, VEL]``,
    ``own[:, ACC]``, ``gap_m``, ``gap_rate_mps`` and the predecessor's broadcast acceleration.
    """

    name = "PloegCACC"

    def __init__(
        self,
        topology: Topology,
        policy: ConstantTimeHeadway | None = None,
        kp_per_s2: float = 0.2,
        kd_per_s: float = 0.7,
    ) -> None:
        self.policy = _time_headway_policy("PloegCACC", policy, default_headway_s=0.7)
        self.kp_per_s2 = check_nonnegative("PloegCACC", "kp_per_s2", kp_per_s2, "1/s^2")
        self.kd_per_s = check_nonnegative("PloegCACC", "kd_per_s", kd_per_s, "1/s")
        super().__init__(topology)
        self.u = np.full(self.n_followers, np.nan)  # NaN: start from the own acceleration

    def _require(self, topology: Topology) -> None:
        self._require_predecessor(topology, "(PloegCACC feeds its acceleration forward)")

    def _insert_state(self, i: int) -> None:
        self.u = np.insert(self.u, i, np.nan)

    def _remove_state(self, i: int) -> None:
        self.u = np.delete(self.u, i)

    def reset(self) -> None:
        self.u = np.full(self.n_followers, np.nan)

    def step(self, received: Received, dt: float) -> np.ndarray:
        dt = _check_dt(self.name, dt)
        rx = self._received(received)
        v = rx.own[:, VEL]
        a = rx.own[:, ACC_FIELD]
        _check(v, "own speed", self.name)
        _check(a, "own acceleration", self.name)
        _check(rx.gap_m, "range-sensor gap", self.name)
        _check(rx.gap_rate_mps, "range-sensor gap rate", self.name)
        u_ahead = self._predecessor(rx, ACC_FIELD)
        _check(u_ahead, "acceleration received from the vehicle ahead", self.name)
        h = self.policy.headway_s
        e = rx.gap_m - self.policy.desired_gap(v)
        e_dot = rx.gap_rate_mps - h * a
        target = self.kp_per_s2 * e + self.kd_per_s * e_dot + u_ahead
        u = np.where(np.isfinite(self.u), self.u, a)
        decay = math.exp(-dt / h)
        self.u = decay * u + (1.0 - decay) * target
        return self.u.copy()


__all__ = ["ACC", "PathCACC", "PathCACCParams", "PloegCACC"]
