"""Gymnasium environments: one policy drives every follower (flat Box spaces), or one learning
follower among followers that run the adaptive law.

Registered on ``import platoon_env`` as ``platoon_env/CarPlatoon-v0``, ``platoon_env/TrainPlatoon-v0``,
``platoon_env/CarPlatoonSingleFollower-v0`` and ``platoon_env/TrainPlatoonSingleFollower-v0``, each
with a batched ``vector_entry_point`` (:mod:`platoon_env.envs.vector`).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._validation import ParameterError, check_choice, check_range
from ..control import follower_name
from .car_platoon import _COMMON_DOC
from .config import CarPlatoonConfig, PlatoonEnvConfig, TrainPlatoonConfig
from .core import PlatoonCore, check_actions
from .rendering import RenderingMixin

RENDER_MODES = ("human", "rgb_array")


def _config(cls, config, kwargs, owner):
    if config is None:
        return cls.from_kwargs(**kwargs)
    if kwargs:
        raise ParameterError(f"{owner}: pass either config or keyword arguments, not both (got {sorted(kwargs)})")
    if not isinstance(config, cls):
        raise ParameterError(f"{owner}.config must be a {cls.__name__}, got {type(config).__name__}")
    return config


def learner_index(owner: str, learning_follower, n_followers: int) -> int:
    """Array index of the learning follower from its 1-based rank (a named error if outside)."""
    if isinstance(learning_follower, bool) or not isinstance(learning_follower, (int, np.integer)):
        raise ParameterError(
            f"{owner}.learning_follower must be an integer rank in [1, {n_followers}], got {learning_follower!r}"
        )
    check_range(owner, "learning_follower", learning_follower, 1, n_followers)
    return int(learning_follower) - 1


def single_platoon_spaces(core: PlatoonCore, obs_clip: float, learner: int | None):
    """Observation and action space of one platoon: all followers' observations concatenated
    and one action each, or (``learner`` set) that follower's alone."""
    n = core.N if learner is None else 1
    return (spaces.Box(-obs_clip, obs_clip, (n * core.obs_dim,), np.float32), spaces.Box(-1.0, 1.0, (n,), np.float32))


class _PlatoonGymEnv(RenderingMixin, gym.Env):
    config_class: type[PlatoonEnvConfig] = PlatoonEnvConfig
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(
        self,
        render_mode: str | None = None,
        config: PlatoonEnvConfig | None = None,
        learning_follower: int | None = None,
        **kwargs,
    ) -> None:
        owner = type(self).__name__
        self.config = _config(self.config_class, config, kwargs, owner)
        if render_mode is not None:
            check_choice(owner, "render_mode", render_mode, RENDER_MODES)
        self.render_mode = render_mode
        self.core = PlatoonCore(self.config, 1)
        # one rendered frame per control period, in simulated time
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.control_period_s}
        self._law_cache = None
        n = self.core.N
        self.agent_names = [follower_name(i) for i in range(n)]
        self.learner = None if learning_follower is None else learner_index(owner, learning_follower, n)
        self.observation_space, self.action_space = single_platoon_spaces(
            self.core, float(self.config.obs_clip), self.learner
        )
        self._init_rendering(render_mode)

    @property
    def observation_names(self) -> list[str]:
        names = self.core.observation_names()
        if self.learner is not None:
            return names
        return [f"{a}.{k}" for a in self.agent_names for k in names]

    def _obs(self) -> np.ndarray:
        o = self.core.obs[0]
        return o[self.learner].copy() if self.learner is not None else o.reshape(-1).copy()

    def _info(self, reset: bool = False) -> dict:
        info = self.core.platoon_info(0)  # platoon-wide arrays, the same in every variant
        if self.learner is not None:
            info["learner"] = self.core.agent_info(0, self.learner)
        if reset:  # the episode's drawn conditions, fixed for the episode: given once
            info["episode_setup"] = dict(self.core.episode[0])
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._law_cache = None
        self.core.reset_platoon(0, self.np_random)
        self._render_reset()
        if self.render_mode == "human":
            self.render()
        return self._obs(), self._info(reset=True)

    def step(self, action):
        core = self.core
        if self.learner is None:
            a = check_actions(np.asarray(action, dtype=float).reshape(core.N), self.agent_names)
            a = np.clip(a, -1.0, 1.0)
            demand = core.demand_from_actions(a, self._law_demand() if core.residual else None)
            acts = core.accel_to_action(demand) if core.residual else a
        else:
            a = check_actions(np.asarray(action, dtype=float).reshape(1), [self.agent_names[self.learner]])
            a = np.clip(a, -1.0, 1.0)
            demand = self._law_demand()
            demand[self.learner] = core.demand_from_actions(a, demand[self.learner : self.learner + 1])[0]
            acts = core.accel_to_action(demand)
            if not core.residual:
                acts[self.learner] = a[0]
        core.step(demand[None, :], actions=acts[None, :])
        reward = float(core.rewards[0].sum() if self.learner is None else core.rewards[0, self.learner])
        terminated = bool(core.terminated[0])
        if self.learner is not None and core.membership_changes and core.left[0, self.learner]:
            # the learner left the platoon: its task ends here, as PettingZoo terminates a leaver
            terminated = True
        self._render_step()
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, bool(core.truncated[0]) and not terminated, self._info()

    def _law_demand(self) -> np.ndarray:
        """The adaptive law's demands (N,) for the current step, computed once per step (the law
        integrates its adaptive gains when it runs): :meth:`baseline_action` and :meth:`step`
        share them."""
        core = self.core
        step = int(core.steps[0])
        if self._law_cache is None or self._law_cache[0] != step:
            self._law_cache = (step, core.law_accel([0])[0].copy())
        return self._law_cache[1].copy()

    def baseline_action(self) -> np.ndarray:
        """The adaptive spacing law's action for what this env's policy drives (all followers,
        or the learning one), normalised like the action space: the baseline to compare a learned
        policy with. Calling it any number of times per step changes nothing."""
        if self.core.residual:  # the law itself: no correction
            acts = np.zeros(self.core.N, dtype=np.float32)
        else:
            acts = np.clip(self.core.accel_to_action(self._law_demand()), -1.0, 1.0).astype(np.float32)
        return acts if self.learner is None else acts[self.learner : self.learner + 1]

    def state(self) -> np.ndarray:
        return self.core.global_state(0)


