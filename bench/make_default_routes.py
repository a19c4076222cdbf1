"""Generate the two shipped default routes (deterministic).

    python bench/make_default_routes.py           # write platoon_env/route/data/*.json
    python bench/make_default_routes.py --check   # exit 1 if the shipped files differ

Both routes are synthetic, built "in the spirit of" the paper's two case studies (the paper's
measured road and track data are not available):

* ``default_road.json``: a 10 km rolling road. Elevation every 10 m = a few long sinusoids
  (wavelengths 330 m - 6 km) plus a smoothed random grade, with fixed seeds, scaled so that
  the steepest grade is 5 %. Dry; ISO 8608 class B irregularity (seed 2022). Speed limits
  60, 80, 100, 70, 90, 50, 80, 60 km/h: seven changes, as in the paper's car case, each
  segment at least 54 s long at its limit.
* ``default_metro_line.json``: a 9 km metro line. Railway vertical alignment: constant-grade
  sections (<= 2.8 %) joined by vertical curves (grade ramps over 150 m, i.e. parabolic
  curves), elevation every 10 m. Four curves, R 300 - 1000 m (the 300 m one inside the
  50 km/h zone). Dry; German low-disturbance irregularity (seed 2022). Speed limits 60, 80,
  70, 80, 50, 80, 60 km/h (six changes), every segment >= 900 m.

Elevations are rounded to 1 mm (survey precision); this keeps the files small
and changes the grade by less than 1e-4. Files: about 15 kB (road) and 12 kB (metro).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from platoon_env.route import IrregularitySpec, Route, load_route, save_route_json  # noqa: E402

DATA_DIR = REPO / "platoon_env" / "route" / "data"
STATION_SPACING_M = 10.0
KMH_PER_MPS = 3.6  # the loader divides km/h by 3.6; do the same so files show round km/h
SEED = 2022


def _stations(length_m: float) -> np.ndarray:
    return np.arange(0.0, length_m + 0.5 * STATION_SPACING_M, STATION_SPACING_M)


def _integrate_grade(x: np.ndarray, grade: np.ndarray, z0: float) -> np.ndarray:
    """Elevation from grade by the trapezoidal rule."""
    dz = 0.5 * (grade[1:] + grade[:-1]) * np.diff(x)
    return z0 + np.concatenate(([0.0], np.cumsum(dz)))


def make_default_road() -> Route:
    length = 10_000.0
    x = _stations(length)
    rng = np.random.default_rng(SEED)
    # Rolling terrain: long waves dominate the elevation, short ones the grade.
    wavelengths = np.array([6000.0, 2600.0, 1300.0, 650.0, 330.0])
    amplitudes = np.array([10.0, 6.0, 3.0, 1.2, 0.4])
    phases = rng.uniform(0.0, 2.0 * np.pi, wavelengths.size)
    z = (amplitudes[:, None] * np.sin(2.0 * np.pi * x[None, :] / wavelengths[:, None] + phases[:, None])).sum(0)
    # A smoothed random grade (Gaussian kernel, sigma 120 m) breaks the regularity of the waves.
    sigma = 120.0
    kernel_x = np.arange(-4 * sigma, 4 * sigma + STATION_SPACING_M, STATION_SPACING_M)
    kernel = np.exp(-0.5 * (kernel_x / sigma) ** 2)
    noise = np.convolve(rng.standard_normal(x.size + kernel.size - 1), kernel / kernel.sum(), mode="valid")
    z += _integrate_grade(x, 0.01 * noise / noise.std(), 0.0)
    # Scale the relief so that the steepest grade is 5 % (road design limit for this class).
    z *= 0.05 / np.max(np.abs(np.gradient(z, x)))
    elevation = np.round(120.0 + z - z[0], 3)

    limits_kmh = [60, 80, 100, 70, 90, 50, 80, 60]
    starts_m = [0, 1200, 2500, 4200, 5300, 6800, 7700, 8900]
    return Route(
        name="Default road (synthetic, 10 km, seven speed changes)",
        distance_m=x,
        elevation_m=elevation,
        speed_limit_start_m=starts_m,
        speed_limit_mps=[v / KMH_PER_MPS for v in limits_kmh],
        friction="dry",
        irregularity=IrregularitySpec.iso8608("B", seed=SEED),
        kind="road",
    )


def make_default_metro_line() -> Route:
    length = 9_000.0
    x = _stations(length)
    # (section length m, grade) of the vertical alignment.
    sections = [
        (600, 0.0),
        (900, 0.012),
        (700, 0.028),
        (500, 0.003),
        (900, -0.018),
        (600, -0.026),
        (800, 0.0),
        (700, 0.020),
        (900, 0.008),
        (600, -0.012),
        (800, -0.022),
        (1000, 0.0),
    ]
    assert sum(s for s, _ in sections) == length
    ends = np.cumsum([s for s, _ in sections])
    grade = np.array([g for _, g in sections])[np.searchsorted(ends, x, side="right").clip(0, len(sections) - 1)]
    # Vertical curves: a 150 m moving average turns each grade step into a linear ramp,
    # i.e. a parabolic vertical curve (radius 150 m / delta-grade, >= 5000 m here).
    half = int(75 / STATION_SPACING_M)
    padded = np.concatenate((np.full(half, grade[0]), grade, np.full(half, grade[-1])))
    grade = np.convolve(padded, np.ones(2 * half + 1) / (2 * half + 1), mode="valid")
    elevation = np.round(_integrate_grade(x, grade, 30.0), 3)

    limits_kmh = [60, 80, 70, 80, 50, 80, 60]
    starts_m = [0, 1000, 2600, 3600, 5200, 6100, 7600]
    # Curves (start m, radius m; positive = left-hand); None = straight.
    curves = [
        (0, None),
        (700, 800.0),
        (1250, None),
        (2800, -450.0),
        (3300, None),
        (5350, 300.0),
        (5950, None),
        (7000, -1000.0),
        (7500, None),
    ]
    return Route(
        name="Default metro line (synthetic, 9 km)",
        distance_m=x,
        elevation_m=elevation,
        speed_limit_start_m=starts_m,
        speed_limit_mps=[v / KMH_PER_MPS for v in limits_kmh],
        curvature_start_m=[s for s, _ in curves],
        curvature_1pm=[0.0 if r is None else 1.0 / r for _, r in curves],
        friction="dry",
        irregularity=IrregularitySpec.track("low", seed=SEED),
        kind="track",
    )


COMMENT = "Synthetic route generated by bench/make_default_routes.py (deterministic); not measured data."


def describe(route: Route) -> str:
    s = route.sample(0.05)
    g = route.grade_at(route.distance_m)
    return (
        f"{route.name}: length {route.length_m:.0f} m, grade {g.min() * 100:+.2f} .. {g.max() * 100:+.2f} %, "
        f"elevation {route.elevation_m.min():.1f} .. {route.elevation_m.max():.1f} m, "
        f"limits {[round(v * 3.6) for v in route.speed_limit_mps]} km/h ({route.speed_change_count} changes), "
        f"curves {sorted({round(1 / k) for k in route.curvature_1pm if k})} m, "
        f"irregularity RMS {1000 * s.irregularity_m.std():.2f} mm"
    )


def write_or_check(routes: dict, data_dir: Path, comment: str, check: bool) -> int:
    """Write ``routes`` (file name -> Route) as JSON into ``data_dir``, or with ``check`` compare
    them with the files there; prints a line per route; returns 1 if a checked file differs."""
    status = 0
    with tempfile.TemporaryDirectory() as tmp:
        for filename, route in routes.items():
            target = data_dir / filename
            out = save_route_json(route, (Path(tmp) if check else data_dir) / filename, comment=comment)
            if check:
                same = target.is_file() and target.read_bytes() == out.read_bytes()
                print(f"{filename}: {'up to date' if same else 'DIFFERS from the generator'}")
                status |= 0 if same else 1
            else:
                assert load_route(out) == route, "round trip changed the route"
                print(f"wrote {out.relative_to(REPO)} ({out.stat().st_size / 1000:.1f} kB)")
            print("  " + describe(route))
    return status


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the shipped files instead of writing")
    args = parser.parse_args(argv)
    routes = {"default_road.json": make_default_road(), "default_metro_line.json": make_default_metro_line()}
    return write_or_check(routes, DATA_DIR, COMMENT, args.check)


if __name__ == "__main__":
    sys.exit(main())
