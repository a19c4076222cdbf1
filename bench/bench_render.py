"""Milliseconds per rendered frame: the full matplotlib redraw the envs used before (baseline,
below) against the cached-background renderer of ``platoon_env.envs.rendering``, from one run.

For cars (5 followers) and trains (2 followers, the defaults) it runs an episode under the
adaptive law (``action_mode="residual"``, action 0) and renders one 800 x 500 ``rgb_array`` frame
per control step; then the ``human`` mode under the non-interactive Agg backend (what a frame costs
without a display). It prints the median wall time and the median CPU time of this process per
frame (on a shared machine the wall time includes the time other processes hold the core; the
CPU time does not), the first frame (figure construction) apart.

    .venv/bin/python bench/bench_render.py [--frames 100]
"""

from __future__ import annotations

import argparse
import time

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from platoon_env import car_platoon_v0, train_platoon_v0  # noqa: E402
from platoon_env.envs.rendering import PlatoonRenderer  # noqa: E402


class FullRedrawRenderer(PlatoonRenderer):
    """The renderer before issue 11: every frame clears the figure, builds the axes and artists
    anew and redraws all of it (side view on the elevation profile, spacing-error traces), here
    fed from the same snapshot."""

    def render(self, env):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        snap = env.core.render_snapshot(self.platoon)
        if self.fig is None:
            self.fig = Figure(figsize=(self.size[0] / 100, self.size[1] / 100), dpi=100)
            FigureCanvasAgg(self.fig)
        fig = self.fig
        fig.clf()
        ax1, ax2 = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1.2, 1.0]})
        route = snap.route
        length = float(np.mean(snap.front_m - snap.rear_m))
        lo, hi = snap.rear_m[-1] - 2 * length - 20.0, snap.front_m[0] + 2 * length + 20.0
        xs = np.linspace(lo, hi, 400)
        z = np.asarray(route.elevation_at(xs))
        ax1.plot(xs, z, color="0.3", lw=1.0)
        ax1.fill_between(xs, z, z.min() - 5.0, color="0.85")
        height = snap.vehicle_height_m
        for k in range(snap.speed_mps.size):
            rear, front = snap.rear_m[k], snap.front_m[k]
            zz = float(route.elevation_at(0.5 * (front + rear)))
            color = "tab:red" if k == 0 else ("tab:orange" if snap.collided[k - 1] else "tab:blue")
            ax1.add_patch(Rectangle((rear, zz), front - rear, height, color=color, alpha=0.9))
            ax1.text(0.5 * (front + rear), zz + height * 1.3, "L" if k == 0 else str(k), ha="center", fontsize=8)
        ax1.set_xlim(lo, hi)
        zc = float(route.elevation_at(0.5 * (lo + hi)))
        span = max(0.02 * (hi - lo), 8.0)
        ax1.set_ylim(zc - span, zc + span)
        ax1.set_xlabel("position along the route [m]")
        ax1.set_ylabel("elevation [m]")
        ax1.set_title(
            f"t = {snap.time_s:.1f} s   leader {snap.speed_mps[0] * 3.6:.0f} km/h   "
            f"limit {float(snap.leader_route.speed_limit_at(snap.front_m[0])) * 3.6:.0f} km/h",
            fontsize=9,
        )
        t, e = self._history()
        keep = t >= t[-1] - self.history_s
        for i in range(e.shape[1]):
            ax2.plot(t[keep], e[keep, i], lw=1.0, label=f"follower_{i + 1}")
        ax2.legend(fontsize=7, ncol=min(e.shape[1], 6), loc="upper left")
        ax2.axhline(0.0, color="0.5", lw=0.5)
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("spacing error [m]")
        fig.tight_layout()
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def time_frames(module, renderer: PlatoonRenderer, frames: int) -> tuple[float, float, float]:
    """(median wall ms, median CPU ms, first-frame wall ms) over ``frames`` steps of one episode."""
    env = module.parallel_env(action_mode="residual", episode_length_s=max(60.0, 0.1 * frames + 1.0))
    env.reset(seed=0)
    renderer.reset(env)
    wall, cpu = [], []
    for _ in range(frames + 1):
        env.step({a: np.zeros(1) for a in env.agents})
        renderer.record(env)
        w0, c0 = time.perf_counter(), time.process_time()
        renderer.render(env)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    renderer.close()
    return 1e3 * float(np.median(wall[1:])), 1e3 * float(np.median(cpu[1:])), 1e3 * wall[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100, help="frames per measurement (after the first)")
    args = ap.parse_args()
    print(f"ms per 800 x 500 frame, median of {args.frames} frames (first frame apart)")
    print("| family | renderer | wall [ms] | CPU [ms] | first frame [ms] |")
    print("|---|---|---:|---:|---:|")
    for family, module in (("car", car_platoon_v0), ("train", train_platoon_v0)):
        rows = [
            ("full redraw (before)", FullRedrawRenderer("rgb_array")),
            ("cached background, rgb_array", PlatoonRenderer("rgb_array")),
            ("cached background, human (Agg)", PlatoonRenderer("human")),
        ]
        base = None
        for name, renderer in rows:
            wall, cpu, first = time_frames(module, renderer, args.frames)
            base = base or (wall, cpu)
            ratio = f" ({base[0] / wall:.0f}x / {base[1] / cpu:.0f}x)" if renderer is not rows[0][1] else ""
            print(f"| {family} | {name}{ratio} | {wall:.1f} | {cpu:.1f} | {first:.0f} |", flush=True)


if __name__ == "__main__":
    main()
