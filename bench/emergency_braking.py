"""The leader's emergency brake from top speed, every topology, dry and wet, ideal and degraded V2V.

For each case the platoon first accelerates to the top speed of a straight level route (cars
100 km/h, trains 80 km/h), then the leader brakes at its maximum (``leader_event=
"emergency-brake"``) and every vehicle comes to rest. The script prints the smallest bumper gap
of the run and whether a follower collided; where one did, it repeats the case with a growing
constant time headway (on top of the standstill spacing) and prints the smallest headway of
the sweep with no collision. The README's table ("Leader emergency braking") is this output.

    .venv/bin/python bench/emergency_braking.py [--family car|train|both] [--quick]

``--quick`` runs the PF topology only. Cars at the drivers' 0.1 ms step; trains at the validated
0.625 ms training step (bench/rail_step_validation.py).
"""

from __future__ import annotations

import argparse

from platoon_env.control import TOPOLOGY_NAMES
from platoon_env.route import Route
from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon

HEADWAYS_S = (0.1, 0.2, 0.3, 0.5, 0.8, 1.2)
V2V = {"ideal": (0.0, 0.0), "degraded": (0.2, 0.2)}  # (delay s, packet loss)


def run(family: str, topology: str, friction: str, delay_s: float, loss: float, headway_s: float) -> dict:
    if family == "car":
        route = Route.uniform(3000.0, 100 / 3.6, name="straight 100 km/h", kind="road", friction=friction)
        return simulate_car_platoon(
            None,
            route=route,
            topology=topology,
            irregularity=False,
            delay_s=delay_s,
            packet_loss=loss,
            headway_s=headway_s,
            leader_event="emergency-brake",
            progress=False,
        )
    route = Route.uniform(4000.0, 80 / 3.6, name="straight 80 km/h", kind="track", friction=friction)
    return simulate_train_platoon(
        None,
        route=route,
        topology=topology,
        irregularity=False,
        delay_s=delay_s,
        packet_loss=loss,
        headway_s=headway_s,
        leader_event="emergency-brake",
        dt_s=6.25e-4,
        progress=False,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", default="both", choices=["car", "train", "both"])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    families = ["car", "train"] if args.family == "both" else [args.family]
    topologies = ["PF"] if args.quick else list(TOPOLOGY_NAMES)
    print(
        "| family | topology | surface | V2V | leader decel [m/s^2] | smallest gap [m] | collision | safe headway [s] |"
    )
    print("|---|---|---|---|---:|---:|---|---:|")
    for family in families:
        for topology in topologies:
            for friction in ("dry", "wet"):
                for v2v, (delay, loss) in V2V.items():
                    s = run(family, topology, friction, delay, loss, 0.0)
                    collided = any(s["collision"])
                    safe = "-"
                    if collided:
                        safe = f"> {HEADWAYS_S[-1]}"
                        for h in HEADWAYS_S:
                            if not any(run(family, topology, friction, delay, loss, h)["collision"]):
                                safe = f"{h}"
                                break
                    ev = s["leader_event"]
                    print(
                        f"| {family} | {topology} | {friction} | {v2v} "
                        f"| {ev.get('leader_mean_decel_mps2', float('nan')):.2f} "
                        f"| {min(s['min_gap_m']):.2f} | {'yes' if collided else 'no'} | {safe} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
