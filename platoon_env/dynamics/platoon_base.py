"""What the car and train platoon fronts share: route tables, record timing, input checks."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from .._validation import ParameterError
from ..route import Route, RouteSamples


def whole_multiple(owner: str, field: str, value_s: float, dt_s: float, minimum: int = 1) -> int:
    """``value_s / dt_s`` as an integer >= ``minimum``, or a named error if it is not whole."""
    n = int(round(value_s / dt_s))
    if n < minimum or abs(n * dt_s - value_s) > 1e-9 * max(value_s, dt_s):
        raise ParameterError(
            f"{owner}.{field} = {value_s:.6g} s must be a positive whole multiple of dt_s = {dt_s:.6g} s"
        )
    return n


def route_tables(routes: Sequence[Route], seeds, grid_m: float, table_of: Callable[[RouteSamples], np.ndarray]):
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
        stacked[r, t.shape[0] :] = t[-1]
    return stacked, np.full(len(tables), grid_m), index, samples


def checked_inputs(
    shape: tuple[int, int], signed, signed_name: str, nonnegative, nonnegative_name: str, unit: str
) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast two per-vehicle inputs to ``shape``; a named error for non-finite or negative entries."""
    if (
        type(signed) is np.ndarray
        and type(nonnegative) is np.ndarray
        and signed.shape == shape
        and nonnegative.shape == shape
        and signed.dtype == np.float64
        and nonnegative.dtype == np.float64
    ):
        a, b = signed, nonnegative  # already what the kernel reads (it only reads them)
    else:
        a = np.empty(shape)
        b = np.empty(shape)
        a[...] = signed
        b[...] = nonnegative
    # the usual all-valid case in three reductions: a finite sum has no NaN or inf in it (a sum
    # that overflows from finite entries falls through to the exact checks below, which pass)
    if math.isfinite(float(a.sum()) + float(b.sum())) and float(b.min()) >= 0.0:
        return a, b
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
    interpolated linearly as the kernels do (clamped at the ends). Reads two rows per position
    (no grid of the whole table is built: a reset touches a few points of a 10 km table)."""
    x = np.asarray(x_m, dtype=float)
    n = table.shape[0]
    u = np.clip(x / dx_m, 0.0, n - 1.0)
    i = np.minimum(np.floor(u).astype(np.int64), n - 2) if n > 1 else np.zeros(u.shape, dtype=np.int64)
    w = u - i
    col = table[:, column]
    if n == 1:
        return np.broadcast_to(col[0], x.shape).astype(float)
    return col[i] * (1.0 - w) + col[i + 1] * w


class TablePoolMixin:
    """Public handling of a front's stack of route tables (``_table_attrs``: names of the
    stack ``(R, n, columns)``, its grid steps ``(R,)`` and the platoons' table index ``(B,)``).

    The environments keep a pool of irregularity realisations on one route and give each
    episode one of them: :meth:`reserve_tables` makes room, :meth:`set_table` fills an entry
    from a sampled route, :meth:`use_table` points a platoon at an entry."""

    _table_attrs: tuple[str, str, str]
    _table_of: Callable

    def reserve_tables(self, n_tables: int) -> None:
        """Room for ``n_tables`` tables of the current length; entries beyond the current ones
        are copies of the first until :meth:`set_table` fills them."""
        tab_name, dx_name, _ = self._table_attrs
        tab, dx = getattr(self, tab_name), getattr(self, dx_name)
        new = np.empty((int(n_tables),) + tab.shape[1:])
        keep = min(tab.shape[0], new.shape[0])
        new[:keep] = tab[:keep]
        new[keep:] = tab[0]
        setattr(self, tab_name, new)
        setattr(self, dx_name, np.concatenate([dx[:keep], np.full(new.shape[0] - keep, dx[0])]))

    def set_table(self, k: int, samples: RouteSamples) -> None:
        """Table ``k`` from a sampled route (the same length and grid as the stack's)."""
        tab_name, dx_name, _ = self._table_attrs
        tab = getattr(self, tab_name)
        table = type(self)._table_of(samples)
        if table.shape[0] > tab.shape[1] or samples.dx_m != getattr(self, dx_name)[k]:
            raise ParameterError(
                f"{type(self).__name__}.set_table: the samples ({table.shape[0]} points at "
                f"{samples.dx_m} m) do not fit the stack ({tab.shape[1]} points)"
            )
        tab[k, : table.shape[0]] = table
        tab[k, table.shape[0] :] = table[-1]

    def use_table(self, b: int, k: int) -> None:
        """Platoon ``b`` runs on table ``k`` from its next reset / advance."""
        tab_name, _, index_name = self._table_attrs
        if not 0 <= int(k) < getattr(self, tab_name).shape[0]:
            raise ParameterError(
                f"{type(self).__name__}.use_table: k = {k} is outside the stack "
                f"[0, {getattr(self, tab_name).shape[0] - 1}]"
            )
        getattr(self, index_name)[b] = int(k)


#: Status a platoon carries during a kernel call that skips it (any non-OK status freezes a
#: platoon in the kernels); never left in a front's ``status``.
STATUS_SKIPPED = 99


def _keep(out) -> None:
    """:func:`masked_status`'s restore when every platoon is active: the call wrote ``status`` itself."""


def masked_status(status: np.ndarray, active, skipped_code: int = STATUS_SKIPPED):
    """The status array a kernel call gets: skipped platoons (``active`` False) carry
    ``skipped_code``, which the kernels treat as any non-OK status (frozen, not integrated).
    Returns ``(array for the call, restore)``; ``restore(array)`` writes the call's statuses
    of the active platoons back."""
    if active is None:
        return status, _keep
    act = np.asarray(active, dtype=bool)
    call = status.copy()
    call[~act & (status == 0)] = skipped_code

    def restore(out):
        status[act] = out[act]

    return call, restore
