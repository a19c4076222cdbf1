"""Validated larger integration step for the train platoon (issue: rail dynamics).

Runs the paper's train case (3 trains x 6 carriages, PF, built-in metro line with track
irregularity) for ``--duration`` seconds at 0.1 ms and at larger steps that divide the 10 ms
control and record periods, up to the 0.634 ms stability bound of the coupler's switch band
(:func:`platoon_env.dynamics.rail_params.check_rail_step`). For each step it prints, relative to
the 0.1 ms run: the max |spacing error| and RMS spacing error of each follower, and the RMS of
the wheel-rail forces (longitudinal Fx, and the dynamic part of the vertical Fz, i.e. Fz minus
its static load, since the total Fz RMS is dominated by the static load and would hide
everything) over all wheelsets of all carriages. The largest step whose figures all stay within
2 % is the validated training step.

    .venv/bin/python bench/rail_step_validation.py [--duration 200]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from platoon_env.simulate import simulate_train_platoon

STEPS_S = (1e-4, 2e-4, 2.5e-4, 3.125e-4, 4e-4, 5e-4, 6.25e-4)


def figures(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path) as f:
        groups = sorted((k for k in f if k.startswith("vehicle_")), key=lambda k: int(k.split("_")[1]))
        fx = np.array([f[g][f"wr_fx_{j}_n"][...] for g in groups for j in range(1, 5)])
        fz = np.array([f[g][f"wr_fz_{j}_n"][...] for g in groups for j in range(1, 5)])
        err = np.array([f["platoon"][k][...] for k in sorted(f["platoon"])])
    fz_dyn = fz - fz.mean(axis=1, keepdims=True)
    return {
        "max_abs_e": np.abs(err).max(axis=1),
        "rms_e": np.sqrt((err**2).mean(axis=1)),
        "rms_fx": np.sqrt((fx**2).mean()),
        "rms_fz_dyn": np.sqrt((fz_dyn**2).mean()),
        "rms_fz": np.sqrt((fz**2).mean()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=200.0, help="simulated time [s]")
    ap.add_argument(
        "--steps-ms",
        type=float,
        nargs="+",
        default=[1e3 * s for s in STEPS_S],
        help="steps to run [ms]; the first is the reference",
    )
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rail_step_"))
    base = None
    steps = [1e-3 * s for s in args.steps_ms]
    print(
        f"train case, {args.duration:.0f} s, PF, irregularity on; deviations relative to the "
        f"{args.steps_ms[0]:g} ms run"
    )
    print(
        f"{'dt [ms]':>8} {'wall [s]':>9} {'max|e| dev [%]':>22} {'rms e dev [%]':>20} "
        f"{'Fx rms dev':>11} {'Fz-dyn rms dev':>15} {'Fz rms dev':>11}  within 2 %"
    )
    best = None
    for dt in steps:
        t0 = time.perf_counter()
        simulate_train_platoon(tmp / f"{dt:g}", duration_s=args.duration, dt_s=dt, progress=False)
        wall = time.perf_counter() - t0
        fig = figures(tmp / f"{dt:g}" / "records.h5")
        if base is None:
            base = fig
        dev = {k: 100.0 * (np.asarray(fig[k]) / np.asarray(base[k]) - 1.0) for k in fig}
        ok = all(np.all(np.abs(dev[k]) <= 2.0) for k in ("max_abs_e", "rms_e", "rms_fx", "rms_fz_dyn"))
        if ok:
            best = dt
        fmt = lambda a: "/".join(f"{x:+.2f}" for x in np.atleast_1d(a))  # noqa: E731
        print(
            f"{dt * 1e3:8.4f} {wall:9.1f} {fmt(dev['max_abs_e']):>22} {fmt(dev['rms_e']):>20} "
            f"{fmt(dev['rms_fx']):>11} {fmt(dev['rms_fz_dyn']):>15} {fmt(dev['rms_fz']):>11}  {'yes' if ok else 'no'}"
        )
    print(
        f"{args.steps_ms[0]:g} ms figures: max|e| {fmt(base['max_abs_e'])} m, Fx rms {base['rms_fx']:.0f} N, "
        f"Fz-dyn rms {base['rms_fz_dyn']:.0f} N"
    )
    print(
        f"largest step within 2 % of the {args.steps_ms[0]:g} ms run: {best * 1e3:g} ms"
        if best
        else "no step within 2 %"
    )


if __name__ == "__main__":
    main()
