"""``platoon evaluate``: run policies on a suite's scenarios and aggregate with confidence intervals.

One row per scenario x policy x episode (:data:`ROW_METRICS`, SI units), computed from the env's
per-step infos with :mod:`platoon_env.metrics`:

* ``spacing_rms_m``, ``spacing_max_m``: RMS and max |spacing error| over all followers and steps;
* ``jerk_rms_mps3``: RMS over the followers of :func:`~platoon_env.metrics.jerk_stats` of each
  follower's period-mean acceleration (the control rate);
* ``iso2631_wk_rms_mps2``: ISO 2631-1 Wk-weighted RMS of the carbody vertical acceleration at
  100 Hz (cars: each follower; trains: carriage 3 of each follower train), mean over followers;
* ``energy_j``: traction energy of all followers (regenerated energy not deducted);
* ``min_gap_m``: smallest bumper (coupler-face) gap; ``min_ttc_s``: smallest time to collision
  at constant speeds (None: no follower ever closed in);
* ``collision``: a gap fell below the env's ``min_gap_m`` (the episode ended there);
* ``max_overspeed_mps``: largest excess of a follower's speed over the legal limit (0 if never).

With joins and leaves (suites ``*-join-leave``), a follower is scored only while it is a member
of the platoon: its samples outside (before it joins, after it leaves: it drives in the adjacent
lane) enter no metric; jerk, ride comfort and energy are computed over each follower's member
interval (one per follower: it joins at most once, before it leaves, and leaves at most once).

Aggregates per suite and policy (and per scenario and policy): interquartile mean (IQM) with
95 % stratified-bootstrap intervals over the episodes (and training seeds: policies given the
same label) and scenarios, from ``rliable`` (Agarwal et al., NeurIPS 2021); the collision rate
as a mean with its interval; ``min_gap_m``, ``min_ttc_s`` and ``max_overspeed_mps`` also as the
worst case over episodes.
"""

from __future__ import annotations

import csv
import json
import math
import time
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validation import ParameterError
from .suites import Scenario

ROW_METRICS = (
    "spacing_rms_m",
    "spacing_max_m",
    "jerk_rms_mps3",
    "iso2631_wk_rms_mps2",
    "energy_j",
    "min_gap_m",
    "min_ttc_s",
    "collision",
    "max_overspeed_mps",
)
#: aggregated as IQM with an interval
IQM_METRICS = (
    "spacing_rms_m",
    "spacing_max_m",
    "jerk_rms_mps3",
    "iso2631_wk_rms_mps2",
    "energy_j",
    "max_overspeed_mps",
)
#: the ride-comfort records' sampling interval [s] (the paper's 100 Hz)
COMFORT_RECORD_INTERVAL_S = 0.01


@dataclass(frozen=True)
class PolicyEntry:
    """A policy to evaluate: ``spec`` (see :func:`agents.resolve.make_policy`) under ``label``
    (entries with the same label are one policy's training seeds, aggregated together)."""

    label: str
    spec: str
    instance: int = 0


def parse_policy_args(values: Sequence[str]) -> list[PolicyEntry]:
    """``LABEL=SPEC`` or ``SPEC`` (the label is then the spec) -> entries, instances numbered per label."""
    out, count = [], {}
    for v in values:
        label, spec = v.split("=", 1) if "=" in v and not v.startswith("pretrained:") else (v, v)
        if not label or not spec:
            raise ParameterError(f"--policy {v!r}: expected SPEC or LABEL=SPEC")
        out.append(PolicyEntry(label, spec, count.get(label, 0)))
        count[label] = count.get(label, 0) + 1
    return out


