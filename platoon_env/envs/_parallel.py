"""PettingZoo ParallelEnv base of the car and train platoon environments."""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from .._validation import ParameterError, check_choice
from ..control import follower_name
from .config import PlatoonEnvConfig
from .core import PlatoonCore, check_actions
from .rendering import RenderingMixin

RENDER_MODES = ("human", "rgb_array")


class PlatoonParallelEnv(RenderingMixin, ParallelEnv):
    """Common implementation; see :class:`~platoon_env.envs.car_platoon.CarPlatoonParallelEnv`."""

    config_class: type[PlatoonEnvConfig] = PlatoonEnvConfig
    metadata = {"render_modes": list(RENDER_MODES), "name": "platoon_v0", "is_parallelizable": True, "render_fps": 10}

    def __init__(self, config: PlatoonEnvConfig | None = None, render_mode: str | None = None, **kwargs) -> None:
        if config is None:
            config = self.config_class.from_kwargs(**kwargs)
        elif kwargs:
            raise ParameterError(
                f"{type(self).__name__}: pass either config or keyword arguments, not both (got {sorted(kwargs)})"
            )
        if not isinstance(config, self.config_class):
            raise ParameterError(f"{type(self).__name__}.config must be a {self.config_class.__name__}")
        if render_mode is not None:
            check_choice(type(self).__name__, "render_mode", render_mode, RENDER_MODES)
        self.config = config
        self.render_mode = render_mode
        self.core = PlatoonCore(config, 1)
        # one rendered frame per control period, in simulated time
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.control_period_s}
        self.possible_agents = [follower_name(i) for i in range(config.n_followers)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        clip = float(config.obs_clip)
        self.observation_spaces = {
            a: spaces.Box(-clip, clip, (self.core.obs_dim,), np.float32) for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (1,), np.float32) for a in self.possible_agents}
        self.state_space = spaces.Box(-clip, clip, (self.core.state_dim,), np.float32)
        self._np_random: np.random.Generator | None = None
        self._np_random_seed = None
        self._init_rendering(render_mode)

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def observation_names(self) -> list[str]:
        """Names of the observation entries (the same for every agent)."""
        return self.core.observation_names()

    @property
    def topology(self):
        return self.core.topology

    @property
    def np_random(self) -> np.random.Generator:
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        self.core.reset_platoon(0, self.np_random)
        self.agents = self._members()
        obs = self._obs()
        all_infos = self.core.agent_infos(0)
        infos = {a: all_infos[self._index[a]] for a in self.agents}
        self._render_reset()
        return obs, infos

    def _members(self) -> list[str]:
        """The followers in the platoon now (all without ``membership_events``), in name order."""
        if not self.core.membership_changes:
            return list(self.possible_agents)
        member = self.core.membership.member[0]
        return [a for a in self.possible_agents if member[self._index[a] + 1]]

    def _obs(self, agents=None) -> dict:
        # one copy of the platoon's rows: each agent's observation is a row of it, apart from the
        # env's buffer that the next step overwrites
        rows = self.core.obs[0].copy()
        return {a: rows[self._index[a]] for a in (self.agents if agents is None else agents)}

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError(f"{type(self).__name__}.step called after the episode ended; call reset()")
        core = self.core
        act = self._fast_actions(actions)
        if act is not None and not core.residual:
            if core.step_actions(act):
                return self._finish_step()  # the usual case: checked, converted and run in one go
            act = None  # an action is not finite: named below
        if act is None or not math.isfinite(float(act.sum())):
            act = self._checked_actions(actions)
        rows = act.reshape(1, core.N)  # the core's (B, N) with B = 1
        if core.residual:
            # the previous-action observation is the normalised demand, the same in both modes
            core.step(core.demand_from_actions(rows, core.law_accel([0])))
        else:
            core.step(core.action_to_accel(rows), actions=rows)
        return self._finish_step()

    def _fast_actions(self, actions: dict) -> np.ndarray | None:
        """The actions as the core's (1, N) rows when they are exactly one number per live agent
        (the usual case, in one array operation; the core checks that they are finite and clips
        them to [-1, 1]); None otherwise, for :meth:`_checked_actions` to name what is wrong."""
        n = self.core.N
        if len(actions) != len(self.agents) or len(self.agents) != n:
            return None
        try:
            act = np.array([actions[a] for a in self.possible_agents], dtype=float)
        except (KeyError, ValueError, TypeError):
            return None
        if act.size != n:
            return None
        return act.reshape(1, n)

    def _checked_actions(self, actions: dict) -> np.ndarray:
        n = self.core.N
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(
                f"{type(self).__name__}.step: no action for {', '.join(missing)}; every live agent "
                f"needs one ({self.agents})"
            )
        act = np.zeros(n)
        for a, val in actions.items():
            if a not in self._index:
                raise ParameterError(f"{type(self).__name__}.step: unknown agent {a!r}; agents: {self.agents}")
            arr = np.asarray(val, dtype=float).reshape(-1)
            if arr.size != 1:
                raise ValueError(f"action of {a} must be one number (shape (1,)), got shape {np.shape(val)}")
            check_actions(arr, [a])
            act[self._index[a]] = arr[0]
        return np.clip(act, -1.0, 1.0)

    def _finish_step(self):
        core = self.core
        term, trunc = bool(core.terminated[0]), bool(core.truncated[0])
        all_infos = core.agent_infos(0)
        if not core.membership_changes:
            # every follower is an agent from reset to the episode's end, in index order: the
            # dicts straight from the core's rows
            agents = self.agents
            obs = dict(zip(agents, core.obs[0].copy(), strict=True))
            rewards = dict(zip(agents, core.rewards[0].tolist(), strict=True))
            terminations = dict.fromkeys(agents, term)
            truncations = dict.fromkeys(agents, trunc)
            infos = dict(zip(agents, all_infos, strict=True))
            self._render_step()
            if term or trunc:
                self.agents = []
            return obs, rewards, terminations, truncations, infos
        # joins and leaves: a leaver's last step terminates it (info "left_platoon"), a joiner
        # appears with its first observation (info "joined_platoon")
        agents = self.agents
        members = self._members()
        left = {a for a in agents if a not in members}
        agents = agents + [a for a in members if a not in agents]
        obs = self._obs(agents)
        reward_list = core.rewards[0].tolist()
        rewards = {a: reward_list[self._index[a]] for a in agents}
        terminations = {a: term or a in left for a in agents}
        truncations = {a: trunc for a in agents}
        infos = {a: all_infos[self._index[a]] for a in agents}
        self._render_step()
        if term or trunc:
            self.agents = []
        else:
            self.agents = [a for a in agents if a not in left]
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state for centralised critics (see :meth:`PlatoonCore.global_state`)."""
        return self.core.global_state(0)
