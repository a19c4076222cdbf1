"""Rendering of a platoon: side view on the elevation profile, speeds under the speed-limit
profile, and the spacing-error history.

The renderer draws what :meth:`PlatoonCore.render_snapshot <platoon_env.envs._core.PlatoonCore.render_snapshot>`
returns (a :class:`RenderSnapshot`); it reads nothing else of the env. The picture is in the
platoon's own frame (positions relative to the leader's front, elevations relative to the road
under it, the last ``history_s`` seconds of spacing error), so that the axes, ticks and labels
stay fixed: they are drawn once into a cached background, and each frame only restores that
background and redraws the moving artists (vehicles, road, limit profile, traces, labels) on the
Agg canvas (blitting). ``bench/bench_render.py`` measures it: 3-6 ms of CPU per 800 x 500 frame
against 150-180 ms for a full redraw (the README's rendering table has the figures). The
background is redrawn only when the view must change (a vehicle leaves the window, a spacing
error leaves the error axis' range).

``rgb_array`` returns an ``(H, W, 3)`` uint8 array; ``human`` draws the same frame into a pyplot
window and blits it (no ``plt.pause``: its event loop costs tens of milliseconds), so it keeps up
with the 10 Hz control rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RenderSnapshot:
    """What a frame shows of one platoon at one instant (SI units; leader first)."""

    #: episode time [s]
    time_s: float
    #: (V,) rear and front end of each vehicle along the route [m] (trains: the whole train)
    rear_m: np.ndarray
    front_m: np.ndarray
    #: (V,) speed of each vehicle [m/s]
    speed_mps: np.ndarray
    #: (N,) spacing error of each follower [m] and its bumper gap to the vehicle ahead [m]
    spacing_error_m: np.ndarray
    gap_m: np.ndarray
    #: (N,) the follower's gap fell below the collision threshold
    collided: np.ndarray
    #: the route (elevation profile, grade, legal limits) and the limits the leader follows
    #: (the route's, scaled by the episode's randomisation)
    route: object
    leader_route: object
    #: drawing height of a vehicle [m]
    vehicle_height_m: float
    #: the platoon's dynamics failed numerically (the state is frozen)
    numerical_failure: bool = False


class PlatoonRenderer:
    """Keeps the spacing-error history of platoon ``b`` of an env's core and draws it.

    The env passes itself; the renderer calls only ``env.core.render_snapshot(b)``.
    """

    #: samples kept in the history ring (30 s at 10 Hz is 300; the ring holds up to 100 Hz)
    HISTORY_CAPACITY = 3000

    def __init__(
        self, mode: str, width_px: int = 800, height_px: int = 500, history_s: float = 30.0, platoon: int = 0
    ) -> None:
        self.mode = mode
        self.size = (width_px, height_px)
        self.history_s = history_s
        self.platoon = platoon
        self.fig = None
        self._t = np.zeros(self.HISTORY_CAPACITY)
        self._err: np.ndarray | None = None
        self._n = 0  # samples recorded since the reset (the ring holds the last HISTORY_CAPACITY)

    # ------------------------------------------------------------------ history
    @property
    def n_recorded(self) -> int:
        """Samples recorded since the last reset (the reset's own included)."""
        return self._n

    def reset(self, env) -> None:
        self._n = 0
        self._err = None
        self._window = None  # the view is chosen again at the first frame
        self.record(env)

    def record(self, env) -> None:
        snap = env.core.render_snapshot(self.platoon)
        if self._err is None or self._err.shape[1] != snap.spacing_error_m.size:
            self._err = np.zeros((self.HISTORY_CAPACITY, snap.spacing_error_m.size))
        k = self._n % self.HISTORY_CAPACITY
        self._t[k] = snap.time_s
        self._err[k] = np.nan_to_num(snap.spacing_error_m)
        self._n += 1

    def _history(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, errors) of the recorded samples, oldest first."""
        n, cap = self._n, self.HISTORY_CAPACITY
        if n <= cap:
            return self._t[:n], self._err[:n]
        order = (np.arange(cap) + n) % cap
        return self._t[order], self._err[order]

    # ------------------------------------------------------------------ figure
    def _build(self, snap: RenderSnapshot) -> None:
        """Create the figure and every artist once; the moving ones are ``animated`` (left out of
        the background and drawn by :meth:`render`)."""
        from matplotlib.patches import Polygon

        w, h = self.size
        if self.mode == "rgb_array":
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            fig = Figure(figsize=(w / 100, h / 100), dpi=100)
            FigureCanvasAgg(fig)
        else:
            import matplotlib.pyplot as plt

            fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
            plt.show(block=False)
        self.fig = fig
        ax_side, ax_speed, ax_err = fig.subplots(3, 1, gridspec_kw={"height_ratios": [1.3, 0.9, 1.0]})
        fig.subplots_adjust(left=0.09, right=0.98, top=0.94, bottom=0.09, hspace=0.55)
        self.axes = (ax_side, ax_speed, ax_err)
        N = snap.spacing_error_m.size
        anim = {"animated": True}
        self.ground = Polygon(np.zeros((4, 2)), closed=True, facecolor="0.85", edgecolor="none", **anim)
        ax_side.add_patch(self.ground)
        (self.road_line,) = ax_side.plot([], [], color="0.3", lw=1.0, **anim)
        colors = ["tab:red"] + ["tab:blue"] * N
        self.bodies = [
            Polygon(np.zeros((4, 2)), closed=True, facecolor=c, edgecolor="k", lw=0.5, alpha=0.9, **anim)
            for c in colors
        ]
        for p in self.bodies:
            ax_side.add_patch(p)
        self.glyphs = _GlyphAtlas()
        ax_side.set_ylabel("elevation [m]\n(rel. leader)", fontsize=7)
        ax_side.set_xlabel("position relative to the leader's front [m]", fontsize=7, labelpad=1)
        (self.limit_line,) = ax_speed.plot(
            [], [], color="tab:gray", lw=1.2, drawstyle="steps-post", label="leader's limit", **anim
        )
        (self.leader_dot,) = ax_speed.plot([], [], "o", color="tab:red", ms=4, zorder=3, label="speed", **anim)
        (self.follower_dots,) = ax_speed.plot([], [], "o", color="tab:blue", ms=4, zorder=3, **anim)
        ax_speed.set_ylabel("speed [km/h]", fontsize=7)
        ax_speed.legend(fontsize=6, loc="lower left", ncol=2, framealpha=0.6)
        self.err_lines = [ax_err.plot([], [], lw=1.0, label=f"follower_{i + 1}", **anim)[0] for i in range(N)]
        ax_err.axhline(0.0, color="0.5", lw=0.5)
        ax_err.set_xlim(-self.history_s, 0.0)
        ax_err.set_xlabel("time relative to now [s]", fontsize=7, labelpad=1)
        ax_err.set_ylabel("spacing error [m]", fontsize=7)
        ax_err.legend(fontsize=6, ncol=min(N, 6), loc="upper left", framealpha=0.6)
        for ax in self.axes:
            ax.tick_params(labelsize=6, pad=1)
        self._animated = [
            self.ground,
            self.road_line,
            *self.bodies,
            self.limit_line,
            self.leader_dot,
            self.follower_dots,
            *self.err_lines,
        ]
        self._err_range = 0.5
        self._window = None
        self._background = None
        # every full draw (ours, or a GUI window's after a resize) refreshes the cached background
        fig.canvas.mpl_connect("draw_event", self._capture_background)

    def _capture_background(self, _event) -> None:
        self._background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def _choose_view(self, snap: RenderSnapshot, v_max_mps: float) -> None:
        """Fix the axes' limits for the coming frames and redraw the cached background."""
        lead = snap.front_m[0]
        extent = float(lead - snap.rear_m[-1])
        margin = max(0.15 * extent, 10.0)
        self._window = (-extent - margin, margin)
        lo, hi = self._window
        span = max(0.02 * (hi - lo), 8.0)
        ax_side, ax_speed, ax_err = self.axes
        ax_side.set_xlim(lo, hi)
        ax_side.set_ylim(-span, span)
        ax_speed.set_xlim(lo, hi)
        ax_speed.set_ylim(0.0, 1.15 * v_max_mps * 3.6)
        ax_err.set_ylim(-self._err_range, self._err_range)
        self.fig.canvas.draw()  # the draw event caches the background

    def render(self, env):
        snap = env.core.render_snapshot(self.platoon)
        route = snap.route
        if self._n == 0:  # a renderer rebuilt after unpickling: its history starts here
            self.record(env)
        if self.fig is None:
            self._build(snap)
        t_hist, e_hist = self._history()
        keep = t_hist >= t_hist[-1] - self.history_s if t_hist.size else slice(0)
        worst = float(np.max(np.abs(e_hist[keep]))) if t_hist.size else 0.0
        lead = float(snap.front_m[0])
        redraw = self._background is None or self._window is None
        if self._window is not None:
            lo, hi = self._window
            redraw |= bool(np.any(snap.rear_m - lead < lo) or np.any(snap.front_m - lead > hi))
        if worst > self._err_range or (worst < 0.25 * self._err_range and self._err_range > 0.5):
            # the error axis doubles (or halves back) in steps, so the background rarely changes
            self._err_range = max(0.5, 2.0 ** np.ceil(np.log2(max(worst, 1e-9) * 1.1)))
            redraw = True
        if redraw:
            self._choose_view(snap, float(np.max(snap.leader_route.speed_limit_mps)))
        lo, hi = self._window
        canvas = self.fig.canvas
        canvas.restore_region(self._background)

        # side view: the road under the window and each vehicle as a box standing on it
        xs = np.linspace(lo, hi, 200)
        z_ref = float(route.elevation_at(lead))
        z = np.asarray(route.elevation_at(lead + xs)) - z_ref
        span = max(0.02 * (hi - lo), 8.0)
        self.road_line.set_data(xs, z)
        self.ground.set_xy(np.concatenate([np.column_stack([xs, z]), [[hi, -2 * span], [lo, -2 * span]]]))
        rear, front = snap.rear_m - lead, snap.front_m - lead
        z_r = np.asarray(route.elevation_at(snap.rear_m)) - z_ref
        z_f = np.asarray(route.elevation_at(snap.front_m)) - z_ref
        hgt = snap.vehicle_height_m
        labels = []  # (text, x, y in data coordinates of the side view, anchor, colour)
        for k, body in enumerate(self.bodies):
            body.set_xy([[rear[k], z_r[k]], [front[k], z_f[k]], [front[k], z_f[k] + hgt], [rear[k], z_r[k] + hgt]])
            if k:
                body.set_facecolor("tab:orange" if snap.collided[k - 1] else "tab:blue")
            labels.append(
                (
                    f"{'L' if k == 0 else k} {snap.speed_mps[k] * 3.6:.0f} km/h",
                    0.5 * (rear[k] + front[k]),
                    max(z_r[k], z_f[k]) + 1.3 * hgt,
                    "bottom",
                    _BLACK,
                )
            )
        for i in range(snap.gap_m.size):
            labels.append(
                (f"{snap.gap_m[i]:.1f} m", 0.5 * (front[i + 1] + rear[i]), min(z_r[i], z_f[i + 1]) - 0.5, "top", _GREY)
            )
        grade = float(route.grade_at(lead)) * 100.0
        limit = float(snap.leader_route.speed_limit_at(lead)) * 3.6
        state = "  NUMERICAL FAILURE" if snap.numerical_failure else ""
        title = (
            f"t = {snap.time_s:6.1f} s  leader {snap.speed_mps[0] * 3.6:3.0f} km/h  limit {limit:3.0f} km/h  "
            f"grade {grade:+4.1f} %  (gaps: bumper to bumper){state}"
        )

        # speeds under the leader's limit profile over the window
        self.limit_line.set_data(xs, np.asarray(snap.leader_route.speed_limit_at(lead + xs)) * 3.6)
        mid = 0.5 * (rear + front)
        self.leader_dot.set_data(mid[:1], snap.speed_mps[:1] * 3.6)
        self.follower_dots.set_data(mid[1:], snap.speed_mps[1:] * 3.6)

        # spacing-error history over the last history_s seconds
        if t_hist.size:
            t_rel = t_hist[keep] - t_hist[-1]
            for i, line in enumerate(self.err_lines):
                line.set_data(t_rel, e_hist[keep, i])

        for a in self._animated:
            self.fig.draw_artist(a)
        # the labels change every frame: as matplotlib text artists Agg lays each out and
        # rasterises it anew (most of a frame's time in the profile), so they are stamped from
        # a glyph atlas instead
        buf = np.asarray(canvas.buffer_rgba())
        ax_side = self.axes[0]
        clip = _pixel_box(ax_side, buf.shape[0])
        pts = ax_side.transData.transform(np.array([(x, y) for _, x, y, _, _ in labels]))
        for (text, _, _, anchor, color), (px, py) in zip(labels, pts, strict=True):
            self.glyphs.stamp(buf, text, px, buf.shape[0] - py, color, ha="center", va=anchor, clip=clip)
        bx = ax_side.bbox
        self.glyphs.stamp(
            buf,
            title,
            0.5 * (bx.x0 + bx.x1),
            buf.shape[0] - bx.y1 - 3,
            _BLACK,
            ha="center",
            va="bottom",
            clip=(0, 0, buf.shape[1], buf.shape[0]),
        )
        if self.mode == "rgb_array":
            return np.take(buf, (0, 1, 2), axis=2)  # a copy; faster than the strided buf[..., :3].copy()
        canvas.blit(self.fig.bbox)
        canvas.flush_events()
        return None

    def close(self) -> None:
        if self.fig is not None and self.mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None
        self._background = None


_BLACK = np.array([0.0, 0.0, 0.0])
_GREY = np.array([64.0, 64.0, 64.0])


def _pixel_box(ax, height_px: int) -> tuple[int, int, int, int]:
    """(col0, row0, col1, row1) of an axes in the canvas buffer (rows from the top)."""
    b = ax.bbox
    return int(b.x0), int(height_px - b.y1), int(np.ceil(b.x1)), int(np.ceil(height_px - b.y0))


class RenderingMixin:
    """The one render / close / pickle implementation of the three front ends (the PettingZoo
    parallel env, the Gymnasium env and the batched vector env): a :class:`PlatoonRenderer`
    built lazily in ``render_mode`` (the vector env renders sub-environment 0 as ``rgb_array``),
    reset with each episode, fed each step, closed with the env; figures are not pickled (a
    copy gets a fresh renderer whose history restarts)."""

    render_mode: str | None
    _renderer: PlatoonRenderer | None = None
    #: the mode the renderer draws in (None: the env's render_mode)
    _renderer_mode: str | None = None

    def _init_rendering(self, render_mode: str | None, renderer_mode: str | None = None, eager: bool = True) -> None:
        self._renderer = None
        self._renderer_mode = renderer_mode
        if render_mode is not None and eager:
            self._renderer = PlatoonRenderer(renderer_mode or render_mode)

    def _render_reset(self) -> None:
        if self._renderer is not None:
            self._renderer.reset(self)
        if self.render_mode == "human":
            self.render()

    def _render_step(self) -> None:
        if self._renderer is not None:
            self._renderer.record(self)
        if self.render_mode == "human":
            self.render()

    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = PlatoonRenderer(self._renderer_mode or self.render_mode)
            self._renderer.reset(self)
        return self._renderer.render(self)

    def _close_rendering(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def close(self) -> None:
        self._close_rendering()

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None  # figures are not pickled; render() builds a fresh one
        return d


class _GlyphAtlas:
    """Monospaced glyphs rasterised once by matplotlib (DejaVu Sans Mono, bundled with it),
    stamped into an RGBA buffer by alpha blending: a label costs tens of microseconds."""

    FIRST, LAST = 32, 126  # printable ASCII

    def __init__(self, fontsize_pt: float = 7.0, dpi: float = 100.0) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        n = self.LAST - self.FIRST + 1
        em_px = fontsize_pt * dpi / 72.0
        self.cell_w = int(np.ceil(0.602 * em_px))  # DejaVu Sans Mono's advance is 0.602 em
        self.cell_h = int(np.ceil(1.25 * em_px))
        self.baseline = int(np.ceil(0.3 * em_px))  # from the cell's bottom
        width = self.cell_w * n
        fig = Figure(figsize=(width / dpi, self.cell_h / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        for i in range(n):
            # integer pixel positions: Agg rounds the origin, so every cell is rasterised alike
            fig.text(
                i * self.cell_w / width,
                self.baseline / self.cell_h,
                chr(self.FIRST + i),
                fontsize=fontsize_pt,
                family="DejaVu Sans Mono",
                ha="left",
                va="baseline",
                color="k",
            )
        canvas.draw()
        alpha = (255 - np.asarray(canvas.buffer_rgba())[..., 0]).astype(np.float32) / 255.0
        self.cells = alpha.reshape(self.cell_h, n, self.cell_w).transpose(1, 0, 2).copy()  # (n, h, w)

    def stamp(
        self,
        buf: np.ndarray,
        text: str,
        x_px: float,
        y_px: float,
        color: np.ndarray,
        *,
        ha: str = "left",
        va: str = "top",
        clip: tuple[int, int, int, int],
    ) -> None:
        """Blend ``text`` into ``buf`` (H, W, 4) at column ``x_px``, row ``y_px`` (from the top),
        anchored by ``ha`` ("left", "center") and ``va`` ("top", "bottom"), inside ``clip``."""
        codes = np.frombuffer(text.encode("ascii", "replace"), dtype=np.uint8).astype(np.intp) - self.FIRST
        codes = np.clip(codes, 0, self.LAST - self.FIRST)
        h, w = self.cell_h, self.cell_w * codes.size
        alpha = self.cells[codes].transpose(1, 0, 2).reshape(h, w)
        c0 = int(round(x_px - (0.5 * w if ha == "center" else 0.0)))
        r0 = int(round(y_px - (h if va == "bottom" else 0.0)))
        a0, b0 = max(c0, clip[0]), max(r0, clip[1])
        a1, b1 = min(c0 + w, clip[2]), min(r0 + h, clip[3])
        if a1 <= a0 or b1 <= b0:
            return
        a = alpha[b0 - r0 : b1 - r0, a0 - c0 : a1 - c0, None]
        region = buf[b0:b1, a0:a1, :3]
        region[...] = (region * (1.0 - a) + color * a).astype(np.uint8)


__all__ = ["PlatoonRenderer", "RenderSnapshot"]
