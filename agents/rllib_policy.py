"""Policies trained with ``platoon train --backend rllib`` behind the :class:`~agents.policies.Policy`
interface (``platoon evaluate --policy rllib:RUN_DIR_OR_CHECKPOINT``; needs the rllib extra).

The RLModules of the checkpoint (one shared by every follower, or one per follower rank) run on
this process with torch, deterministically (the mean action) unless asked otherwise. Action
modes as for :class:`~agents.trained.TrainedPolicy` (this class is one): a residual policy on an
absolute env runs the adaptive law from the observations and adds its correction.
"""

from __future__ import annotations

import numpy as np

from platoon_env._validation import ParameterError

from .resolve import RLLIB_PREFIX  # noqa: F401 (re-exported)
from .trained import TrainedPolicy


class _ObservationShape:
    """What :class:`TrainedPolicy` reads of a model: its observation space."""

    def __init__(self, space) -> None:
        self.observation_space = space


class RLlibPolicy(TrainedPolicy):
    """RLlib modules (:class:`platoon_env.training.rllib_backend.ModuleActor`) as a policy."""

    name = "rllib"

    def __init__(self, env, actor, meta: dict, deterministic: bool = True) -> None:
        first = actor.modules[actor.module_of_rank[0]]
        super().__init__(
            env,
            _ObservationShape(first.observation_space),
            None,
            action_mode=meta["action_mode"],
            residual_scale_mps2=meta["residual_scale_mps2"],
            family=meta["family"],
            deterministic=deterministic,
        )
        if meta["policies"] == "per_rank" and len(actor.module_of_rank) != self.n:
            raise ParameterError(
                f"rllib policy: trained with one module per rank for {len(actor.module_of_rank)} "
                f"followers, the env has {self.n}"
            )
        if meta["policies"] == "shared":  # one module: any platoon length
            actor.module_of_rank = [actor.module_of_rank[0]] * self.n
        self.actor = actor
        self.meta = meta
        self._live: list[int] = []

    def act(self, observations: dict) -> dict:
        self._live = [i for i, a in enumerate(self.agents) if a in observations]
        return super().act(observations)

    def raw_actions(self, obs: np.ndarray) -> np.ndarray:
        return self.actor.actions(obs, np.asarray(self._live), self.deterministic)


def load_rllib_policy(path, env, deterministic: bool = True) -> RLlibPolicy:
    """The policy of an RLlib run directory or checkpoint on the parallel env ``env``."""
    try:
        import ray.rllib  # noqa: F401

        from platoon_env.training.rllib_backend import load_actor
    except ImportError as e:
        raise ParameterError(
            f"rllib policy {str(path)!r} needs the rllib extra (pip install 'platoon_env[rllib]'): {e}"
        ) from None
    actor, meta = load_actor(path)
    return RLlibPolicy(env, actor, meta, deterministic=deterministic)


__all__ = ["RLLIB_PREFIX", "RLlibPolicy", "load_rllib_policy"]
