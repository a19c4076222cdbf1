"""Baseline and trained policies for the platoon environments (``from agents import ...``).

Every policy is built from a PettingZoo parallel env (``Policy(env)``), then ``reset(seed)`` and
``act(observations) -> actions``; see :mod:`agents.policies` and, for models trained with
``platoon train``, :func:`agents.trained.load_trained_policy`.
"""

from .policies import (
    ACCPolicy,
    AdaptiveLawPolicy,
    PathCACCPolicy,
    PloegCACCPolicy,
    Policy,
    RandomPolicy,
    received_from_observations,
)
from .policies import __all__ as _policies_all
from .trained import TrainedPolicy, load_trained_policy

__all__ = [
    "ACCPolicy",
    "AdaptiveLawPolicy",
    "PathCACCPolicy",
    "PloegCACCPolicy",
    "Policy",
    "RandomPolicy",
    "received_from_observations",
    "TrainedPolicy",
    "load_trained_policy",
]
# the re-exports above are the policies module's public names, no more, no fewer
assert __all__[: len(_policies_all)] == list(_policies_all), "agents.__all__ is out of date with agents.policies"
