"""Environment throughput: env steps/s and agent steps/s of the car and train platoon envs.

Side by side, in the same run: a random-action rollout of highway-env's ``highway-fast-v0`` and of
Gymnasium's MuJoCo ``Ant-v5`` (skipped with a message when highway-env or mujoco is not installed:
``pip install -e ".[bench]"``). Every figure is the median of ``--repeats`` timed runs of
``--steps`` steps after a warm-up (the kernels are compiled, or loaded from numba's cache, first).

Platoon envs at their default control period (0.1 s of simulated time per env step, 1000 dynamics
substeps of 0.1 ms): the PettingZoo parallel env (B = 1) and the batched vector env
(``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) at B = 8 and 64. One env
step advances one platoon by one control period; agent steps = env steps x followers.

    .venv/bin/python bench/bench_envs.py [--steps 200] [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _median_rate(run, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        n = run()
        rates.append(n / (time.perf_counter() - t))
    return statistics.median(rates)


def bench_parallel(module, steps: int, repeats: int):
    env = module.parallel_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run():
        n = 0
        for _ in range(steps):
            if not env.agents:
                env.reset()
            env.step({a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents})
            n += 1
        return n

    run()  # warm-up
    return _median_rate(run, repeats), len(env.possible_agents)


def bench_vector(env_id: str, num_envs: int, steps: int, repeats: int):
    import gymnasium as gym

    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    env.action_space.seed(0)
    n_agents = env.unwrapped.core.N

    def run():
        for _ in range(steps):
            env.step(env.action_space.sample())
        return steps * num_envs

    run()
    rate = _median_rate(run, repeats)
    env.close()
    return rate, n_agents


def bench_gym(env_id: str, steps: int, repeats: int, make_kwargs=None):
    import gymnasium as gym

    env = gym.make(env_id, **(make_kwargs or {}))
    env.reset(seed=0)
    env.action_space.seed(0)

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        return steps

    run()
    rate = _median_rate(run, repeats)
    env.close()
    return rate


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=200, help="env steps per timed run (vector: per sub-env)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="a few steps only (smoke test of the script)")
    args = ap.parse_args(argv)
    steps, repeats = (5, 1) if args.quick else (args.steps, args.repeats)

    import platoon_env  # noqa: F401  registers the ids
    from platoon_env import car_platoon_v0, train_platoon_v0

    rows = []
    sim_dt = 0.1
    for name, module, env_id in (
        ("car platoon (5 followers)", car_platoon_v0, "platoon_env/CarPlatoon-v0"),
        ("train platoon (2 followers x 6 carriages)", train_platoon_v0, "platoon_env/TrainPlatoon-v0"),
    ):
        rate, n = bench_parallel(module, steps, repeats)
        rows.append((f"{name}, parallel env, B=1", rate, rate * n, rate * sim_dt))
        for b in (8, 64):
            vsteps = max(2, steps // (4 if b == 64 else 1) // (3 if "train" in name else 1))
            rate, n = bench_vector(env_id, b, vsteps, repeats)
            rows.append((f"{name}, vector env, B={b}", rate, rate * n, rate * sim_dt))
    try:
        import highway_env  # noqa: F401
    except ImportError as e:
        print(f"skipping highway-fast-v0: highway-env is not importable ({e}); pip install -e '.[bench]'")
    else:
        rate = bench_gym("highway-fast-v0", steps, repeats)
        rows.append(("highway-env highway-fast-v0 (random actions)", rate, rate, None))
    try:
        import mujoco  # noqa: F401
        from gymnasium.envs.mujoco.ant_v5 import AntEnv  # noqa: F401  (needs imageio too)
    except ImportError as e:
        print(f"skipping Ant-v5: Gymnasium's MuJoCo envs are not importable ({e}); pip install -e '.[bench]'")
    else:
        rate = bench_gym("Ant-v5", steps * 5, repeats)
        rows.append(("Gymnasium MuJoCo Ant-v5 (random actions)", rate, rate, None))

    width = max(len(r[0]) for r in rows)
    print(f"\n{'environment':<{width}}  {'env steps/s':>12}  {'agent steps/s':>13}  {'sim s / wall s':>14}")
    for label, env_rate, agent_rate, rtf in rows:
        rtf_s = f"{rtf:14.1f}" if rtf is not None else f"{'-':>14}"
        print(f"{label:<{width}}  {env_rate:12.0f}  {agent_rate:13.0f}  {rtf_s}")
    print(
        "\nplatoon envs: one env step = 0.1 s of simulated time (1000 multibody substeps of 0.1 ms per vehicle); "
        "medians of",
        repeats,
        "runs",
    )


if __name__ == "__main__":
    main()
