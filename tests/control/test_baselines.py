"""Baselines (ACC, PATH CACC, Ploeg CACC) on a point-mass platoon, and what they read.

Point mass: 6 cars, first-order actuator lag 0.3 s, demands clipped to +2 / -3.5 m/s^2, no
resistance (the baselines assume, as in their papers, an ideal lower-level loop that turns
the acceleration demand into force including resistance; with uncompensated resistance
their PD laws keep an offset of resistance / kp: 0.7 m ACC, 0.24 m PATH, 1.2 m Ploeg).
Leader: 20 m/s, +1 m/s^2 from 5 s to 10 s, -1 m/s^2 from 35 s to 40 s; control period 10 ms.
"""

from __future__ import annotations

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.control.baselines import ACC, PathCACC, PathCACCParams, PloegCACC
from platoon_env.control.communication import Received
from platoon_env.control.spacing_policy import ConstantSpacing, ConstantTimeHeadway
from platoon_env.control.topology import Topology

TAU, A_MAX, A_MIN = 0.3, 2.0, -3.5
N, V0, DT = 6, 20.0, 0.01
CHANGES = ((5.0, 5.0), (35.0, -5.0))


def _lag(p, v, a, u, dt):
    e = np.exp(-dt / TAU)
    k = TAU * (1.0 - e)
    return p + v * dt + 0.5 * u * dt * dt + (a - u) * TAU * (dt - k), v + u * dt + (a - u) * k, u + (a - u) * e


def simulate(ctrl, t_end=60.0):
    pol = ctrl.policy
    lead = np.array([0.0, V0, 0.0])
    gaps = pol.desired_gap(np.full(N, V0))
    fol = np.column_stack([-np.cumsum(gaps), np.full(N, V0), np.zeros(N)])
    errs, us = [], []
    for k in range(int(round(t_end / DT))):
        t = k * DT
        rx = Received.from_platoon(lead, fol, ctrl.topology)
        u = ctrl.step(rx, DT)
        a_lead = sum(np.sign(dv) for t0, dv in CHANGES if t0 <= t < t0 + abs(dv))
        lead = np.array(_lag(*lead, a_lead, DT))
        fol = np.column_stack(_lag(fol[:, 0], fol[:, 1], fol[:, 2], np.clip(u, A_MIN, A_MAX), DT))
        ahead = np.concatenate([[lead[0]], fol[:-1, 0]])
        errs.append(ahead - fol[:, 0] - pol.desired_gap(fol[:, 1]))
        us.append(u)
    return np.array(errs), np.array(us)


def _only_own_sensor(rx: Received) -> Received:
    n = rx.n_followers
    own = np.full_like(rx.own, np.nan)
    own[:, 1] = rx.own[:, 1]
    return Received(own, np.full((n, n, 3), np.nan), np.full((n, 3), np.nan), rx.gap_m, rx.gap_rate_mps)


@pytest.mark.parametrize(
    "make, topo, max_err",
    [
        (lambda t: ACC(t), "PF", 0.3),
        (lambda t: PathCACC(t), "PLF", 0.2),
        (lambda t: PloegCACC(t), "PF", 0.45),
    ],
    ids=["ACC", "PathCACC", "PloegCACC"],
)
def test_baselines_converge(make, topo, max_err):
    ctrl = make(Topology.named(topo, N))
    errs, us = simulate(ctrl)
    mx = np.abs(errs).max(axis=0)
    print(f"\n{type(ctrl).__name__} on {topo}: max |e| {np.round(mx, 3)}, final {np.round(np.abs(errs[-1]), 4)}")
    assert np.abs(errs[-1]).max() < 0.02
    assert mx.max() < max_err
    assert np.isfinite(us).all()


def test_acc_reads_nothing_but_its_own_sensor():
    top = Topology.named("PF", N)
    lead = np.array([0.0, 21.0, 0.3])
    fol = np.column_stack([-31.0 * np.arange(1, N + 1), np.full(N, 20.0), np.full(N, 0.1)])
    rx = Received.from_platoon(lead, fol, top)
    u_full = ACC(top).step(rx, DT)
    u_own = ACC(top).step(_only_own_sensor(rx), DT)
    np.testing.assert_array_equal(u_full, u_own)
    assert np.isfinite(u_own).all()
    # any topology, even one nobody could use for CACC, is fine for ACC
    ACC(Topology.named("BD", N)).step(_only_own_sensor(Received.from_platoon(lead, fol, Topology.named("BD", N))), DT)
    gap = rx.gap_m.copy()
    gap[2] = np.nan
    with pytest.raises(ParameterError, match=r"ACC: follower_3: range-sensor gap is not finite"):
        ACC(top).step(Received(rx.own, rx.neighbours, rx.leader, gap, rx.gap_rate_mps), DT)