def _episode_metrics(
    steps: list[dict], az: list[np.ndarray], fs_az: float, limits: list[np.ndarray], dt: float
) -> dict:
    from ..metrics import (
        iso2631_weighted_rms,
        jerk_stats,
        min_gap_m,
        time_to_collision_s,
        traction_and_regenerated_energy,
    )

    def col(key):  # (N, T)
        return np.array([s[key] for s in steps]).T

    if "member" in steps[0]:
        member = col("member").astype(bool)
        if not member.all():
            return _member_metrics(col, member, az, fs_az, limits, dt)
    err, gap, rel, speed = col("spacing_error_m"), col("gap_m"), col("relative_speed_mps"), col("speed_mps")
    accel, power = col("accel_mps2"), col("traction_power_w")
    jerk = np.atleast_1d(jerk_stats(accel, 1.0 / dt)["rms_mps3"]) if err.shape[1] >= 2 else np.zeros(1)
    wk = np.atleast_1d(iso2631_weighted_rms(np.concatenate(az, axis=1), fs_az, "Wk"))
    # traction power is force x speed: integrated as a "force" at unit speed
    energy = (
        np.atleast_1d(traction_and_regenerated_energy(power, np.ones_like(power), 1.0 / dt)["traction_j"])
        if err.shape[1] >= 2
        else power.sum(axis=1) * dt
    )
    _, ttc = time_to_collision_s(gap, -rel)
    ttc_min = float(np.min(ttc))
    over = float(np.max(speed - np.array(limits).T))
    return {
        "spacing_rms_m": float(np.sqrt(np.mean(err**2))),
        "spacing_max_m": float(np.max(np.abs(err))),
        "jerk_rms_mps3": float(np.sqrt(np.mean(jerk**2))),
        "iso2631_wk_rms_mps2": float(np.mean(wk)),
        "energy_j": float(np.sum(energy)),
        "min_gap_m": float(np.min(min_gap_m(gap))),
        "min_ttc_s": ttc_min if math.isfinite(ttc_min) else None,
        "collision": bool(any(any(s["collision"]) for s in steps)),
        "max_overspeed_mps": max(over, 0.0),
    }


def _member_metrics(col, member: np.ndarray, az: list[np.ndarray], fs_az: float, limits, dt: float) -> dict:
    """:func:`_episode_metrics` over the member samples only (``member`` (N, T) bool)."""
    from ..metrics import iso2631_weighted_rms, jerk_stats, time_to_collision_s, traction_and_regenerated_energy

    err, gap, rel, speed = col("spacing_error_m"), col("gap_m"), col("relative_speed_mps"), col("speed_mps")
    accel, power = col("accel_mps2"), col("traction_power_w")
    az_all = np.concatenate(az, axis=1)  # (N, T k)
    per_step = az_all.shape[1] // member.shape[1]
    jerk, wk, energy, ttc = [], [], [], [np.inf]
    for i in range(member.shape[0]):
        k = np.flatnonzero(member[i])
        if k.size == 0:
            continue
        sl = slice(k[0], k[-1] + 1)  # one member interval per follower
        if k.size >= 2:
            jerk.append(float(jerk_stats(accel[i, sl], 1.0 / dt)["rms_mps3"]))
            energy.append(float(traction_and_regenerated_energy(power[i, sl], np.ones(k.size), 1.0 / dt)["traction_j"]))
        else:
            energy.append(float(power[i, sl].sum() * dt))
        wk.append(float(iso2631_weighted_rms(az_all[i, k[0] * per_step : (k[-1] + 1) * per_step], fs_az, "Wk")))
        ttc.append(float(time_to_collision_s(gap[i, sl], -rel[i, sl])[1]))
    over = float(np.max(np.where(member, speed - np.array(limits).T, -np.inf)))
    ttc_min = min(ttc)
    return {
        "spacing_rms_m": float(np.sqrt(np.mean(err[member] ** 2))),
        "spacing_max_m": float(np.max(np.abs(err[member]))),
        "jerk_rms_mps3": float(np.sqrt(np.mean(np.square(jerk)))) if jerk else 0.0,
        "iso2631_wk_rms_mps2": float(np.mean(wk)),
        "energy_j": float(np.sum(energy)),
        "min_gap_m": float(np.min(gap[member])),
        "min_ttc_s": ttc_min if math.isfinite(ttc_min) else None,
        "collision": bool(np.any(col("collision").astype(bool) & member)),
        "max_overspeed_mps": max(over, 0.0),
    }


def rollout(env, policy, seed: int) -> dict:
    """One episode of ``policy`` on the parallel env ``env`` from ``env.reset(seed=seed)``: the
    metrics of :data:`ROW_METRICS` plus ``steps``, ``sim_time_s`` and ``numerical_failure``."""
    core = env.core
    obs, _ = env.reset(seed=int(seed))
    policy.reset(int(seed))
    agents = list(env.possible_agents)
    steps, az, limits = [], [], []
    fs_az, failed = 0.0, False
    keys = (
        "spacing_error_m",
        "gap_m",
        "relative_speed_mps",
        "speed_mps",
        "accel_mps2",
        "traction_power_w",
        "collision",
    )
    while env.agents:
        obs, _, _, _, infos = env.step(policy.act(obs))
        if core.membership_changes:  # joins and leaves: every follower's values from the core, with the member mask
            rows = core.agent_infos(0)
            step = {k: [r[k] for r in rows] for k in keys}
            step["member"] = [r["member"] for r in rows]
            steps.append(step)
        else:
            steps.append({k: [infos[a][k] for a in agents] for k in keys})
        fs_az, chunk = core.vertical_accel_last_step(0)
        az.append(chunk)
        limits.append(core.follower_speed_limits(0))
        failed = failed or bool(core.plant.status[0] != 0)
    row = _episode_metrics(steps, az, fs_az, limits, env.config.control_period_s)
    row.update(steps=len(steps), sim_time_s=len(steps) * env.config.control_period_s, numerical_failure=failed)
    return row


