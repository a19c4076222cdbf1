"""Arguments for the compiled kernels: contiguous float arrays of one shape, flattened.

The kernels take C-contiguous float64 arrays (one compiled version per argument type, so the
public functions hand them one kind only). ``np.broadcast_arrays`` views would do without a
copy, but numba reads their ``writeable`` flag, which NumPy deprecates for broadcast views.
"""

from __future__ import annotations

import numpy as np


def flat_float(x, shape: tuple[int, ...]) -> np.ndarray:
    """``x`` broadcast to ``shape`` as a contiguous float64 array, flattened (no copy where ``x``
    already is one of that shape)."""
    a = np.asarray(x, dtype=float)
    if a.shape == shape:
        return np.ascontiguousarray(a).reshape(-1)
    out = np.empty(shape)
    out[...] = a  # broadcasting assignment: a C loop, unlike np.broadcast_to
    return out.reshape(-1)


def flat_floats(*xs) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """The broadcast shape of ``xs`` and each of them as :func:`flat_float` of it."""
    arrays = [np.asarray(x, dtype=float) for x in xs]
    shape = np.broadcast(*arrays).shape
    return shape, [flat_float(a, shape) for a in arrays]
