"""Where an env step's time goes: the platoon envs against their kernel-only bound and against
Gymnasium's MuJoCo ``Ant-v5``, in one run (issue 11's targets).

Rows (medians of ``--repeats`` timed runs of ``--steps`` steps after a warm-up):

* car parallel env, B = 1 (PettingZoo, 5 followers, random actions) at the paper's 0.1 ms step
  and, when the env accepts it, at the validated training step (``dt_s="training"``);
* the same platoon's dynamics alone (one ``advance`` of the kernel per control period, zero
  inputs): the kernel-only bound of the env step;
* car vector env, B = 64 (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``),
  against its kernel-only bound;
* train parallel env, B = 1 (2 followers x 6 carriages), against its kernel-only bound, at the
  paper's step and at the validated training step;
* ``gymnasium.make_vec("platoon_env/CarPlatoon-v0", num_envs=2)`` with ``"async"`` (two worker
  processes) against ``"sync"``;
* the car vector env at B = 2 and B = 64 with ``n_processes=2`` (the calling process steps half
  the platoons, one worker process the other half, through shared memory) against
  ``n_processes=1``, timed in turn round by round: the ratio is the median of the per-round
  ratios (issue 11's "async vector env on 2 processes", target >= 1.7x);
* the car kernel alone in two processes at the same time against one (the machine's own scaling
  over its two cores for a kernel-bound step, the ceiling of the async row), and the async /
  sync ratio of a pure-CPU env whose step is as long as the car env's (:class:`BusyEnv`): what
  Gymnasium's two vector envs give any env of that step length here at that moment; and the
  time of a vector step of two envs that do nothing, sync and async (the async path's own cost);
* ``Ant-v5`` (random actions) when MuJoCo is installed (``pip install "gymnasium[mujoco]"``),
  timed in turn with the two car B = 1 rows, round by round: each ratio to Ant-v5 is the median
  of the per-round ratios, printed with their range.

Ratios are printed from this one run: the machine is shared, so absolute rates vary between
runs, their ratios much less.

    .venv/bin/python bench/bench_env_step.py [--steps 200] [--repeats 5] [--quick]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

# the timing helper of the env throughput script beside this one (bench/ is on the path when a
# script of it runs)
from bench_envs import _median_rate


def parallel_env_runner(module, steps: int, **kwargs):
    """(run, env): ``run()`` steps a PettingZoo parallel env at B = 1 ``steps`` times with random
    actions (resetting at episode ends) and returns ``steps``; warmed up."""
    env = module.parallel_env(**kwargs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = [{a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.possible_agents} for _ in range(64)]

    def run():
        for k in range(steps):
            if not env.agents:
                env.reset()
            env.step(actions[k % 64])
        return steps

    run()
    return run, env


def parallel_env_rate(module, steps: int, repeats: int, **kwargs) -> tuple[float, float]:
    """(env steps/s, kernel-only steps/s) of a PettingZoo parallel env at B = 1."""
    run, env = parallel_env_runner(module, steps, **kwargs)
    rate = _median_rate(run, repeats)
    return rate, kernel_rate(env.unwrapped.core, steps, repeats)


def interleaved_rates(runs: dict, repeats: int) -> dict:
    """Rates of several ``run()`` closures timed in turn, round after round: ``{name: [rate per
    round]}``. A ratio of two of them taken round by round compares them at the same moment of
    a shared machine whose speed drifts over a run."""
    rates = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            t = time.perf_counter()
            n = run()
            rates[name].append(n / (time.perf_counter() - t))
    return rates


def kernel_rate(core, steps: int, repeats: int) -> float:
    """Control periods per second of the core's dynamics alone (zero inputs, all platoons)."""
    sim = core.plant.sim
    zeros = np.zeros(sim.state.shape[1:])

    def run():
        for _ in range(steps):
            sim.advance(zeros, zeros, core.dt)
        return steps

    run()
    return _median_rate(run, repeats)


