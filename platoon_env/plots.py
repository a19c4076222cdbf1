"""Figures of the two case studies (the paper's car and train figures), as PNG files.

Inputs are run files written by the simulation driver (:mod:`platoon_env.io.records`):
``/time_s``, groups ``vehicle_<i>`` (``i = 0`` the leader, ...) holding the per-vehicle
channels, and group ``platoon`` holding ``spacing_error_<k>_m`` for followers ``k = 1, 2, ...``.
For trains, vehicle ``i`` is carriage ``i mod n`` of train ``i // n`` (``n`` carriages per
train: from the metadata's ``train.layout`` when present, else ``n_vehicles / (n_followers + 1)``).

Car figures (:func:`write_car_figures`):

- ``fig_elevation_speed.png``: route elevation and the leader's speed with the speed limits,
  against the leader's position;
- ``fig_spacing_errors.png``: spacing error of every follower against time;
- ``fig_tyre_forces_last_car.png``: tyre Fx and Fz (front and rear axle) of the last car, with
  the smooth-road run overlaid when given;
- ``fig_follower3_accel_psd.png``: carbody x and z accelerations of follower 3 (vehicle 3)
  against time and their Welch PSDs (log scale) with the peaks marked.

Train figures (:func:`write_train_figures`):

- ``fig_elevation_speed.png``, ``fig_spacing_errors.png`` as for cars (leader speed: mean of the
  leading train's carriages, as in the run summary);
- ``fig_wheel_rail_forces.png``: wheel-rail Fx and Fz of wheelset 1 of carriage 3 of the first
  follower train, with and without irregularity;
- ``fig_coupler_force_accel.png``: that carriage's rear coupler force and carbody x and z
  accelerations;
- ``fig_wheel_rail_fz_psd.png``: PSD of that wheelset's vertical wheel-rail force with peaks.

PSDs are :func:`platoon_env.metrics.psd_welch` (10 s Hann segments, 50 % overlap) on the full
record; peaks are :func:`platoon_env.metrics.psd_peaks` (3 largest, >= 0.2 Hz, 0.5 Hz apart),
the same settings as the run summary's ``vertical_accel_psd_peaks_hz``. The peaks that a figure
marks are returned by :func:`car_psd_peaks` and :func:`train_psd_peaks` (from a run file) and
stored in the PNG itself (text chunk ``psd_peaks_hz``, read back by :func:`read_marked_peaks`).

Time series longer than :data:`MAX_PLOT_POINTS` samples are drawn from a min/max envelope per
bucket of samples (:func:`decimate_for_plot`), so extremes survive and a 1000 s, 100 Hz record
draws in about a second per figure.

Matplotlib is used through ``Figure`` objects and the Agg canvas only: no pyplot, no global
state is changed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .metrics import psd_peaks, psd_welch

DPI = 120
#: Time series with more samples than this are drawn from a min/max envelope of about as many
#: points (some 3-6 per pixel column of a 9-inch figure at 120 dpi: visually identical).
MAX_PLOT_POINTS = 6_000
#: Welch segment length for every PSD (s): 0.1 Hz resolution, as the run summary.
PSD_SEGMENT_S = 10.0
#: Number of PSD peaks marked.
N_PSD_PEAKS = 3

CAR_ACCEL_FOLLOWER = 3
#: carriage (1-based) of the first follower train whose forces are shown
TRAIN_CARRIAGE = 3
TRAIN_WHEELSET = 1

_MAIN_COLOUR = "C0"
_SMOOTH_COLOUR = "C1"


# ---------------------------------------------------------------------------------------------
# Reading records
# ---------------------------------------------------------------------------------------------
@dataclass
class _Run:
    """Channels read from one run file on demand (only what a figure needs)."""

    path: Path
    time_s: np.ndarray
    metadata: dict
    groups: dict[str, tuple[str, ...]]
    _cache: dict

    @classmethod
    def open(cls, path: str | Path) -> _Run:
        import h5py

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no run file at {path}")
        with h5py.File(path, "r") as f:
            if "time_s" not in f:
                raise ValueError(f"{path}: missing dataset 'time_s' (not a platoon_env run file?)")
            time_s = np.asarray(f["time_s"][...], dtype=float)
            groups = {name: tuple(g.keys()) for name, g in f.items() if isinstance(g, h5py.Group)}
            try:
                metadata = json.loads(f.attrs.get("metadata", "{}"))
            except (TypeError, ValueError):
                metadata = {}
        if time_s.size < 2:
            raise ValueError(f"{path}: the record holds {time_s.size} sample(s); at least 2 are needed")
        return cls(path, time_s, metadata if isinstance(metadata, dict) else {}, groups, {})

    @property
    def fs_hz(self) -> float:
        dt = float(np.median(np.diff(self.time_s)))
        if not dt > 0.0:
            raise ValueError(f"{self.path}: time_s is not increasing")
        return 1.0 / dt

    @property
    def n_vehicles(self) -> int:
        n = 0
        while f"vehicle_{n}" in self.groups:
            n += 1
        if n == 0:
            raise ValueError(f"{self.path}: no vehicle groups (expected 'vehicle_0', 'vehicle_1', ...)")
        return n

    @property
    def n_followers(self) -> int:
        chans = self.groups.get("platoon", ())
        k = 0
        while f"spacing_error_{k + 1}_m" in chans:
            k += 1
        if k == 0:
            raise ValueError(f"{self.path}: missing channel 'platoon/spacing_error_1_m' (no spacing errors recorded)")
        return k

    def label(self, default: str) -> str:
        irr = self.metadata.get("summary", {}).get("irregularity")
        if irr is True:
            return "with irregularity"
        if irr is False:
            return "without irregularity"
        return default

    def require(self, group: str, channels: Iterable[str], why: str = "") -> None:
        have = self.groups.get(group)
        for ch in channels:
            if have is None or ch not in have:
                what = f"group '{group}' absent" if have is None else f"'{group}' has {len(have)} channels"
                raise ValueError(
                    f"{self.path}: missing channel '{group}/{ch}'"
                    + (f" (needed for {why})" if why else "")
                    + f"; {what}"
                )

    def get(self, group: str, channel: str, why: str = "") -> np.ndarray:
        key = f"{group}/{channel}"
        if key not in self._cache:
            self.require(group, [channel], why)
            import h5py

            with h5py.File(self.path, "r") as f:
                values = np.asarray(f[key][...], dtype=float)
            if values.shape != self.time_s.shape:
                raise ValueError(f"{self.path}: channel '{key}' has shape {values.shape}, expected {self.time_s.shape}")
            self._cache[key] = values
        return self._cache[key]


def _carriages_per_train(run: _Run) -> int:
    n_veh = run.n_vehicles
    n_trains = run.n_followers + 1
    layout = run.metadata.get("train", {}).get("layout") if isinstance(run.metadata.get("train"), dict) else None
    if isinstance(layout, str) and layout and len(layout) * n_trains == n_veh:
        return len(layout)
    if n_veh % n_trains:
        raise ValueError(
            f"{run.path}: {n_veh} vehicles do not split into {n_trains} equal trains "
            f"({n_trains - 1} spacing-error channels)"
        )
    return n_veh // n_trains


def _route_for(run: _Run, route, kind: str):
    if route is not None:
        return route
    meta_route = run.metadata.get("route")
    if isinstance(meta_route, dict):
        from .route import route_from_dict

        return route_from_dict(meta_route, source=f"{run.path} metadata route")
    from .route import default_metro_line, default_road

    return default_road() if kind == "car" else default_metro_line()


# ---------------------------------------------------------------------------------------------
# Helpers (public: tested directly)
# ---------------------------------------------------------------------------------------------
def decimate_for_plot(t: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to at most about ``max_points`` points for drawing.

    Short series are returned unchanged. Longer ones are cut into buckets of ``b`` samples and
    each bucket contributes its minimum and its maximum, in time order, so that the drawn
    envelope keeps every extreme (plain striding would alias force spikes away). The last
    sample is always kept.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = y.size
    if n <= max_points:
        return t, y
    b = math.ceil(n / (max_points // 2))
    nb = n // b
    blocks = y[: nb * b].reshape(nb, b)
    base = np.arange(nb) * b
    i_min = base + np.argmin(blocks, axis=1)
    i_max = base + np.argmax(blocks, axis=1)
    idx = np.sort(np.stack([i_min, i_max], axis=1), axis=1).ravel()
    tail = np.arange(nb * b, n)
    if tail.size:
        idx = np.concatenate([idx, [tail[np.argmin(y[tail])], tail[np.argmax(y[tail])]]])
        idx = np.unique(idx)  # sorted, no duplicate
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return t[idx], y[idx]


def psd_with_peaks(
    x: np.ndarray, fs_hz: float, n_peaks: int = N_PSD_PEAKS, segment_s: float | None = PSD_SEGMENT_S
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Welch PSD of ``x`` and its ``n_peaks`` largest peaks: ``(f_hz, pxx, peaks_hz)``.

    The exact computation every PSD figure draws and marks (full record, no decimation).
    """
    f, pxx = psd_welch(np.asarray(x, dtype=float), fs_hz, segment_s=segment_s)
    if f.size < 3:
        return f, pxx, np.zeros(0)
    return f, pxx, psd_peaks(f, pxx, n=n_peaks)


