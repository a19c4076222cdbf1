"""Wall time of the simulation driver with the MPI backend against one process.

    .venv-mpi/bin/python bench/bench_mpi.py [--duration 30] [--repeats 3] [--ranks 1 2 4]

Needs the ``[mpi]`` extra (mpi4py and the MPICH wheel, whose ``mpiexec`` sits next to the
interpreter). Cases: the paper's train case (3 trains x 6 carriages = 18 carriages), a 64-car
platoon and 10 trains (60 carriages), each run by the driver (``simulate_*``, controllers on
rank 0, no files) for ``--duration`` simulated seconds at the 10 ms control period.

For every case and K it launches one job (``mpiexec -n K``; K = 1 without mpiexec, the proxy
alone) and, as the baseline, the plain single-process driver, each in its own process, and
runs the driver ``--repeats`` times in it (the first compiles or loads the kernels, the
proxies are built outside the timed loop). It prints medians: wall time per control step and
the speed-up against the baseline; the master's own integration, its wait for the workers and
the workers' integration per step; and the exchange alone (one control step's messages, no
integration: ``MPIPlatoonDynamics.measure_exchange``). From those it gives the expected time
per step on K ranks,

    T(K) = T_master + T_dynamics / K + T_exchange(K),   T_exchange(K) = (K - 1) t_message,

with T_master the baseline's step time minus its integration (the controllers, run on rank 0
whatever K), T_dynamics the baseline's integration and t_message the measured exchange with one
worker. K = 4 on this 2-core machine oversubscribes the cores (MPICH allows it): its figures
measure contention, not scaling.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
CASES = {
    "train, 3 x 6 carriages": ("train", {"n_trains": 3}),
    "cars, 64": ("car", {"n_cars": 64}),
    "train, 10 x 6 carriages": ("train", {"n_trains": 10}),
}


def _driver(kind: str):
    from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon

    return simulate_car_platoon if kind == "car" else simulate_train_platoon


def rank_run(case: str, parallel: str | None, duration_s: float, repeats: int) -> None:
    """One job: the driver ``repeats`` times; rank 0 prints one JSON line."""
    kind, kwargs = CASES[case]
    if parallel:
        from platoon_env.parallel import mpi

        if mpi.is_worker():
            mpi.serve()
            return
    run = _driver(kind)
    walls = []
    master_compute, master_wait, worker_compute = [], [], []
    for _ in range(repeats):
        summary = run(None, duration_s=duration_s, progress=False, parallel=parallel, **kwargs)
        n = int(round(summary["sim_time_s"] / 0.01))
        walls.append(summary["wall_time_s"] / n)
        if parallel:
            t = mpi.active_dynamics().timings
            master_compute.append(t["master_compute_s"] / t["steps"])
            master_wait.append(t["master_wait_s"] / t["steps"])
            worker_compute.append(max(t["worker_compute_s"].values(), default=0.0) / t["steps"])
    out = {"case": case, "parallel": parallel, "step_s": float(np.median(walls)), "steps": n}
    if parallel:
        proxy = mpi.active_dynamics()
        out.update(ranks=proxy.n_ranks, assignment=proxy.assignment,
                   master_compute_s=float(np.median(master_compute)), master_wait_s=float(np.median(master_wait)),
                   worker_compute_s=float(np.median(worker_compute)),
                   exchange_s=proxy.measure_exchange(repeats=300) if proxy.n_ranks > 1 else 0.0)
    else:
        out["dynamics_s"] = _dynamics_only(kind, kwargs, n, repeats)
    print("RESULT " + json.dumps(out), flush=True)


def _dynamics_only(kind: str, kwargs: dict, n_steps: int, repeats: int) -> float:
    """Median time per control step of the integration alone (held inputs, one process)."""
    from platoon_env.dynamics import CarPlatoonDynamics
    from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics

    sim = CarPlatoonDynamics(**kwargs) if kind == "car" else TrainPlatoonDynamics(**kwargs)
    sim.reset(v_mps=15.0)
    shape = (sim.n_platoons, sim.state.shape[2])
    a = np.full(shape, 100.0 if kind == "car" else 5e3)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n_steps):
            sim.advance(a, np.zeros(shape), 0.01)
        samples.append((time.perf_counter() - t0) / n_steps)
    return float(np.median(samples))


def _launch(case: str, k: int | None, args) -> dict:
    bin_dir = Path(sys.executable).parent
    cmd = [sys.executable, str(HERE), "--rank-run", case, "--duration", str(args.duration), "--repeats",
           str(args.repeats)]
    if k is not None:
        cmd += ["--parallel", "mpi"]
        if k > 1:
            cmd = [str(bin_dir / "mpiexec"), "-n", str(k)] + cmd
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds per driver run")
    parser.add_argument("--repeats", type=int, default=3, help="driver runs per job (median)")
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--rank-run", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--parallel", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rank_run:
        rank_run(args.rank_run, args.parallel, args.duration, args.repeats)
        return

    print(f"load average before: {os.getloadavg()[0]:.1f} (cores: {os.cpu_count()})")
    print(f"driver runs of {args.duration:g} s simulated (10 ms control, 0.1 ms step), median of {args.repeats}; "
          f"times per control step\n")
    header = (f"{'case':26s} {'K':>2s} {'wall ms':>8s} {'speed-up':>8s} {'master int. ms':>14s} "
              f"{'master wait ms':>14s} {'worker int. ms':>14s} {'exchange us':>11s}")
    print(header)
    print("-" * len(header))
    models = []
    for case in CASES:
        base = _launch(case, None, args)
        print(f"{case:26s} {'-':>2s} {1e3 * base['step_s']:8.3f} {1.0:8.2f} {1e3 * base['dynamics_s']:14.3f}"
              f" {'':14s} {'':14s} {'':11s}  (one process, no MPI; integration alone)")
        t_msg = None
        for k in args.ranks:
            r = _launch(case, k, args)
            if k == 2:
                t_msg = r["exchange_s"]
            print(f"{case:26s} {k:2d} {1e3 * r['step_s']:8.3f} {base['step_s'] / r['step_s']:8.2f} "
                  f"{1e3 * r['master_compute_s']:14.3f} {1e3 * r['master_wait_s']:14.3f} "
                  f"{1e3 * r['worker_compute_s']:14.3f} {1e6 * r['exchange_s']:11.1f}")
        models.append((case, base["step_s"], base["dynamics_s"], t_msg))
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    print("\nexpected time per step T(K) = T_master + T_dynamics / K + (K - 1) t_message, from the one-process "
          "run and the K = 2 exchange:")
    ks = (2, 8, 32, 128)
    print(f"{'case':26s} {'T_master ms':>11s} {'T_dyn ms':>8s} {'t_msg us':>8s} "
          + " ".join(f"{'S(' + str(k) + ')':>6s}" for k in ks) + f" {'S max':>6s}")
    for case, step, dyn, t_msg in models:
        if t_msg is None:
            continue
        master = max(step - dyn, 0.0)
        s = [step / (master + dyn / k + (k - 1) * t_msg) for k in ks]
        k_best = max(1.0, (dyn / t_msg) ** 0.5)
        s_max = step / (master + dyn / k_best + (k_best - 1) * t_msg)
        print(f"{case:26s} {1e3 * master:11.3f} {1e3 * dyn:8.3f} {1e6 * t_msg:8.1f} "
              + " ".join(f"{x:6.2f}" for x in s) + f" {s_max:6.2f}  (best K ~ {k_best:.0f})")


if __name__ == "__main__":
    main()