def vector_env_rate(
    env_id: str, num_envs: int, steps: int, repeats: int, mode: str = "vector_entry_point", with_kernel: bool = True
) -> tuple[float, float | None]:
    """(platoon steps/s, kernel-only platoon steps/s) of a Gymnasium vector env."""
    import gymnasium as gym

    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode)
    env.reset(seed=0)
    env.action_space.seed(0)
    acts = [env.action_space.sample() for _ in range(16)]

    def run():
        for k in range(steps):
            env.step(acts[k % 16])
        return steps * num_envs

    run()
    rate = _median_rate(run, repeats)
    bound = kernel_rate(env.unwrapped.core, steps, repeats) * num_envs if with_kernel else None
    env.close()
    return rate, bound


def _busy_cpu_s() -> float:
    """CPU seconds the whole machine spent outside idle and I/O wait since boot (Linux)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    return (sum(fields) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")


def _process_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of process ``pid`` so far (Linux)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def multiprocess_vector_rates(num_envs: int, steps: int, repeats: int) -> tuple[dict, float]:
    """Platoon steps/s of the car vector env with ``n_processes`` 1 and 2, timed in turn round by
    round: ``{n_processes: [rate per round]}``, and the cores that other processes of the machine
    kept busy meanwhile (on average: the two processes of ``n_processes=2`` need both cores)."""
    import gymnasium as gym

    envs = {n: gym.make_vec("platoon_env/CarPlatoon-v0", num_envs=num_envs, n_processes=n) for n in (1, 2)}
    pids = [os.getpid()] + [w.process.pid for w in envs[2].unwrapped._pool.workers]
    envs[1].action_space.seed(0)
    acts = [envs[1].action_space.sample() for _ in range(16)]
    runs = {}
    for n, env in envs.items():
        env.reset(seed=0)

        def run(env=env):
            for k in range(steps):
                env.step(acts[k % 16])
            return steps * num_envs

        run()
        runs[n] = run
    try:
        ours, busy, t = sum(_process_cpu_s(p) for p in pids), _busy_cpu_s(), time.perf_counter()
        rates = interleaved_rates(runs, repeats)
        ours, busy = sum(_process_cpu_s(p) for p in pids) - ours, _busy_cpu_s() - busy
        return rates, min(max(busy - ours, 0.0) / (time.perf_counter() - t), float(os.cpu_count()))
    finally:
        for env in envs.values():
            env.close()


def _kernel_rate_in_process(steps: int, repeats: int, start, out) -> None:
    from platoon_env import car_platoon_v0

    env = car_platoon_v0.parallel_env()
    env.reset(seed=0)
    start.wait()  # both processes time the kernel at the same time
    out.put(kernel_rate(env.unwrapped.core, steps, repeats))


def two_process_kernel_scaling(steps: int, repeats: int) -> float:
    """Summed kernel-only rate of two processes running the car kernel at the same time, over
    one process alone: what the machine's two cores give a compiled, kernel-bound step (the
    ceiling of any two-process vector env on it)."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    rates = []
    for n in (1, 2):
        start, out = ctx.Barrier(n), ctx.Queue()
        procs = [ctx.Process(target=_kernel_rate_in_process, args=(steps, repeats, start, out)) for _ in range(n)]
        for p in procs:
            p.start()
        rates.append(sum(out.get() for _ in procs))
        for p in procs:
            p.join()
    return rates[1] / rates[0]


class BusyEnv:
    """A Gymnasium env whose step spins the CPU for ``step_s`` seconds and returns an
    observation and info of the car env's sizes: what Gymnasium's async vector env gives a
    pure-CPU step of that length on this machine, at this moment (the async row's ceiling)."""

    def __new__(cls, step_s: float):
        import gymnasium as gym
        from gymnasium import spaces

        class _Busy(gym.Env):
            observation_space = spaces.Box(-1.0, 1.0, (35,), np.float32)
            action_space = spaces.Box(-1.0, 1.0, (5,), np.float32)

            def reset(self, seed=None, options=None):
                super().reset(seed=seed)
                return np.zeros(35, np.float32), {}

            def step(self, action):
                end = time.perf_counter() + step_s
                while time.perf_counter() < end:
                    pass
                info = {"time_s": 0.0, "spacing_error_m": np.zeros(5), "gap_m": np.zeros(5)}
                return np.zeros(35, np.float32), 0.0, False, False, info

        return _Busy()


