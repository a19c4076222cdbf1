"""A hilly validation road for margin checks of model selection (not a held-out route).

    .venv/bin/python train/make_stress_route.py OUT.json [--seed 9101]
    .venv/bin/python train/make_stress_route.py OUT.json --track [--seed 9201]

Same generator as ``bench/make_heldout_routes.py``'s hilly road (8 km, grades up to 7 %, limits
50-110 km/h, three curves, ISO 8608 class B) with another terrain seed, phases, limit sequence and
irregularity seed, so that the grades a held-out route has are represented at selection time
without selecting on a held-out route (``train/eval_teacher.py --stress-route OUT.json``).
``--track``: a metro line for trains like the held-out hilly metro line (8 km, grade sections up
to 3.5 % smoothed over 150 m, limits 40-90 km/h, curves R 300-1000 m, German low-disturbance
track) with another section order and length, limit sequence, curves and irregularity seed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))


def main(argv: list[str] | None = None) -> int:
    from make_heldout_routes import _alignment, _rolling_road, _route

    from platoon_env.route import IrregularitySpec
    from platoon_env.route.io import save_route_json

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=None, help="irregularity (and terrain) seed; 9101, --track 9201")
    ap.add_argument("--track", action="store_true", help="a metro line for trains instead of a road")
    a = ap.parse_args(argv)
    if a.track:
        seed = 9201 if a.seed is None else a.seed
        x, z = _alignment(
            8000.0,
            [
                (600, 0.0),
                (700, -0.03),
                (900, 0.035),
                (500, 0.0),
                (800, -0.035),
                (900, 0.02),
                (700, 0.03),
                (800, -0.015),
                (1000, 0.0),
                (1100, 0.01),
            ],
            60.0,
        )
        line = _route(
            f"Validation stress metro line (synthetic, 8 km, up to 3.5 %, seed {seed})",
            x,
            z,
            [0, 700, 1800, 3000, 4200, 5500, 6800],
            [45, 80, 60, 90, 40, 70, 55],
            [(0, None), (1100, -300.0), (1500, None), (4000, 1000.0), (4600, None), (6200, -450.0), (6600, None)],
            IrregularitySpec.track("low", seed=seed),
            "track",
        )
        save_route_json(
            line, a.out, comment="Synthetic validation stress line of train/make_stress_route.py; not a held-out route."
        )
        print(f"wrote {a.out}")
        return 0
    a.seed = 9101 if a.seed is None else a.seed
    x, z = _rolling_road(8000.0, [3600.0, 1500.0, 700.0, 380.0], [12.0, 9.0, 3.5, 1.0], 0.07, a.seed)
    road = _route(
        f"Validation stress road (synthetic, 8 km, up to 7 %, seed {a.seed})",
        x,
        z,
        [0, 1000, 2200, 3400, 4700, 5900, 7100],
        [60, 90, 110, 70, 100, 50, 80],
        [(0, None), (1200, -350.0), (1600, None), (4200, 300.0), (4500, None), (6300, -500.0), (6700, None)],
        IrregularitySpec.iso8608("B", seed=a.seed),
        "road",
    )
    save_route_json(
        road, a.out, comment="Synthetic validation stress road of train/make_stress_route.py; not a held-out route."
    )
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