def evaluate(
    scenarios: Iterable[Scenario],
    policies: Sequence[PolicyEntry],
    episodes: int,
    *,
    episode_length_s: float | None = None,
    dt_s: float | str | None = None,
    progress: bool = False,
):
    """Run every policy on every scenario for ``episodes`` episodes (the scenario's first seeds);
    ``episode_length_s`` / ``dt_s`` (None: the scenario's) shorten the episodes / set the
    dynamics step of every env.

    Returns ``(rows, skipped)``: one dict per scenario x policy x episode, and the
    (scenario, policy) pairs that could not run, with the reason (e.g. PATH CACC without a leader
    link, a suite that needs an env field this version lacks).
    """
    from agents.resolve import make_policy

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ParameterError(f"episodes = {episodes!r} must be an integer >= 1")
    scenarios = list(scenarios)
    for sc in scenarios:
        if episodes > len(sc.seeds):
            raise ParameterError(f"episodes = {episodes} is more than the {len(sc.seeds)} seeds of {sc.name}")
    rows, skipped = [], []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(scenarios) * len(policies) * episodes, unit="episode", desc="evaluating")

    def skip_scenario(sc, reason: str) -> None:
        """Every policy of ``sc`` listed as not run, with ``reason``."""
        skipped.extend(
            {"scenario": sc.name, "policy": p.label, "policy_spec": p.spec, "reason": reason} for p in policies
        )
        if bar:
            bar.update(len(policies) * episodes)

    for sc in scenarios:
        missing = sc.missing_fields()
        if missing:
            skip_scenario(sc, f"needs env config field(s) {', '.join(missing)}, not in this version")
            continue
        overrides = {"record_interval_s": COMFORT_RECORD_INTERVAL_S}
        if episode_length_s is not None:
            overrides["episode_length_s"] = float(episode_length_s)
        if dt_s is not None:  # a name ("training") is resolved by each scenario's config, for its masses
            overrides["dt_s"] = dt_s if isinstance(dt_s, str) else float(dt_s)
        try:
            env = sc.make_env(**overrides)
        except ParameterError as e:  # e.g. a leader event after the shortened episode's end
            skip_scenario(sc, f"the scenario's env with {overrides}: {e}")
            continue
        for p in policies:
            try:
                policy = make_policy(p.spec, env)
                # a trained policy may need env settings of its own (e.g. its action mode): it
                # lists them in ``env_overrides``; the scenario's conditions stay as they are
                need = dict(getattr(policy, "env_overrides", None) or {})
                penv = env
                if any(getattr(env.config, k, object()) != v for k, v in need.items()):
                    penv = sc.make_env(**overrides, **need)
                    policy = make_policy(p.spec, penv)
            except ParameterError as e:  # a baseline that cannot run on this configuration
                skipped.append({"scenario": sc.name, "policy": p.label, "policy_spec": p.spec, "reason": str(e)})
                if bar:
                    bar.update(episodes)
                continue
            for seed in sc.seeds[:episodes]:
                t = time.perf_counter()
                row = rollout(penv, policy, seed)
                rows.append(
                    {
                        "suite": sc.suite,
                        "suite_version": sc.suite_version,
                        "split": sc.split,
                        "scenario": sc.name,
                        "condition": sc.condition,
                        "route": sc.route or "builtin",
                        "policy": p.label,
                        "policy_spec": p.spec,
                        "policy_instance": p.instance,
                        "seed": int(seed),
                        **row,
                        "wall_s": time.perf_counter() - t,
                    }
                )
                if bar:
                    bar.update(1)
    if bar:
        bar.close()
    return rows, skipped


# --------------------------------------------------------------------------------------------
# aggregation
# --------------------------------------------------------------------------------------------


def _score_matrix(rows: list[dict], metric: str) -> np.ndarray | None:
    """(runs, scenarios) matrix of one policy's rows: runs = instance x seed; None if ragged."""
    by_sc: dict[str, list] = {}
    for r in sorted(rows, key=lambda r: (r["scenario"], r["policy_instance"], r["seed"])):
        v = r[metric]
        by_sc.setdefault(r["scenario"], []).append(float(v))
    cols = list(by_sc.values())
    if not cols or len({len(c) for c in cols}) != 1:
        return None
    return np.array(cols).T


