"""Baseline policies for the platoon environments (``from agents import ...``).

Every policy is built from a PettingZoo parallel env (``Policy(env)``), then ``reset(seed)`` and
``act(observations) -> actions``; see :mod:`agents.policies`.
"""
from .policies import (  # noqa: F401  (the names of policies.__all__)
    ACCPolicy,
    AdaptiveLawPolicy,
    PathCACCPolicy,
    PloegCACCPolicy,
    Policy,
    RandomPolicy,
    __all__,
    received_from_observations,
)
