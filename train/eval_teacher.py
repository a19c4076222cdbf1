"""Evaluate PD feed-forward teacher laws (and optionally models) as ``platoon evaluate`` does.

    .venv/bin/python train/eval_teacher.py --teacher KP,KV[,KPL,KVL] [--teacher ...]
        [--policy SPEC ...] [--suite car-nominal ...] [--split validation] [--episodes 8]
        [--episode-length 30] [--dt DT] [--out DIR]
        [--stress LAG ...] [--stress-route FILE ...] [--stress-suite SUITE ...]

Each ``--teacher`` is the law ``a = a_pred + kp e + kv de/dt (+ kpl e_L + kvl de_L/dt where the
leader is read beyond the predecessor)`` of :func:`platoon_env.training.imitation.pd_feedforward_actions`,
run from the observations in absolute mode (for the train family pass the train suites and
``--dt 5e-4``, the step the train recipes use); ``--policy`` adds baselines or models as
``platoon evaluate`` takes them (the adaptive law is always included). Prints, per suite, the IQM
spacing and jerk RMS, the collision rate and the ratios to the law's IQMs (the goal's criteria),
and writes the outputs of ``platoon evaluate`` into ``--out``. Default split: validation (model
selection); never pick a model on the held-out split.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path


def _teacher_class(kp: float, kv: float, kpl: float, kvl: float):
    from agents.policies import Policy
    from platoon_env.training.imitation import pd_feedforward_actions

    class TeacherPolicy(Policy):
        name = f"pd_ff({kp:g},{kv:g},{kpl:g},{kvl:g})"

        def act(self, observations: dict) -> dict:
            live = [i for i, a in enumerate(self.agents) if a in observations]
            m = self._matrix(observations)
            act = pd_feedforward_actions(m, self.names, self.cfg, kp, kv, kpl, kvl).ravel()
            return {a: act[i : i + 1].astype("float32") for i, a in enumerate(self.agents) if i in live}

    return TeacherPolicy


def goal_summary(aggregates: list[dict], law: str = "adaptive") -> dict:
    """Per suite and policy: IQM spacing / jerk, collision rate, ratios to the law's IQMs."""
    by = {(a["suite"], a["policy"]): a for a in aggregates}
    out = {}
    for (suite, pol), a in by.items():
        ref = by.get((suite, law))
        s, j = a["spacing_rms_m_iqm"], a["jerk_rms_mps3_iqm"]
        out.setdefault(suite, {})[pol] = {
            "spacing_iqm_m": s,
            "jerk_iqm_mps3": j,
            "collision_rate": a["collision_rate"],
            "spacing_ratio": s / ref["spacing_rms_m_iqm"] if ref else None,
            "jerk_ratio": j / ref["jerk_rms_mps3_iqm"] if ref else None,
        }
    return out


def meets_goal(summary: dict, pol: str) -> bool:
    """The issue's criteria on these suites: no collision; spacing and jerk below the law's on
    car-actuator and car-v2v (train-actuator and train-v2v); spacing at most 1.5x the law's on
    car-nominal (train-nominal) (and no collision on a stress suite)."""
    ok = True
    for suite, rows in summary.items():
        r = rows[pol]
        suite = suite.removeprefix("stress-")  # --stress-suite: the suite's own criteria on the stress road
        ok &= r["collision_rate"] == 0.0
        if suite in ("car-actuator", "car-v2v", "train-actuator", "train-v2v"):
            ok &= r["spacing_ratio"] < 1.0 and r["jerk_ratio"] < 1.0
        if suite in ("car-nominal", "train-nominal"):
            ok &= r["spacing_ratio"] <= 1.5
    return bool(ok)


