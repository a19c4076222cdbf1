"""Batched Gymnasium vector environments: ``num_envs`` platoons in ONE compiled dynamics call per step.

The ``vector_entry_point`` of the registered ids, so that
``gymnasium.make_vec("platoon_env/CarPlatoon-v0", num_envs=B)`` (default mode: vector entry point)
steps B platoons together. Sub-environment ``i`` behaves exactly like the single environment
``gymnasium.make(id)`` reset with seed ``seed + i`` (tested). Autoreset mode: ``NEXT_STEP`` (the
Gymnasium default): the step after a sub-environment ended resets it and returns its first
observation with reward 0 and ``terminated = truncated = False``.

``n_processes > 1`` splits the B platoons into that many contiguous groups: the calling process
steps the first group itself and each of ``n_processes - 1`` worker processes steps one other
group (a ``PlatoonVectorEnv`` of its own, sub-environment seeds ``seed + global index``), so the
results equal ``n_processes=1`` bit for bit (tested), but for one case: the car kernel runs the
cars in SIMD blocks of 4, and a platoon whose cars sit in a block of another shape in its group
than in the whole batch (a "packed tail", ``platoon_env/dynamics/car_kernel.py``) may see a tyre
force rounded differently in the last bit (with 2 followers and B = 3 split 2 + 1, say). A step
moves no pickled data: actions, observations, rewards, flags and infos go through shared memory,
and the two sides wake each other through counting semaphores on which they spin for
``spin_window_s`` before blocking (``platoon_env/envs/_vector_workers.py``).
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._validation import ParameterError, check_choice
from ..control import follower_name
from ._vector_workers import WorkerPool, flat_fields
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
        n_processes: how many processes step the B platoons (1..B): the calling process steps the
            first of ``n_processes`` contiguous groups and ``n_processes - 1`` worker processes one
            other group each (the first ``B % n_processes`` groups hold one platoon more). Through
            ``gymnasium.make_vec(id, num_envs=B, n_processes=2)`` (a keyword of the vector entry
            point: ``make_vec`` refuses ``vector_kwargs`` in this mode). ``close()`` stops them.
            The env's ``core`` is then the calling process's group's, its first platoons only.
        spin_window_s: with ``n_processes > 1``, how long each side of a step spins on its
            semaphore (burning its core) before it blocks; a blocked process's wake-up costs a few
            hundred microseconds here, as long as a whole car step. 0 blocks at once; a worker
            idle for longer (the policy's time between steps) blocks until the next command.
        start_method: how the workers start: "forkserver" (the default, as Stable-Baselines3's
            ``SubprocVecEnv``), "spawn" or "fork".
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
        n_processes: int = 1,
        spin_window_s: float = 2e-3,
        start_method: str = "forkserver",
        _index_offset: int = 0,
        **kwargs,
    ) -> None:
        owner = type(self).__name__
        self._pool = None  # set before any check: close() and __del__ work on a half-built env
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ParameterError(f"{owner}.num_envs = {num_envs!r} must be an integer >= 1")
        if (
            isinstance(n_processes, bool)
            or not isinstance(n_processes, (int, np.integer))
            or not 1 <= n_processes <= num_envs
        ):
            raise ParameterError(
                f"{owner}.n_processes = {n_processes!r} must be an integer in 1..num_envs (num_envs = {num_envs})"
            )
        if isinstance(spin_window_s, bool) or not np.isfinite(spin_window_s) or not 0 <= spin_window_s <= 1:
            raise ParameterError(f"{owner}.spin_window_s = {spin_window_s!r} must be a number of seconds in [0, 1]")
        check_choice(owner, "start_method", start_method, ("forkserver", "spawn", "fork"))
        self.n_processes = int(n_processes)
        self._index_offset = int(_index_offset)
        self.config = _config(self.config_class, config, kwargs, owner)
        if render_mode not in (None, "rgb_array"):
            raise ParameterError(
                f"{owner}.render_mode = {render_mode!r} is not one of the allowed values (None, 'rgb_array')"
            )
        self.render_mode = render_mode
        # one rendered frame per control period, in simulated time
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.config.control_period_s}
        self.num_envs = int(num_envs)
        # contiguous groups, the first num_envs % n_processes one platoon larger
        sizes = [len(g) for g in np.array_split(np.arange(self.num_envs), self.n_processes)]
        bounds = np.concatenate([[0], np.cumsum(sizes)]).astype(int).tolist()
        self.groups = list(zip(bounds[:-1], bounds[1:], strict=True))
        group_kwargs = dict(
            learning_follower=learning_follower, config=self.config, max_episode_steps=max_episode_steps
        )
        if self.n_processes > 1:
            # the workers start first (seconds each), the calling process builds its own group meanwhile
            probe = type(self)(1, **group_kwargs)
            template = [("obs", probe._obs()), *flat_fields("info", probe._infos())]
            self._pool = WorkerPool(
                type(self),
                self.groups[1:],
                group_kwargs,
                template,
                probe.single_action_space.shape,
                spin_window_s,
                start_method,
            )
            probe.close()
            try:
                self._group = type(self)(sizes[0], **group_kwargs)
                # the calling process's group only (its first sizes[0] platoons, rendering's
                # platoon 0 among them): the workers' cores live in their processes
                self.core = self._group.core
                self._pool.wait_started()
            except BaseException:
                self._pool.close()
                raise
        else:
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
        if self._pool is not None:
            return self._reset_groups(seeds, options, mask)
        for b in np.flatnonzero(mask):
            if seeds[b] is not None or self._rngs[b] is None:
                self._rngs[b], _ = seeding.np_random(seeds[b])
            self.core.reset_platoon(int(b), self._rngs[b])
        self._autoreset[mask] = False
        self._render_reset()
        return self._obs(), self._infos()

    def _actions(self, actions) -> np.ndarray:
        """The batch's actions as a float array (num_envs, N or 1); raises for a non-finite one
        of a sub-environment that does not autoreset this step (those actions are ignored, in
        next-step autoreset), naming its global index."""
        a = np.asarray(actions, dtype=float).reshape(self.num_envs, self.core.N if self.learner is None else 1)
        bad = ~np.isfinite(a).all(axis=1) & ~self._autoreset
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            names = self.agent_names if self.learner is None else [self.agent_names[self.learner]]
            try:
                check_actions(a[b], names)
            except ValueError as e:
                raise ValueError(f"sub-environment {b + self._index_offset}: {e}") from None
        return a

    def step(self, actions):
        a = self._actions(actions)
        if self._pool is not None:
            return self._step_groups(a)
        core = self.core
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

    # ------------------------------------------------------------------ n_processes > 1
    def _gather(self, own: tuple, views: list[dict], with_step: bool) -> tuple:
        """The whole batch's outputs: the calling process's group's ``own`` outputs followed by
        each worker's (copied out of its shared block)."""
        obs = np.concatenate([own[0], *(v["obs"] for v in views)])
        own_infos = own[-1]
        infos = {}
        for key, value in own_infos.items():
            if isinstance(value, dict):
                infos[key] = {k: np.concatenate([x, *(v[f"info/{key}/{k}"] for v in views)]) for k, x in value.items()}
            else:
                infos[key] = np.concatenate([value, *(v[f"info/{key}"] for v in views)])
        if not with_step:
            return obs, infos
        rewards = np.concatenate([own[1], *(v["rewards"] for v in views)])
        terminated = np.concatenate([own[2], *(v["terminated"] for v in views)])
        truncated = np.concatenate([own[3], *(v["truncated"] for v in views)])
        return obs, rewards, terminated, truncated, infos

    def _run_groups(self, own_call, with_step: bool) -> tuple:
        """The calling process's group's ``own_call()`` while the workers run theirs (already
        sent), then their replies; every reply is collected before an error is raised."""
        try:
            own = own_call()
        except BaseException:
            try:
                self._pool.collect()  # leave no reply pending (the calling process's error wins)
            except Exception:  # noqa: BLE001
                pass
            raise
        return self._gather(own, self._pool.collect(), with_step)

    def _reset_groups(self, seeds: list, options: dict | None, mask: np.ndarray):
        def options_of(start, stop):
            if not options:
                return options
            return {**options, "reset_mask": mask[start:stop]} if "reset_mask" in options else options

        self._check_open()
        self._pool.send_reset(seeds, options_of)
        start, stop = self.groups[0]
        out = self._run_groups(
            lambda: self._group.reset(seed=seeds[start:stop], options=options_of(start, stop)), with_step=False
        )
        self._autoreset[mask] = False
        self._render_reset()
        return out

    def _step_groups(self, a: np.ndarray):
        self._check_open()
        self._pool.send_step(a)
        start, stop = self.groups[0]
        out = self._run_groups(lambda: self._group.step(a[start:stop]), with_step=True)
        self._autoreset = out[2] | out[3]
        self._render_step()
        return out

    def _check_open(self) -> None:
        if self._pool is None or not self._pool.workers:
            raise RuntimeError(f"{type(self).__name__}: the worker processes are stopped (closed env or dead worker)")

    # Gymnasium's close (which calls close_extras), not the mixin's
    close = VectorEnv.close

    def close_extras(self, **kwargs) -> None:
        self._close_rendering()
        if self._pool is not None:
            self._pool.close()
            if getattr(self, "_group", None) is not None:
                self._group.close()

    def __del__(self):
        try:
            if getattr(self, "_pool", None) is not None:
                self._pool.close()
        except Exception:  # noqa: BLE001  (interpreter exit: best effort)
            pass

    def __getstate__(self):
        if getattr(self, "_pool", None) is not None:
            raise TypeError(f"{type(self).__name__} with n_processes > 1 cannot be pickled (it owns worker processes)")
        return super().__getstate__()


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
