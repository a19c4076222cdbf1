"""The scalable adaptive spacing law on a point-mass platoon, and the spacing policies.

Point-mass platoon (the figures the defaults are tuned on): 6 cars of 2.2 t, double
integrator with a first-order actuator lag of 0.3 s, demands clipped to +2 / -3.5 m/s^2,
rolling (0.012) and air (0.5 rho Cd A = 0.414 kg/m) resistance that the followers do NOT
compensate (the lumped uncertainty the adaptive beta absorbs), constant spacing 12 m between
car centres, control period 10 ms. The leader's own cruise control is ideal: 20 m/s, +1 m/s^2
from 5 s to 10 s (25 m/s), -1 m/s^2 from 35 s to 40 s (20 m/s), through the same 0.3 s lag.

Run with ``-s`` to see the measured figures.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.control.adaptive_law import (
    AdaptiveLawParams,
    AdaptiveSpacingLaw,
    solve_are,
)
from platoon_env.control.communication import CommunicationChannel, Received
from platoon_env.control.spacing_policy import (
    CAR_SPACING_M,
    TRAIN_CARRIAGE_SPACING_M,
    ConstantSpacing,
    ConstantTimeHeadway,
)
from platoon_env.control.topology import TOPOLOGY_NAMES, Topology

TAU, A_MAX, A_MIN, MASS = 0.3, 2.0, -3.5, 2200.0
N, V0, SPACING = 6, 20.0, 12.0
CHANGES = ((5.0, 5.0), (35.0, -5.0))  # (start [s], speed change [m/s]) at 1 m/s^2
T_END = 60.0
STEADY = ((20.0, 35.0), (50.0, 60.0))  # 10 s after the end of each ramp


def resistance(v):
    return 0.012 * 9.81 + 0.414 * v * np.abs(v) / MASS


def leader_accel(t, changes=CHANGES):
    return sum(np.sign(dv) for t0, dv in changes if t0 <= t < t0 + abs(dv))


def lag_step(p, v, act, u, dt, res, tau=TAU):
    """Exact zero-order-hold step: act -> u with lag tau; net acceleration act - res."""
    e = np.exp(-dt / tau)
    k = tau * (1.0 - e)
    return (
        p + v * dt + 0.5 * (u - res) * dt * dt + (act - u) * tau * (dt - k),
        v + (u - res) * dt + (act - u) * k,
        u + (act - u) * e,
    )


class PointMassPlatoon:
    """Leader + followers; ``x = [p, v, actuator acceleration]``; broadcast acceleration is net."""

    def __init__(self, n=N, v0=V0, gaps=None, resist=True, follower_lag_s=TAU):
        gaps = np.full(n, SPACING) if gaps is None else np.asarray(gaps, float)
        self.resist = resist
        self.tau = follower_lag_s
        r0 = resistance(v0) if resist else 0.0
        self.lead = np.array([0.0, v0, r0])
        self.fol = np.column_stack([-np.cumsum(gaps), np.full(n, v0), np.full(n, r0)])

    def _res(self, v):
        return resistance(v) if self.resist else 0.0 * v

    def states(self):
        lead = self.lead.copy()
        lead[2] -= self._res(lead[1])
        fol = self.fol.copy()
        fol[:, 2] -= self._res(fol[:, 1])
        return lead, fol

    def step(self, a_leader, u, dt):
        rl = self._res(self.lead[1])
        self.lead = np.array(lag_step(*self.lead, a_leader + rl, dt, rl))
        f = self.fol
        u = np.clip(u, A_MIN, A_MAX)
        self.fol = np.column_stack(lag_step(f[:, 0], f[:, 1], f[:, 2], u, dt, self._res(f[:, 1]), self.tau))

    def spacing_errors(self, policy):
        lead, fol = self.states()
        ahead = np.concatenate([[lead[0]], fol[:-1, 0]])
        return ahead - fol[:, 0] - policy.desired_gap(fol[:, 1])


def simulate(ctrl, *, t_end=T_END, dt=0.01, channel=None, events=(), changes=CHANGES, platoon=None):
    """Run ``ctrl`` (any object with ``step(received, dt)``); returns times, errors per step
    (list, lengths may change with events), demands and snapshots of the adaptive gains."""
    plat = platoon if platoon is not None else PointMassPlatoon(ctrl.topology.n_followers)
    policy = ctrl.policy
    ts, errs, us, gains = [], [], [], []
    events = sorted(events, key=lambda e: e[0])
    for k in range(int(round(t_end / dt))):
        t = k * dt
        while events and t >= events[0][0] - 1e-9:
            events.pop(0)[1](ctrl, plat, channel)
        lead, fol = plat.states()
        rx = Received.from_platoon(lead, fol, ctrl.topology, channel=channel, t_s=t)
        u = ctrl.step(rx, dt)
        plat.step(leader_accel(t, changes), u, dt)
        ts.append(t + dt)
        errs.append(plat.spacing_errors(policy))
        us.append(u)
        if hasattr(ctrl, "c"):
            gains.append((ctrl.c.copy(), ctrl.beta.copy()))
    return np.array(ts), errs, us, gains


def figures(ts, errs):
    e = np.array(errs)
    steady = np.zeros(len(ts), bool)
    for a, b in STEADY:
        steady |= (ts >= a) & (ts < b)
    return np.abs(e).max(axis=0), np.abs(e[steady]).max(axis=0), np.sqrt((e**2).sum(axis=0) * (ts[1] - ts[0]))


@functools.cache
def run_named(name, dt=0.01, channel_key=None, resist=True):
    channel = None if channel_key is None else CommunicationChannel(**dict(channel_key))
    law = AdaptiveSpacingLaw(Topology.named(name, N), ConstantSpacing(SPACING))
    return simulate(law, dt=dt, channel=channel, platoon=PointMassPlatoon(resist=resist))


# ------------------------------------------------------------------------------ design
@pytest.mark.parametrize("lag", [0.3, None, 1.0])
@pytest.mark.parametrize("omega", [0.5, 2.0, 7.0])
def test_scaled_design_satisfies_the_riccati_inequality(lag, omega):
    p = AdaptiveLawParams(actuator_lag_s=lag, bandwidth_rad_s=omega, error_scale_m=2.5)
    a, b = p.model()
    p_w, k_w = p.scaled_design()
    m = a @ p_w + p_w @ a.T - 2.0 * b @ b.T
    assert np.linalg.eigvalsh(0.5 * (m + m.T)).max() < 0.0
    assert np.linalg.eigvalsh(p_w).min() > 0.0
    np.testing.assert_allclose(k_w, (b.T @ np.linalg.inv(p_w)).ravel())
    if lag is None:  # docs/models/control.md#adaptive-spacing-law: K = [1, sqrt 3] scaled to omega
        np.testing.assert_allclose(k_w, [omega**2, np.sqrt(3.0) * omega])
    # the closed loop of one follower on a fixed reference is stable for every c >= 1
    for c in (1.0, 3.0, 30.0):
        assert np.linalg.eigvals(a - c * b @ k_w[None, :]).real.max() < 0.0


def test_are_solver_matches_scipy():
    scipy_linalg = pytest.importorskip("scipy.linalg")
    a_t, b_t, x_t, _ = AdaptiveLawParams().unit_design()
    ref = scipy_linalg.solve_continuous_are(a_t, b_t, np.diag([1.0, 20.0, 20.0]), np.array([[0.5]]))
    np.testing.assert_allclose(x_t, ref, rtol=1e-9)
    np.testing.assert_allclose(
        solve_are(a_t, b_t, np.eye(3), 2.0) - scipy_linalg.solve_continuous_are(a_t, b_t, np.eye(3), np.array([[0.5]])),
        0.0,
        atol=1e-9,
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(bandwidth_rad_s=0.0),
            r"AdaptiveLawParams.bandwidth_rad_s = 0 rad/s is outside the allowed range \(0, inf\)",
        ),
        (dict(actuator_lag_s=-0.1), r"AdaptiveLawParams.actuator_lag_s = -0.1 s is outside"),
        (dict(state_weights=(1.0, 2.0)), r"state_weights must have 3 entries \(position, speed, acceleration\)"),
        (dict(state_weights=(1.0, 0.0, 2.0)), r"state_weights\[1\] = 0 is outside"),
        (dict(c_initial=5.0, c_max=2.0), r"c_max = 2 is outside the allowed range \[5, inf\)"),
        (dict(saturation_eps_mps2=0.0), r"saturation_eps_mps2 = 0 m/s\^2 is outside"),
        (dict(sampled_gain_limit=1.5), r"sampled_gain_limit = 1.5 is outside the allowed range \(0, 1\]"),
        (dict(gamma_c=-1.0), r"gamma_c = -1 is outside the allowed range \[0, inf\)"),
    ],
)
def test_bad_parameters_are_named(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        AdaptiveLawParams(**kwargs)


# ------------------------------------------------------------------------------ spacing policies
def test_spacing_policy_offsets():
    cs = ConstantSpacing()
    assert cs.spacing_m == CAR_SPACING_M == 12.0 and TRAIN_CARRIAGE_SPACING_M == 49.0
    np.testing.assert_allclose(cs.cumulative_offsets(np.full(4, 20.0)), [12, 24, 36, 48])
    np.testing.assert_allclose(cs.offset_behind_leader(np.arange(1, 4), np.nan), [12, 24, 36])
    np.testing.assert_allclose(cs.pair_offset(np.array([1, -1, 2]), np.full(3, np.nan)), [12, -12, 24])
    np.testing.assert_allclose(cs.desired_gap(np.array([0.0, 30.0])), [12, 12])

    cth = ConstantTimeHeadway(standstill_m=5.0, headway_s=0.5)
    v = np.array([20.0, 22.0, 18.0])
    np.testing.assert_allclose(cth.desired_gap(v), [15.0, 16.0, 14.0])
    np.testing.assert_allclose(cth.cumulative_offsets(v), [15.0, 31.0, 45.0])  # true rear-vehicle sum
    np.testing.assert_allclose(cth.offset_behind_leader(np.arange(1, 4), v), [15.0, 32.0, 42.0])  # k (r + h v_k)
    # a pair is evaluated at the speed of its rear vehicle: both ends of a link agree
    assert cth.pair_offset(2, 18.0) == pytest.approx(-cth.pair_offset(-2, 18.0)) == pytest.approx(28.0)
    # equal to the true sum at a common speed
    np.testing.assert_allclose(
        cth.offset_behind_leader(np.arange(1, 4), 20.0), cth.cumulative_offsets(np.full(3, 20.0))
    )


def test_spacing_policy_validation():
    with pytest.raises(
        ParameterError, match=r"ConstantSpacing.spacing_m = 0 m is outside the allowed range \(0, inf\) m"
    ):
        ConstantSpacing(0.0)
    with pytest.raises(
        ParameterError, match=r"ConstantTimeHeadway.headway_s = -1 s is outside the allowed range \[0, inf\) s"
    ):
        ConstantTimeHeadway(5.0, -1.0)
    with pytest.raises(ParameterError, match=r"ConstantTimeHeadway.standstill_m"):
        ConstantTimeHeadway(float("nan"), 1.0)


# ------------------------------------------------------------------------------ performance
def test_pf_max_and_steady_spacing_errors():
    ts, errs, _, gains = run_named("PF")
    mx, steady, _ = figures(ts, errs)
    print(f"\nPF max |e| per follower [m]: {np.round(mx, 4)}; steady: {np.round(steady, 4)}")
    assert mx.max() < 0.3
    assert steady.max() < 0.05
    c_end, beta_end = gains[-1]
    assert (c_end >= 3.0).all() and (c_end <= 10.0).all() and (beta_end >= 0).all()


def test_pf_errors_do_not_grow_along_the_platoon():
    ts, errs, _, _ = run_named("PF")
    mx, _, l2 = figures(ts, errs)
    ratios_inf, ratios_l2 = mx[1:] / mx[:-1], l2[1:] / l2[:-1]
    print(
        f"\nPF ratios Linf {np.round(ratios_inf, 4)} L2 {np.round(ratios_l2, 4)}; head-to-tail "
        f"Linf {mx[-1] / mx[0]:.4f} L2 {l2[-1] / l2[0]:.4f}"
    )
    # a relative-only PF law cannot be strictly string stable (Seiler et al. 2004); the
    # growth is bounded to a fraction of a percent per vehicle
    assert ratios_inf.max() < 1.01 and ratios_l2.max() < 1.01
    assert mx[-1] / mx[0] < 1.03


@pytest.mark.parametrize("name", TOPOLOGY_NAMES)
def test_converges_on_every_topology(name):
    # without the resistance the errors must vanish; with it (uncompensated, the same on every
    # car) BD adds the followers' offsets up towards the head: 0.15 m at follower_1
    ts, errs, us, _ = run_named(name, dt=0.02, resist=False)
    mx, steady, _ = figures(ts, errs)
    final = np.abs(errs[-1])
    print(f"\n{name}: max {np.round(mx, 3)} steady {np.round(steady, 3)} final {np.round(final, 4)}")
    assert final.max() < 0.005
    assert steady.max() < 0.05
    assert mx.max() < (0.8 if name == "BD" else 0.2)  # BD accumulates the errors towards the head
    assert np.isfinite(np.array(us)).all()


def test_pf_under_delay_and_loss():
    key = (("delay_s", 0.1), ("packet_loss", 0.1), ("seed", 11))
    ts, errs, _, _ = run_named("PF", channel_key=key)
    mx, steady, _ = figures(ts, errs)
    ts0, errs0, _, _ = run_named("PF")
    print(f"\nPF, 100 ms delay, 10 % loss: max {np.round(mx, 3)} steady {np.round(steady, 3)}")
    assert mx.max() < 0.5 and steady.max() < 0.05
    assert mx.max() > figures(ts0, errs0)[0].max()  # larger errors than the ideal channel
    assert np.abs(errs[-1]).max() < 0.02


def test_pf_dt_robustness_20ms():
    ts, errs, _, _ = run_named("PF", dt=0.02)
    mx, steady, _ = figures(ts, errs)
    assert mx.max() < 0.3 and steady.max() < 0.05


@pytest.mark.parametrize("plant_lag", [0.15, 0.6])
def test_pf_with_a_plant_lag_other_than_the_design_lag(plant_lag):
    # the design lag (0.3 s) should not exceed the true one by much more than 2x: a much
    # faster actuator than designed for makes the own-acceleration loop chatter at dt
    law = AdaptiveSpacingLaw(Topology.named("PF", N), ConstantSpacing(SPACING))
    ts, errs, _, _ = simulate(law, dt=0.01, platoon=PointMassPlatoon(follower_lag_s=plant_lag))
    mx, steady, _ = figures(ts, errs)
    print(f"\nplant lag {plant_lag} s, design 0.3 s: max {np.round(mx, 3)} steady {np.round(steady, 3)}")
    assert mx.max() < 0.3 and steady.max() < 0.05


# ------------------------------------------------------------------------------ joining / leaving
def _insert_midway(index):
    def event(law, plat, channel):
        mid = 0.5 * (plat.fol[index - 1, 0] + plat.fol[index, 0])
        plat.fol = np.insert(plat.fol, index, [mid, plat.fol[index, 1], plat.fol[index, 2]], axis=0)
        before = (law.c.copy(), law.beta.copy())
        law.insert_follower(index)
        event.check = (before, (law.c.copy(), law.beta.copy()))

    return event


def _remove(index):
    def event(law, plat, channel):
        plat.fol = np.delete(plat.fol, index, axis=0)
        before = (law.c.copy(), law.beta.copy())
        law.remove_follower(index)
        event.check = (before, (law.c.copy(), law.beta.copy()))

    return event


@pytest.mark.parametrize("kind", ["insert", "remove"])
def test_join_and_leave_mid_run(kind):
    t_ev = 15.0
    ev = _insert_midway(3) if kind == "insert" else _remove(2)
    law = AdaptiveSpacingLaw(Topology.named("PF", N), ConstantSpacing(SPACING))
    ts, errs, us, _ = simulate(law, t_end=45.0, dt=0.02, events=[(t_ev, ev)], changes=((5.0, 5.0),))
    (c0, b0), (c1, b1) = ev.check
    if kind == "insert":  # the joiner gets c0, beta0; everybody else keeps theirs exactly
        np.testing.assert_array_equal(np.delete(c1, 3), c0)
        np.testing.assert_array_equal(np.delete(b1, 3), b0)
        assert c1[3] == law.params.c_initial and b1[3] == law.params.beta_initial_mps2
        step_error, hit = 6.0, [3, 4]
    else:
        np.testing.assert_array_equal(c1, np.delete(c0, 2))
        np.testing.assert_array_equal(b1, np.delete(b0, 2))
        step_error, hit = 12.0, [2]
    assert law.topology == Topology.named("PF", N + (1 if kind == "insert" else -1))
    k = int(np.searchsorted(ts, t_ev + 1e-9))
    post = np.array(errs[k:])
    mx = np.abs(post).max(axis=0)
    others = np.delete(mx, hit)
    settle = ts[k + np.flatnonzero(np.abs(post).max(axis=1) > 0.05)[-1]] - t_ev
    print(
        f"\n{kind}: max |e| after the change {np.round(mx, 3)}, back within 0.05 m after {settle:.1f} s, "
        f"largest demand {np.abs(np.array(us[k:])).max():.0f} m/s^2 (clipped by the vehicle)"
    )
    assert mx.max() < step_error + 0.1  # no overshoot beyond the gap the change created
    assert others.max() < 0.2  # the others are barely disturbed
    assert np.abs(post[-1]).max() < 0.05 and settle < 25.0
    assert (post > -SPACING + 4.0).all()  # gaps never below 4 m between centres


# ------------------------------------------------------------------------------ data access
def _masked(rx: Received, topology: Topology) -> Received:
    """The same data with NaN in every entry the topology does not allow."""
    adj = topology.adjacency.astype(bool)
    pin = topology.pinning.astype(bool)
    nb = np.where(adj[:, :, None], rx.neighbours, np.nan)
    ld = np.where(pin[:, None], rx.leader, np.nan)
    links = np.concatenate([pin[:, None], adj], axis=1)
    age = None if rx.age_s is None else np.where(links, rx.age_s, np.nan)
    return Received(rx.own, nb, ld, np.full(rx.n_followers, np.nan), np.full(rx.n_followers, np.nan), age_s=age)


def _full(topology: Topology, seed=0) -> Received:
    rng = np.random.default_rng(seed)
    n = topology.n_followers
    lead = np.array([0.0, 20.0, 0.2])
    fol = np.column_stack(
        [-12.0 * np.arange(1, n + 1) + rng.normal(0, 0.3, n), 20 + rng.normal(0, 0.3, n), rng.normal(0, 0.2, n)]
    )
    rx = Received.from_platoon(lead, fol, topology)
    # fill every entry, allowed or not, with plausible numbers
    full_nb = np.broadcast_to(fol[None], (n, n, 3)).copy()
    return Received(
        rx.own,
        full_nb,
        np.broadcast_to(lead, (n, 3)).copy(),
        rx.gap_m,
        rx.gap_rate_mps,
        age_s=np.full((n, n + 1), 0.05),
    )


@pytest.mark.parametrize("name", TOPOLOGY_NAMES)
@pytest.mark.parametrize("lag", [0.3, None])
def test_reads_only_the_allowed_entries(name, lag):
    top = Topology.named(name, N)
    rx = _full(top)
    params = AdaptiveLawParams(actuator_lag_s=lag)
    u_full = AdaptiveSpacingLaw(top, params=params).step(rx, 0.01)
    u_masked = AdaptiveSpacingLaw(top, params=params).step(_masked(rx, top), 0.01)
    np.testing.assert_array_equal(u_full, u_masked)
    assert np.isfinite(u_masked).all()
    if lag is None:
        # the double-integrator observer uses position and speed only; a received acceleration serves
        # only the prediction over the data's age, and where it is NaN that prediction is at
        # constant speed
        own = rx.own.copy()
        own[:, 2] = np.nan
        m = _masked(rx, top)
        nb, ld = m.neighbours.copy(), m.leader.copy()
        nb[..., 2] = np.nan
        ld[..., 2] = np.nan
        fresh = AdaptiveSpacingLaw(top, params=params).step(
            Received(rx.own, m.neighbours, m.leader, m.gap_m, m.gap_rate_mps, age_s=None), 0.01
        )
        u_pv = AdaptiveSpacingLaw(top, params=params).step(
            Received(own, nb, ld, m.gap_m, m.gap_rate_mps, age_s=None), 0.01
        )
        np.testing.assert_array_equal(u_pv, fresh)
        aged = AdaptiveSpacingLaw(top, params=params).step(
            Received(own, nb, ld, m.gap_m, m.gap_rate_mps, age_s=m.age_s), 0.01
        )
        assert np.isfinite(aged).all()
        if np.nanmax(m.age_s) > 0.0 and np.any(np.asarray(m.neighbours)[..., 2][np.isfinite(m.neighbours[..., 2])]):
            assert not np.array_equal(aged, u_full)  # with accelerations the prediction differs


def test_nan_in_a_read_entry_names_the_follower():
    top = Topology.named("PF", N)
    rx = _masked(_full(top), top)
    law = AdaptiveSpacingLaw(top)
    nb = rx.neighbours.copy()
    nb[3, 2, 0] = np.nan  # follower_4's copy of follower_3's position
    with pytest.raises(
        ParameterError, match=r"follower_4: position/speed/acceleration received from follower_3 is not finite"
    ):
        law.step(Received(rx.own, nb, rx.leader, rx.gap_m, rx.gap_rate_mps, age_s=rx.age_s), 0.01)
    own = rx.own.copy()
    own[1, 1] = np.inf
    with pytest.raises(ParameterError, match=r"follower_2: own position/speed/acceleration is not finite \(inf\)"):
        law.step(Received(own, rx.neighbours, rx.leader, rx.gap_m, rx.gap_rate_mps), 0.01)
    plf = Topology.named("PLF", N)
    rx2 = _masked(_full(plf), plf)
    ld = rx2.leader.copy()
    ld[4, 1] = np.nan
    with pytest.raises(
        ParameterError, match=r"follower_5: position/speed/acceleration received from the leader is not finite"
    ):
        AdaptiveSpacingLaw(plf).step(Received(rx2.own, rx2.neighbours, ld, rx2.gap_m, rx2.gap_rate_mps), 0.01)
    age = rx.age_s.copy()
    age[0, 0] = np.nan
    with pytest.raises(ParameterError, match=r"follower_1: age of the data received from the leader is not finite"):
        law.step(Received(rx.own, rx.neighbours, rx.leader, rx.gap_m, rx.gap_rate_mps, age_s=age), 0.01)
    with pytest.raises(ParameterError, match=r"AdaptiveSpacingLaw.step.dt = 0 s is outside"):
        law.step(rx, 0.0)


def test_cth_policy_and_double_integrator_variant_converge():
    top = Topology.named("PF", N)
    cth = ConstantTimeHeadway(standstill_m=7.0, headway_s=0.6)
    law = AdaptiveSpacingLaw(top, cth)
    gaps = cth.desired_gap(np.full(N, V0))
    _, errs, _, _ = simulate(law, t_end=40.0, dt=0.02, changes=((5.0, 5.0),), platoon=PointMassPlatoon(gaps=gaps))
    mx = np.abs(np.array(errs)).max(axis=0)
    print(f"\nCTH (7 m + 0.6 s) PF: max {np.round(mx, 3)} final {np.round(np.abs(errs[-1]), 3)}")
    assert np.abs(errs[-1]).max() < 0.05 and mx.max() < 0.3
    # double-integrator variant (docs/models/control.md#adaptive-spacing-law): stable, converges, but
    # amplifies along the platoon
    di = AdaptiveSpacingLaw(top, params=AdaptiveLawParams(actuator_lag_s=None))
    _, errs, _, _ = simulate(di, t_end=40.0, dt=0.02, changes=((5.0, 5.0),))
    mx = np.abs(np.array(errs)).max(axis=0)
    print(f"\ndouble-integrator variant (K = [w^2, sqrt 3 w]): max {np.round(mx, 3)}")
    assert np.abs(errs[-1]).max() < 0.05


@pytest.mark.parametrize("topology_name", ["PF", "BD", "TPLF"])
def test_batched_law_equals_independent_laws(topology_name):
    """step_arrays over B platoons gives each platoon what its own law's step gives, and the
    platoons it does not advance keep their gains."""
    from platoon_env.control import Received

    n, b_count = 4, 3
    topo = Topology.named(topology_name, n)
    policy = ConstantSpacing(12.0)
    batched = AdaptiveSpacingLaw(topo, policy, n_platoons=b_count)
    singles = [AdaptiveSpacingLaw(topo, policy) for _ in range(b_count)]
    rng = np.random.default_rng(3)
    links = np.concatenate([topo.pinning[:, None], topo.adjacency], axis=1).astype(bool)
    for step in range(25):
        x = -12.0 * np.arange(n + 1)[None, :] + rng.normal(0.0, 0.3, (b_count, n + 1))
        v = 20.0 + rng.normal(0.0, 0.5, (b_count, n + 1))
        a = rng.normal(0.0, 0.5, (b_count, n + 1))
        states = np.stack([x, v, a], axis=2)
        rx = np.broadcast_to(states[:, None], (b_count, n, n + 1, 3)).copy()
        age = np.where(links, rng.uniform(0.0, 0.2, (b_count, n, n + 1)), 0.0)
        active = np.array([True, step % 3 != 0, True])
        got = batched.step_arrays(states[:, 1:], rx, age, 0.1, active)
        for b in range(b_count):
            if not active[b]:
                continue
            rec = Received(
                own=states[b, 1:],
                neighbours=np.where(links[:, 1:, None], rx[b, :, 1:], np.nan),
                leader=np.where(links[:, :1], rx[b, :, 0], np.nan),
                gap_m=x[b, :-1] - x[b, 1:],
                gap_rate_mps=v[b, :-1] - v[b, 1:],
                age_s=np.where(links, age[b], np.nan),
            )
            want = singles[b].step(rec, 0.1)
            np.testing.assert_allclose(got[b], want, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(batched.c[b], singles[b].c, rtol=1e-12)
            np.testing.assert_allclose(batched.beta[b], singles[b].beta, rtol=1e-12)
    assert not np.allclose(batched.c, AdaptiveLawParams().c_initial)  # the gains did adapt
    with pytest.raises(ParameterError, match="step_arrays"):
        batched.step(Received.from_platoon(states[0, 0], states[0, 1:], topo), 0.1)
