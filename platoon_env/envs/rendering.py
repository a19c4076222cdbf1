"""Matplotlib rendering of a platoon: side view on the elevation profile plus spacing-error traces.

``rgb_array`` draws off-screen (Agg canvas, no display needed) and returns an ``(H, W, 3)``
uint8 array; ``human`` opens an interactive window and updates it every step.
"""
from __future__ import annotations

import numpy as np


class PlatoonRenderer:
    """Keeps the spacing-error history of platoon 0 of an env's core and draws it."""

    def __init__(self, mode: str, width_px: int = 800, height_px: int = 500, history_s: float = 30.0) -> None:
        self.mode = mode
        self.size = (width_px, height_px)
        self.history_s = history_s
        self.fig = None
        self.t: list[float] = []
        self.err: list[np.ndarray] = []

    def reset(self, env) -> None:
        self.t, self.err = [], []
        self.record(env)

    def record(self, env, b: int = 0) -> None:
        core = env.core
        self.t.append(float(core.t[b]))
        self.err.append(np.nan_to_num(core.spacing_error[b]).copy())

    def _figure(self):
        if self.fig is None:
            if self.mode == "rgb_array":
                from matplotlib.backends.backend_agg import FigureCanvasAgg
                from matplotlib.figure import Figure

                self.fig = Figure(figsize=(self.size[0] / 100, self.size[1] / 100), dpi=100)
                FigureCanvasAgg(self.fig)
            else:
                import matplotlib.pyplot as plt

                plt.ion()
                self.fig = plt.figure(figsize=(self.size[0] / 100, self.size[1] / 100), dpi=100)
        return self.fig

    def render(self, env, b: int = 0):
        core = env.core
        fig = self._figure()
        fig.clf()
        ax1, ax2 = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1.2, 1.0]})
        plant = core.plant
        x = np.nan_to_num(plant.body_positions()[b])
        route = core.route
        length = plant.length_m if core.train else core.cfg.vehicle_length_m
        lo, hi = x[-1] - 2 * length - 20.0, x[0] + 2 * length + 20.0
        xs = np.linspace(lo, hi, 400)
        z = np.asarray(route.elevation_at(xs))
        ax1.plot(xs, z, color="0.3", lw=1.0)
        ax1.fill_between(xs, z, z.min() - 5.0, color="0.85")
        height = 3.5 if core.train else 1.5
        for k, xv in enumerate(x):
            front = xv + plant.front_offset_m
            rear = front - length
            zz = float(route.elevation_at(0.5 * (front + rear)))
            color = "tab:red" if k == 0 else ("tab:orange" if core.collided[b, k - 1] else "tab:blue")
            ax1.add_patch(_rect(rear, zz, length, height, color))
            ax1.text(0.5 * (front + rear), zz + height * 1.3, "L" if k == 0 else str(k), ha="center", fontsize=8)
        ax1.set_xlim(lo, hi)
        zc = float(route.elevation_at(0.5 * (lo + hi)))
        span = max(0.02 * (hi - lo), 8.0)
        ax1.set_ylim(zc - span, zc + span)
        ax1.set_xlabel("position along the route [m]")
        ax1.set_ylabel("elevation [m]")
        v0 = float(np.nan_to_num(plant.speeds()[b, 0]))
        ax1.set_title(f"t = {core.t[b]:.1f} s   leader {v0 * 3.6:.0f} km/h   "
                      f"limit {float(core.leader_route(b).speed_limit_at(x[0] + plant.front_offset_m)) * 3.6:.0f} km/h",
                      fontsize=9)
        if self.t:
            t = np.asarray(self.t)
            e = np.asarray(self.err)
            keep = t >= t[-1] - self.history_s
            for i in range(e.shape[1]):
                ax2.plot(t[keep], e[keep, i], lw=1.0, label=f"follower_{i + 1}")
            ax2.legend(fontsize=7, ncol=min(e.shape[1], 6), loc="upper left")
        ax2.axhline(0.0, color="0.5", lw=0.5)
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("spacing error [m]")
        fig.tight_layout()
        if self.mode == "rgb_array":
            fig.canvas.draw()
            buf = np.asarray(fig.canvas.buffer_rgba())
            return buf[..., :3].copy()
        import matplotlib.pyplot as plt

        fig.canvas.draw_idle()
        plt.pause(0.001)
        return None

    def close(self) -> None:
        if self.fig is not None and self.mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None


def _rect(x0, z0, w, h, color):
    from matplotlib.patches import Rectangle

    return Rectangle((x0, z0), w, h, color=color, alpha=0.9)