def test_cacc_read_only_their_links_and_name_bad_entries():
    lead = np.array([0.0, 21.0, 0.3])
    fol = np.column_stack([-12.0 * np.arange(1, N + 1), np.full(N, 20.0), np.full(N, 0.1)])
    plf = Topology.named("PLF", N)
    rx = Received.from_platoon(lead, fol, plf)  # NaN outside the PLF links already
    assert np.isfinite(PathCACC(plf).step(rx, DT)).all()
    pf = Topology.named("PF", N)
    rx_pf = Received.from_platoon(lead, fol, pf)
    ploeg = PloegCACC(pf)
    assert np.isfinite(ploeg.step(rx_pf, DT)).all()
    nb = rx_pf.neighbours.copy()
    nb[4, 3, 2] = np.nan
    with pytest.raises(
        ParameterError, match=r"PloegCACC: follower_5: acceleration received from the vehicle ahead is not finite"
    ):
        ploeg.step(Received(rx_pf.own, nb, rx_pf.leader, rx_pf.gap_m, rx_pf.gap_rate_mps), DT)
    ld = rx.leader.copy()
    ld[2, 1] = np.nan
    with pytest.raises(ParameterError, match=r"PathCACC: follower_3: speed received from the leader is not finite"):
        PathCACC(plf).step(Received(rx.own, rx.neighbours, ld, rx.gap_m, rx.gap_rate_mps), DT)


def test_topology_requirements_are_named():
    with pytest.raises(ParameterError, match=r"PathCACC: follower_2 must receive from the leader.*'PF'"):
        PathCACC(Topology.named("PF", N))
    a = np.zeros((3, 3), int)
    a[1, 0] = 1
    a[2, 0] = 1  # follower_3 hears follower_1, not its predecessor
    with pytest.raises(ParameterError, match=r"PloegCACC: follower_3 must receive from its predecessor follower_2"):
        PloegCACC(Topology.custom(a, [1, 0, 0]))
    with pytest.raises(ParameterError, match=r"ACC.lambda_per_s = 0 1/s is outside"):
        ACC(Topology.named("PF", 2), lambda_per_s=0.0)
    with pytest.raises(ParameterError, match=r"PathCACCParams.xi = 0.5 is outside the allowed range \[1, inf\)"):
        PathCACCParams(xi=0.5)
    with pytest.raises(ParameterError, match=r"PathCACC.policy must be a ConstantSpacing"):
        PathCACC(Topology.named("PLF", 2), policy=ConstantTimeHeadway())
    with pytest.raises(ParameterError, match=r"PloegCACC.policy must be a ConstantTimeHeadway"):
        PloegCACC(Topology.named("PF", 2), policy=ConstantSpacing())


def test_path_gains_follow_rajamani():
    a1, a2, a3, a4, a5 = PathCACCParams(c1=0.5, xi=1.0, omega_n_rad_s=0.2).alphas()
    assert (a1, a2) == (0.5, 0.5)
    assert a3 == pytest.approx(-(2.0 - 0.5) * 0.2) and a4 == pytest.approx(-0.5 * 0.2) and a5 == pytest.approx(-0.04)


def test_ploeg_state_survives_joining_and_leaving():
    top = Topology.named("PF", 4)
    lead = np.array([0.0, 20.0, 0.0])
    fol = np.column_stack([-(7.0 + 0.7 * 20.0) * np.arange(1, 5) - 0.5, np.full(4, 20.0), np.full(4, 0.2)])
    ploeg = PloegCACC(top)
    for _ in range(5):
        ploeg.step(Received.from_platoon(lead, fol, top), DT)
    before = ploeg.u.copy()
    ploeg.insert_follower(2)
    assert np.isnan(ploeg.u[2]) and np.array_equal(np.delete(ploeg.u, 2), before)
    fol5 = np.insert(fol, 2, [fol[1, 0] - 21.0, 20.0, 0.0], axis=0)
    u = ploeg.step(Received.from_platoon(lead, fol5, ploeg.topology), DT)
    assert np.isfinite(u).all()
    kept = ploeg.u.copy()
    ploeg.remove_follower(0)
    np.testing.assert_array_equal(ploeg.u, kept[1:])
    assert ploeg.topology == Topology.named("PF", 4)