def _iqm_rows(a: np.ndarray) -> np.ndarray:
    """Interquartile mean of each row: rliable's ``aggregate_iqm`` (scipy's 25 % ``trim_mean``
    over all entries: sort, drop ``int(0.25 n)`` at each end, average), over the rows at once; the
    bootstrap calls it once per resample, where scipy's per-call overhead (about 2 ms) would
    dominate. ``tests/scenarios`` checks it against ``rliable.metrics.aggregate_iqm``."""
    a = np.sort(a, axis=1)
    cut = int(0.25 * a.shape[1])
    return a[:, cut : a.shape[1] - cut].mean(axis=1)


def aggregate(rows: list[dict], *, by: str = "suite", reps: int = 2000, seed: int = 0) -> list[dict]:
    """Aggregates per ``by`` ("suite" or "scenario") and policy (see the module docstring).

    One stratified bootstrap per group covers every metric: the (runs, scenarios) matrices of
    the metrics sit side by side as the bootstrap's tasks, so that each metric's scenarios are
    resampled within themselves exactly as in a bootstrap of that metric alone (rliable's
    ``StratifiedBootstrap`` draws every task's runs independently), at one pass instead of one
    per metric."""
    from rliable import library as rly
    from rliable import metrics as rlm

    names = list(IQM_METRICS) + ["collision"]
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault((r[by], r["policy"]), []).append(r)
    out = []
    for (key, label), rs in groups.items():
        agg = {
            by: key,
            "policy": label,
            "episodes": len(rs),
            "scenarios": len({r["scenario"] for r in rs}),
            "instances": len({r["policy_instance"] for r in rs}),
        }
        blocks = [_score_matrix(rs, m) for m in names]
        if any(b is None for b in blocks):  # ragged: not every scenario has the same runs
            for m in names:
                agg[f"{m}_{'rate' if m == 'collision' else 'iqm'}"] = None
        else:
            width = blocks[0].shape[1]
            joined = np.concatenate(blocks, axis=1)

            def stats(x, width=width):
                parts = [x[:, k * width : (k + 1) * width] for k in range(len(names))]
                iqm = _iqm_rows(np.stack([p.ravel() for p in parts[:-1]]))
                return np.append(iqm, rlm.aggregate_mean(parts[-1]))

            with warnings.catch_warnings():  # arch (under rliable) deprecates the RandomState argument
                warnings.simplefilter("ignore", FutureWarning)
                point, ci = rly.get_interval_estimates(
                    {label: joined}, stats, reps=reps, random_state=np.random.RandomState(seed)
                )
            for k, m in enumerate(names):
                agg[f"{m}_{'rate' if m == 'collision' else 'iqm'}"] = float(point[label][k])
                agg[f"{m}_ci95"] = [float(ci[label][0, k]), float(ci[label][1, k])]
        agg["min_gap_m_worst"] = float(min(r["min_gap_m"] for r in rs))
        ttc = [r["min_ttc_s"] for r in rs if r["min_ttc_s"] is not None]
        agg["min_ttc_s_worst"] = float(min(ttc)) if ttc else None
        agg["max_overspeed_mps_worst"] = float(max(r["max_overspeed_mps"] for r in rs))
        agg["numerical_failures"] = int(sum(r["numerical_failure"] for r in rs))
        out.append(agg)
    return out


# --------------------------------------------------------------------------------------------
# outputs
# --------------------------------------------------------------------------------------------