def car_psd_peaks(records_path: str | Path, follower: int = CAR_ACCEL_FOLLOWER) -> dict[str, np.ndarray]:
    """Peak frequencies (Hz) marked in ``fig_follower3_accel_psd.png``: keys ``"ax_mps2"`` and
    ``"az_mps2"`` (carbody accelerations of vehicle ``follower``), largest peak first."""
    run = _Run.open(records_path)
    group = _vehicle_group(run, follower, f"follower {follower}")
    return {
        ch: psd_with_peaks(run.get(group, ch, "the acceleration PSD"), run.fs_hz)[2] for ch in ("ax_mps2", "az_mps2")
    }


def train_psd_peaks(records_path: str | Path) -> dict[str, np.ndarray]:
    """Peak frequencies (Hz) marked in ``fig_wheel_rail_fz_psd.png``: key ``"wr_fz_<w>_n"`` of
    carriage 3 of the first follower train, largest peak first."""
    run = _Run.open(records_path)
    group = _train_carriage_group(run)
    ch = f"wr_fz_{TRAIN_WHEELSET}_n"
    return {ch: psd_with_peaks(run.get(group, ch, "the wheel-rail force PSD"), run.fs_hz)[2]}


def _vehicle_group(run: _Run, index: int, what: str) -> str:
    group = f"vehicle_{index}"
    if group not in run.groups:
        raise ValueError(f"{run.path}: missing group '{group}' ({what}); the file has {run.n_vehicles} vehicles")
    return group


