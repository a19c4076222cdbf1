"""Training on a mixture of conditions: the platoons of one parameter-sharing VecEnv split over
several env configurations (e.g. the conditions of scenario suites' ``train`` split).

:class:`MixtureFollowerVecEnv` holds one :class:`~platoon_env.envs.follower_vec.FollowerVecEnv`
per condition (one compiled dynamics call per condition and step) and concatenates their slots,
so that one shared network learns under every condition at once (e.g. actuator lag with a jerk
limit next to degraded V2V). Platoon ``b`` of the mixture (the conditions' platoons in order) is
seeded ``seed + b``, as in one ``FollowerVecEnv``; every condition must give the same observation
layout (the same family, number of followers and observation options).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from .._validation import ParameterError


class MixtureFollowerVecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``parts = [(config, n_platoons), ...]``: the slots of part 0, then of
    part 1, ...

    Args:
        family: "car" or "train".
        parts: (env configuration, number of platoons >= 1) per condition.
        seed: seed of the first reset (platoon b of the mixture: ``seed + b``).
        observe_law_action: as :class:`~platoon_env.envs.follower_vec.FollowerVecEnv`'s.
    """

    def __init__(self, family: str, parts, seed: int | None = None, observe_law_action: bool = False) -> None:
        from ..envs import CarFollowerVecEnv, TrainFollowerVecEnv

        cls = CarFollowerVecEnv if family == "car" else TrainFollowerVecEnv
        parts = list(parts)
        if not parts:
            raise ParameterError(f"{type(self).__name__}: parts must hold at least one (config, n_platoons)")
        self.envs = []
        offset = 0
        for config, n in parts:
            self.envs.append(
                cls(
                    n,
                    config=config,
                    seed=None if seed is None else seed + offset,
                    observe_law_action=observe_law_action,
                )
            )
            offset += n
        first = self.envs[0]
        for k, env in enumerate(self.envs[1:], 1):
            if env.observation_names != first.observation_names:
                raise ParameterError(
                    f"{type(self).__name__}: part {k}'s observation layout differs from part 0's "
                    f"({len(env.observation_names)} against {len(first.observation_names)} "
                    "entries): every condition needs the same observation options"
                )
        self.n_followers = first.n_followers
        self.n_platoons = offset
        self.observation_names = first.observation_names
        self._bounds = np.cumsum([0] + [e.num_envs for e in self.envs])
        self.render_mode = None
        super().__init__(int(self._bounds[-1]), first.observation_space, first.action_space)

    @property
    def configs(self) -> list:
        """The env configuration of each part."""
        return [e.config for e in self.envs]

    def _part_indices(self, indices):
        """(part, local indices) pairs covering the global slot indices."""
        idx = np.asarray(list(self._get_indices(indices)), dtype=int)
        part = np.searchsorted(self._bounds, idx, side="right") - 1
        return [(k, (idx[part == k] - self._bounds[k]).tolist()) for k in np.unique(part)]

    def seed(self, seed: int | None = None) -> list:
        if seed is None:
            # as SB3's VecEnv.seed: from NumPy's global state, which SB3's set_random_seed seeds
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))  # noqa: NPY002
        out, offset = [], 0
        for env in self.envs:
            out += env.seed(int(seed) + offset)
            offset += env.n_platoons
        return out

    def reset(self) -> np.ndarray:
        obs = [env.reset() for env in self.envs]
        self.reset_infos = [i for env in self.envs for i in env.reset_infos]
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        for k, env in enumerate(self.envs):
            env.step_async(actions[self._bounds[k] : self._bounds[k + 1]])

    def step_wait(self):
        obs, rew, dones, infos = [], [], [], []
        for env in self.envs:
            o, r, d, i = env.step_wait()
            obs.append(o), rew.append(r), dones.append(d), infos.extend(i)
        self.reset_infos = [i for env in self.envs for i in env.reset_infos]
        return np.concatenate(obs), np.concatenate(rew), np.concatenate(dones), infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [v for k, local in self._part_indices(indices) for v in self.envs[k].get_attr(attr_name, local)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for k, local in self._part_indices(indices):
            self.envs[k].set_attr(attr_name, value, local)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [
            v
            for k, local in self._part_indices(indices)
            for v in self.envs[k].env_method(method_name, *method_args, indices=local, **method_kwargs)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        raise NotImplementedError(f"{type(self).__name__} does not render; render the parallel env instead")


__all__ = ["MixtureFollowerVecEnv"]
