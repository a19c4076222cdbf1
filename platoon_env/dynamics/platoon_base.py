"""What the car and train platoon fronts share: route tables, record timing, input checks."""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from .._validation import ParameterError
from ..route import Route, RouteSamples


def whole_multiple(owner: str, field: str, value_s: float, dt_s: float, minimum: int = 1) -> int:
    """``value_s / dt_s`` as an integer >= ``minimum``, or a named error if it is not whole."""
    n = int(round(value_s / dt_s))
    if n < minimum or abs(n * dt_s - value_s) > 1e-9 * max(value_s, dt_s):
        raise ParameterError(
            f"{owner}.{field} = {value_s:.6g} s must be a positive whole multiple of dt_s = {dt_s:.6g} s")
    return n


def route_tables(routes: Sequence[Route], seeds, grid_m: float,
                 table_of: Callable[[RouteSamples], np.ndarray]):
    """Stack the sampled route tables of B platoons (identical route and seed share a table).

    ``seeds``: None (each route's own irregularity seed), an int (platoon b gets ``seed + b``)
    or one seed per platoon. Returns ``(tables (R, n_max, columns), dx (R,), index (B,),
    samples (R,))``; shorter tables are padded with their last row, so beyond its end a route
    stays as it is at its end (the kernels clamp there too).
    """
    n = len(routes)
    if seeds is None or isinstance(seeds, (int, np.integer)):
        seeds = [None if seeds is None else int(seeds) + b for b in range(n)]
    seeds = list(seeds)
    if len(seeds) != n:
        raise ParameterError(f"irregularity_seeds has {len(seeds)} entries; expected n_platoons = {n}")
    keys: dict = {}
    tables, samples = [], []
    index = np.zeros(n, dtype=np.int64)
    for b, (route, seed) in enumerate(zip(routes, seeds, strict=True)):
        key = (id(route), seed)
        if key not in keys:
            keys[key] = len(tables)
            s = route.sample(grid_m, seed=seed)
            samples.append(s)
            tables.append(table_of(s))
        index[b] = keys[key]
    n_max = max(t.shape[0] for t in tables)
    stacked = np.empty((len(tables), n_max, tables[0].shape[1]))
    for r, t in enumerate(tables):
        stacked[r, : t.shape[0]] = t
        stacked[r, t.shape[0]:] = t[-1]
    return stacked, np.full(len(tables), grid_m), index, samples


def checked_inputs(shape: tuple[int, int], signed, signed_name: str, nonnegative, nonnegative_name: str,
                   unit: str) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast two per-vehicle inputs to ``shape``; a named error for non-finite or negative entries."""
    a = np.empty(shape)
    b = np.empty(shape)
    a[...] = signed
    b[...] = nonnegative
    if np.isfinite(a).all() and np.isfinite(b).all() and (b >= 0.0).all():
        return a, b
    for name, arr in ((signed_name, a), (nonnegative_name, b)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            i, j = bad[0]
            raise ValueError(f"{name}[{i}, {j}] = {arr[i, j]} is not finite")
    i, j = np.argwhere(b < 0.0)[0]
    raise ValueError(f"{nonnegative_name}[{i}, {j}] = {b[i, j]:.6g} {unit} is negative; allowed range [0, inf)")


def profile_height_m(table: np.ndarray, dx_m: float, x_m, column: int = 0) -> np.ndarray:
    """Height of a kernel road/track table's irregularity column at route positions ``x_m``,
    interpolated linearly as the kernels do (clamped at the ends)."""
    grid = np.arange(table.shape[0]) * dx_m
    return np.interp(np.asarray(x_m, dtype=float), grid, table[:, column])
