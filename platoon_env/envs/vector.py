"""Batched Gymnasium vector environments: ``num_envs`` platoons in ONE compiled dynamics call per step.

The ``vector_entry_point`` of the registered ids, so that
``gymnasium.make_vec("platoon_env/CarPlatoon-v0", num_envs=B)`` (default mode: vector entry point)
steps B platoons together. Sub-environment ``i`` behaves exactly like the single environment
``gymnasium.make(id)`` reset with seed ``seed + i`` (tested). Autoreset mode: ``NEXT_STEP`` (the
Gymnasium default): the step after a sub-environment ended resets it and returns its first
observation with reward 0 and ``terminated = truncated = False``.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._validation import ParameterError
from ..control import follower_name
from .config import CarPlatoonConfig, PlatoonEnvConfig, TrainPlatoonConfig
from .core import PlatoonCore, check_actions
from .gym_envs import _config, learner_index, single_platoon_spaces
from .rendering import RenderingMixin

#: per-platoon infos of a vector step (arrays with a leading num_envs axis)
INFO_KEYS = ("spacing_error_m", "gap_m")


class PlatoonVectorEnv(RenderingMixin, VectorEnv):
    """B platoons stepped together; see the module docstring.

    Args:
        num_envs: B (>= 1).
        learning_follower: None: one policy drives all followers (the ``CarPlatoon-v0`` layout);
            a rank ``1..N``: the single-follower layout (the others run the adaptive law).
        render_mode: "rgb_array" renders sub-environment 0.
        config / keyword arguments: the environment configuration.
        max_episode_steps: ignored unless given (the episode length is ``episode_length_s``).
    """

    config_class: type[PlatoonEnvConfig] = PlatoonEnvConfig
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        learning_follower: int | None = None,
        render_mode: str | None = None,
        config: PlatoonEnvConfig | None = None,
        max_episode_steps: int | None = None,
        **kwargs,
    ) -> None:
        owner = type(self).__name__
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ParameterError(f"{owner}.num_envs = {num_envs!r} must be an integer >= 1")
        self.config = _config(self.config_class, config, kwargs, owner)
        if render_mode not in (None, "rgb_array"):
            raise ParameterError(
                f"{owner}.render_mode = {render_mode!r} is not one of the allowed values (None, 'rgb_array')"
            )
        self.render_mode = render_mode
        # one rendered frame per control period, in simulated time
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.control_period_s}
        self.num_envs = int(num_envs)
        self.core = PlatoonCore(self.config, self.num_envs)
        if max_episode_steps is not None:
            self.core.max_steps = min(self.core.max_steps, int(max_episode_steps))
        n = self.core.N
        self.agent_names = [follower_name(i) for i in range(n)]
        self.learner = None if learning_follower is None else learner_index(owner, learning_follower, n)
        self.single_observation_space, self.single_action_space = single_platoon_spaces(
            self.core, float(self.config.obs_clip), self.learner
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        # the vector env renders sub-environment 0, as an rgb_array (built on the first render())
        self._init_rendering(render_mode, renderer_mode="rgb_array", eager=False)

    # ------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        o = self.core.obs
        return o[:, self.learner].copy() if self.learner is not None else o.reshape(self.num_envs, -1).copy()

    def _infos(self) -> dict:
        core = self.core
        ok = np.ones(self.num_envs, dtype=bool)
        infos = {
            "spacing_error_m": np.nan_to_num(core.spacing_error).copy(),
            "_spacing_error_m": ok,
            "gap_m": np.nan_to_num(core.bumper_gap).copy(),
            "_gap_m": ok,
            "collision": core.collided.any(axis=1),
            "_collision": ok,
            "numerical_failure": core.plant.status != 0,
            "_numerical_failure": ok,
        }
        if self.learner is not None:
            i = self.learner
            infos["reward_terms"] = {k: -v[:, i].copy() for k, v in core.terms.items()}
            infos["_reward_terms"] = ok
        return infos

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every sub-environment (or those of ``options["reset_mask"]``); an int seed gives
        sub-environment i the seed ``seed + i``, a list one seed each."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ParameterError(f"{type(self).__name__}.reset: {len(seeds)} seeds for num_envs = {self.num_envs}")
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool).reshape(self.num_envs)
        for b in np.flatnonzero(mask):
            if seeds[b] is not None or self._rngs[b] is None:
                self._rngs[b], _ = seeding.np_random(seeds[b])
            self.core.reset_platoon(int(b), self._rngs[b])
        self._autoreset[mask] = False
        self._render_reset()
        return self._obs(), self._infos()

    def step(self, actions):
        core = self.core
        n = core.N
        if self.learner is None:
            a = np.asarray(actions, dtype=float).reshape(self.num_envs, n)
        else:
            a = np.asarray(actions, dtype=float).reshape(self.num_envs, 1)
        # the actions of sub-environments that autoreset this step are ignored (next-step
        # autoreset), so only the others must be finite
        bad = ~np.isfinite(a).all(axis=1) & ~self._autoreset
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            names = self.agent_names if self.learner is None else [self.agent_names[self.learner]]
            try:
                check_actions(a[b], names)
            except ValueError as e:
                raise ValueError(f"sub-environment {b}: {e}") from None
        a = np.clip(np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)
        restart = self._autoreset.copy()
        for b in np.flatnonzero(restart):
            core.reset_platoon(int(b), self._rngs[b])
        live = [int(b) for b in np.flatnonzero(~restart)]
        if self.learner is None:
            demand = core.demand_from_actions(a, core.law_accel(live) if core.residual else None)
            acts = core.accel_to_action(demand) if core.residual else a
        else:
            demand = core.law_accel(live)
            acts = core.accel_to_action(demand)
            demand[:, self.learner] = core.demand_from_actions(a[:, 0], demand[:, self.learner])
            if not core.residual:
                acts[:, self.learner] = a[:, 0]
        core.step(demand, actions=acts, skip=restart if restart.any() else None)
        if self.learner is None:
            rewards = core.rewards.sum(axis=1)
        else:
            rewards = core.rewards[:, self.learner].copy()
        terminated = core.terminated.copy()
        truncated = core.truncated.copy()
        rewards[restart] = 0.0
        terminated[restart] = False
        truncated[restart] = False
        self._autoreset = terminated | truncated
        self._render_step()
        return self._obs(), rewards.astype(np.float64), terminated, truncated, self._infos()

    # Gymnasium's close (which calls close_extras), not the mixin's
    close = VectorEnv.close

    def close_extras(self, **kwargs) -> None:
        self._close_rendering()


class CarPlatoonVectorEnv(PlatoonVectorEnv):
    """Batched ``platoon_env/CarPlatoon-v0`` (one policy for all followers)."""

    config_class = CarPlatoonConfig


class TrainPlatoonVectorEnv(PlatoonVectorEnv):
    """Batched ``platoon_env/TrainPlatoon-v0``."""

    config_class = TrainPlatoonConfig


__all__ = [
    "CarPlatoonVectorEnv",
    "PlatoonVectorEnv",
    "TrainPlatoonVectorEnv",
]
