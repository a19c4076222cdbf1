"""Benchmark of the compiled car kernel (a script, not a test).

Prints, from one run on one core: ns per car-substep and the real-time factor of a 6-car
platoon at dt = 0.1 ms; the same batched over B = 1, 8, 64 platoons; the compiled kernel
against the plain NumPy reference as a ratio; and one call's fixed overhead. Every figure is
the median of several repeats (machines here are shared and noisy). The batched figures take
their repeats in ``--rounds`` rounds over B = 1, 8, 64 in turn, so that a neighbour's burst of
load, which lasts seconds, falls on a minority of each median's samples.

    python bench/bench_car_kernel.py [--repeats 7] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from platoon_env.dynamics import car_kernel as ck  # noqa: E402
from platoon_env.dynamics.car_params import CarParams  # noqa: E402
from platoon_env.dynamics.car_platoon import road_table  # noqa: E402
from platoon_env.dynamics.car_reference import reference_advance  # noqa: E402
from platoon_env.route import default_road  # noqa: E402

N_CARS = 6
DT = 1e-4


def build(n_platoons: int):
    p = CarParams()
    state = np.zeros((ck.N_STATE, n_platoons, N_CARS))
    params = np.zeros((ck.N_PARAM, n_platoons, N_CARS))
    for b in range(n_platoons):
        for i in range(N_CARS):
            state[:, b, i] = ck.car_rest_state(p, x_m=200.0 - 12.0 * i, v_mps=20.0)
            params[:, b, i] = ck.car_param_vector(p)
    road = road_table(default_road().sample(0.05, seed=1))[None]
    drive = np.full((n_platoons, N_CARS), 250.0)
    brake = np.zeros((n_platoons, N_CARS))
    return state, params, road, np.array([0.05]), np.zeros(n_platoons, dtype=np.int64), drive, brake


def kernel_samples(n_platoons: int, n_substeps: int, repeats: int, record_every: int = 100) -> list[float]:
    """Wall times [s] of ``repeats`` calls of ``n_substeps`` substeps (after one warm-up call)."""
    state, params, road, dx, ri, drive, brake = build(n_platoons)
    records = np.zeros((n_platoons, N_CARS, n_substeps // record_every + 1, ck.N_REC))
    status = np.zeros(n_platoons, dtype=np.int64)
    ck.advance_car_platoons(state, params, road, dx, ri, drive, brake, 10, DT, record_every, 0, records, status)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ck.advance_car_platoons(
            state, params, road, dx, ri, drive, brake, n_substeps, DT, record_every, 0, records, status
        )
        samples.append(time.perf_counter() - t0)
    assert np.all(status == 0)
    return samples


def time_kernel(n_platoons: int, n_substeps: int, repeats: int, record_every: int = 100) -> float:
    """Median wall time [s] of one call (see :func:`kernel_samples`)."""
    return statistics.median(kernel_samples(n_platoons, n_substeps, repeats, record_every))


def time_reference(n_substeps: int, repeats: int) -> float:
    state, params, road, dx, ri, drive, brake = build(1)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        reference_advance(state, params, road, dx, ri, drive, brake, n_substeps, DT, record_every=100)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7, help="timed calls per B and round")
    ap.add_argument("--rounds", type=int, default=3, help="rounds over B = 1, 8, 64")
    args = ap.parse_args()
    r = args.repeats
    batches = (1, 8, 64)
    substeps = {b: 10000 if b <= 8 else 2000 for b in batches}
    samples = {b: [] for b in batches}
    for _ in range(args.rounds):
        for b in batches:
            samples[b] += kernel_samples(b, substeps[b], r)
    print(f"car kernel, {N_CARS}-car platoons, dt = {DT * 1e3:.1f} ms, one core, median of {args.rounds} x {r} calls")
    print(f"{'B':>4} {'cars':>5} {'ns/car-substep':>15} {'real-time factor (per platoon x B)':>36}")
    per_substep = {}
    for b in batches:
        n = substeps[b]
        t = statistics.median(samples[b])
        ns = t / (n * b * N_CARS) * 1e9
        per_substep[b] = ns
        rtf = n * DT / t
        print(f"{b:>4} {b * N_CARS:>5} {ns:>15.1f} {rtf:>14.1f} x  ({rtf * b:.1f} platoon-seconds per second)")
    n_ref = 200
    t_ref = time_reference(n_ref, max(3, r // 2))
    ns_ref = t_ref / (n_ref * N_CARS) * 1e9
    print(
        f"NumPy reference (B=1): {ns_ref:.0f} ns/car-substep; compiled / reference speed ratio: "
        f"{ns_ref / per_substep[1]:.0f}x"
    )
    t1 = time_kernel(1, 1, max(r, 25), record_every=1)
    t100 = time_kernel(1, 100, max(r, 25), record_every=100)
    print(
        f"fixed call overhead (B=1, 1 substep): {t1 * 1e6:.1f} us; one 10 ms control period (100 substeps): "
        f"{t100 * 1e6:.1f} us"
    )


if __name__ == "__main__":
    main()
