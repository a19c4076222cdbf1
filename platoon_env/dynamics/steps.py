"""Named integration steps: ``"paper"`` (the paper's 0.1 ms) and ``"training"`` (the validated
larger step of the vehicle family), accepted wherever a step ``dt_s`` is (env configs,
``platoon simulate --dt``)."""

from __future__ import annotations

from .._validation import ParameterError
from .car_params import CAR_PAPER_STEP_S, CAR_TRAINING_STEP_S
from .rail_params import RAIL_PAPER_STEP_S, RAIL_TRAINING_STEP_S

#: step [s] of each name, per family ("car", "train")
NAMED_STEPS_S = {
    "car": {"paper": CAR_PAPER_STEP_S, "training": CAR_TRAINING_STEP_S},
    "train": {"paper": RAIL_PAPER_STEP_S, "training": RAIL_TRAINING_STEP_S},
}


def resolve_step_s(owner: str, name: str, value, family: str) -> float:
    """``value`` as a step [s]: a number as it is, ``"paper"`` or ``"training"`` the family's step.
    Anything else is a :class:`ParameterError` naming ``owner.name`` and the allowed values."""
    steps = NAMED_STEPS_S[family]
    if isinstance(value, str):
        if value not in steps:
            raise ParameterError(
                f"{owner}.{name} = {value!r} is not one of the allowed values: a step in s, "
                + " or ".join(f"{k!r} ({v * 1e3:g} ms)" for k, v in steps.items())
            )
        return steps[value]
    if isinstance(value, bool):
        raise ParameterError(f"{owner}.{name} = {value!r} must be a step in s or one of {tuple(steps)}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{name} = {value!r} must be a step in s or one of {tuple(steps)}") from None


__all__ = ["NAMED_STEPS_S", "resolve_step_s"]
