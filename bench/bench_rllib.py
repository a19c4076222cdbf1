"""Where the time of an RLlib PPO iteration on the platoon env goes, and the throughput with 0, 1
and 2 env runners (needs the rllib extra).

One run prints one table: agent steps per second (a follower acting for one control step is
one agent step) of

* the env alone (:class:`~platoon_env.training.rllib_env.PlatoonMultiAgentEnv`, zero actions):
  the ceiling of one process;
* PPO iterations (``platoon_env.training.rllib_backend``, one shared module) with
  ``num_env_runners`` = 0 (the driver samples; once with torch's default intra-op threads in the
  driver, once with one thread as ``platoon train`` sets), 1 and 2 (remote EnvRunner actors), each
  iteration sampling ``--steps`` control steps of each of ``--platoons`` platoons per runner;
  with RLlib's own timers for sampling and the learner update. The first iteration of each
  setting (actor start, numba cache load) is dropped; medians over the others.

    .venv-extras/bin/python bench/bench_rllib.py [--iterations 4] [--steps 100] [--platoons 2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def env_alone(env_cfg, steps: int, repeats: int = 3) -> float:
    from platoon_env.training.rllib_env import PlatoonMultiAgentEnv

    env = PlatoonMultiAgentEnv({"family": "car", "config": env_cfg})
    env.reset(seed=0)
    zero = {a: np.zeros(1, np.float32) for a in env.possible_agents}
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(zero)
            if term["__all__"] or trunc["__all__"]:
                env.reset()
        rates.append(steps * len(env.possible_agents) / (time.perf_counter() - t))
    return statistics.median(rates)


def ppo_run(cfg: dict, iterations: int, torch_threads: int | None) -> dict:
    import torch

    from platoon_env.training import rllib_backend as rb

    default_threads = torch.get_num_threads()
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    algo = rb.build_algorithm(cfg)
    n = cfg["env"].get("n_followers", 5)
    rates, sample_s, learn_s, iter_s = [], [], [], []
    try:
        for k in range(iterations + 1):
            t = time.perf_counter()
            res = algo.train()
            wall = time.perf_counter() - t
            if k == 0:
                continue  # actor start-up, first compile/cache load
            env_steps = res["env_runners"]["num_env_steps_sampled"]
            rates.append(env_steps * n / wall)
            iter_s.append(wall)
            timers = res.get("timers", {})
            sample_s.append(float(timers.get("env_runner_sampling_timer", float("nan"))))
            learn_s.append(float(timers.get("learner_update_timer", float("nan"))))
    finally:
        algo.stop()
        torch.set_num_threads(default_threads)
    return {
        "agent_steps_per_s": statistics.median(rates),
        "iteration_s": statistics.median(iter_s),
        "sampling_s": statistics.median(sample_s),
        "learner_s": statistics.median(learn_s),
        "rates": rates,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=4, help="timed iterations per setting (after one warm-up)")
    ap.add_argument("--steps", type=int, default=100, help="control steps per platoon and iteration (n_steps)")
    ap.add_argument("--platoons", type=int, default=2, help="platoons per env runner (n_platoons)")
    ap.add_argument("--runners", type=int, nargs="+", default=[0, 1, 2], help="num_env_runners settings")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args = ap.parse_args()

    import ray

    from platoon_env.training import config as tc
    from platoon_env.training import rllib_backend as rb

    base = {
        "family": "car",
        "algorithm": "PPO",
        "backend": "rllib",
        "seed": 0,
        "n_platoons": args.platoons,
        "out": "runs/bench_rllib",
        "progress_bar": False,
        "env": {"episode_length_s": 10.0, "action_mode": "residual"},
        "algo": {"n_steps": args.steps, "batch_size": 100, "n_epochs": 5},
        "normalize": {"obs": False, "reward": False},
        "eval": {"every_steps": 0},
    }
    cfg0 = tc.resolve(base)
    t = time.perf_counter()
    rb.init_ray("", quiet=True)
    ray_init_s = time.perf_counter() - t
    alone = env_alone(tc.env_config(cfg0), 300)
    rows = [("env alone (1 process, zero actions)", alone, None, None, None)]
    figures = {"ray_init_s": ray_init_s, "env_alone_agent_steps_per_s": alone, "runs": {}}
    import torch

    # the driver's torch at its default intra-op threads (what the issue measured) against one
    # thread (what `platoon train` sets, torch_threads = 1); Ray sets its actors' OMP_NUM_THREADS to their CPUs (1)
    settings = [(0, None)] + [(r, 1) for r in args.runners]
    for r, threads in settings:
        cfg = tc.resolve({**base, "rllib": {"num_env_runners": r}})
        res = ppo_run(cfg, args.iterations, threads)
        figures["runs"][f"{r}_threads_{threads or 'default'}"] = res
        label = (
            f"PPO, num_env_runners = {r}, driver torch threads = "
            f"{threads if threads else f'default ({torch.get_num_threads()})'}"
        )
        rows.append((label, res["agent_steps_per_s"], res["iteration_s"], res["sampling_s"], res["learner_s"]))
    ray.shutdown()
    n = cfg0["env"].get("n_followers", 5) if "n_followers" in cfg0["env"] else tc.env_config(cfg0).n_followers
    print(
        f"car platoon, {n} followers, 10 s episodes, {args.platoons} platoons per runner, "
        f"{args.steps} steps per platoon and iteration; ray.init {ray_init_s:.1f} s; medians of "
        f"{args.iterations} iterations"
    )
    print("| setting | agent steps/s | ratio to env alone | iteration [s] | sampling [s] | learner update [s] |")
    print("|---|---|---|---|---|---|")

    def f(v):
        return "" if v is None else f"{v:.2f}"

    for name, rate, it, sa, le in rows:
        print(f"| {name} | {rate:.0f} | {rate / alone:.2f} | {f(it)} | {f(sa)} | {f(le)} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(figures, fh, indent=1)


if __name__ == "__main__":
    main()