def main(argv: list[str] | None = None) -> int:
    import agents.resolve as resolve
    from platoon_env.scenarios.evaluate import aggregate, evaluate, parse_policy_args
    from platoon_env.scenarios.suites import SUITES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--teacher", action="append", default=[], help="KP,KV[,KPL,KVL]")
    ap.add_argument("--policy", action="append", default=[])
    ap.add_argument("--suite", action="append", default=None)
    ap.add_argument("--split", default="validation")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--episode-length", type=float, default=30.0)
    ap.add_argument("--dt", default=None, help="dynamics step [s] or 'training' (None: each scenario's); trains: 5e-4")
    ap.add_argument("--out", default=None)
    ap.add_argument(
        "--stress",
        action="append",
        default=[],
        metavar="LAG",
        help="one more scenario (suite 'stress'): actuator lag LAG [s] with the jerk limit, PF, on the "
        "split's route and seeds (a margin check beyond car-actuator's 0.2 s)",
    )
    ap.add_argument(
        "--stress-route",
        action="append",
        default=[],
        metavar="FILE",
        help="a road (e.g. train/make_stress_route.py's) on which the --stress scenarios and every "
        "condition of car-actuator (train-actuator for train suites) also run (suites 'stress' and "
        "'stress-actuator'); never a held-out route",
    )
    ap.add_argument(
        "--stress-suite",
        action="append",
        default=[],
        metavar="SUITE",
        help="also run this suite's conditions on every --stress-route (suite 'stress-SUITE', judged by "
        "SUITE's criteria), e.g. train-nominal: the nominal spacing on the stress line's grades",
    )
    a = ap.parse_args(argv)
    suites = a.suite or ["car-nominal", "car-actuator", "car-v2v"]
    specs = ["adaptive"]
    for t in a.teacher:
        g = [float(x) for x in t.split(",")] + [0.0, 0.0]
        name = "teacher:" + t
        resolve.BASELINES[name] = _teacher_class(*g[:4])
        specs.append(name)
    specs += a.policy
    entries = parse_policy_args(specs)
    scenarios = [sc for s in suites for sc in SUITES[s].scenarios(a.split)]
    from platoon_env.scenarios.suites import HELD_OUT_ROUTES

    # the actuator suite of the family evaluated (train-actuator when train suites are given)
    act_suite = "train-actuator" if any(s.startswith("train-") for s in suites) else "car-actuator"
    for f in a.stress_route:
        if Path(f).name in HELD_OUT_ROUTES["car"] + HELD_OUT_ROUTES["train"]:
            ap.error(f"--stress-route {f}: a held-out route")
        for sc in SUITES[act_suite].scenarios(a.split):
            moved = sc.on_route(f)
            scenarios.append(dataclasses.replace(moved, suite="stress-actuator", name="stress-" + moved.name))
        for name in a.stress_suite:
            for sc in SUITES[name].scenarios(a.split):
                moved = sc.on_route(f)
                scenarios.append(dataclasses.replace(moved, suite="stress-" + name, name="stress-" + moved.name))
    for lag in a.stress:
        base = SUITES[act_suite].scenarios(a.split)[-1]  # the longer lag with the jerk limit
        routes = {sc.route for sc in SUITES[act_suite].scenarios(a.split)} | set(a.stress_route)
        for r in routes:
            where = "builtin" if r is None else Path(r).stem
            scenarios.append(
                dataclasses.replace(
                    base,
                    name=f"stress/{a.split}/lag{lag}-jerk@{where}",
                    suite="stress",
                    condition=f"lag{lag}-jerk",
                    route=r,
                    config={**base.config, "actuator_lag_s": float(lag), "jerk_limit": True},
                )
            )
    dt = None if a.dt is None else (a.dt if a.dt in ("paper", "training") else float(a.dt))
    rows, skipped = evaluate(scenarios, entries, a.episodes, episode_length_s=a.episode_length, dt_s=dt)
    agg = aggregate(rows, by="suite", reps=200)
    summary = goal_summary(agg)
    for suite, pols in summary.items():
        for pol, r in pols.items():
            ratio = "" if r["spacing_ratio"] is None else f"  ratio {r['spacing_ratio']:.2f}x / {r['jerk_ratio']:.2f}x"
            print(
                f"{suite:13s} {pol:40s} spacing {r['spacing_iqm_m']:.4f} m  jerk {r['jerk_iqm_mps3']:.3f}"
                f"  coll {r['collision_rate']:.3f}{ratio}"
            )
    for pol in dict.fromkeys(e.label for e in entries):
        if pol != "adaptive":
            print(f"goal on {a.split} ({', '.join(suites)}): {pol}: {'MET' if meets_goal(summary, pol) else 'not met'}")
    per_sc = {}
    for r in rows:
        k = (r["scenario"].split("/", 2)[2], r["policy"])
        per_sc.setdefault(k, []).append(r)
    for (sc, pol), rs in sorted(per_sc.items()):
        import numpy as np

        print(
            f"  {sc:28s} {pol:40s} spacing mean {np.mean([r['spacing_rms_m'] for r in rs]):.4f}"
            f" jerk {np.mean([r['jerk_rms_mps3'] for r in rs]):.3f} coll {sum(r['collision'] for r in rs)}/{len(rs)}"
            f" worst gap {min(r['min_gap_m'] for r in rs):.2f} m"
        )
    if a.out:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "rows.json").write_text(json.dumps(rows, indent=1, default=str))
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
    if skipped:
        print("skipped:", skipped)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
