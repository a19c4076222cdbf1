"""Benchmark of the compiled rail kernel (a script, not a test).

Prints, from one run on one core: ns per carriage-substep and the real-time factor of the
paper's 18-carriage platoon (3 trains x 6 carriages) at dt = 0.1 ms, batched over B platoons,
the kernel against the plain NumPy reference as a ratio, and one call's fixed overhead.
Medians of several repeats.

    python bench/bench_rail_kernel.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from platoon_env.dynamics import rail_kernel as rk
from platoon_env.dynamics.rail_reference import reference_advance_trains
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics

DT = 1e-4


def build(n_platoons: int):
    sim = TrainPlatoonDynamics(n_platoons=n_platoons, n_trains=3, irregularity_seeds=1)
    sim.reset(v_mps=15.0)
    traction, brake, _ = sim.distribute(80e3)
    return sim, traction, brake


def time_kernel(n_platoons: int, n_substeps: int, repeats: int, record_every: int = 100) -> float:
    sim, tr, fr = build(n_platoons)
    records = np.zeros((n_platoons, sim.n_carriages, n_substeps // record_every + 1, rk.N_REC))
    args = (sim.params, sim.track, sim.track_dx, sim.track_index, sim.coupled, tr, fr)
    rk.advance_train_platoons(sim.state, *args, 10, DT, record_every, 0, 1, records, sim.status)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        rk.advance_train_platoons(sim.state, *args, n_substeps, DT, record_every, 0, 1, records, sim.status)
        samples.append(time.perf_counter() - t0)
    assert np.all(sim.status == 0)
    return statistics.median(samples)


def time_reference(n_substeps: int, repeats: int) -> float:
    sim, tr, fr = build(1)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        reference_advance_trains(
            sim.state,
            sim.params,
            sim.track,
            sim.track_dx,
            sim.track_index,
            sim.coupled,
            tr,
            fr,
            n_substeps,
            DT,
            record_every=100,
        )
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    r = ap.parse_args().repeats
    n_car = 18
    print(f"rail kernel, 3 trains x 6 carriages = {n_car} carriages, dt = {DT * 1e3:.1f} ms, one core, median of {r}")
    print(f"{'B':>4} {'carriages':>10} {'ns/carriage-substep':>20} {'real-time factor':>18}")
    ns = {}
    for b in (1, 8, 32):
        n = 5000 if b == 1 else (1000 if b == 8 else 300)
        t = time_kernel(b, n, r)
        ns[b] = t / (n * b * n_car) * 1e9
        rtf = n * DT / t
        print(f"{b:>4} {b * n_car:>10} {ns[b]:>20.1f} {rtf:>12.1f} x  ({rtf * b:.1f} platoon-seconds per second)")
    n_ref = 100
    t_ref = time_reference(n_ref, max(3, r // 2))
    ns_ref = t_ref / (n_ref * n_car) * 1e9
    print(f"NumPy reference (B=1): {ns_ref:.0f} ns/carriage-substep; compiled / reference: {ns_ref / ns[1]:.0f}x")
    t1 = time_kernel(1, 1, max(r, 25), record_every=1)
    t100 = time_kernel(1, 100, max(r, 25))
    print(f"fixed call overhead (B=1, 1 substep): {t1 * 1e6:.1f} us; one 10 ms control period: {t100 * 1e6:.1f} us")


if __name__ == "__main__":
    main()