def _fmt_ci(a: dict, metric: str, kind: str, digits: int) -> str:
    v = a.get(f"{metric}_{kind}")
    if v is None:
        return "n/a"
    lo, hi = a[f"{metric}_ci95"]
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_table(aggregates: list[dict], by: str = "suite") -> str:
    """The aggregates as a Markdown table (IQM [95 % CI]; collision rate; worst gap and TTC)."""
    head = (
        f"| {by} | policy | episodes | spacing RMS [m] | spacing max [m] | jerk RMS [m/s^3] | "
        "ISO 2631 Wk RMS [m/s^2] | energy [kJ] | collision rate | min gap [m] | min TTC [s] | "
        "max overspeed [m/s] |"
    )
    lines = [head, "|" + "---|" * 2 + "---:|" * 10]
    # overspeed: IQM [CI] of the episodes' maxima, then the worst episode
    for a in sorted(aggregates, key=lambda a: (a[by], a["policy"])):
        e = dict(a)
        for k in ("energy_j_iqm", "energy_j_ci95"):
            if e.get(k) is not None:
                e[k] = [x / 1e3 for x in e[k]] if isinstance(e[k], list) else e[k] / 1e3
        ttc = "none" if a["min_ttc_s_worst"] is None else f"{a['min_ttc_s_worst']:.1f}"
        lines.append(
            f"| {a[by]} | {a['policy']} | {a['episodes']} | {_fmt_ci(e, 'spacing_rms_m', 'iqm', 3)} | "
            f"{_fmt_ci(e, 'spacing_max_m', 'iqm', 3)} | {_fmt_ci(e, 'jerk_rms_mps3', 'iqm', 3)} | "
            f"{_fmt_ci(e, 'iso2631_wk_rms_mps2', 'iqm', 3)} | {_fmt_ci(e, 'energy_j', 'iqm', 0)} | "
            f"{_fmt_ci(e, 'collision', 'rate', 2)} | {a['min_gap_m_worst']:.2f} | {ttc} | "
            f"{_fmt_ci(e, 'max_overspeed_mps', 'iqm', 2)}, worst {a['max_overspeed_mps_worst']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def _plots(out: Path, aggregates: list[dict]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    suites = sorted({a["suite"] for a in aggregates})
    panels = (
        ("spacing_rms_m", "spacing RMS [m]"),
        ("jerk_rms_mps3", "jerk RMS [m/s^3]"),
        ("iso2631_wk_rms_mps2", "Wk RMS [m/s^2]"),
    )
    for suite in suites:
        rs = sorted((a for a in aggregates if a["suite"] == suite), key=lambda a: a["policy"])
        fig, axes = plt.subplots(1, len(panels), figsize=(4.0 * len(panels), 3.2), constrained_layout=True)
        for ax, (metric, label) in zip(axes, panels, strict=True):
            names = [a["policy"] for a in rs if a.get(f"{metric}_iqm") is not None]
            vals = np.array([a[f"{metric}_iqm"] for a in rs if a.get(f"{metric}_iqm") is not None])
            ci = np.array([a[f"{metric}_ci95"] for a in rs if a.get(f"{metric}_iqm") is not None]).reshape(-1, 2)
            y = np.arange(len(names))
            ax.barh(y, vals, xerr=np.abs(ci.T - vals), color="tab:blue", alpha=0.7, capsize=3)
            ax.set_yticks(y, names)
            ax.set_xlabel(f"{label}, IQM, 95 % CI")
            if metric == "spacing_rms_m" and len(vals) and vals.max() > 0 and vals.max() / max(vals.min(), 1e-9) > 50:
                ax.set_xscale("log")
        fig.suptitle(suite)
        f = out / f"fig_{suite}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files


def write_outputs(
    out_dir, rows: list[dict], skipped: list[dict], meta: dict, *, reps: int = 2000, figures: bool = True
) -> dict:
    """``results.json`` (the rows), ``results.csv``, ``aggregates.json``, ``results.md`` and
    ``fig_<suite>.png`` into ``out_dir``; returns the paths and the aggregates."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    cols = list(rows[0]) if rows else ["suite", "scenario", "policy", "seed", *ROW_METRICS]
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in cols})
    by_suite = aggregate(rows, by="suite", reps=reps) if rows else []
    by_scenario = aggregate(rows, by="scenario", reps=reps) if rows else []
    (out / "aggregates.json").write_text(
        json.dumps({"meta": meta, "by_suite": by_suite, "by_scenario": by_scenario, "skipped": skipped}, indent=1)
    )
    md = [
        f"# platoon evaluate: {meta.get('suites')} ({meta.get('split')})",
        "",
        f"{meta.get('episodes')} episode(s) per scenario and policy, seeds from the split's list; "
        "IQM with 95 % stratified-bootstrap intervals (rliable); collision rate: mean; min gap / TTC: worst case.",
        "",
        "## Per suite",
        "",
        markdown_table(by_suite, "suite"),
        "## Per scenario",
        "",
        markdown_table(by_scenario, "scenario"),
    ]
    if skipped:
        md += ["## Not run", ""] + [f"- {s['scenario']} / {s['policy']}: {s['reason']}" for s in skipped] + [""]
    (out / "results.md").write_text("\n".join(md))
    figs = _plots(out, by_suite) if figures and by_suite else []
    return {
        "results_json": out / "results.json",
        "results_csv": out / "results.csv",
        "aggregates": by_suite,
        "markdown": out / "results.md",
        "figures": figs,
    }


__all__ = [
    "COMFORT_RECORD_INTERVAL_S",
    "IQM_METRICS",
    "ROW_METRICS",
    "PolicyEntry",
    "aggregate",
    "evaluate",
    "markdown_table",
    "parse_policy_args",
    "rollout",
    "write_outputs",
]
