"""The platoon PettingZoo parallel envs as RLlib ``MultiAgentEnv`` s (needs the rllib extra)."""

from __future__ import annotations

from ray.rllib.env.multi_agent_env import MultiAgentEnv

from .._validation import ParameterError


class PlatoonMultiAgentEnv(MultiAgentEnv):
    """A platoon PettingZoo parallel env as an RLlib ``MultiAgentEnv`` (new API stack).

    ``env_config``: ``{"family": "car" | "train", "config": CarPlatoonConfig | TrainPlatoonConfig,
    "infos": bool}``. Written here instead of RLlib's ``ParallelPettingZooEnv`` wrapper, which
    resets the env without a seed in its constructor and calls ``render(self.render_mode)`` on an
    env whose ``render()`` takes no argument.

    Every follower is an agent; all of them act at every step and the episode ends for all at
    once, so the step at termination or truncation returns the final observation and reward of
    every agent (RLlib's episodes bootstrap the value at truncation from that observation). The
    env is not reset here: the env runner's first ``reset(seed=...)`` seeds it (RLlib passes
    ``config.seed + worker_index``, plus the index within the runner's vector of envs); later
    resets continue the env's own random stream, so a seeded run repeats. ``infos = False`` (the
    default) returns no per-agent info dicts: RLlib would copy them into its episodes every step
    without using them.
    """

    def __init__(self, env_config: dict | None = None) -> None:
        super().__init__()
        env_config = dict(env_config or {})
        family = env_config.get("family", "car")
        from .. import car_platoon_v0, train_platoon_v0

        module = {"car": car_platoon_v0, "train": train_platoon_v0}.get(family)
        if module is None:
            raise ParameterError(f"PlatoonMultiAgentEnv: family = {family!r}; allowed: car, train")
        config = env_config.get("config")
        self.par_env = module.parallel_env(config=config) if config is not None else module.parallel_env()
        self.keep_infos = bool(env_config.get("infos", False))
        self.possible_agents = list(self.par_env.possible_agents)
        self.agents = list(self.possible_agents)
        self.observation_spaces = {a: self.par_env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.par_env.action_space(a) for a in self.possible_agents}
        self.render_mode = self.par_env.render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = self.par_env.reset(seed=seed, options=options)
        self.agents = list(self.par_env.agents)
        return obs, (infos if self.keep_infos else {})

    def step(self, action_dict: dict):
        obs, rewards, terminateds, truncateds, infos = self.par_env.step(action_dict)
        self.agents = list(self.par_env.agents)
        done = bool(terminateds) and all(terminateds.values())
        terminateds["__all__"] = done
        truncateds["__all__"] = not done and bool(truncateds) and all(truncateds.values())
        return obs, rewards, terminateds, truncateds, (infos if self.keep_infos else {})

    def render(self):
        return self.par_env.render()

    def close(self) -> None:
        self.par_env.close()


__all__ = ["PlatoonMultiAgentEnv"]