def _train_carriage_group(run: _Run) -> str:
    n_per = _carriages_per_train(run)
    if n_per < TRAIN_CARRIAGE:
        raise ValueError(f"{run.path}: trains of {n_per} carriages have no carriage {TRAIN_CARRIAGE}")
    return _vehicle_group(run, n_per + TRAIN_CARRIAGE - 1, f"carriage {TRAIN_CARRIAGE} of the first follower train")


# ---------------------------------------------------------------------------------------------
# Drawing
# ---------------------------------------------------------------------------------------------
def _new_figure(
    nrows: int, ncols: int = 1, height_per_row: float = 2.6, width: float = 9.0, sharex: bool | str = False
):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, max(3.0, height_per_row * nrows + 0.8)), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


#: PNG text chunk in which PSD figures store the peak frequencies they mark (JSON).
PEAKS_PNG_KEY = "psd_peaks_hz"


def _save(fig, out_dir: Path, name: str, peaks: dict[str, np.ndarray] | None = None) -> Path:
    path = out_dir / name
    metadata = {"Software": "platoon_env.plots"}
    if peaks is not None:
        metadata[PEAKS_PNG_KEY] = json.dumps({k: [round(float(f), 6) for f in v] for k, v in peaks.items()})
    fig.savefig(path, dpi=DPI, format="png", metadata=metadata)
    fig.clear()
    return path


def read_marked_peaks(png_path: str | Path) -> dict[str, list[float]]:
    """Peak frequencies (Hz) that a PSD figure marks, read back from the PNG file itself
    (key: channel name, e.g. ``"az_mps2"``); ``{}`` for a figure without PSD."""
    from PIL import Image

    with Image.open(png_path) as im:
        text = getattr(im, "text", None) or im.info
        raw = text.get(PEAKS_PNG_KEY)
    return json.loads(raw) if raw else {}


