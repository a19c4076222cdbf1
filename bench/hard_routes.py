"""The platoons on the hard example routes (``platoon_env.route.examples``), every topology:
per-vehicle worst overspeed, worst spacing error, smallest gap. The README's hard-route table
("Speed limits, hard routes and emergency braking") is this output.

    .venv/bin/python bench/hard_routes.py [--family car|train|both] [--topology PF ...]

Cars at 0.1 ms, trains at the validated 0.625 ms training step; irregularity on, seed 7.
"""

from __future__ import annotations

import argparse
import time

from platoon_env.control import TOPOLOGY_NAMES
from platoon_env.dynamics.rail_params import RAIL_TRAINING_STEP_S
from platoon_env.route.examples import hard_road, hard_track
from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", default="both", choices=["car", "train", "both"])
    ap.add_argument("--topology", nargs="+", default=list(TOPOLOGY_NAMES), choices=list(TOPOLOGY_NAMES))
    ap.add_argument("--no-supervision", action="store_true")
    args = ap.parse_args()
    sup = None if args.no_supervision else "default"
    print(
        "| family | route | topology | max overspeed per vehicle [m/s] | max \\|e\\| [m] | smallest gap [m] | "
        "collision | wall [s] |"
    )
    print("|---|---|---|---|---:|---:|---|---:|")
    for family in ["car", "train"] if args.family == "both" else [args.family]:
        for topology in args.topology:
            t0 = time.perf_counter()
            if family == "car":
                route = hard_road()
                s = simulate_car_platoon(None, route=route, topology=topology, seed=7, supervision=sup, progress=False)
            else:
                route = hard_track()
                s = simulate_train_platoon(
                    None,
                    route=route,
                    topology=topology,
                    seed=7,
                    dt_s=RAIL_TRAINING_STEP_S,
                    supervision=sup,
                    progress=False,
                )
            over = " ".join(f"{o:.2f}" for o in s["max_overspeed_mps"])
            print(
                f"| {family} | {route.name} | {topology} | {over} | {max(s['max_abs_spacing_error_m']):.3f} | "
                f"{min(s['min_gap_m']):.2f} | {'yes' if any(s['collision']) else 'no'} | "
                f"{time.perf_counter() - t0:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