_GYM_DOC = """
    ## Gymnasium spaces

    ``CarPlatoon-v0`` / ``TrainPlatoon-v0``: observation ``Box(-obs_clip, obs_clip, (N * D,), float32)``, the
    N followers' observations (below) concatenated in rank order; action ``Box(-1, 1, (N,), float32)``, one
    normalised demand per follower; reward: the sum of the followers' rewards. The single-follower
    variants (``learning_follower``, rank 1..N, default 1): observation ``(D,)`` and action ``(1,)`` of that
    follower, reward its own; every other follower runs the adaptive spacing law
    (:class:`~platoon_env.control.AdaptiveSpacingLaw`, the simulation driver's controller) on what its
    topology lets it receive. ``info`` carries the platoon's spacing errors and gaps (arrays, every
    variant) and, in the single-follower variants, the learner's physical quantities under
    ``"learner"``; the reset's ``info`` also has the episode's drawn conditions under
    ``"episode_setup"`` (start, drive mode, limit scaling, masses, surface, delay). With
    ``membership_events``, a single-follower episode terminates at the step where the learner
    leaves the platoon (``info["learner"]["left_platoon"]``); a learner that joins later drives in
    the adjacent lane until its join whatever its action, with a zero observation and reward 0.
    Arguments:
    ``render_mode`` plus the config fields as keyword arguments (or ``config=``).
"""


class CarPlatoonEnv(_PlatoonGymEnv):
    __doc__ = (
        """Car platoon, one policy for all followers (``platoon_env/CarPlatoon-v0``).

    ## Description

    The car platoon of :class:`~platoon_env.envs.car_platoon.CarPlatoonParallelEnv` (leader under cruise
    control on the built-in road, 5 multibody followers 12 m apart, 0.1 s control period, 60 s episodes)
    as a single-agent Gymnasium environment. ``platoon_env/CarPlatoonSingleFollower-v0`` is this class
    registered with ``learning_follower=1``: only the follower of that rank is the policy's, the others
    run the adaptive spacing law.
"""
        + _GYM_DOC
        + _COMMON_DOC
    )
    config_class = CarPlatoonConfig

    def __init__(
        self,
        render_mode: str | None = None,
        config: CarPlatoonConfig | None = None,
        learning_follower: int | None = None,
        **kwargs,
    ) -> None:
        super().__init__(render_mode=render_mode, config=config, learning_follower=learning_follower, **kwargs)


class TrainPlatoonEnv(_PlatoonGymEnv):
    __doc__ = (
        """Train platoon (virtual coupling), one policy for all follower trains (``platoon_env/TrainPlatoon-v0``).

    ## Description

    The train platoon of :class:`~platoon_env.envs.train_platoon.TrainPlatoonParallelEnv` (leader metro
    train under cruise control, 2 follower trains of 6 carriages, 49 m carriage-centre spacing) as a
    single-agent Gymnasium environment. ``platoon_env/TrainPlatoonSingleFollower-v0`` is this class
    registered with ``learning_follower=1``.
"""
        + _GYM_DOC
        + _COMMON_DOC
    )
    config_class = TrainPlatoonConfig

    def __init__(
        self,
        render_mode: str | None = None,
        config: TrainPlatoonConfig | None = None,
        learning_follower: int | None = None,
        **kwargs,
    ) -> None:
        super().__init__(render_mode=render_mode, config=config, learning_follower=learning_follower, **kwargs)


__all__ = ["CarPlatoonEnv", "TrainPlatoonEnv"]