def busy_vector_rates(step_s: float, steps: int, repeats: int) -> tuple[float, float]:
    """(sync, async) vector steps/s of two :class:`BusyEnv` (``step_s`` each), the async one on
    two worker processes."""
    import gymnasium as gym

    rates = []
    for cls in (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv):
        env = cls([lambda: BusyEnv(step_s)] * 2)
        env.reset(seed=0)
        act = env.action_space.sample()

        def run(env=env, act=act):
            for _ in range(steps):
                env.step(act)
            return steps

        run()
        rates.append(_median_rate(run, repeats))
        env.close()
    return rates[0], rates[1]


def ant_runner(steps: int):
    """``run()`` stepping ``Ant-v5`` ``steps`` times with random actions (warmed up), or None
    when MuJoCo is unavailable."""
    try:
        import gymnasium as gym
        import mujoco  # noqa: F401

        env = gym.make("Ant-v5")
    except Exception as e:  # noqa: BLE001  (any reason MuJoCo is unavailable)
        print(f"skipping Ant-v5: {e}")
        return None
    env.reset(seed=0)
    env.action_space.seed(0)

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        return steps

    run()
    return run


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="a few steps only (smoke test of the script)")
    args = ap.parse_args(argv)
    steps, repeats = (4, 1) if args.quick else (args.steps, args.repeats)

    import platoon_env  # noqa: F401  registers the ids
    from platoon_env import car_platoon_v0, train_platoon_v0
    from platoon_env._validation import ParameterError

    load_before = os.getloadavg()[0]
    rows = []
    # the car env at both steps and Ant-v5 timed in turn, round by round: their ratios are
    # the medians of the per-round ratios (the machine's speed drifts within a run)
    run_car, env_car = parallel_env_runner(car_platoon_v0, steps)
    runs = {"car": run_car}
    try:
        run_car_t, env_car_t = parallel_env_runner(car_platoon_v0, steps, dt_s="training")
        runs["car_t"] = run_car_t
    except (ParameterError, TypeError, ValueError) as e:
        print(f"no training step row: {e}")
    run_ant = ant_runner(steps * 5)
    if run_ant is not None:
        runs["ant"] = run_ant
    rates = interleaved_rates(runs, repeats)
    car = statistics.median(rates["car"])
    rows.append(("car parallel env B=1, 0.1 ms", car, kernel_rate(env_car.unwrapped.core, steps, repeats)))
    car_t = statistics.median(rates["car_t"]) if "car_t" in rates else None
    if car_t is not None:
        bound_t = kernel_rate(env_car_t.unwrapped.core, steps, repeats)
        rows.append(("car parallel env B=1, training step", car_t, bound_t))
    ant = statistics.median(rates["ant"]) if "ant" in rates else None
    vec, vec_kernel = vector_env_rate("platoon_env/CarPlatoon-v0", 64, max(2, steps // 8), repeats)
    rows.append(("car vector env B=64 (platoon steps/s)", vec, vec_kernel))
    train, train_kernel = parallel_env_rate(train_platoon_v0, max(2, steps // 4), repeats)
    rows.append(("train parallel env B=1", train, train_kernel))
    train_t, train_t_kernel = parallel_env_rate(train_platoon_v0, max(2, steps // 4), repeats, dt_s="training")
    rows.append(("train parallel env B=1, training step", train_t, train_t_kernel))
    sync, _ = vector_env_rate("platoon_env/CarPlatoon-v0", 2, steps, repeats, "sync", with_kernel=False)
    asyn, _ = vector_env_rate("platoon_env/CarPlatoon-v0", 2, steps, repeats, "async", with_kernel=False)
    scaling = two_process_kernel_scaling(steps, repeats)
    # a pure-CPU env as long as one car env step (in the sync row), through the same two paths
    busy_sync, busy_async = busy_vector_rates(1.0 / sync, steps, repeats)
    busy = busy_async / busy_sync
    # the same with no work in the step: what one vector step of each path costs by itself
    idle_sync, idle_async = busy_vector_rates(0.0, steps, repeats)
    # the vector env on 2 processes against 1, at B = 2 and 64, timed in turn
    multi = {b: multiprocess_vector_rates(b, st, repeats) for b, st in ((2, steps), (64, max(2, steps // 8)))}
    rows.append(("CarPlatoon-v0 make_vec sync, 2 envs", sync, None))
    rows.append(("CarPlatoon-v0 make_vec async, 2 processes", asyn, None))
    for b, (r, _) in multi.items():
        for n in (1, 2):
            rows.append((f"car vector env B={b}, n_processes={n} (platoon steps/s)", statistics.median(r[n]), None))
    if ant is not None:
        rows.append(("Gymnasium MuJoCo Ant-v5 (timed in turn with the car rows)", ant, None))

    width = max(len(r[0]) for r in rows)
    print(f"\n{'':<{width}}  {'steps/s':>9}  {'kernel-only':>11}  {'env / kernel':>12}")
    for label, rate, bound in rows:
        b = f"{bound:11.0f}" if bound else f"{'-':>11}"
        r = f"{rate / bound:12.2f}" if bound else f"{'-':>12}"
        print(f"{label:<{width}}  {rate:9.0f}  {b}  {r}")
    print("\nratios from this run:")
    if ant is not None:

        def ratio(name):  # median over rounds of the ratio within each round, and its range
            r = [c / a for c, a in zip(rates[name], rates["ant"], strict=True)]
            return f"{statistics.median(r):.2f} (rounds {min(r):.2f}-{max(r):.2f})"

        print(
            f"  car parallel env B=1 / Ant-v5: {ratio('car')} at 0.1 ms (target >= 1)"
            + (f", {ratio('car_t')} at the training step (target >= 3)" if car_t else "")
        )
    print(f"  car vector env B=64 / its kernel-only bound: {vec / vec_kernel:.2f} (target >= 0.85)")
    print(
        f"  async / sync make_vec on 2 processes: {asyn / sync:.2f} (target >= 1.7); the car kernel alone in two "
        f"processes at once: {scaling:.2f}x one process; a pure-CPU env of the same step length: async / sync "
        f"{busy:.2f} (this machine's ceilings, from this run); a vector step of two envs that do nothing: "
        f"{1e6 / idle_sync:.0f} us sync, {1e6 / idle_async:.0f} us async"
    )

    def multi_ratio(b):  # median over rounds of n_processes=2 / n_processes=1 within each round
        rates, others = multi[b]
        r = [two / one for one, two in zip(rates[1], rates[2], strict=True)]
        return f"{statistics.median(r):.2f} at B={b} (rounds {min(r):.2f}-{max(r):.2f}; other jobs: {others:.2f} cores)"

    print(
        f"  async vector env on 2 processes: {multi_ratio(2)}, {multi_ratio(64)} (target >= 1.7); "
        f"B=2 on 2 processes / make_vec sync of 2 single envs: {statistics.median(multi[2][0][2]) / sync:.2f}"
    )
    print(
        f"  train parallel env B=1: {train:.0f} env steps/s at 0.1 ms (its kernel alone: {train_kernel:.0f}), "
        f"{train_t:.0f} at the training step (issue 11 measured 462 before the rework; target >= 2x that)"
    )
    print(
        f"medians of {repeats} runs of {steps} steps; one env step = 0.1 s of simulated time; load average "
        f"{load_before:.2f} before the run, {os.getloadavg()[0]:.2f} after"
    )


if __name__ == "__main__":
    main()
