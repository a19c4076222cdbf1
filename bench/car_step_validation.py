"""Validated larger integration step for the car platoon (issue 11, item 3).

Runs the paper's car case (``platoon simulate car`` defaults: 6 cars, PF, adaptive law, the
built-in 10 km road with its ISO 8608 class B irregularity, to the route end) at 0.1 ms and at
larger steps that divide the driver's 10 ms control and record periods, up to the car's explicit
stability bound (:meth:`platoon_env.dynamics.CarParams.stability_step_bound_s`, 1.6 ms). For each
step it prints, relative to the 0.1 ms run, the worst case over the followers resp. tyres of:

- ``max|e|``: each follower's max |spacing error| over the run;
- ``rms e``: each follower's RMS spacing error over the run;
- ``Fx rms``: each tyre's RMS longitudinal force over the run (``tyre_fx_front_n`` /
  ``tyre_fx_rear_n`` of every car, the axle's force, sampled every 10 ms), compared tyre by tyre.

The largest step whose three figures all stay within 2 % is the validated step. For information
it also prints the worst per-tyre deviation of the RMS of the dynamic vertical tyre force (Fz
minus its run mean; the total is dominated by the static load). ``--case wet`` runs the same on
a wet road, ``--case hard`` on the hard example road (``platoon_env.route.examples.hard_road``,
wet, class C, 7 % grades, stop-and-go limits).

    .venv/bin/python bench/car_step_validation.py [--case paper wet hard] [--topology PF BD ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from platoon_env.route import default_road
from platoon_env.route.examples import hard_road
from platoon_env.simulate import simulate_car_platoon

#: candidate steps [s]: every step up to the 1.6 ms bound that divides 10 ms (0.8 and 1.6 ms do not)
STEPS_S = (1e-4, 2e-4, 2.5e-4, 4e-4, 5e-4, 6.25e-4, 1e-3, 1.25e-3)
WITHIN_PCT = 2.0


def _route(case: str):
    if case == "paper":
        return None  # the driver's default: the built-in road
    if case == "wet":
        return dataclasses.replace(default_road(), friction="wet")
    return hard_road("wet")


def figures(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path) as f:
        cars = sorted((k for k in f if k.startswith("vehicle_")), key=lambda k: int(k.split("_")[1]))
        fx = np.array([f[c][f"tyre_fx_{a}_n"][...] for c in cars for a in ("front", "rear")])
        fz = np.array([f[c][f"tyre_fz_{a}_n"][...] for c in cars for a in ("front", "rear")])
        err = np.array([f["platoon"][k][...] for k in sorted(f["platoon"])])
    fz_dyn = fz - fz.mean(axis=1, keepdims=True)
    return {
        "max_abs_e": np.nanmax(np.abs(err), axis=1),
        "rms_e": np.sqrt(np.nanmean(err**2, axis=1)),
        "rms_fx": np.sqrt((fx**2).mean(axis=1)),
        "rms_fz_dyn": np.sqrt((fz_dyn**2).mean(axis=1)),
    }


def worst_dev_pct(fig: dict, base: dict, key: str) -> float:
    """Signed deviation [%] of the follower / tyre with the largest |deviation|."""
    dev = 100.0 * (np.asarray(fig[key]) / np.asarray(base[key]) - 1.0)
    return float(dev[np.argmax(np.abs(dev))])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", nargs="+", default=["paper"], choices=["paper", "wet", "hard"])
    ap.add_argument("--topology", nargs="+", default=["PF"])
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: to the route end)")
    ap.add_argument(
        "--steps-ms",
        type=float,
        nargs="+",
        default=[1e3 * s for s in STEPS_S],
        help="steps to run [ms]; the first is the reference",
    )
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="car_step_"))
    steps = [1e-3 * s for s in args.steps_ms]
    print(
        f"car case, deviations relative to the {args.steps_ms[0]:g} ms run (worst follower / tyre); "
        f"criterion: max|e|, rms e and Fx rms within {WITHIN_PCT:g} %"
    )
    print(
        f"| case | topology | dt [ms] | wall [s] | max\\|e\\| dev [%] | rms e dev [%] | Fx rms dev [%] | "
        f"Fz-dyn rms dev [%] | within {WITHIN_PCT:g} % |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---|")
    for case in args.case:
        for topology in args.topology:
            base, best, failed_once = None, None, False
            for dt in steps:
                out = tmp / f"{case}_{topology}_{dt:g}"
                t0 = time.perf_counter()
                s = simulate_car_platoon(
                    out, route=_route(case), topology=topology, duration_s=args.duration, dt_s=dt, progress=False
                )
                wall = time.perf_counter() - t0
                fig = figures(out / "records.h5")
                if base is None:
                    base = fig
                dev = {k: worst_dev_pct(fig, base, k) for k in fig}
                ok = (not s["numerical_failure"]) and all(
                    abs(dev[k]) <= WITHIN_PCT for k in ("max_abs_e", "rms_e", "rms_fx")
                )
                # the validated step is the largest of an unbroken run of passing steps from the reference
                failed_once |= not ok
                if ok and not failed_once:
                    best = dt
                print(
                    f"| {case} | {topology} | {dt * 1e3:g} | {wall:.1f} | {dev['max_abs_e']:+.2f} | "
                    f"{dev['rms_e']:+.2f} | {dev['rms_fx']:+.2f} | {dev['rms_fz_dyn']:+.2f} | "
                    f"{'yes' if ok else 'no'}{' (numerical failure)' if s['numerical_failure'] else ''} |",
                    flush=True,
                )
            print(
                f"{case} {topology}: {args.steps_ms[0]:g} ms figures: max|e| "
                f"{'/'.join(f'{x:.3f}' for x in base['max_abs_e'])} m, rms e "
                f"{'/'.join(f'{x:.3f}' for x in base['rms_e'])} m, Fx rms "
                f"{base['rms_fx'].min():.0f}-{base['rms_fx'].max():.0f} N; largest step within "
                f"{WITHIN_PCT:g} %: {best * 1e3:g} ms"
                if best
                else f"{case} {topology}: no step within 2 %",
                flush=True,
            )


if __name__ == "__main__":
    main()
