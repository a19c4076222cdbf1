"""Training throughput of ``platoon train`` (agent steps per second) with 1 and 2 processes.

Runs the shipped car PPO recipe (residual mode, 16 platoons x 5 followers) for a fixed number of
agent steps, without evaluations or checkpoints, once per process count and repeat, and prints
the medians and their ratio from this one run. One agent step = one follower, one 0.1 s control
step (1000 multibody substeps of its car), including PPO's updates.

    .venv/bin/python bench/bench_train.py [--steps 81920] [--repeats 3] [--config FILE]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(config: Path, processes: int, steps: int, out: Path) -> float:
    from platoon_env.training import config as tc
    from platoon_env.training.trainer import train

    cfg = tc.load(
        config,
        {
            "n_processes": processes,
            "total_timesteps": steps,
            "out": str(out),
            "progress_bar": False,
            "eval": {"every_steps": 0, "episodes": 1, "envs": [{"name": "default"}]},
            "checkpoint": {"every_steps": 0},
        },
    )
    return train(cfg, quiet=True)["agent_steps_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "train" / "configs" / "car_ppo_residual.toml"))
    ap.add_argument("--steps", type=int, default=81_920, help="agent steps per run")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rates = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for p in (1, 2):  # interleaved, so that a neighbour's burst hits both
                rates[p].append(run(Path(args.config), p, args.steps, Path(tmp) / f"p{p}_{r}"))
                print(f"repeat {r}: {p} process(es): {rates[p][-1]:.0f} agent steps/s", flush=True)
    med = {p: statistics.median(v) for p, v in rates.items()}
    print(f"median agent steps/s: 1 process {med[1]:.0f}, 2 processes {med[2]:.0f}, ratio {med[2] / med[1]:.2f}")


if __name__ == "__main__":
    main()
