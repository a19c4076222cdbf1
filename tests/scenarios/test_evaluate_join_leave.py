"""``platoon evaluate`` on the join-leave suites: a follower is scored only while it is a member,
and the rows equal a direct rollout."""

import numpy as np
import pytest

from agents import AdaptiveLawPolicy
from platoon_env.scenarios import get_suite
from platoon_env.scenarios.evaluate import PolicyEntry, evaluate


def test_join_leave_rows_score_members_only_and_equal_a_direct_rollout():
    sc = [s for s in get_suite("car-join-leave").scenarios("validation") if s.condition == "leave-mid"][0]
    kw = dict(episode_length_s=21.0, dt_s=1.25e-3)
    rows, skipped = evaluate(
        [sc], [PolicyEntry("adaptive", "adaptive"), PolicyEntry("acc", "acc")], 1, episode_length_s=21.0, dt_s=1.25e-3
    )
    assert [r["policy"] for r in rows] == ["adaptive", "acc"] and not skipped
    assert rows[1]["spacing_max_m"] > 10.0 and np.isfinite(rows[1]["jerk_rms_mps3"])
    row = rows[0]
    # the direct rollout: spacing errors of the members only (follower_2 leaves at 20 s)
    env = sc.make_env(**kw, record_interval_s=0.01)
    policy = AdaptiveLawPolicy(env)
    obs, _ = env.reset(seed=int(sc.seeds[0]))
    policy.reset(int(sc.seeds[0]))
    errs, members = [], []
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
        errs.append(env.core.spacing_error[0].copy())
        members.append(env.core.membership.member[0, 1:].copy())
    errs, members = np.array(errs), np.array(members)
    assert not members[-5:, 1].any() and members[:-15].all()
    assert np.isnan(errs[~members]).all()
    assert row["spacing_rms_m"] == pytest.approx(float(np.sqrt(np.mean(errs[members] ** 2))), rel=1e-12)
    assert row["spacing_max_m"] == pytest.approx(float(np.max(np.abs(errs[members]))), rel=1e-12)
    for key in ("jerk_rms_mps3", "iso2631_wk_rms_mps2", "energy_j", "min_gap_m"):
        assert np.isfinite(row[key]), key
    assert row["spacing_max_m"] > 10.0  # follower_3 faces the gap follower_2 left
    assert not row["collision"]
