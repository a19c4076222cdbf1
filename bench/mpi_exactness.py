"""The two case studies to the route end, in one process and on K MPI ranks: are the records equal?

    .venv-mpi/bin/python bench/mpi_exactness.py [--ranks 2] [--duration S] [--out runs/mpi_exactness]
                                                [--split G] [--cases train]

Runs ``platoon simulate car|train`` (PF, irregularity on, seed 2022, no smooth run, no figures)
once without and once with ``mpiexec -n K ... --parallel mpi`` and compares every channel of the
two ``records.h5`` files bit for bit; prints, per case, whether they are identical and else the
largest difference relative to the channel's largest magnitude, and the two wall times.
``--split G`` runs the train case with its trains split across the ranks
(``--mpi-grouping carriages --mpi-exchange-every G``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _compare(a: Path, b: Path) -> tuple[bool, float, str]:
    from platoon_env.io import read_run_hdf5

    ta, ga, _ = read_run_hdf5(a)
    tb, gb, _ = read_run_hdf5(b)
    if not np.array_equal(ta, tb):
        return False, float("inf"), "time_s"
    identical, worst, where = True, 0.0, ""
    for group in ga:
        for name, x in ga[group].items():
            y = gb[group][name]
            if not np.array_equal(x, y, equal_nan=True):
                identical = False
                rel = float(np.nanmax(np.abs(x - y))) / max(float(np.nanmax(np.abs(x))), 1e-300)
                if rel > worst:
                    worst, where = rel, f"{group}/{name}"
    return identical, worst, where


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ranks", type=int, default=2)
    parser.add_argument("--duration", type=float, default=None, help="simulated time (default: to the route end)")
    parser.add_argument("--out", default="runs/mpi_exactness")
    parser.add_argument(
        "--split",
        type=int,
        default=None,
        metavar="G",
        help="train: split the trains across the ranks, exchanging at the cuts every G substeps",
    )
    parser.add_argument("--cases", nargs="+", default=["car", "train"], choices=["car", "train"])
    args = parser.parse_args()
    bin_dir = Path(sys.executable).parent
    for case in args.cases:
        walls = []
        for label, prefix in (("serial", []), ("mpi", [str(bin_dir / "mpiexec"), "-n", str(args.ranks)])):
            out = Path(args.out) / f"{case}_{label}"
            cmd = prefix + [
                str(bin_dir / "platoon"),
                "simulate",
                case,
                "--out",
                str(out),
                "--no-compare",
                "--no-figures",
                "--quiet",
            ]
            cmd += ["--parallel", "mpi"] if label == "mpi" else []
            if label == "mpi" and case == "train" and args.split is not None:
                cmd += ["--mpi-grouping", "carriages", "--mpi-exchange-every", str(args.split)]
            cmd += ["--duration", str(args.duration)] if args.duration else []
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
            walls.append((time.perf_counter() - t0, json.loads(proc.stdout)["sim_time_s"]))
        identical, worst, where = _compare(
            Path(args.out) / f"{case}_serial" / "records.h5", Path(args.out) / f"{case}_mpi" / "records.h5"
        )
        verdict = "bit-identical" if identical else f"max relative difference {worst:.3g} ({where})"
        print(
            f"{case}: {walls[0][1]:.2f} s simulated, {verdict}; wall {walls[0][0]:.1f} s in one process, "
            f"{walls[1][0]:.1f} s on {args.ranks} ranks",
            flush=True,
        )


if __name__ == "__main__":
    main()
