"""The parameter-sharing vector env over several processes.

:class:`SubprocFollowerVecEnv` splits ``n_platoons`` platoons evenly over ``n_processes``
worker processes, each holding one :class:`~platoon_env.envs.follower_vec.FollowerVecEnv` (one
compiled call per step in each), and concatenates their slots: it behaves exactly like one
``FollowerVecEnv(n_platoons)`` (platoon ``b`` seeded ``seed + b``; tested), with the dynamics of
the groups running in parallel.
"""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from .._validation import ParameterError


def _worker(remote, parent, family: str, n_platoons: int, config, seed, observe_law_action: bool) -> None:
    parent.close()
    from ..envs import CarFollowerVecEnv, TrainFollowerVecEnv

    cls = CarFollowerVecEnv if family == "car" else TrainFollowerVecEnv
    env = cls(n_platoons, config=config, seed=seed, observe_law_action=observe_law_action)
    try:
        while True:
            cmd, data = remote.recv()
            if cmd == "step":
                env.step_async(data)
                remote.send(env.step_wait())
            elif cmd == "reset":
                obs = env.reset()
                remote.send((obs, env.reset_infos))
            elif cmd == "seed":
                remote.send(env.seed(data))
            elif cmd == "get_attr":
                remote.send(getattr(env, data))
            elif cmd == "set_attr":
                remote.send(setattr(env, data[0], data[1]))
            elif cmd == "env_method":
                name, args, kwargs = data
                remote.send(getattr(env, name)(*args, **kwargs))
            elif cmd == "close":
                remote.close()
                break
            else:  # pragma: no cover
                raise ValueError(cmd)
    except (KeyboardInterrupt, EOFError):  # pragma: no cover - the parent went away
        pass


class SubprocFollowerVecEnv(VecEnv):
    """``n_platoons`` platoons (one slot per follower) over ``n_processes`` processes.

    Args:
        family: "car" or "train".
        n_platoons: B, a multiple of ``n_processes``.
        n_processes: worker processes (>= 1).
        config: the env configuration (a CarPlatoonConfig / TrainPlatoonConfig).
        seed: seed of the first reset (platoon b: ``seed + b``).
        start_method: multiprocessing start method (default "forkserver", as SB3's SubprocVecEnv).
        observe_law_action: as :class:`~platoon_env.envs.follower_vec.FollowerVecEnv`'s.
    """

    def __init__(
        self,
        family: str,
        n_platoons: int,
        n_processes: int,
        config,
        seed: int | None = None,
        start_method: str = "forkserver",
        observe_law_action: bool = False,
    ) -> None:
        if n_processes < 1 or n_platoons % n_processes:
            raise ParameterError(
                f"SubprocFollowerVecEnv: n_platoons = {n_platoons} must be a multiple of "
                f"n_processes = {n_processes} (>= 1)"
            )
        self.per = n_platoons // n_processes
        self.n_platoons = n_platoons
        self.n_followers = config.n_followers
        ctx = mp.get_context(start_method)
        self.remotes, self.processes = [], []
        for k in range(n_processes):
            here, there = ctx.Pipe()
            s = None if seed is None else seed + k * self.per
            p = ctx.Process(
                target=_worker, args=(there, here, family, self.per, config, s, observe_law_action), daemon=True
            )
            p.start()
            there.close()
            self.remotes.append(here)
            self.processes.append(p)
        self.remotes[0].send(("get_attr", "observation_space"))
        obs_space = self.remotes[0].recv()
        self.remotes[0].send(("get_attr", "action_space"))
        act_space = self.remotes[0].recv()
        self.render_mode = None
        self.closed = False
        self._waiting = False
        self.slots_per = self.per * self.n_followers
        super().__init__(n_platoons * self.n_followers, obs_space, act_space)

    def seed(self, seed: int | None = None) -> list:
        if seed is None:
            # as SB3's VecEnv.seed: from NumPy's global state, which SB3's set_random_seed seeds
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))  # noqa: NPY002
        for k, r in enumerate(self.remotes):
            r.send(("seed", int(seed) + k * self.per))
        return [s for r in self.remotes for s in r.recv()]

    def reset(self) -> np.ndarray:
        for r in self.remotes:
            r.send(("reset", None))
        out = [r.recv() for r in self.remotes]
        self.reset_infos = [i for _, infos in out for i in infos]
        return np.concatenate([o for o, _ in out])

    def step_async(self, actions) -> None:
        a = np.asarray(actions).reshape(self.num_envs, -1)
        for k, r in enumerate(self.remotes):
            r.send(("step", a[k * self.slots_per : (k + 1) * self.slots_per]))
        self._waiting = True

    def step_wait(self):
        out = [r.recv() for r in self.remotes]
        self._waiting = False
        obs = np.concatenate([o[0] for o in out])
        rew = np.concatenate([o[1] for o in out])
        dones = np.concatenate([o[2] for o in out])
        infos = []
        for k, o in enumerate(out):
            for info in o[3]:
                info["platoon"] += k * self.per
                infos.append(info)
        return obs, rew, dones, infos

    def close(self) -> None:
        if self.closed:
            return
        if self._waiting:
            for r in self.remotes:
                r.recv()
        for r in self.remotes:
            r.send(("close", None))
        for p in self.processes:
            p.join(timeout=10)
        self.closed = True

    def _groups(self, indices):
        """(remote, count) per worker for the requested slot indices."""
        idx = list(self._get_indices(indices))
        return [(self.remotes[k], sum(1 for i in idx if i // self.slots_per == k)) for k in range(len(self.remotes))]

    def get_attr(self, attr_name: str, indices=None) -> list:
        out = []
        for r, n in self._groups(indices):
            if n:
                r.send(("get_attr", attr_name))
                out += [r.recv()] * n
        return out

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for r in self.remotes:
            r.send(("set_attr", (attr_name, value)))
            r.recv()

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        out = []
        for r, n in self._groups(indices):
            if n:
                r.send(("env_method", (method_name, method_args, method_kwargs)))
                out += [r.recv()] * n
        return out

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        raise NotImplementedError("SubprocFollowerVecEnv does not render")


__all__ = ["SubprocFollowerVecEnv"]
