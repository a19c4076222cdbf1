"""Wall time of the simulation driver with the MPI backend against one process.

    .venv-mpi/bin/python bench/bench_mpi.py [--duration 30] [--repeats 3] [--ranks 1 2 4] [--cases split]

Needs the ``[mpi]`` extra (mpi4py and the MPICH wheel, whose ``mpiexec`` sits next to the
interpreter). Cases: the paper's train case (3 trains x 6 carriages = 18 carriages), a 64-car
platoon and 10 trains (60 carriages), each run by the driver (``simulate_*``, controllers on
rank 0, no files) for ``--duration`` simulated seconds at the 10 ms control period; and the train
case split across the ranks (``MPIOptions(grouping="carriages")``: 9 + 9 carriages on 2 ranks,
4 + 4 + 5 + 5 on 4, a cut inside a train at every block boundary), exchanging at the cuts every
substep (``g = 1``) and every 5 substeps (``g = 5``), for at most ``--split-duration`` seconds.
``--cases`` keeps the cases whose name contains one of the given words.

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
worker. For a split train, each control step adds ``n_x = ceil(100 / g)`` kernel calls and cut
exchanges in sequence on every rank,

    T_split(K) = T(K) + n_x (t_call + t_cut),

with t_call the cost of one more kernel call from Python (measured in one process: the
integration in calls of g substeps, ``TrainPlatoonDynamics.integrate_substeps`` as the split
train's blocks call it, against one call) and t_cut one exchange at a cut (median of
``MPIPlatoonDynamics.measure_cut_exchange`` at K = 2: the states of g carriages both ways, no
integration). K = 4 on this 2-core machine oversubscribes the cores (MPICH allows it): its
figures measure contention, not scaling.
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
# name: (kind, driver arguments, exchange interval g of a split train or None: whole trains/cars)
CASES = {
    "train, 3 x 6 carriages": ("train", {"n_trains": 3}, None),
    "cars, 64": ("car", {"n_cars": 64}, None),
    "train, 10 x 6 carriages": ("train", {"n_trains": 10}, None),
    "train, 3 x 6, split g = 1": ("train", {"n_trains": 3}, 1),
    "train, 3 x 6, split g = 5": ("train", {"n_trains": 3}, 5),
}


def _driver(kind: str):
    from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon

    return simulate_car_platoon if kind == "car" else simulate_train_platoon


def rank_run(case: str, parallel: str | None, duration_s: float, repeats: int) -> None:
    """One job: the driver ``repeats`` times; rank 0 prints one JSON line."""
    kind, kwargs, every = CASES[case]
    if parallel:
        from platoon_env.parallel import MPIOptions, mpi

        if mpi.is_worker():
            mpi.serve()
            return
        if every is not None:
            parallel = MPIOptions("carriages", every)
    run = _driver(kind)
    walls = []
    master_compute, master_wait, worker_compute, master_exchange = [], [], [], []
    for _ in range(repeats):
        summary = run(None, duration_s=duration_s, progress=False, parallel=parallel, **kwargs)
        n = int(round(summary["sim_time_s"] / 0.01))
        walls.append(summary["wall_time_s"] / n)
        if parallel:
            t = mpi.active_dynamics().timings
            master_compute.append(t["master_compute_s"] / t["steps"])
            master_wait.append(t["master_wait_s"] / t["steps"])
            worker_compute.append(max(t["worker_compute_s"].values(), default=0.0) / t["steps"])
            master_exchange.append(t["master_exchange_s"] / t["steps"])
    out = {"case": case, "parallel": str(parallel), "step_s": float(np.median(walls)), "steps": n}
    if parallel:
        proxy = mpi.active_dynamics()
        out.update(
            ranks=proxy.n_ranks,
            assignment=proxy.assignment,
            master_compute_s=float(np.median(master_compute)),
            master_wait_s=float(np.median(master_wait)),
            worker_compute_s=float(np.median(worker_compute)),
            master_exchange_s=float(np.median(master_exchange)),
            exchanges_per_step=proxy.timings["master_exchanges"] / proxy.timings["steps"],
            exchange_s=proxy.measure_exchange(repeats=300) if proxy.n_ranks > 1 else 0.0,
        )
        cut = proxy.measure_cut_exchange(repeats=300) if proxy.n_ranks > 1 else {}
        out["cut_exchange_s"] = max(cut.values(), default=0.0)
    else:
        out["dynamics_s"] = _dynamics_only(kind, kwargs, n, repeats)
        if every is not None:
            out["dynamics_chunked_s"] = _dynamics_only(kind, kwargs, n, repeats, every)
    print("RESULT " + json.dumps(out), flush=True)


def _dynamics_only(kind: str, kwargs: dict, n_steps: int, repeats: int, every: int | None = None) -> float:
    """Median time per control step of the integration alone (held inputs, one process), in one
    kernel call per control step or (``every``) in calls of ``every`` substeps."""
    from platoon_env.dynamics import CarPlatoonDynamics
    from platoon_env.dynamics.platoon_base import checked_inputs
    from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics

    sim = CarPlatoonDynamics(**kwargs) if kind == "car" else TrainPlatoonDynamics(**kwargs)
    sim.reset(v_mps=15.0)
    shape = (sim.n_platoons, sim.state.shape[2])
    a = np.full(shape, 100.0 if kind == "car" else 5e3)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n_steps):
            if every is None:
                sim.advance(a, np.zeros(shape), 0.01)
            else:  # as a split train's block: inputs checked once, then calls without the checks
                trac, fric = checked_inputs(shape, a, "traction_force_n", np.zeros(shape), "brake_force_n", "N")
                done = 0
                while done < 100:
                    k = min(every, 100 - done)
                    sim.integrate_substeps(trac, fric, k)
                    done += k
        samples.append((time.perf_counter() - t0) / n_steps)
    return float(np.median(samples))


def _launch(case: str, k: int | None, args) -> dict:
    bin_dir = Path(sys.executable).parent
    duration = args.duration if CASES[case][2] is None else min(args.duration, args.split_duration)
    cmd = [sys.executable, str(HERE), "--rank-run", case, "--duration", str(duration), "--repeats", str(args.repeats)]
    if k is not None:
        cmd += ["--parallel", "mpi"]
        if k > 1:
            cmd = [str(bin_dir / "mpiexec"), "-n", str(k)] + cmd
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT ") :])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds per driver run")
    parser.add_argument("--repeats", type=int, default=3, help="driver runs per job (median)")
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument(
        "--split-duration",
        type=float,
        default=3.0,
        help="simulated seconds per driver run of the split-train cases (at most --duration)",
    )
    parser.add_argument("--cases", nargs="+", default=None, help="only the cases whose name contains one of these")
    parser.add_argument("--rank-run", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--parallel", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rank_run:
        rank_run(args.rank_run, args.parallel, args.duration, args.repeats)
        return

    cases = [c for c in CASES if not args.cases or any(w in c for w in args.cases)]
    print(f"load average before: {os.getloadavg()[0]:.1f} (cores: {os.cpu_count()})")
    print(
        f"driver runs of {args.duration:g} s simulated (split trains: {min(args.duration, args.split_duration):g} s; "
        f"10 ms control, 0.1 ms step), median of {args.repeats}; times per control step\n"
    )
    header = (
        f"{'case':26s} {'K':>2s} {'wall ms':>8s} {'speed-up':>8s} {'master int. ms':>14s} "
        f"{'master wait ms':>14s} {'worker int. ms':>14s} {'exchange us':>11s} {'cut exch. ms':>12s} "
        f"{'cut msg us':>10s}"
    )
    print(header)
    print("-" * len(header))
    models = []
    for case in cases:
        every = CASES[case][2]
        base = _launch(case, None, args)
        print(
            f"{case:26s} {'-':>2s} {1e3 * base['step_s']:8.3f} {1.0:8.2f} {1e3 * base['dynamics_s']:14.3f}"
            f" {'':14s} {'':14s} {'':11s} {'':12s} {'':10s}  (one process, no MPI; integration alone)"
        )
        if every is not None:
            print(
                f"{'':26s} {'':2s} {'':8s} {'':8s} {1e3 * base['dynamics_chunked_s']:14.3f}   "
                f"(one process, the integration in calls of {every} substeps)"
            )
        t_msg = t_cut = None
        for k in args.ranks:
            r = _launch(case, k, args)
            if k == 2:
                t_msg, t_cut = r["exchange_s"], r["cut_exchange_s"]
            cut = (
                f" {1e3 * r['master_exchange_s']:12.3f} {1e6 * r['cut_exchange_s']:10.1f}  "
                f"({r['exchanges_per_step']:.0f} exchanges per step)"
                if every is not None
                else ""
            )
            print(
                f"{case:26s} {k:2d} {1e3 * r['step_s']:8.3f} {base['step_s'] / r['step_s']:8.2f} "
                f"{1e3 * r['master_compute_s']:14.3f} {1e3 * r['master_wait_s']:14.3f} "
                f"{1e3 * r['worker_compute_s']:14.3f} {1e6 * r['exchange_s']:11.1f}" + cut
            )
        models.append((case, every, base, t_msg, t_cut))
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    print(
        "\nexpected time per step T(K) = T_master + T_dynamics / K + (K - 1) t_message [+ n_x (t_call + t_cut) for "
        "a split train], from the one-process run and the K = 2 exchanges:"
    )
    ks = (2, 8, 32, 128)
    print(
        f"{'case':26s} {'T_master ms':>11s} {'T_dyn ms':>8s} {'t_msg us':>8s} {'n_x':>4s} {'t_call us':>9s} "
        f"{'t_cut us':>8s} " + " ".join(f"{'S(' + str(k) + ')':>6s}" for k in ks) + f" {'S max':>6s}"
    )
    for case, every, base, t_msg, t_cut in models:
        if t_msg is None:
            continue
        step, dyn = base["step_s"], base["dynamics_s"]
        master = max(step - dyn, 0.0)
        n_x, t_call, fixed = 0, 0.0, 0.0
        if every is not None:
            n_x = -(-100 // every)
            t_call = max(base["dynamics_chunked_s"] - dyn, 0.0) / max(n_x - 1, 1)
            fixed = n_x * (t_call + t_cut)
        s = [step / (master + dyn / k + (k - 1) * t_msg + fixed) for k in ks]
        k_best = max(1.0, (dyn / t_msg) ** 0.5)
        s_max = step / (master + dyn / k_best + (k_best - 1) * t_msg + fixed)
        print(
            f"{case:26s} {1e3 * master:11.3f} {1e3 * dyn:8.3f} {1e6 * t_msg:8.1f} {n_x:4d} {1e6 * t_call:9.1f} "
            f"{1e6 * (t_cut or 0.0):8.1f} "
            + " ".join(f"{x:6.2f}" for x in s)
            + f" {s_max:6.2f}  (best K ~ {k_best:.0f})"
        )


if __name__ == "__main__":
    main()