def _title(run: _Run, what: str) -> str:
    s = run.metadata.get("summary", {})
    parts = [what]
    extra = [str(s[k]) for k in ("topology", "controller") if s.get(k) is not None]
    if extra:
        parts.append(", ".join(extra))
    return " - ".join(parts)


def _line(ax, t, y, **kw):
    td, yd = decimate_for_plot(t, y)
    return ax.plot(td, yd, **kw)


def _overlay(ax, main: _Run, smooth: _Run | None, group: str, channel: str, why: str, scale: float = 1.0):
    _line(ax, main.time_s, main.get(group, channel, why) * scale, color=_MAIN_COLOUR, lw=0.8, label=main.label("run"))
    if smooth is not None:
        _line(
            ax,
            smooth.time_s,
            smooth.get(group, channel, why) * scale,
            color=_SMOOTH_COLOUR,
            lw=0.8,
            alpha=0.85,
            label=smooth.label("smooth run"),
        )


def _figure_legend(fig, ax) -> None:
    """One legend for all panels of an overlay figure (the runs), below the panels."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=len(handles), fontsize=9, frameon=False)


def _psd_axis(
    ax, x, fs, name: str, unit: str, smooth_x=None, smooth_fs=None, smooth_label="smooth", main_label="run"
) -> np.ndarray:
    """Draw the PSD of ``x`` (log y), mark its peaks; return the marked peak frequencies."""
    f, pxx, peaks = psd_with_peaks(x, fs)
    keep = f > 0.0
    ax.semilogy(f[keep], np.maximum(pxx[keep], 1e-300), color=_MAIN_COLOUR, lw=0.9, label=main_label)
    if smooth_x is not None:
        fs2, p2, _ = psd_with_peaks(smooth_x, smooth_fs)
        k2 = fs2 > 0.0
        ax.semilogy(fs2[k2], np.maximum(p2[k2], 1e-300), color=_SMOOTH_COLOUR, lw=0.8, alpha=0.85, label=smooth_label)
    if peaks.size:
        pk = np.interp(peaks, f, pxx)
        ax.plot(
            peaks,
            pk,
            "v",
            color="C3",
            ms=7,
            mec="k",
            mew=0.5,
            label="peaks: " + ", ".join(f"{fp:.1f}" for fp in peaks) + " Hz",
        )
        for rank, (fp, pp) in enumerate(zip(peaks, pk, strict=True), start=1):
            ax.annotate(
                str(rank), (fp, pp), textcoords="offset points", xytext=(0, 7), ha="center", fontsize=8, color="C3"
            )
    # the range of the main spectrum decides the axis: a smooth-run overlay decades below it
    # must not squash the trace that matters
    band = pxx[keep & (f >= 0.2)] if np.any(keep & (f >= 0.2)) else pxx[keep]
    band = band[band > 0.0]
    if band.size:
        top = float(band.max())
        ax.set_ylim(max(float(band.min()) / 10.0, top * 1e-9), top * 20.0)
    ax.set_xlim(0.0, fs / 2.0)
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel(f"PSD of {name} [{unit}²/Hz]")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return peaks


def _elevation_speed_figure(
    run: _Run, route, out_dir: Path, leader_speed: np.ndarray, what: str, position_label: str
) -> Path:
    x_lead = run.get("vehicle_0", "x_m", "the elevation/speed figure")
    x_rear = run.get(f"vehicle_{run.n_vehicles - 1}", "x_m", "the elevation/speed figure")
    x0 = float(min(np.min(x_lead), np.min(x_rear)))
    x1 = float(np.max(x_lead))
    pad = max(0.02 * (x1 - x0), 5.0)
    x0, x1 = x0 - pad, x1 + pad
    grid = np.linspace(x0, x1, 2000)

    fig, axes = _new_figure(2, sharex=True)
    ax_e, ax_v = axes[0, 0], axes[1, 0]
    ax_e.plot(grid, np.asarray(route.elevation_at(grid), dtype=float), color="C2", lw=1.2, label="route elevation")
    ax_e.set_ylabel("elevation z [m]")
    ax_e.set_title(_title(run, what))
    ax_e.grid(True, alpha=0.3)
    ax_e.legend(fontsize=8, loc="best")

    starts = np.asarray(getattr(route, "speed_limit_start_m", []), dtype=float)
    xs = np.unique(np.concatenate([[x0], starts[(starts > x0) & (starts < x1)], [x1]]))
    limits = np.asarray(route.speed_limit_at(xs), dtype=float)
    ax_v.step(xs, limits, where="post", color="k", ls="--", lw=1.2, label="speed limit")
    xd, vd = decimate_for_plot(x_lead, leader_speed)
    ax_v.plot(xd, vd, color=_MAIN_COLOUR, lw=1.0, label="leader speed")
    ax_v.set_xlabel(position_label)
    ax_v.set_ylabel("speed v [m/s]")
    ax_v.set_ylim(bottom=0.0)
    ax_v.set_xlim(x0, x1)
    sec = ax_v.secondary_yaxis("right", functions=(lambda v: v * 3.6, lambda k: k / 3.6))
    sec.set_ylabel("[km/h]")
    ax_v.grid(True, alpha=0.3)
    ax_v.legend(fontsize=8, loc="lower right")
    return _save(fig, out_dir, "fig_elevation_speed.png")


def _spacing_figure(run: _Run, out_dir: Path, what: str) -> Path:
    n_f = run.n_followers
    fig, axes = _new_figure(1, height_per_row=4.0)
    ax = axes[0, 0]
    for k in range(1, n_f + 1):
        _line(
            ax,
            run.time_s,
            run.get("platoon", f"spacing_error_{k}_m", "the spacing-error figure"),
            lw=0.9,
            color=f"C{(k - 1) % 10}",
            label=f"follower {k}",
        )
    for s in (-0.05, 0.05):
        ax.axhline(s, color="0.4", ls=":", lw=0.9, label="±0.05 m" if s > 0 else None)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("spacing error e [m]  (+: gap larger than desired)")
    ax.set_title(_title(run, what))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right", ncol=min(n_f + 1, 4))
    return _save(fig, out_dir, "fig_spacing_errors.png")


def _open_pair(records_path, smooth_records_path) -> tuple[_Run, _Run | None]:
    run = _Run.open(records_path)
    smooth = _Run.open(smooth_records_path) if smooth_records_path is not None else None
    return run, smooth


# ---------------------------------------------------------------------------------------------
# Cars
# ---------------------------------------------------------------------------------------------
def write_car_figures(
    out_dir: str | Path, records_path: str | Path, smooth_records_path: str | Path | None = None, route=None
) -> list[Path]:
    """Write the car case's four figures into ``out_dir``; return their paths.

    Args:
        out_dir: directory for the PNG files (created if missing).
        records_path: run file of the platoon (normally with road irregularity).
        smooth_records_path: optional run file of the same case without irregularity; its tyre
            forces and acceleration PSDs are overlaid.
        route: the :class:`~platoon_env.route.Route` driven; default: a route stored as a dict
            under the metadata key ``"route"``, else :func:`~platoon_env.route.default_road`.

    Raises:
        ValueError: a needed group or channel is missing (the message names file and channel).
    """
    out = Path(out_dir)
    run, smooth = _open_pair(records_path, smooth_records_path)
    # check every channel up front: no half-written figure set
    n = run.n_vehicles
    last = f"vehicle_{n - 1}"
    acc = _vehicle_group(run, CAR_ACCEL_FOLLOWER, f"follower {CAR_ACCEL_FOLLOWER}")
    tyre = ("tyre_fx_front_n", "tyre_fx_rear_n", "tyre_fz_front_n", "tyre_fz_rear_n")
    for r in (run, smooth):
        if r is None:
            continue
        r.require("vehicle_0", ("x_m", "v_mps"), "the elevation/speed figure")
        r.require(f"vehicle_{r.n_vehicles - 1}", ("x_m",), "the elevation/speed figure")
        r.require("platoon", [f"spacing_error_{k}_m" for k in range(1, r.n_followers + 1)], "the spacing figure")
        r.require(last, tyre, "the tyre-force figure")
        r.require(acc, ("ax_mps2", "az_mps2"), "the acceleration figure")
    route = _route_for(run, route, "car")
    out.mkdir(parents=True, exist_ok=True)

    paths = [
        _elevation_speed_figure(
            run,
            route,
            out,
            run.get("vehicle_0", "v_mps"),
            "Car platoon: route and leader",
            "leader position x (carbody centre) [m]",
        ),
        _spacing_figure(run, out, f"Car platoon: spacing errors of {run.n_followers} followers"),
    ]

    # tyre forces of the last car
    fig, axes = _new_figure(2, 2, height_per_row=2.8, width=11.0, sharex=True)
    for j, axle in enumerate(("front", "rear")):
        for i, (comp, desc) in enumerate((("fx", "longitudinal"), ("fz", "vertical"))):
            ax = axes[i, j]
            _overlay(ax, run, smooth, last, f"tyre_{comp}_{axle}_n", "the tyre-force figure", scale=1e-3)
            sym = comp.capitalize()
            ax.set_title(f"{axle} axle: {desc} tyre force {sym}", fontsize=10)
            ax.set_ylabel(f"{sym} [kN]")
            ax.grid(True, alpha=0.3)
            if i == 1:
                ax.set_xlabel("time t [s]")
    _figure_legend(fig, axes[0, 0])
    fig.suptitle(_title(run, f"Car platoon: tyre forces of the last car (vehicle {n - 1}), per axle"))
    paths.append(_save(fig, out, "fig_tyre_forces_last_car.png"))

    # follower 3: accelerations and PSDs
    fig, axes = _new_figure(2, 2, height_per_row=3.0, width=11.0)
    marked = {}
    for i, (ch, desc) in enumerate((("ax_mps2", "longitudinal a_x"), ("az_mps2", "vertical a_z"))):
        ax = axes[i, 0]
        _overlay(ax, run, smooth, acc, ch, "the acceleration figure")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(f"{desc} [m/s²]")
        ax.set_title(f"carbody {desc}", fontsize=10)
        ax.grid(True, alpha=0.3)
        marked[ch] = _psd_axis(
            axes[i, 1],
            run.get(acc, ch),
            run.fs_hz,
            desc,
            "(m/s²)",
            smooth_x=None if smooth is None else smooth.get(acc, ch),
            smooth_fs=None if smooth is None else smooth.fs_hz,
            smooth_label="" if smooth is None else smooth.label("smooth run"),
            main_label=run.label("run"),
        )
        axes[i, 1].set_title(f"PSD of carbody {desc}", fontsize=10)
    _figure_legend(fig, axes[0, 0])
    fig.suptitle(_title(run, f"Car platoon: carbody accelerations of follower {CAR_ACCEL_FOLLOWER}"))
    paths.append(_save(fig, out, "fig_follower3_accel_psd.png", peaks=marked))
    return paths


# ---------------------------------------------------------------------------------------------
# Trains
# ---------------------------------------------------------------------------------------------
def write_train_figures(
    out_dir: str | Path, records_path: str | Path, smooth_records_path: str | Path | None = None, route=None
) -> list[Path]:
    """Write the train case's five figures into ``out_dir``; return their paths.

    Args:
        out_dir: directory for the PNG files (created if missing).
        records_path: run file of the train platoon (normally with track irregularity).
        smooth_records_path: optional run file of the same case without irregularity, overlaid
            on the wheel-rail force, coupler and acceleration plots and the PSD.
        route: the route driven; default: a route dict under the metadata key ``"route"``, else
            :func:`~platoon_env.route.default_metro_line`.

    Raises:
        ValueError: a needed group or channel is missing (the message names file and channel).
    """
    out = Path(out_dir)
    run, smooth = _open_pair(records_path, smooth_records_path)
    n_per = _carriages_per_train(run)
    car = _train_carriage_group(run)
    w = TRAIN_WHEELSET
    wr = (f"wr_fx_{w}_n", f"wr_fz_{w}_n")
    cpl = ("coupler_rear_force_n", "ax_mps2", "az_mps2")
    for r in (run, smooth):
        if r is None:
            continue
        for i in range(n_per):
            r.require(f"vehicle_{i}", ("x_m", "v_mps") if i == 0 else ("v_mps",), "the elevation/speed figure")
        r.require(f"vehicle_{r.n_vehicles - 1}", ("x_m",), "the elevation/speed figure")
        r.require("platoon", [f"spacing_error_{k}_m" for k in range(1, r.n_followers + 1)], "the spacing figure")
        r.require(car, wr, "the wheel-rail force figure")
        r.require(car, cpl, "the coupler/acceleration figure")
    route = _route_for(run, route, "train")
    out.mkdir(parents=True, exist_ok=True)
    where = f"carriage {TRAIN_CARRIAGE} of follower train 1 ({car.replace('_', ' ')})"

    lead_v = np.mean([run.get(f"vehicle_{i}", "v_mps") for i in range(n_per)], axis=0)
    paths = [
        _elevation_speed_figure(
            run,
            route,
            out,
            lead_v,
            f"Train platoon ({run.n_followers + 1} x {n_per} carriages): route and leader",
            "leader position x (front-carriage centre) [m]",
        ),
        _spacing_figure(run, out, f"Train platoon: spacing errors of {run.n_followers} follower trains"),
    ]

    fig, axes = _new_figure(2, height_per_row=2.8, sharex=True)
    for i, (ch, desc) in enumerate(((wr[0], "longitudinal (creep) force Fx"), (wr[1], "vertical force Fz"))):
        ax = axes[i, 0]
        _overlay(ax, run, smooth, car, ch, "the wheel-rail force figure", scale=1e-3)
        ax.set_ylabel(f"{desc.split()[-1]} [kN]")
        ax.set_title(f"wheelset {w}: wheel-rail {desc}", fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[1, 0].set_xlabel("time t [s]")
    _figure_legend(fig, axes[0, 0])
    fig.suptitle(_title(run, f"Train platoon: wheel-rail forces,\n{where}"))
    paths.append(_save(fig, out, "fig_wheel_rail_forces.png"))

    fig, axes = _new_figure(3, height_per_row=2.4, sharex=True)
    specs = (
        ("coupler_rear_force_n", "rear coupler force (+ tension)", "F [kN]", 1e-3),
        ("ax_mps2", "carbody longitudinal acceleration", "a_x [m/s²]", 1.0),
        ("az_mps2", "carbody vertical acceleration", "a_z [m/s²]", 1.0),
    )
    for i, (ch, desc, ylab, scale) in enumerate(specs):
        ax = axes[i, 0]
        _overlay(ax, run, smooth, car, ch, "the coupler/acceleration figure", scale=scale)
        ax.set_ylabel(ylab)
        ax.set_title(desc, fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[2, 0].set_xlabel("time t [s]")
    _figure_legend(fig, axes[0, 0])
    fig.suptitle(_title(run, f"Train platoon: coupler force and carbody accelerations,\n{where}"))
    paths.append(_save(fig, out, "fig_coupler_force_accel.png"))

    fig, axes = _new_figure(1, height_per_row=4.0)
    fz_peaks = _psd_axis(
        axes[0, 0],
        run.get(car, wr[1]),
        run.fs_hz,
        "wheel-rail Fz",
        "N",
        smooth_x=None if smooth is None else smooth.get(car, wr[1]),
        smooth_fs=None if smooth is None else smooth.fs_hz,
        smooth_label="" if smooth is None else smooth.label("smooth run"),
        main_label=run.label("run"),
    )
    axes[0, 0].set_title(_title(run, f"Train platoon: PSD of wheel-rail Fz, wheelset {w},\n{where}"))
    paths.append(_save(fig, out, "fig_wheel_rail_fz_psd.png", peaks={wr[1]: fz_peaks}))
    return paths


__all__ = [
    "car_psd_peaks",
    "decimate_for_plot",
    "psd_with_peaks",
    "read_marked_peaks",
    "train_psd_peaks",
    "write_car_figures",
    "write_train_figures",
]


def _main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - convenience
    import argparse

    p = argparse.ArgumentParser(description="Write the case-study figures from run files.")
    p.add_argument("case", choices=["car", "train"])
    p.add_argument("records")
    p.add_argument("--smooth", default=None)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    fn = write_car_figures if a.case == "car" else write_train_figures
    for path in fn(a.out, a.records, a.smooth):
        print(path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
