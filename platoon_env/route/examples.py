"""Demanding example routes: steep, wet, stop-and-go limits, tight curves.

The tests of the speed supervision and of the platoon-aware leader run on these
(``tests/test_simulate_hard_routes.py``), and so do the README's hard-route figures
(``bench/hard_routes.py``); users may run them with ``platoon simulate`` from Python.
"""

from __future__ import annotations

import numpy as np

from platoon_env.route.irregularity import IrregularitySpec
from platoon_env.route.route import Route


def _elevation(distance_m: np.ndarray, grades) -> np.ndarray:
    """Elevation [m] from piecewise-constant grades ``[(start_m, end_m, grade), ...]``."""
    slope = np.zeros_like(distance_m)
    for a, b, g in grades:
        slope += np.where((distance_m >= a) & (distance_m < b), g, 0.0)
    return np.concatenate([[0.0], np.cumsum(0.5 * (slope[1:] + slope[:-1]) * np.diff(distance_m))])


def hard_road(friction: str = "wet") -> Route:
    """1.6 km road: stop-and-go limits between 20 and 100 km/h, a 7 % climb and a 7 % descent
    (250 m each, the first with a 20 km/h limit at its top), a 40 m and a 30 m radius curve, an
    ISO 8608 class C surface (a worse road than the built-in one's B)."""
    d = np.arange(0.0, 1601.0, 10.0)
    kmh = [50, 100, 20, 100, 30, 90]
    return Route(
        name=f"hard road ({friction})",
        distance_m=d,
        elevation_m=_elevation(d, [(300, 550, 0.07), (900, 1150, -0.07)]),
        speed_limit_start_m=[0, 150, 550, 700, 1150, 1300],
        speed_limit_mps=[k / 3.6 for k in kmh],
        curvature_start_m=[0, 600, 700, 1350],
        curvature_1pm=[0, 1 / 40.0, 0, -1 / 30.0],
        friction=friction,
        kind="road",
        irregularity=IrregularitySpec(kind="iso8608", road_class="C", seed=7),
    )


def hard_track(friction: str = "wet") -> Route:
    """2.5 km track: a 3 % climb of 900 m on which the limit rises from 45 to 80 km/h (an uphill
    acceleration at the traction envelope), a 3 % descent, 250 m and 200 m radius curves, the
    "high" irregularity level of the German track spectrum."""
    d = np.arange(0.0, 2501.0, 10.0)
    return Route(
        name=f"hard track ({friction})",
        distance_m=d,
        elevation_m=_elevation(d, [(400, 1300, 0.03), (1700, 2200, -0.03)]),
        speed_limit_start_m=[0, 500, 1400, 1800],
        speed_limit_mps=[k / 3.6 for k in (45, 80, 40, 70)],
        curvature_start_m=[0, 800, 1100, 1900, 2100],
        curvature_1pm=[0, 1 / 250.0, 0, -1 / 200.0, 0],
        friction=friction,
        kind="track",
        irregularity=IrregularitySpec(kind="track", level="high", seed=7),
    )


__all__ = ["hard_road", "hard_track"]
