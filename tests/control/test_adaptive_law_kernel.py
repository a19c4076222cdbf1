"""The adaptive law's numba kernels against the NumPy implementation they replaced.

The oracle below is the batched NumPy code of :class:`AdaptiveSpacingLaw` (``_xi``,
``_predict``, ``_step_xi``) as it was before the kernels, kept here verbatim in substance so
that the kernels can be checked to rounding on random inputs: every topology, both design
models, both spacing policies, with and without the prediction over the packet ages and the
sampled-data gain cap, and with the projections binding.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from platoon_env._validation import ParameterError
from platoon_env.control.adaptive_law import (
    MULTIBODY_LAW_PARAMS,
    AdaptiveLawParams,
    AdaptiveSpacingLaw,
    adaptive_law_kernel,
)
from platoon_env.control.communication import ACC, POS, VEL, Received
from platoon_env.control.spacing_policy import ConstantSpacing, ConstantTimeHeadway
from platoon_env.control.topology import TOPOLOGY_NAMES, Topology

N = 5
B = 4
DT = 0.1
RTOL, ATOL = 1e-12, 1e-12


# ------------------------------------------------------------------------------ the oracle
def _reference_predict(x, age, accel=None):
    if not age.any():
        return x
    out = x.copy()
    if x.shape[-1] == 3:
        a = x[..., 2]
    else:
        a = np.zeros(x.shape[:-1]) if accel is None else np.nan_to_num(accel, nan=0.0, posinf=0.0, neginf=0.0)
    out[..., POS] += x[..., VEL] * age + 0.5 * a * age * age
    out[..., VEL] += a * age
    return out


class ReferenceLaw:
    """The NumPy batched law before the kernels (state (B, N), one array expression per term)."""

    def __init__(self, topology, policy, params, n_platoons):
        self.policy, self.params = policy, params
        self.cth = float(getattr(policy, "headway_s", 0.0)) > 0.0
        _, _, self.x_unit, _ = params.unit_design()
        self.s = np.diag(params.scaling()).copy()
        self.k = params.scaled_design()[1]
        n = topology.n_followers
        self.rows, self.cols = np.nonzero(topology.adjacency.astype(bool))
        self.lead = np.flatnonzero(topology.pinning)
        self.rank = np.arange(1, n + 1, dtype=float)
        self.n_gaps = self.rank[self.rows] - self.rank[self.cols]
        self.ahead = self.n_gaps > 0
        self.incidence = np.zeros((n, self.rows.size))
        self.incidence[self.rows, np.arange(self.rows.size)] = 1.0
        m = params.n_states
        self.c = np.full((n_platoons, n), params.c_initial)
        self.beta = np.full((n_platoons, n), params.beta_initial_mps2)
        self.last_xi = np.zeros((n_platoons, n, m))
        self.last_rho = np.zeros((n_platoons, n))
        self.last_u = np.zeros((n_platoons, n))

    def step_arrays(self, own, received_states, age_s, dt, gain_cap, active=None):
        m = self.params.n_states
        rows, cols, lead = self.rows, self.cols, self.lead
        own = np.asarray(own, dtype=float)[..., :m]
        nb = received_states[..., rows, cols + 1, :m]
        ld = received_states[..., lead, 0, :m]
        if self.params.predict_received:
            acc_nb = received_states[..., rows, cols + 1, ACC] if m == 2 else None
            acc_ld = received_states[..., lead, 0, ACC] if m == 2 else None
            nb = _reference_predict(nb, age_s[..., rows, cols + 1], acc_nb)
            ld = _reference_predict(ld, age_s[..., lead, 0], acc_ld)
        own_rows = own[..., rows, :]
        v_rear = np.where(self.ahead, own_rows[..., VEL], nb[..., VEL])
        diff = own_rows - nb
        diff[..., POS] += self.policy.pair_offset(self.n_gaps, v_rear)
        own_lead = own[..., lead, :]
        lead_err = own_lead - ld
        lead_err[..., POS] += self.policy.offset_behind_leader(self.rank[lead], own_lead[..., VEL])
        if m == 3 and self.cth:
            a_rear = np.where(self.ahead, own_rows[..., ACC], nb[..., ACC])
            diff[..., VEL] += self.policy.pair_offset_rate(self.n_gaps, a_rear)
            lead_err[..., VEL] += self.policy.pair_offset_rate(self.rank[lead], own_lead[..., ACC])
        xi = self.incidence @ diff
        xi[..., lead, :] += lead_err

        pr = self.params
        w, ell = pr.bandwidth_rad_s, pr.error_scale_m
        z = xi @ self.k
        xs = xi * self.s
        rho = np.einsum("...ni,ij,...nj->...n", xs, self.x_unit, xs)
        mult = self.c + rho + self.beta / (np.abs(z) + pr.saturation_eps_mps2)
        if pr.sampled_gain_limit is not None:
            mult = np.minimum(mult, gain_cap)
        u = -mult * z
        zs = z / (ell * w * w)
        c = (self.c + dt * (pr.gamma_c * w * zs * zs + pr.sigma_c_per_s * pr.c_initial)) / (1.0 + dt * pr.sigma_c_per_s)
        b = (self.beta + dt * (pr.gamma_beta * w * np.abs(z) + pr.sigma_beta_per_s * pr.beta_initial_mps2)) / (
            1.0 + dt * pr.sigma_beta_per_s
        )
        c = np.maximum(c, pr.c_initial)
        b = np.maximum(b, pr.beta_initial_mps2)
        c = c if pr.c_max is None else np.minimum(c, pr.c_max)
        b = b if pr.beta_max_mps2 is None else np.minimum(b, pr.beta_max_mps2)
        act = np.ones(c.shape[0], dtype=bool) if active is None else active
        self.c[act], self.beta[act] = c[act], b[act]
        self.last_xi[act], self.last_rho[act], self.last_u[act] = xi[act], rho[act], u[act]
        return u


# ------------------------------------------------------------------------------ inputs
def _random_inputs(rng, n_platoons, n, error_m, acc_nan=False, spacing_m=12.0, stale=True):
    """True states of B platoons near ``spacing_m`` at 20 m/s, each follower's copy of them
    with per-receiver noise, sent ``age`` ago if ``stale``, ages with some exact zeros."""
    rank = np.arange(n + 1)
    x = -spacing_m * rank[None, :] + rng.normal(0.0, error_m, (n_platoons, n + 1))
    v = 20.0 + rng.normal(0.0, min(error_m, 1.0), (n_platoons, n + 1))
    a = rng.normal(0.0, min(error_m, 0.5), (n_platoons, n + 1))
    states = np.stack([x, v, a], axis=2)
    age = rng.uniform(0.0, 0.3, (n_platoons, n, n + 1))
    age[rng.random(age.shape) < 0.2] = 0.0
    rx = states[:, None] + rng.normal(0.0, 0.01, (n_platoons, n, n + 1, 3))
    if stale:  # what was sent age_s ago (at constant acceleration)
        rx[..., POS] -= rx[..., VEL] * age - 0.5 * rx[..., ACC] * age * age
        rx[..., VEL] -= rx[..., ACC] * age
    if acc_nan:  # a sender without an acceleration (constant-speed prediction)
        rx[:, :, rng.integers(0, n + 1), ACC] = np.nan
    return np.ascontiguousarray(states[:, 1:]), rx, age


CASES = [
    # (actuator lag, policy, sampled gain limit, predict)
    (0.3, ConstantSpacing(12.0), 0.5, True),
    (None, ConstantSpacing(12.0), 0.5, True),
    (0.3, ConstantTimeHeadway(7.0, 0.6), None, True),
    (None, ConstantTimeHeadway(7.0, 0.6), 0.5, False),
]


@pytest.mark.parametrize("case", range(len(CASES)))
@pytest.mark.parametrize("topology_name", TOPOLOGY_NAMES)
def test_kernel_equals_the_numpy_law(topology_name, case):
    lag, policy, limit, predict = CASES[case]
    params = AdaptiveLawParams(actuator_lag_s=lag, sampled_gain_limit=limit, predict_received=predict)
    if lag is None:
        params = AdaptiveLawParams(
            actuator_lag_s=None, bandwidth_rad_s=3.0, sampled_gain_limit=limit, predict_received=predict
        )
    topo = Topology.named(topology_name, N)
    law = AdaptiveSpacingLaw(topo, policy, params, n_platoons=B)
    ref = ReferenceLaw(topo, policy, params, B)
    rng = np.random.default_rng(11 + case)
    for step in range(12):
        # large errors at first (the projections bind), then small ones (c, beta leak back)
        error_m = 3.0 if step < 4 else 0.05
        own, rx, age = _random_inputs(rng, B, N, error_m, lag is None, float(policy.desired_gap(20.0)), predict)
        active = rng.random(B) < 0.75
        before = [a.copy() for a in (law.c, law.beta, law.last_xi, law.last_rho, law.last_u)]
        got = law.step_arrays(own, rx, age, DT, None if step == 0 else active)
        act = np.ones(B, dtype=bool) if step == 0 else active
        want = ref.step_arrays(own, rx, age, DT, law.gain_limit(DT), None if step == 0 else active)
        np.testing.assert_allclose(got[act], want[act], rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(law.last_xi, ref.last_xi, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(law.last_rho, ref.last_rho, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(law.c, ref.c, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(law.beta, ref.beta, rtol=RTOL, atol=ATOL)
        # platoons that are not active are untouched, bit for bit
        for now, then in zip((law.c, law.beta, law.last_xi, law.last_rho, law.last_u), before, strict=True):
            np.testing.assert_array_equal(now[~act], then[~act])
        np.testing.assert_array_equal(got[~act], before[4][~act])
        if step == 3:  # the bounds were reached, so the projections were exercised
            assert (law.beta == params.beta_max_mps2).any()
            assert (law.c == params.c_max).any()
    assert (law.c < params.c_max).any()


@pytest.mark.parametrize("topology_name", ["PF", "BDL"])
@pytest.mark.parametrize("with_age", [True, False])
def test_unbatched_step_goes_through_the_kernel_as_one_platoon(topology_name, with_age):
    """``step(Received)`` of an unbatched law equals the oracle at B = 1 (NaN where the topology
    allows no link; ages None: no prediction)."""
    topo = Topology.named(topology_name, N)
    law = AdaptiveSpacingLaw(topo, ConstantTimeHeadway(7.0, 0.6))
    params = AdaptiveLawParams(predict_received=with_age)
    ref = ReferenceLaw(topo, ConstantTimeHeadway(7.0, 0.6), params, 1)
    links = np.concatenate([topo.pinning[:, None], topo.adjacency], axis=1).astype(bool)
    rng = np.random.default_rng(5)
    for _ in range(6):
        own, rx, age = _random_inputs(rng, 1, N, 1.0)
        received = Received(
            own=own[0],
            neighbours=np.where(links[:, 1:, None], rx[0, :, 1:], np.nan),
            leader=np.where(links[:, :1], rx[0, :, 0], np.nan),
            gap_m=np.zeros(N),
            gap_rate_mps=np.zeros(N),
            age_s=np.where(links, age[0], np.nan) if with_age else None,
        )
        got = law.step(received, DT)
        want = ref.step_arrays(own, rx, age, DT, law.gain_limit(DT))[0]
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(law.neighbourhood_error(received), ref.last_xi[0], rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(law.c, ref.c[0], rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(law.beta, ref.beta[0], rtol=RTOL, atol=ATOL)


def test_non_finite_inputs_stay_in_their_platoon():
    topo = Topology.named("BDL", N)
    clean = AdaptiveSpacingLaw(topo, ConstantSpacing(12.0), MULTIBODY_LAW_PARAMS, n_platoons=3)
    dirty = AdaptiveSpacingLaw(topo, ConstantSpacing(12.0), MULTIBODY_LAW_PARAMS, n_platoons=3)
    own, rx, age = _random_inputs(np.random.default_rng(2), 3, N, 0.3)
    bad_rx = rx.copy()
    bad_rx[1, 2, 2, VEL] = np.inf  # follower_3 of platoon 1 reads follower_2's speed (BDL link)
    bad_rx[1, 0, 4, POS] = np.nan  # not a link of follower_1: never read
    bad_rx[2, 0, 4, :] = np.nan  # not a link either, in platoon 2
    u_clean = clean.step_arrays(own, rx, age, DT)
    u_dirty = dirty.step_arrays(own, bad_rx, age, DT)
    np.testing.assert_array_equal(u_dirty[[0, 2]], u_clean[[0, 2]])
    np.testing.assert_array_equal(dirty.c[[0, 2]], clean.c[[0, 2]])
    assert not np.isfinite(u_dirty[1, 2])
    # the other followers of the platoon do not read that entry
    np.testing.assert_array_equal(np.delete(u_dirty[1], 2), np.delete(u_clean[1], 2))


@njit
def _fused_step(own, received, age_s, active, law_args):
    """A stand-in for the compiled control step: the kernel called from another njit function."""
    adaptive_law_kernel(own, received, age_s, active, *law_args)


def test_kernel_is_callable_from_a_compiled_step():
    topo = Topology.named("TPLF", N)
    law = AdaptiveSpacingLaw(topo, ConstantTimeHeadway(7.0, 0.6), n_platoons=B)
    twin = AdaptiveSpacingLaw(topo, ConstantTimeHeadway(7.0, 0.6), n_platoons=B)
    rng = np.random.default_rng(8)
    args = law.kernel_args(DT)
    active = np.array([True, False, True, True])
    for step in range(4):
        own, rx, age = _random_inputs(rng, B, N, 1.0)
        _fused_step(own, rx, age, active, args)
        want = twin.step_arrays(own, rx, age, DT, active)
        np.testing.assert_array_equal(law.last_u, want)
        np.testing.assert_array_equal(law.c, twin.c)
        np.testing.assert_array_equal(law.beta, twin.beta)
        if step == 1:  # reset works in place: the tuple stays valid
            law.reset()
            twin.reset()
    assert (law.c[active] > law.params.c_initial).any()
    assert (law.c[~active] == law.params.c_initial).all()


def test_unbatched_kernel_args_are_views_of_the_law_state():
    law = AdaptiveSpacingLaw(Topology.named("PF", N))
    args = law.kernel_args(DT)
    c, beta, xi, rho, u = args[-5:]
    assert c.shape == (1, N) and xi.shape == (1, N, 3)
    assert np.shares_memory(c, law.c) and np.shares_memory(u, law.last_u)
    with pytest.raises(ParameterError, match=r"kernel_args.dt = -0.1 s"):
        law.kernel_args(-0.1)


def test_bad_shapes_and_non_affine_policies_are_refused():
    law = AdaptiveSpacingLaw(Topology.named("PF", N), n_platoons=2)
    own, rx, age = _random_inputs(np.random.default_rng(0), 2, N, 0.1)
    with pytest.raises(ParameterError, match=r"step_arrays: age_s must have shape \(2, 5, 6\), got \(2, 5, 5\)"):
        law.step_arrays(own, rx, age[..., 1:], DT)
    with pytest.raises(ParameterError, match=r"step_arrays: active must have shape \(2,\)"):
        law.step_arrays(own, rx, age, DT, np.ones(3, dtype=bool))

    class QuadraticHeadway(ConstantTimeHeadway):
        def pair_offset(self, n_gaps, rear_speed_mps):
            return np.asarray(n_gaps) * (self.standstill_m + 0.01 * np.asarray(rear_speed_mps) ** 2)

    with pytest.raises(ParameterError, match=r"QuadraticHeadway.pair_offset\(n, v\) must be"):
        AdaptiveSpacingLaw(Topology.named("PF", N), QuadraticHeadway())


def test_strided_inputs_and_unused_ages():
    """Views with strides (e.g. the own states cut from the platoon's states) and float32 data
    give what contiguous float64 copies give; without the prediction the ages may be None."""
    topo = Topology.named("TPF", N)
    params = AdaptiveLawParams(predict_received=False)
    own, rx, age = _random_inputs(np.random.default_rng(4), B, N, 0.5)
    states = np.concatenate([np.zeros((B, 1, 3)), own], axis=1)  # leader first
    active = np.array([True, True, False, True])
    for data in (rx, rx.astype(np.float32)):
        wide_rx = np.zeros(rx.shape[:3] + (5,), dtype=data.dtype)
        wide_rx[..., 1:4] = data
        strided = AdaptiveSpacingLaw(topo, params=params, n_platoons=B)
        dense = AdaptiveSpacingLaw(topo, params=params, n_platoons=B)
        got = strided.step_arrays(states[:, 1:], wide_rx[..., 1:4], None, DT, active)
        want = dense.step_arrays(own.copy(), data.astype(float), age, DT, active)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(strided.c, dense.c)
        assert (got[2] == 0.0).all() and (got[[0, 1, 3]] != 0.0).all()
