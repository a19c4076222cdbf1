"""The scenario benchmark: named, versioned suites with train / validation / held-out splits
(:mod:`.suites`), and ``platoon evaluate`` (:mod:`.evaluate`)."""

from .suites import (  # noqa: F401
    EMERGENCY_FIELD,
    HELD_OUT_ROUTES,
    HELD_OUT_SEEDS,
    SPLITS,
    SUITES,
    TRAIN_SEEDS,
    VALIDATION_SEEDS,
    Scenario,
    Suite,
    get_suite,
    list_suites,
    route_path,
)

__all__ = [
    "EMERGENCY_FIELD",
    "HELD_OUT_ROUTES",
    "HELD_OUT_SEEDS",
    "SPLITS",
    "SUITES",
    "TRAIN_SEEDS",
    "VALIDATION_SEEDS",
    "Scenario",
    "Suite",
    "get_suite",
    "list_suites",
    "route_path",
]
