"""Validation helpers shared by every parameter set.

Every error names the owning parameter set, the field, the value received and the allowed
range, so that a user who mistypes a configuration knows at once what to change.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any


class ParameterError(ValueError):
    """A parameter is outside its allowed range (subclass of ``ValueError``)."""


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return repr(v)


def check_range(
    owner: str,
    field: str,
    value: float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> float:
    """Check ``lo <= value <= hi`` (open ends if requested) and finiteness.

    Returns the value as float. Raises :class:`ParameterError` naming ``owner.field``.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{field} must be a number, got {value!r}") from None
    bad = not math.isfinite(v)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        bad = True
    if hi is not None and (v > hi or (hi_open and v == hi)):
        bad = True
    if bad:  # the message is built only here: the check runs in hot paths too
        lo_s = "-inf" if lo is None else _fmt(float(lo))
        hi_s = "inf" if hi is None else _fmt(float(hi))
        rng = f"{'(' if (lo_open or lo is None) else '['}{lo_s}, {hi_s}{')' if (hi_open or hi is None) else ']'}"
        u = f" {unit}" if unit else ""
        raise ParameterError(f"{owner}.{field} = {_fmt(v)}{u} is outside the allowed range {rng}{u}")
    return v


def check_positive(owner: str, field: str, value: float, unit: str = "") -> float:
    """Strictly positive and finite."""
    return check_range(owner, field, value, 0.0, None, lo_open=True, unit=unit)


def check_nonnegative(owner: str, field: str, value: float, unit: str = "") -> float:
    """Zero or positive and finite."""
    return check_range(owner, field, value, 0.0, None, unit=unit)


def check_choice(owner: str, field: str, value: Any, allowed: Iterable[Any]) -> Any:
    """``value`` must be one of ``allowed``."""
    allowed = tuple(allowed)
    if value not in allowed:
        raise ParameterError(f"{owner}.{field} = {value!r} is not one of the allowed values {allowed}")
    return value
