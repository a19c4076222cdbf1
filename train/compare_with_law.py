"""A trained run against the adaptive law on the same seeded episodes, away from the training and
validation seeds (until the scenario suites of ``platoon evaluate`` take over).

    .venv/bin/python train/compare_with_law.py RUN_DIR [--episodes 16] [--seed 2000000]
                                               [--episode-length 60] [--out FILE.json]
    (RUN_DIR may be a checkpoint .zip of the run)

For each of the run's ``eval.envs`` (its config), ``--episodes`` platoons seeded ``--seed ..``
run one episode under the policy and under the law; prints per env the mean spacing RMS [m],
jerk RMS [m/s^3] and their 95 % bootstrap intervals (scipy), max |spacing error|, collisions,
and the policy/law ratios of the means. The JSON (default: next to the model,
``<model>_vs_law.json``) has the per-episode values.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
from pathlib import Path

import numpy as np


def _ci(values) -> list[float]:
    from scipy.stats import bootstrap

    v = np.asarray(values, dtype=float)
    if np.ptp(v) == 0.0:
        return [float(v[0]), float(v[0])]
    r = bootstrap((v,), np.mean, confidence_level=0.95, n_resamples=2000, random_state=0)
    return [float(r.confidence_interval.low), float(r.confidence_interval.high)]


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run directory of platoon train, or one of its checkpoints (.zip)")
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--seed", type=int, default=2_000_000)
    ap.add_argument("--episode-length", type=float, default=60.0, help="[s]")
    ap.add_argument("--out", default=None, help="JSON file (default RUN/compare_with_law.json)")
    args = ap.parse_args(argv)

    from stable_baselines3 import PPO, SAC

    from platoon_env.training import config as tc
    from platoon_env.training.trainer import adaptive_law_metrics, checkpoint_files, rollout_metrics

    files = checkpoint_files(args.run)
    run = files["model"].parent
    if not (run / "config.toml").is_file():  # a checkpoint: the run directory is one up
        run = run.parent
    cfg = tc.load(run / "config.toml")
    model = {"PPO": PPO, "SAC": SAC}[cfg["algorithm"]].load(str(files["model"]), device="cpu")
    vn = None
    if files["vecnormalize"] is not None:
        with open(files["vecnormalize"], "rb") as f:
            vn = pickle.load(f)

    def act(obs):
        o = vn.normalize_obs(obs) if vn is not None else obs
        return model.predict(o, deterministic=True)[0].reshape(len(obs), 1)

    result = {
        "run": str(run),
        "model": str(files["model"]),
        "episodes": args.episodes,
        "seed": args.seed,
        "episode_length_s": args.episode_length,
        "envs": {},
    }
    for e in cfg["eval"]["envs"]:
        env_cfg = dataclasses.replace(tc.env_config(cfg, e), episode_length_s=args.episode_length)
        pol = rollout_metrics(cfg["family"], env_cfg, args.episodes, args.seed, act, cfg["observe_law_action"])
        law = adaptive_law_metrics(cfg["family"], env_cfg, args.episodes, args.seed)
        row = {}
        for who, m in (("policy", pol), ("adaptive_law", law)):
            row[who] = {
                **m,
                "spacing_rms_mean_m": float(np.mean(m["spacing_rms_m"])),
                "spacing_rms_ci95_m": _ci(m["spacing_rms_m"]),
                "jerk_rms_mean_mps3": float(np.mean(m["jerk_rms_mps3"])),
                "jerk_rms_ci95_mps3": _ci(m["jerk_rms_mps3"]),
                "collisions": int(np.sum(m["collision"])),
            }
        row["spacing_ratio"] = row["policy"]["spacing_rms_mean_m"] / row["adaptive_law"]["spacing_rms_mean_m"]
        row["jerk_ratio"] = row["policy"]["jerk_rms_mean_mps3"] / row["adaptive_law"]["jerk_rms_mean_mps3"]
        result["envs"][e["name"]] = row
        p, b = row["policy"], row["adaptive_law"]
        print(
            f"{e['name']}: spacing RMS policy {p['spacing_rms_mean_m']:.3f} m {np.round(p['spacing_rms_ci95_m'], 3)} "
            f"law {b['spacing_rms_mean_m']:.3f} m {np.round(b['spacing_rms_ci95_m'], 3)} "
            f"(ratio {row['spacing_ratio']:.2f}); "
            f"jerk RMS policy {p['jerk_rms_mean_mps3']:.2f} {np.round(p['jerk_rms_ci95_mps3'], 2)} "
            f"law {b['jerk_rms_mean_mps3']:.2f} {np.round(b['jerk_rms_ci95_mps3'], 2)} "
            f"(ratio {row['jerk_ratio']:.2f}); "
            f"max |e| {max(p['spacing_max_m']):.2f} / {max(b['spacing_max_m']):.2f} m; "
            f"collisions {p['collisions']} / {b['collisions']} of {args.episodes}",
            flush=True,
        )
    out = Path(args.out) if args.out else files["model"].with_name(files["model"].stem + "_vs_law.json")
    out.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
