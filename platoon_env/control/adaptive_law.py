"""Scalable, fully distributed adaptive spacing law (the paper's space controller, reconstructed).

See :class:`AdaptiveSpacingLaw` for the equations, their sources and the units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .._validation import ParameterError, check_nonnegative, check_positive, check_range
from .communication import ACC, N_FIELDS, POS, VEL, Received
from .spacing_policy import ConstantSpacing, SpacingPolicy
from .topology import Topology, follower_name


@dataclass(frozen=True)
class AdaptiveLawParams:
    """Gains of :class:`AdaptiveSpacingLaw` (SI units; see its docstring for the equations).

    The defaults are tuned on the 6-car point-mass platoon of ``tests/control`` (2.2 t,
    first-order actuator lag 0.3 s, acceleration limits +2 / -3.5 m/s^2, leader speed steps
    of +-5 m/s at 1 m/s^2); the figures are in the class docstring of the law.
    """

    #: tau, the nominal first-order actuator lag the design model includes [s]. ``None``:
    #: the double-integrator model (observer on position and speed only; docs/models/control.md). Set
    #: it to the vehicle's acceleration response time constant or somewhat below: a design
    #: lag 2x the true one still works (0.3 s on 0.15 s); 4x or more (0.2 s on 0.05 s, 0.05 s
    #: on 0.02 s) makes the own-acceleration loop chatter at a 10 ms control period. For an
    #: actuator faster than about 50 ms use ``None``
    actuator_lag_s: float | None = 0.3
    #: omega, the bandwidth the unit-time design is scaled to [rad/s]
    bandwidth_rad_s: float = 2.0
    #: diagonal of Q~ in the ARE  A~' X + X A~ - 2 X B~ B~' X + Q~ = 0  of the scaled model
    #: (position, speed[, acceleration] weights). ``None``: (1, 20, 20) with the lag; without it
    #: the matrix P^-1 = [[sqrt 3, 1], [1, sqrt 3]], K = [1, sqrt 3] (the ARE
    #: solution for Q~ = [[2, sqrt 3], [sqrt 3, 4]])
    state_weights: tuple[float, ...] | None = None
    #: l, the error length scale [m] that makes rho and the c update dimensionless
    error_scale_m: float = 1.0
    #: c_i(0) and the value the sigma-modification leaks c_i back to [-]. Peak of the linear
    #: PF predecessor-to-follower transfer |T| with the default lag design: 1.037 at c = 1,
    #: 1.013 at c = 3, 1.004 at c = 10 (a relative-only PF law cannot reach 1: Seiler, Pant,
    #: Hedrick, IEEE TAC 49(10), 2004); the double-integrator design: 2.1 at c = 1
    c_initial: float = 3.0
    #: adaptation gain of c [-]: dc/dt = gamma_c omega (K xi / (l omega^2))^2 - sigma_c (c - c0)
    gamma_c: float = 1.0
    #: leakage rate of c [1/s]
    sigma_c_per_s: float = 0.05
    #: upper bound of c (parameter projection; None: unbounded) [-]
    c_max: float | None = 10.0
    #: beta_i(0) and the value beta leaks back to [m/s^2]
    beta_initial_mps2: float = 0.0
    #: adaptation gain of beta [-]: dbeta/dt = gamma_beta omega |K xi| - sigma_beta (beta - beta0)
    gamma_beta: float = 1.0
    #: leakage rate of beta [1/s]
    sigma_beta_per_s: float = 0.05
    #: upper bound of beta (projection; None: unbounded) [m/s^2]
    beta_max_mps2: float | None = 3.5
    #: boundary layer of sat_eps(z) = z / (|z| + eps) [m/s^2]
    saturation_eps_mps2: float = 0.5
    #: sampled-data gain limit kappa (None: off): the total gain multiplier
    #: m_i = c_i + rho_i + beta_i / (|K xi_i| + eps) is capped at kappa times the multiplier
    #: at which the fastest local loop (own acceleration through the lag; own speed without
    #: the lag) becomes unstable at the control period dt, given the follower's in-degree
    sampled_gain_limit: float | None = 0.5
    #: extrapolate each received state over its age (``Received.age_s``) before use
    predict_received: bool = True

    def __post_init__(self) -> None:
        o = type(self).__name__
        if self.actuator_lag_s is not None:
            check_positive(o, "actuator_lag_s", self.actuator_lag_s, "s")
        check_positive(o, "bandwidth_rad_s", self.bandwidth_rad_s, "rad/s")
        if self.state_weights is not None:
            w = tuple(self.state_weights)
            if len(w) != self.n_states:
                raise ParameterError(
                    f"{o}.state_weights must have {self.n_states} entries (position, speed"
                    f"{', acceleration' if self.n_states == 3 else ''}) for actuator_lag_s = {self.actuator_lag_s!r}, "
                    f"got {len(w)}"
                )
            for k, q in enumerate(w):
                check_positive(o, f"state_weights[{k}]", q)
            object.__setattr__(self, "state_weights", tuple(float(q) for q in w))
        check_positive(o, "error_scale_m", self.error_scale_m, "m")
        check_positive(o, "c_initial", self.c_initial)
        for name in ("gamma_c", "sigma_c_per_s", "gamma_beta", "sigma_beta_per_s", "beta_initial_mps2"):
            check_nonnegative(o, name, getattr(self, name))
        check_positive(o, "saturation_eps_mps2", self.saturation_eps_mps2, "m/s^2")
        if self.sampled_gain_limit is not None:
            check_range(o, "sampled_gain_limit", self.sampled_gain_limit, 0.0, 1.0, lo_open=True)
        if self.c_max is not None:
            check_range(o, "c_max", self.c_max, self.c_initial, None)
        if self.beta_max_mps2 is not None:
            check_range(o, "beta_max_mps2", self.beta_max_mps2, self.beta_initial_mps2, None, unit="m/s^2")

    @property
    def n_states(self) -> int:
        """3 (position, speed, acceleration) with the actuator lag, else 2."""
        return 2 if self.actuator_lag_s is None else 3

    # ------------------------------------------------------------------ design matrices
    def model(self) -> tuple[np.ndarray, np.ndarray]:
        """Physical design model ``(A, B)``: double integrator, or with the lag
        ``A = [[0,1,0],[0,0,1],[0,0,-1/tau]]``, ``B = [0,0,1/tau]'``."""
        if self.actuator_lag_s is None:
            return np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
        t = float(self.actuator_lag_s)
        return (np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / t]]), np.array([[0.0], [0.0], [1.0 / t]]))

    def scaling(self) -> np.ndarray:
        """``S = diag(1/l, 1/(l w)[, 1/(l w^2)])``: physical error -> scaled error."""
        ell, w = float(self.error_scale_m), float(self.bandwidth_rad_s)
        return np.diag([1.0 / (ell * w**k) for k in range(self.n_states)])

    def unit_design(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Scaled model and design ``(A~, B~, X~ = P~^-1, K~ = B~' X~)`` (time ``w t``,
        lengths ``/ l``); ``X~`` solves ``A~' X + X A~ - 2 X B~ B~' X + Q~ = 0``, hence
        ``A~ P~ + P~ A~' - 2 B~ B~' = -P~ Q~ P~ < 0``."""
        a, b = self.model()
        s = self.scaling()
        w, ell = float(self.bandwidth_rad_s), float(self.error_scale_m)
        a_t = s @ a @ np.linalg.inv(s) / w
        b_t = ell * w * (s @ b)
        if self.actuator_lag_s is None and self.state_weights is None:
            r3 = math.sqrt(3.0)
            x_t = np.array([[r3, 1.0], [1.0, r3]])
        else:
            q = self.state_weights if self.state_weights is not None else (1.0, 20.0, 20.0)[: self.n_states]
            x_t = solve_are(a_t, b_t, np.diag(q), 2.0)
        return a_t, b_t, x_t, (b_t.T @ x_t).ravel()

    def scaled_design(self) -> tuple[np.ndarray, np.ndarray]:
        """``(P_w, K_w)`` in physical units: ``P_w = S^-1 P~ S^-1 / (l^2 w^3)`` satisfies
        ``A P_w + P_w A' - 2 B B' < 0`` for the physical ``(A, B)`` and ``K_w = B' P_w^-1``
        (without the lag: ``[w^2, sqrt 3 w]``; with it: ``[w X31, X32, X33 / w] / tau``)."""
        _, _, x_t, _ = self.unit_design()
        s = self.scaling()
        ell, w = float(self.error_scale_m), float(self.bandwidth_rad_s)
        s_inv = np.linalg.inv(s)
        p_w = s_inv @ np.linalg.inv(x_t) @ s_inv / (ell**2 * w**3)
        _, b = self.model()
        k_w = (b.T @ np.linalg.inv(p_w)).ravel()
        return p_w, k_w


#: The gains the simulation driver and the environments' baseline use on the multibody cars and
#: trains: no actuator-lag model (torques act at once; the lag model would feed back a measured
#: acceleration that carries the suspension and coupler vibrations) and a 3 rad/s bandwidth.
#: On the built-in cases (PF): cars max |e| 0.038 -> 0.151 m along the platoon (0.082 -> 0.353 m
#: at 2 rad/s, where the start-up transient grows 1.5x per car), trains 0.03 / 0.04 m.
MULTIBODY_LAW_PARAMS = AdaptiveLawParams(actuator_lag_s=None, bandwidth_rad_s=3.0)


def solve_are(a: np.ndarray, b: np.ndarray, q: np.ndarray, r_inv: float = 2.0) -> np.ndarray:
    """Stabilising solution ``X`` of ``A' X + X A - r_inv X B B' X + Q = 0`` (NumPy only:
    stable invariant subspace of the Hamiltonian ``[[A, -r_inv B B'], [-Q, -A']]``)."""
    n = a.shape[0]
    h = np.block([[a, -r_inv * (b @ b.T)], [-q, -a.T]])
    vals, vecs = np.linalg.eig(h)
    stable = vecs[:, vals.real < 0]
    if stable.shape[1] != n:
        raise ParameterError("AdaptiveLawParams: the design Riccati equation has no stabilising solution")
    x = np.real(stable[n:, :] @ np.linalg.inv(stable[:n, :]))
    return 0.5 * (x + x.T)


class AdaptiveSpacingLaw:
    r"""Fully distributed adaptive spacing law for N followers (acceleration demand).

    **Model.** Each follower is ``x_i' = A x_i + B u_i`` with, by default, the first-order
    actuator lag of the "exact linearisation" platoon model (the third-order model of Zheng
    et al. 2016, whose six topologies the paper uses): ``x = [p, v, a]``,
    ``A = [[0, 1, 0], [0, 0, 1], [0, 0, -1/tau]]``, ``B = [0, 0, 1/tau]'``, ``u`` the
    acceleration demand. ``actuator_lag_s=None`` selects the double integrator
    ``x = [p, v]`` (docs/models/control.md#adaptive-spacing-law). The lag model is the default because, with a 0.3 s
    actuator lag, the double-integrator design amplifies the maximum spacing error along a PF
    platoon by a factor 1.6 to 2.7 per vehicle in the point-mass tests (peak of the linear
    predecessor-to-follower transfer 2.1 at c = 1, 3.0 at c = 3), while the lag-aware design
    stays within 0.4 % per vehicle (peak 1.037 at c = 1, 1.013 at c = 3).

    **Observer** (position-based local neighbourhood error, docs/models/control.md#adaptive-spacing-law). For follower
    ``i`` of platoon rank ``k_i = i + 1``, leader 0, desired offset ``D_i`` behind the leader and
    ``e_i = [p_i + D_i - p_0, v_i - v_0(, a_i - a_0)]``:

    .. math:: \xi_i = \sum_j a_{ij} (e_i - e_j) + g_i e_i

    The neighbour terms need no leader data: ``e_i - e_j = [p_i - p_j + (D_i - D_j), v_i - v_j
    (, a_i - a_j)]``. Follower ``i`` reads only its own sensors, the broadcasts of the
    neighbours ``j`` with ``a_ij = 1`` and, when ``g_i = 1``, the leader's. ``D_i - D_j`` and
    ``D_i`` come from the spacing policy (:meth:`ConstantSpacing.pair_offset
    <platoon_env.control.spacing_policy.ConstantSpacing.pair_offset>`,
    :meth:`~platoon_env.control.spacing_policy.ConstantSpacing.offset_behind_leader`);
    offsets enter the position component; for CTH their rate ``n h a_rear`` is also added to the
    speed component when the model knows accelerations (lag model). With ``predict_received``
    every received state is first extrapolated over its age (``Received.age_s``) at constant
    acceleration: the lag model's own acceleration state, or without it the broadcast
    acceleration where the sender provides one (constant speed where it is NaN). This removes
    the ``v * delay`` position bias a 100 ms delay would otherwise turn into a 2 m spacing error
    at 20 m/s, and the ``a * delay`` speed bias that made the multibody PF cars' start-up
    transient reach 0.99 m under 100 ms and 10 % loss (0.27 m with it; 0.15 m ideal).

    **Law** (Li, Wen, Duan, Ren, "Designing fully distributed consensus protocols for linear
    multi-agent systems with directed graphs", IEEE TAC 60(4):1152-1157, 2015; robust term,
    boundary layer and sigma-modification after Li, Duan, Lewis, "Distributed robust consensus
    control of multi-agent systems with heterogeneous matching uncertainties", Automatica
    50(3):883-889, 2014; leakage as in Ioannou & Kokotovic's sigma-modification):

    .. math::

        u_i &= -(c_i + \rho_i) K \xi_i - \beta_i \,\mathrm{sat}_\varepsilon(K \xi_i),
        \qquad \rho_i = \tilde\xi_i^T P^{-1} \tilde\xi_i,
        \qquad \mathrm{sat}_\varepsilon(z) = z / (|z| + \varepsilon) \\
        \dot c_i &= \gamma_c\, \omega\, (K \xi_i / (\ell \omega^2))^2 - \sigma_c (c_i - c_0) \\
        \dot\beta_i &= \gamma_\beta\, \omega\, |K \xi_i| - \sigma_\beta (\beta_i - \beta_0)

    with ``K = B' P^-1`` from the Riccati inequality ``A P + P A' - 2 B B' < 0`` (below).
    ``c_i`` is kept in ``[c_0, c_max]`` and ``beta_i`` in ``[beta_0, beta_max]`` (parameter
    projection). ``c_i`` raises the loop gain while the neighbourhood error persists, which is
    how the law copes, without knowing it, with a small ``lambda_min(L + G)`` (BD: 0.058 for
    N = 6) that a fixed gain would have to be designed for (Li et al.'s condition is
    ``lambda c >= 1``, reached adaptively); ``beta_i`` absorbs the lumped matched uncertainty
    (resistance, grade, mass error, unmodelled actuator dynamics and the leader's acceleration,
    which a PF follower never receives). The leakage pulls ``c`` back to ``c_0`` (not to 0:
    Li-Duan-Lewis leak their gain to 1), so the nominal loop remains when the errors vanish.
    Gains are integrated once per control step: explicit in the error, implicit in the leakage.

    Sampled-data limit: the theory is continuous-time, but ``(c + rho) K`` multiplies the
    feedback of the follower's own acceleration (own speed without the lag), and that loop
    goes unstable at the control period ``dt`` above a gain set by ``dt``, ``tau`` and the
    follower's in-degree ``sum_j a_ij + g_i`` (both known locally). The total multiplier
    ``m_i = c_i + rho_i + beta_i / (|K xi_i| + eps)`` (so that ``u_i = -m_i K xi_i``) is capped
    at ``sampled_gain_limit`` times that bound (:meth:`gain_limit`). The adaptation still sees
    the uncapped error.

    **Units and the time scaling.** The design is made on a unit problem and written back in
    physical units. With a length scale ``l`` [m] and the bandwidth ``omega`` [rad/s], the
    scaled error ``xi~ = S xi``, ``S = diag(1/l, 1/(l omega)(, 1/(l omega^2)))``, scaled time
    ``t~ = omega t`` and ``u = l omega^2 u~`` turn ``xi' = A xi + B u`` exactly into
    ``d xi~/dt~ = A~ xi~ + B~ u~`` with ``A~ = S A S^-1 / omega``, ``B~ = l omega S B``: for the
    double integrator ``A~ = A, B~ = B`` (time scaling is exact); with the lag the scaled lag
    becomes ``omega tau``. ``X~ = P~^-1`` solves ``A~' X + X A~ - 2 X B~ B~' X + Q~ = 0`` (so
    ``A~ P~ + P~ A~' - 2 B~ B~' = -P~ Q~ P~ < 0``; without the lag and ``state_weights=None`` it
    is ``[[sqrt 3, 1], [1, sqrt 3]]``). Multiplying the scaled inequality by
    ``omega S^-1 (.) S^-1 / (l^2 omega^3)`` shows that the physical
    ``P_w = S^-1 P~ S^-1 / (l^2 omega^3)`` satisfies ``A P_w + P_w A' - 2 B B' < 0`` for the
    physical ``(A, B)``: the inequality survives the scaling, and ``K_w = B' P_w^-1 =
    l omega^2 K~ S`` (double integrator: ``[omega^2, sqrt 3 omega]``;
    :meth:`AdaptiveLawParams.scaled_design`). In the law ``K xi = K_w xi`` [m/s^2];
    ``rho = xi~' X~ xi~`` and ``c`` are dimensionless, ``beta`` and ``eps`` in m/s^2.

    **API.** ``step(received, dt)`` returns the acceleration demand (N,) [m/s^2]; the caller
    turns it into a traction/brake force and clips it to the vehicle's limits (during large
    transients such as a vehicle joining, the demand exceeds the limits by far). The law reads
    ``received.own[:, :n]``, ``received.neighbours[i, j, :n]`` only where ``a_ij = 1``,
    ``received.leader[i, :n]`` only where ``g_i = 1`` (``n = 3`` with the lag model: position,
    speed, acceleration; ``n = 2`` without, plus the received acceleration for the prediction
    over the data's age, where finite) and the matching ``received.age_s`` entries; any
    other entry may be NaN. A non-finite entry that it does read is an error naming the
    follower. ``insert_follower`` / ``remove_follower`` change the topology (and the ranks of
    the followers behind) and add or drop one follower's ``c, beta``; every other follower
    keeps its gains and its law.

    **Compiled step.** The observer and the law run as numba kernels over B platoons
    (:func:`neighbourhood_error_kernel`, :func:`adaptive_gain_kernel`, both in one
    :func:`adaptive_law_kernel`); ``step`` is the B = 1 case, ``step_arrays`` the batched one,
    and a compiled control step calls ``adaptive_law_kernel(own, received, age_s, active,
    *law.kernel_args(dt))`` (:meth:`kernel_args`). The state ``c``, ``beta``, ``last_xi``,
    ``last_rho``, ``last_u`` is updated in place.

    **Measured figures** with the defaults (``tests/control/test_adaptive_law.py``: 6
    point-mass cars of 2.2 t, lag 0.3 s, limits +2 / -3.5 m/s^2, rolling and air resistance
    not compensated, 12 m constant spacing, leader 20 -> 25 -> 20 m/s at 1 m/s^2, control
    period 10 ms; "steady" = from 10 s after a speed change; ratio = max error of follower_6
    over follower_1):

    ========  ===================  ====================  ===========================
    topology  ideal: max / steady  100 ms delay, 10 %    10 Hz beacons, 100 ms, 10 %
    ========  ===================  ====================  ===========================
    PF        0.072 / 0.013 m      0.173 / 0.013 m       0.79 / 0.019 m
    PLF       0.070 / 0.013 m      0.089 / 0.013 m       0.12 / 0.013 m
    BD        0.49 / 0.098 m       1.25 / 0.72 m         -
    BDL       0.093 / 0.021 m      0.144 / 0.020 m       -
    TPF       0.070 / 0.013 m      0.089 / 0.013 m       -
    TPLF      0.070 / 0.013 m      0.089 / 0.013 m       -
    ========  ===================  ====================  ===========================

    PF error growth along the platoon: 0.4 % per vehicle (L-inf), 0.2 % (L2), 2.0 % head
    to tail. BD adds the followers' resistance offsets towards the head (follower_1 carries
    six); without resistance every topology converges to zero error. A vehicle joining midway
    in a 12 m gap (a 6 m error for two followers) or leaving (a 12 m gap) is absorbed without
    overshoot and back within 0.05 m in 11 s and 15 s; the other followers move by < 0.1 m.

    Args:
        topology: who receives from whom.
        policy: spacing policy (default: constant 12 m between car centres).
        params: gains (:class:`AdaptiveLawParams`).
    """

    def __init__(
        self,
        topology: Topology,
        policy: SpacingPolicy | None = None,
        params: AdaptiveLawParams | None = None,
        n_platoons: int | None = None,
    ) -> None:
        if n_platoons is not None and (
            isinstance(n_platoons, bool) or not isinstance(n_platoons, (int, np.integer)) or n_platoons < 1
        ):
            raise ParameterError(f"AdaptiveSpacingLaw.n_platoons = {n_platoons!r} must be None or an integer >= 1")
        self.batch_shape = () if n_platoons is None else (int(n_platoons),)
        if not isinstance(topology, Topology):
            raise ParameterError(f"AdaptiveSpacingLaw.topology must be a Topology, got {type(topology).__name__}")
        if params is not None and not isinstance(params, AdaptiveLawParams):
            raise ParameterError(f"AdaptiveSpacingLaw.params must be an AdaptiveLawParams, got {type(params).__name__}")
        self.policy = policy if policy is not None else ConstantSpacing()
        if not all(
            hasattr(self.policy, f)
            for f in ("pair_offset", "offset_behind_leader", "desired_gap", "standstill_m", "headway_s")
        ):
            raise ParameterError(
                f"AdaptiveSpacingLaw.policy must be a spacing policy (ConstantSpacing, ConstantTimeHeadway), "
                f"got {type(self.policy).__name__}"
            )
        # the kernel evaluates the policy's gap as standstill_m + headway_s * v_rear: check that
        # this policy is one of that affine family
        self._standstill_m = float(self.policy.standstill_m)
        self._headway_s = float(self.policy.headway_s)
        probe_gaps, probe_speeds = np.array([1.0, -2.0, 3.0]), np.array([0.0, 10.0, 25.0])
        probe = self._standstill_m + self._headway_s * probe_speeds
        if not np.allclose(self.policy.pair_offset(probe_gaps, probe_speeds), probe_gaps * probe, rtol=1e-12, atol=0.0):
            raise ParameterError(
                f"AdaptiveSpacingLaw.policy: {type(self.policy).__name__}.pair_offset(n, v) must be "
                "n * (standstill_m + headway_s * v), as for ConstantSpacing and ConstantTimeHeadway"
            )
        self._cth = self._headway_s > 0.0 and hasattr(self.policy, "pair_offset_rate")
        self.params = params if params is not None else AdaptiveLawParams()
        _, _, self._x_unit, _ = self.params.unit_design()
        self._s = np.diag(self.params.scaling()).copy()
        self._k = self.params.scaled_design()[1]
        self._set_topology(topology)
        n = topology.n_followers
        shape = self.batch_shape + (n,)
        self.c = np.full(shape, self.params.c_initial, dtype=float)
        self.beta = np.full(shape, self.params.beta_initial_mps2, dtype=float)
        m = self.params.n_states
        self.last_xi = np.zeros(shape + (m,))
        self.last_rho = np.zeros(shape)
        self.last_u = np.zeros(shape)
        self._all_active = np.ones(self.batch_shape[0] if self.batch_shape else 1, dtype=bool)

    def _set_topology(self, topology: Topology) -> None:
        self.topology = topology
        n = topology.n_followers
        adj = topology.adjacency.astype(bool)
        rows, cols = np.nonzero(adj)  # link k: follower rows[k] receives from follower cols[k]
        self._rows = np.ascontiguousarray(rows, dtype=np.int64)
        self._cols = np.ascontiguousarray(cols, dtype=np.int64)
        self._lead = np.ascontiguousarray(np.flatnonzero(topology.pinning), dtype=np.int64)
        self._deg = adj.sum(axis=1) + topology.pinning.astype(float)
        self._own_gain = self._own_feedback_gain(adj, topology.pinning.astype(bool))
        # the same for the first m followers alone (a platoon of m members in rank space: the
        # top-left m x m block of the topology, see :mod:`platoon_env.control.membership`)
        self._own_gain_by_members = [self._own_feedback_gain(adj[:m, :m], topology.pinning[:m] > 0) for m in range(n)]
        self._limit_cache: dict[float, np.ndarray] = {}
        self._gain_params_cache: dict[float, tuple] = {}
        self.n_members = np.full(self.batch_shape[0] if self.batch_shape else 1, n, dtype=np.int64)

    def _own_feedback_gain(self, adj: np.ndarray, pinned: np.ndarray) -> np.ndarray:
        """The weight of a follower's own acceleration (lag model) or speed in ``K xi`` for the
        link matrix ``adj`` and pinning ``pinned`` (see :meth:`gain_limit`)."""
        n = adj.shape[0]
        rows, cols = np.nonzero(adj)
        lead = np.flatnonzero(pinned)
        rank = np.arange(1, n + 1, dtype=float)
        n_gaps = rank[rows] - rank[cols]  # > 0: the sender is ahead
        ahead = n_gaps > 0
        deg = adj.sum(axis=1) + pinned.astype(float)
        # gaps behind a vehicle ahead (neighbour or leader) whose CTH offset uses the own speed
        n_rear = np.zeros(n)
        np.add.at(n_rear, rows[ahead], n_gaps[ahead])
        n_rear[lead] += rank[lead]
        h = self._headway_s
        k = self._k
        if self.params.n_states == 3:  # own-acceleration feedback weight of K xi
            return k[2] * deg + (k[1] * h * n_rear if self._cth else 0.0)
        return k[1] * deg + k[0] * h * n_rear  # own-speed feedback weight of K xi

    @property
    def gain(self) -> np.ndarray:
        """``K_w`` [1/s^2, 1/s(, 1)]: ``K xi`` is an acceleration [m/s^2]."""
        return self._k.copy()

    @property
    def n_followers(self) -> int:
        return self.topology.n_followers

    # ------------------------------------------------------------------ observer
    def neighbourhood_error(self, received: Received) -> np.ndarray:
        """``xi`` (N, n) [m, m/s(, m/s^2)] from what each follower is allowed to read."""
        return self._checked_error(received)[0]

    def _checked_error(self, received: Received) -> np.ndarray:
        """``xi`` (1, N, n) of one platoon (:func:`neighbourhood_error_kernel` at B = 1); a
        non-finite entry that a follower reads is an error naming the follower."""
        n = self.n_followers
        if not isinstance(received, Received):
            raise ParameterError(f"AdaptiveSpacingLaw: received must be a Received, got {type(received).__name__}")
        if received.n_followers != n:
            raise ParameterError(
                f"AdaptiveSpacingLaw: received data for {received.n_followers} followers, the law has {n}"
            )
        predict = self.params.predict_received and received.age_s is not None
        # the kernels' B = 1 layout: own (1, N, 3), received (1, N, N + 1, 3), age_s (1, N, N + 1)
        rx = np.empty((1, n, n + 1, received.own.shape[1]))
        rx[0, :, 0] = received.leader
        rx[0, :, 1:] = received.neighbours
        age = np.ascontiguousarray(received.age_s)[None] if predict else np.zeros((1, n, n + 1))
        xi = np.empty((1, n, self.params.n_states))
        own = np.ascontiguousarray(received.own)[None]
        neighbourhood_error_kernel(own, rx, age, self._all_active, *self._observer_args(predict), xi)
        # every non-finite entry that is read makes xi non-finite: only then look for it
        if not np.isfinite(xi).all():
            self._check_finite(received, predict)
        return xi

    def _check_finite(self, received: Received, predict: bool) -> None:
        """Raise naming the first follower that reads a non-finite entry."""
        n = self.n_followers
        m = self.params.n_states
        what = FIELD_LIST[m]
        rows, cols, lead = self._rows, self._cols, self._lead
        _check_rows(received.own[:, :m], np.arange(n), None, f"own {what}")
        _check_rows(received.neighbours[rows, cols, :m], rows, cols, f"{what} received from")
        _check_rows(received.leader[lead, :m], lead, None, f"{what} received from the leader")
        if predict:
            _check_rows(received.age_s[rows, cols + 1][:, None], rows, cols, "age of the data received from")
            _check_rows(received.age_s[lead, 0][:, None], lead, None, "age of the data received from the leader")

    def _observer_args(self, predict: bool) -> tuple:
        """The topology and policy arguments of :func:`neighbourhood_error_kernel`."""
        offset_rate = self.params.n_states == 3 and self._cth
        return (
            self._rows,
            self._cols,
            self._lead,
            self.n_members,
            self._standstill_m,
            self._headway_s,
            offset_rate,
            bool(predict),
        )

    def gain_limit(self, dt: float) -> np.ndarray:
        """Per-follower cap (N,) of the gain multiplier at control period ``dt`` (inf when
        ``sampled_gain_limit`` is None). With the lag model the own-acceleration loop
        ``a+ = e a + (1 - e) u``, ``u = -m G a`` (``e = exp(-dt/tau)``) is stable for
        ``m G < (1 + e) / (1 - e)``, with ``G = K3 deg + K2 h n`` the weight of the own
        acceleration in ``K xi`` (``deg = sum_j a_ij + g_i``; ``h n``: the CTH offset rate, ``n`` the
        gaps to the vehicles ahead the follower receives from); without the lag the own-speed
        loop ``v+ = v + dt u``, ``u = -m G v``, ``G = K2 deg + K1 h n``, for ``m G < 2 / dt``."""
        return self._gain_cap_table(dt)[self.n_followers]

    def _gain_cap_table(self, dt: float) -> np.ndarray:
        """(N + 1, N): row ``m`` the caps of :meth:`gain_limit` for the first ``m`` followers alone
        (a platoon of ``m`` members; inf beyond), row N those of the whole topology."""
        cached = self._limit_cache.get(dt)
        if cached is not None:
            return cached
        pr = self.params
        n = self.n_followers
        out = np.full((n + 1, n), np.inf)
        if pr.sampled_gain_limit is not None:
            if pr.actuator_lag_s is None:
                bound = 2.0 / dt
            else:
                e = math.exp(-dt / pr.actuator_lag_s)
                bound = (1.0 + e) / (1.0 - e)
            out[n] = pr.sampled_gain_limit * bound / self._own_gain
            for m in range(1, n):
                out[m, :m] = pr.sampled_gain_limit * bound / self._own_gain_by_members[m]
        self._limit_cache[dt] = out
        return out

    # ------------------------------------------------------------------ law
    def step(self, received: Received, dt: float) -> np.ndarray:
        """Acceleration demand (N,) [m/s^2] for this control step; then integrates ``c, beta``
        over ``dt`` [s]."""
        if not (isinstance(dt, (int, float)) and 0.0 < dt < math.inf):
            dt = check_positive("AdaptiveSpacingLaw.step", "dt", dt, "s")
        if self.batch_shape:
            raise ParameterError("AdaptiveSpacingLaw.step: a batched law (n_platoons given) steps with step_arrays()")
        xi = self._checked_error(received)
        dt = float(dt)
        self.last_xi[...] = xi[0]
        adaptive_gain_kernel(
            self.last_xi[None],
            self._all_active,
            self.n_members,
            dt,
            *self._gain_params(dt),
            self.c[None],
            self.beta[None],
            self.last_rho[None],
            self.last_u[None],
        )
        return self.last_u.copy()

    def step_arrays(self, own, received_states, age_s, dt: float, active=None) -> np.ndarray:
        """The law of a batched law (``n_platoons`` given) for B platoons at once: ``own``
        (B, N, 3) each follower's own state, ``received_states`` (B, N, N + 1, 3) what each
        follower holds from ``[leader, followers]`` (as :meth:`ChannelBatch.transmit
        <platoon_env.control.communication.ChannelBatch.transmit>` returns it; only the linked
        entries are read), ``age_s`` (B, N, N + 1) their ages. Returns the demands (B, N)
        [m/s^2]; the gains advance where ``active`` (B,) bool (default: everywhere). No check
        of the values (the caller's data come from the simulation; the shapes are checked):
        non-finite inputs give non-finite demands in their platoon only.

        One call of :func:`adaptive_law_kernel`. The returned array is a copy of
        :attr:`last_u`: a platoon that is not active keeps its previous demand there, and its
        errors, demands and gains are not computed."""
        if not self.batch_shape:
            raise ParameterError("AdaptiveSpacingLaw.step_arrays: only a batched law (n_platoons given)")
        n_platoons, n = self.batch_shape[0], self.n_followers
        # C-contiguous float64 (no copy when they are already): one compiled specialisation
        own = np.ascontiguousarray(own, dtype=float)
        received_states = np.ascontiguousarray(received_states, dtype=float)
        if age_s is None and not self.params.predict_received:  # ages unused
            age_s = np.zeros(received_states.shape[:3])
        age_s = np.ascontiguousarray(age_s, dtype=float)
        act = self._all_active if active is None else np.ascontiguousarray(active, dtype=bool)
        m = self.params.n_states
        if own.ndim != 3 or own.shape[:2] != (n_platoons, n) or own.shape[2] < m:
            raise ParameterError(
                f"AdaptiveSpacingLaw.step_arrays: own must have shape {(n_platoons, n, N_FIELDS)}, got {own.shape}"
            )
        for name, arr, want in (
            ("received_states", received_states, (n_platoons, n, n + 1, N_FIELDS)),
            ("age_s", age_s, (n_platoons, n, n + 1)),
            ("active", act, (n_platoons,)),
        ):
            if arr.shape != want:
                raise ParameterError(f"AdaptiveSpacingLaw.step_arrays: {name} must have shape {want}, got {arr.shape}")
        adaptive_law_kernel(own, received_states, age_s, act, *self.kernel_args(dt))
        return self.last_u.copy()

    def kernel_args(self, dt: float) -> tuple:
        """Everything :func:`adaptive_law_kernel` takes after ``(own, received, age_s, active)``,
        in its argument order, for control period ``dt`` [s]: ``(dt, link_follower,
        link_sender, pinned, n_members, standstill_m, headway_s, offset_rate_in_speed, predict, gain_k,
        scale, x_unit, gain_cap, c_initial, gamma_c, sigma_c_per_s, c_max, beta_initial_mps2,
        gamma_beta, sigma_beta_per_s, beta_max_mps2, saturation_eps_mps2, bandwidth_rad_s,
        error_scale_m, c, beta, xi_out, rho_out, u_out)``.

        The last five are this law's own state and output arrays (:attr:`c`, :attr:`beta`,
        :attr:`last_xi`, :attr:`last_rho`, :attr:`last_u`; an unbatched law's as B = 1 views),
        which the kernel updates in place: a compiled control step calls
        ``adaptive_law_kernel(own, received, age_s, active, *law.kernel_args(dt))``. The tuple
        stays valid across :meth:`reset`; fetch it again after :meth:`insert_follower` or
        :meth:`remove_follower` (new topology, new arrays)."""
        if not (isinstance(dt, float) and 0.0 < dt < math.inf):
            dt = check_positive("AdaptiveSpacingLaw.kernel_args", "dt", dt, "s")
        state = (self.c, self.beta, self.last_xi, self.last_rho, self.last_u)
        if not self.batch_shape:  # B = 1 views: the kernel writes through them
            state = tuple(a[None] for a in state)
        return (dt, *self._observer_args(self.params.predict_received), *self._gain_params(dt), *state)

    def _gain_params(self, dt: float) -> tuple:
        """The constant arguments of :func:`adaptive_gain_kernel` between ``dt`` and ``c``."""
        cached = self._gain_params_cache.get(dt)
        if cached is not None:
            return cached
        pr = self.params
        out = (
            self._k,
            self._s,
            self._x_unit,
            self._gain_cap_table(dt),
            float(pr.c_initial),
            float(pr.gamma_c),
            float(pr.sigma_c_per_s),
            math.inf if pr.c_max is None else float(pr.c_max),
            float(pr.beta_initial_mps2),
            float(pr.gamma_beta),
            float(pr.sigma_beta_per_s),
            math.inf if pr.beta_max_mps2 is None else float(pr.beta_max_mps2),
            float(pr.saturation_eps_mps2),
            float(pr.bandwidth_rad_s),
            float(pr.error_scale_m),
        )
        self._gain_params_cache[dt] = out
        return out

    # ------------------------------------------------------------------ joining / leaving
    def insert_follower(self, index: int, topology: Topology | None = None) -> None:
        """A follower joins at ``index`` (``0 .. N``) with fresh gains ``c_0, beta_0``; the
        topology becomes ``topology`` or, by default, ``self.topology.with_follower_inserted(index)``.
        Every other follower keeps its ``c, beta``."""
        if self.batch_shape:
            raise ParameterError(
                "AdaptiveSpacingLaw.insert_follower: not available on a batched law (n_platoons given)"
            )
        i = Topology.check_index("index", index, self.n_followers)
        new = topology if topology is not None else self.topology.with_follower_inserted(i)
        if new.n_followers != self.n_followers + 1:
            raise ParameterError(
                f"AdaptiveSpacingLaw.insert_follower: the new topology has {new.n_followers} followers, "
                f"expected {self.n_followers + 1}"
            )
        self._set_topology(new)
        self.c = np.insert(self.c, i, self.params.c_initial)
        self.beta = np.insert(self.beta, i, self.params.beta_initial_mps2)
        self.last_xi = np.insert(self.last_xi, i, 0.0, axis=0)
        self.last_rho = np.insert(self.last_rho, i, 0.0)
        self.last_u = np.insert(self.last_u, i, 0.0)

    def remove_follower(self, index: int, topology: Topology | None = None) -> None:
        """The follower at ``index`` leaves; every other follower keeps its ``c, beta``."""
        if self.batch_shape:
            raise ParameterError(
                "AdaptiveSpacingLaw.remove_follower: not available on a batched law (n_platoons given)"
            )
        i = Topology.check_index("index", index, self.n_followers - 1)
        new = topology if topology is not None else self.topology.with_follower_removed(i)
        if new.n_followers != self.n_followers - 1:
            raise ParameterError(
                f"AdaptiveSpacingLaw.remove_follower: the new topology has {new.n_followers} followers, "
                f"expected {self.n_followers - 1}"
            )
        self._set_topology(new)
        self.c = np.delete(self.c, i)
        self.beta = np.delete(self.beta, i)
        self.last_xi = np.delete(self.last_xi, i, axis=0)
        self.last_rho = np.delete(self.last_rho, i)
        self.last_u = np.delete(self.last_u, i)

    def insert_member(self, platoon: int, index: int) -> None:
        """A batched law's platoon ``platoon`` gets a member follower at rank index ``index``
        (``0 .. n_members``) with fresh gains ``c_0, beta_0``; the followers behind move back one
        rank and keep theirs (the topology among the members is the top-left block of this
        law's topology: :mod:`platoon_env.control.membership`)."""
        b, m = int(platoon), int(self.n_members[platoon])
        i = Topology.check_index("index", index, m)
        if m >= self.n_followers:
            raise ParameterError(f"AdaptiveSpacingLaw.insert_member: platoon {b} already has all {m} followers")
        for arr, fresh in ((self.c, self.params.c_initial), (self.beta, self.params.beta_initial_mps2)):
            arr[b, i + 1 : m + 1] = arr[b, i:m].copy()
            arr[b, i] = fresh
        self.n_members[b] = m + 1

    def remove_member(self, platoon: int, index: int) -> None:
        """The member follower at rank index ``index`` of platoon ``platoon`` leaves (batched
        law); the followers behind move up one rank with their gains."""
        b, m = int(platoon), int(self.n_members[platoon])
        i = Topology.check_index("index", index, m - 1)
        for arr, fresh in ((self.c, self.params.c_initial), (self.beta, self.params.beta_initial_mps2)):
            arr[b, i : m - 1] = arr[b, i + 1 : m].copy()
            arr[b, m - 1] = fresh
        self.n_members[b] = m - 1

    def reset(self, platoon: int | None = None) -> None:
        """Gains back to their initial values (of one platoon of a batched law, or all), in
        place (a :meth:`kernel_args` tuple stays valid)."""
        if platoon is None:
            self.c[...] = self.params.c_initial
            self.beta[...] = self.params.beta_initial_mps2
        else:
            self.c[platoon] = self.params.c_initial
            self.beta[platoon] = self.params.beta_initial_mps2


# ---------------------------------------------------------------------- compiled kernels
# Plain njit functions over B platoons (arrays in, results written in place, no allocation),
# callable from Python and from other njit functions (a compiled control step). They follow the
# NumPy expressions they replace operation for operation, so that results agree to rounding
# (no fastmath; error_model="numpy": a division by zero gives inf/NaN as in NumPy, never an
# exception inside a compiled control step).


@njit(cache=True, error_model="numpy")
def _predicted(received, age_s, b, i, col, accel_is_state, predict):
    """``(position, speed, acceleration)`` that follower ``i`` of platoon ``b`` holds from
    column ``col`` (0: the leader), extrapolated over its age at constant acceleration (the
    receiver's delay/hold compensation). The acceleration is the received one where
    ``accel_is_state`` (the lag model's state); otherwise the broadcast acceleration where it
    is finite, else 0 (constant speed)."""
    pos, vel, acc = received[b, i, col, POS], received[b, i, col, VEL], received[b, i, col, ACC]
    age = age_s[b, i, col]
    if predict and age != 0.0:
        a = acc if (accel_is_state or math.isfinite(acc)) else 0.0
        pos = pos + (vel * age + 0.5 * a * age * age)
        vel = vel + a * age
    return pos, vel, acc


@njit(cache=True, error_model="numpy")
def _pair_offset_m(n_gaps, standstill_m, headway_s, rear_speed_mps):
    """The spacing policy's ``pair_offset(n_gaps, v_rear) = n_gaps (r + h v_rear)``
    (:class:`~platoon_env.control.spacing_policy.ConstantTimeHeadway`; constant spacing,
    ``h = 0``, never reads the speed)."""
    if headway_s == 0.0:
        return n_gaps * standstill_m
    return n_gaps * (standstill_m + headway_s * rear_speed_mps)


@njit(cache=True, error_model="numpy")
def neighbourhood_error_kernel(
    own,
    received,
    age_s,
    active,
    link_follower,
    link_sender,
    pinned,
    n_members,
    standstill_m,
    headway_s,
    offset_rate_in_speed,
    predict,
    xi_out,
):
    """The observer's ``xi`` of every follower of the active platoons, written into ``xi_out``.

    Signature (float64 unless said; B platoons, N followers, L links, P pinned followers,
    n = ``xi_out.shape[2]`` the design's state count, 2 or 3):

    - ``own`` (B, N, >= n): each follower's own ``[position m, speed m/s(, acceleration m/s^2)]``;
    - ``received`` (B, N, N + 1, 3): what follower i holds from ``[leader, follower_1..N]``
      (``[position, speed, acceleration]``; only the linked entries are read);
    - ``age_s`` (B, N, N + 1): the ages of those entries [s] (read only if ``predict``);
    - ``active`` (B,) bool: platoons to compute; the others' ``xi_out`` rows are untouched;
    - ``link_follower``, ``link_sender`` (L,) int64: link k makes follower ``link_follower[k]``
      read follower ``link_sender[k]`` (0-based follower indices, ``a_ij = 1``), in the order
      of ``np.nonzero(adjacency)``;
    - ``pinned`` (P,) int64: the followers that read the leader (``g_i = 1``);
    - ``n_members`` (B,) int64: the member followers of each platoon (rank space,
      :mod:`platoon_env.control.membership`; N: all): links from or to a follower at index
      ``>= n_members[b]`` are left out and its row is 0;
    - ``standstill_m``, ``headway_s``: the spacing policy's gap ``r + h v_rear`` [m, s];
    - ``offset_rate_in_speed`` bool: add the CTH offset rate ``n h a_rear`` to the speed error
      (lag model with a time headway);
    - ``predict`` bool: extrapolate each received state over its age first;
    - ``xi_out`` (B, N, n): output.

    Non-finite inputs give non-finite errors only for the followers that read them."""
    n_platoons, n_followers, n_states = xi_out.shape
    for b in range(n_platoons):
        if not active[b]:
            continue
        for i in range(n_followers):
            for q in range(n_states):
                xi_out[b, i, q] = 0.0
        n_in = n_members[b]
        # sum over the links of (e_i - e_j): [p_i - p_j + (D_i - D_j), v_i - v_j(, a_i - a_j)]
        for k in range(link_follower.size):
            i, j = link_follower[k], link_sender[k]
            if i >= n_in or j >= n_in:
                continue
            pos, vel, acc = _predicted(received, age_s, b, i, j + 1, n_states == 3, predict)
            n_gaps = float(i - j)  # rank difference, > 0: the sender is ahead
            ahead = n_gaps > 0.0
            v_rear = own[b, i, VEL] if ahead else vel  # the pair's rear vehicle
            xi_out[b, i, POS] += own[b, i, POS] - pos + _pair_offset_m(n_gaps, standstill_m, headway_s, v_rear)
            d_vel = own[b, i, VEL] - vel
            if offset_rate_in_speed:
                a_rear = own[b, i, ACC] if ahead else acc
                d_vel += n_gaps * headway_s * a_rear
            xi_out[b, i, VEL] += d_vel
            if n_states == 3:
                xi_out[b, i, ACC] += own[b, i, ACC] - acc
        # + g_i e_i, e_i = [p_i + D_i - p_0, v_i - v_0(, a_i - a_0)] with D_i = k_i (r + h v_i)
        for k in range(pinned.size):
            i = pinned[k]
            if i >= n_in:
                continue
            pos, vel, acc = _predicted(received, age_s, b, i, 0, n_states == 3, predict)
            rank = float(i + 1)
            xi_out[b, i, POS] += own[b, i, POS] - pos + _pair_offset_m(rank, standstill_m, headway_s, own[b, i, VEL])
            d_vel = own[b, i, VEL] - vel
            if offset_rate_in_speed:
                d_vel += rank * headway_s * own[b, i, ACC]
            xi_out[b, i, VEL] += d_vel
            if n_states == 3:
                xi_out[b, i, ACC] += own[b, i, ACC] - acc


@njit(cache=True, error_model="numpy")
def adaptive_gain_kernel(
    xi,
    active,
    n_members,
    dt,
    gain_k,
    scale,
    x_unit,
    gain_cap,
    c_initial,
    gamma_c,
    sigma_c_per_s,
    c_max,
    beta_initial_mps2,
    gamma_beta,
    sigma_beta_per_s,
    beta_max_mps2,
    saturation_eps_mps2,
    bandwidth_rad_s,
    error_scale_m,
    c,
    beta,
    rho_out,
    u_out,
):
    """The demand ``u = -min(c + rho + beta / (|K xi| + eps), cap) K xi`` and the gain update
    (explicit drive, implicit leakage, projection) of every follower of the active platoons.

    Signature (float64 unless said; B platoons, N followers, n states): ``xi`` (B, N, n) the
    neighbourhood errors; ``active`` (B,) bool (the others are untouched); ``n_members`` (B,)
    int64 the member followers (rows ``>= n_members[b]``: demand and rho 0, gains untouched);
    ``dt`` the control period [s]; ``gain_k`` (n,) ``K_w``; ``scale`` (n,) the diagonal of
    ``S``; ``x_unit`` (n, n) ``P~^-1``; ``gain_cap`` (N + 1, N) the multiplier cap of follower
    ``i`` in a platoon of ``m`` members at ``[m, i]`` (:meth:`AdaptiveSpacingLaw.gain_limit`,
    inf: none); the :class:`AdaptiveLawParams` scalars ``c_initial, gamma_c, sigma_c_per_s, c_max,
    beta_initial_mps2, gamma_beta, sigma_beta_per_s, beta_max_mps2, saturation_eps_mps2,
    bandwidth_rad_s, error_scale_m`` (an absent bound as inf); ``c``, ``beta`` (B, N) the
    adaptive gains, updated in place; outputs ``rho_out`` and ``u_out`` (B, N) [-, m/s^2]."""
    n_platoons, n_followers, n_states = xi.shape
    z_scale = error_scale_m * bandwidth_rad_s * bandwidth_rad_s  # K xi [m/s^2] -> unit problem
    c_leak = 1.0 + dt * sigma_c_per_s
    beta_leak = 1.0 + dt * sigma_beta_per_s
    for b in range(n_platoons):
        if not active[b]:
            continue
        n_in = n_members[b]
        for i in range(n_followers):
            if i >= n_in:
                rho_out[b, i] = 0.0
                u_out[b, i] = 0.0
                continue
            z = 0.0  # K xi [m/s^2]
            for q in range(n_states):
                z += xi[b, i, q] * gain_k[q]
            rho = 0.0  # xi~' P~^-1 xi~ with xi~ = S xi
            for q in range(n_states):
                xs_q = xi[b, i, q] * scale[q]
                for r in range(n_states):
                    rho += xs_q * x_unit[q, r] * (xi[b, i, r] * scale[r])
            mult = c[b, i] + rho + beta[b, i] / (abs(z) + saturation_eps_mps2)
            if mult > gain_cap[n_in, i]:  # (a NaN multiplier stays NaN, as with np.minimum)
                mult = gain_cap[n_in, i]
            rho_out[b, i] = rho
            u_out[b, i] = -mult * z  # = -(c + rho) K xi - beta sat_eps(K xi) below the cap
            zs = z / z_scale
            c_new = (c[b, i] + dt * (gamma_c * bandwidth_rad_s * zs * zs + sigma_c_per_s * c_initial)) / c_leak
            beta_new = (
                beta[b, i] + dt * (gamma_beta * bandwidth_rad_s * abs(z) + sigma_beta_per_s * beta_initial_mps2)
            ) / beta_leak
            # projection onto [c_0, c_max] and [beta_0, beta_max] (comparisons keep a NaN)
            if c_new < c_initial:
                c_new = c_initial
            if c_new > c_max:
                c_new = c_max
            if beta_new < beta_initial_mps2:
                beta_new = beta_initial_mps2
            if beta_new > beta_max_mps2:
                beta_new = beta_max_mps2
            c[b, i] = c_new
            beta[b, i] = beta_new


@njit(cache=True, error_model="numpy")
def adaptive_law_kernel(
    own,
    received,
    age_s,
    active,
    dt,
    link_follower,
    link_sender,
    pinned,
    n_members,
    standstill_m,
    headway_s,
    offset_rate_in_speed,
    predict,
    gain_k,
    scale,
    x_unit,
    gain_cap,
    c_initial,
    gamma_c,
    sigma_c_per_s,
    c_max,
    beta_initial_mps2,
    gamma_beta,
    sigma_beta_per_s,
    beta_max_mps2,
    saturation_eps_mps2,
    bandwidth_rad_s,
    error_scale_m,
    c,
    beta,
    xi_out,
    rho_out,
    u_out,
):
    """One control step of :class:`AdaptiveSpacingLaw` over B platoons: the neighbourhood
    errors (:func:`neighbourhood_error_kernel`) into ``xi_out`` (B, N, n), then the demands and
    the gain update (:func:`adaptive_gain_kernel`): ``u_out``, ``rho_out`` (B, N), ``c``,
    ``beta`` (B, N) in place, for the platoons where ``active`` (B,) is True; the others'
    arrays are untouched. The arguments are those of the two kernels, in this order;
    everything after ``(own, received, age_s, active)`` is
    :meth:`AdaptiveSpacingLaw.kernel_args`."""
    neighbourhood_error_kernel(
        own,
        received,
        age_s,
        active,
        link_follower,
        link_sender,
        pinned,
        n_members,
        standstill_m,
        headway_s,
        offset_rate_in_speed,
        predict,
        xi_out,
    )
    adaptive_gain_kernel(
        xi_out,
        active,
        n_members,
        dt,
        gain_k,
        scale,
        x_unit,
        gain_cap,
        c_initial,
        gamma_c,
        sigma_c_per_s,
        c_max,
        beta_initial_mps2,
        gamma_beta,
        sigma_beta_per_s,
        beta_max_mps2,
        saturation_eps_mps2,
        bandwidth_rad_s,
        error_scale_m,
        c,
        beta,
        rho_out,
        u_out,
    )


FIELD_LIST = {2: "position/speed", 3: "position/speed/acceleration"}


def _check_rows(values: np.ndarray, rows: np.ndarray, cols: np.ndarray | None, what: str) -> None:
    """Raise naming the follower (and the sender) of the first non-finite entry read."""
    if values.size == 0 or np.isfinite(values).all():
        return
    k = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
    bad = float(values[k][~np.isfinite(values[k])][0])
    who = follower_name(int(rows[k]))
    src = f" {follower_name(int(cols[k]))}" if cols is not None else ""
    raise ParameterError(f"AdaptiveSpacingLaw: {who}: {what}{src} is not finite ({bad!r})")


__all__ = [
    "AdaptiveLawParams",
    "AdaptiveSpacingLaw",
    "adaptive_gain_kernel",
    "adaptive_law_kernel",
    "neighbourhood_error_kernel",
    "solve_are",
]
