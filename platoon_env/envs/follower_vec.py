"""Parameter-sharing vector environments: every follower of every platoon is one slot.

``B`` platoons of ``N`` followers give ``B * N`` slots, each with one follower's observation
(the per-agent observation of the PettingZoo env, ``(D,)``) and one action (``(1,)``), so that ONE
shared network drives every follower, as the PettingZoo design intends. All ``B`` platoons advance
in ONE compiled dynamics call per control step (:class:`~platoon_env.envs.core.PlatoonCore`, as
the batched Gymnasium vector env). Slot ``b * N + i`` is follower ``i + 1`` of platoon ``b``.

Two fronts share the step:

* :class:`FollowerVecEnv` implements Stable-Baselines3's ``VecEnv`` (``step_async`` /
  ``step_wait``, ``reset``, ``seed``, ``get_attr`` / ``set_attr`` / ``env_method``,
  ``env_is_wrapped``): dones per slot, ``info["terminal_observation"]`` and
  ``info["TimeLimit.truncated"]`` at episode ends and the platoon reset in the same step (SB3's
  autoreset), so ``VecNormalize``, ``VecMonitor`` and every SB3 algorithm work on it. Needs the
  ``train`` extra (SB3).
* :class:`FollowerGymVectorEnv` is a Gymnasium ``VectorEnv`` with the ``SAME_STEP`` autoreset
  mode (``infos["final_obs"]`` / ``infos["final_info"]`` with their masks).

``observe_law_action=True`` appends one entry to every slot's observation: the adaptive law's
demand for the coming step as a normalised action (``law_action``; the law runs for every
follower every step, on the state the policy observes), so that a residual policy sees what it
corrects. :func:`agents.trained.load_trained_policy` rebuilds it from the parallel env's
observations.

Joins and leaves (config ``membership_events``, or drawn per episode with
``random_leave_probability`` / ``random_join_probability``): every slot stays, since an SB3 slot cannot leave.
A follower outside its platoon (before it joins, after it leaves) is masked: its observation is
zeros, its reward 0, its action ignored (the adjacent lane's speed loop drives it), its info has
``member`` False (``left_platoon`` / ``joined_platoon`` at its events), and its slot is done only
when the platoon's episode ends; filter on ``info["member"]`` where those samples matter.

Seeding: platoon ``b`` is seeded ``seed + b`` and then runs exactly as the parallel env
``car_platoon_v0.parallel_env(...)`` reset with that seed (and reset without a seed after each
episode, continuing its random stream): the same observations, rewards and ends (tested).

SB3's attribute calls reach the one environment object behind all slots: ``get_attr`` returns its
attribute once per requested index, ``set_attr`` sets it for all slots, ``env_method`` calls the
method once and returns its result once per index.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from .._validation import ParameterError
from ..control import follower_name
from .config import CarPlatoonConfig, PlatoonEnvConfig, TrainPlatoonConfig
from .core import PlatoonCore, check_actions
from .gym_envs import _config


class _FollowerSlots:
    """The step shared by both fronts: B platoons as B * N follower slots, same-step autoreset."""

    config_class: type[PlatoonEnvConfig] = PlatoonEnvConfig

    def _setup(self, n_platoons, config, kwargs, observe_law_action: bool = False) -> None:
        owner = type(self).__name__
        if isinstance(n_platoons, bool) or not isinstance(n_platoons, (int, np.integer)) or n_platoons < 1:
            raise ParameterError(f"{owner}.n_platoons = {n_platoons!r} must be an integer >= 1")
        self.config = _config(self.config_class, config, kwargs, owner)
        self.n_platoons = int(n_platoons)
        self.core = PlatoonCore(self.config, self.n_platoons)
        self.n_followers = self.core.N
        self.n_slots = self.n_platoons * self.n_followers
        if not isinstance(observe_law_action, bool):
            raise ParameterError(f"{owner}.observe_law_action must be True or False, got {observe_law_action!r}")
        self.observe_law_action = observe_law_action
        self._law_now = None  # the adaptive law's demands (B, N) for the coming step, when computed
        clip = float(self.config.obs_clip)
        dim = self.core.obs_dim + (1 if observe_law_action else 0)
        self.slot_observation_space = spaces.Box(-clip, clip, (dim,), np.float32)
        self.slot_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.agent_names = [follower_name(i) for i in range(self.n_followers)]
        self._rngs: list = [None] * self.n_platoons
        self._next_seeds: list = [None] * self.n_platoons

    @property
    def observation_names(self) -> list[str]:
        """Names of one slot's observation entries (the parallel env's per-agent names, then
        ``law_action`` if ``observe_law_action``)."""
        return self.core.observation_names() + (["law_action"] if self.observe_law_action else [])

    def _platoon_seeds(self, seed) -> list:
        if seed is None:
            return [None] * self.n_platoons
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + b for b in range(self.n_platoons)]
        seeds = list(seed)
        if len(seeds) != self.n_platoons:
            raise ParameterError(f"{type(self).__name__}: {len(seeds)} seeds for n_platoons = {self.n_platoons}")
        return seeds

    def _reset_all(self, seeds) -> None:
        for b in range(self.n_platoons):
            if seeds[b] is not None or self._rngs[b] is None:
                self._rngs[b], _ = seeding.np_random(seeds[b])
            self.core.reset_platoon(b, self._rngs[b])
        self._law_now = self.core.law_accel() if self.observe_law_action else None

    def _slot_obs(self) -> np.ndarray:
        o = self.core.obs.reshape(self.n_slots, -1)
        if not self.observe_law_action:
            return o.copy()
        law = self.core.accel_to_action(self._law_now).reshape(self.n_slots, 1).astype(np.float32)
        return np.concatenate([o, law], axis=1)

    def _advance(self, actions, before_restart=None):
        """One control step of every platoon, then the ended platoons restarted; returns per slot
        the observations (after the restarts), the observations before them, rewards,
        terminated, truncated, and the platoons that ended. ``before_restart()`` is called
        before the restarts (for the infos of the ended episodes)."""
        core = self.core
        a = np.asarray(actions, dtype=float)
        if a.size != self.n_slots:
            raise ValueError(
                f"{type(self).__name__}.step: {a.size} actions for {self.n_slots} slots "
                f"({self.n_platoons} platoons x {self.n_followers} followers), one per slot"
            )
        a = a.reshape(self.n_platoons, self.n_followers)
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            try:
                check_actions(a[b], self.agent_names)
            except ValueError as e:
                raise ValueError(
                    f"platoon {b} (slots {b * self.n_followers}..{(b + 1) * self.n_followers - 1}): {e}"
                ) from None
        a = np.clip(a, -1.0, 1.0)
        if core.residual:
            # the law's demands: computed at the end of the last step when observed (the state
            # has not changed since), else now; the law runs once per step either way
            law = self._law_now if self._law_now is not None else core.law_accel()
            # the previous-action observation is the normalised demand, the same in both modes
            core.step(core.demand_from_actions(a, law))
        else:
            core.step(core.action_to_accel(a), actions=a)
        n = self.n_followers
        rewards = core.rewards.reshape(-1).copy()
        terminated = np.repeat(core.terminated, n)
        truncated = np.repeat(core.truncated, n)
        ended = np.flatnonzero(core.terminated | core.truncated)
        self._law_now = core.law_accel() if self.observe_law_action else None
        final = self._slot_obs()
        if before_restart is not None:
            before_restart()
        for b in ended:
            self._restart(b)
        if ended.size and self.observe_law_action:
            # the new episodes' first law step (the law was reset with the platoon)
            self._law_now[ended] = core.law_accel([int(b) for b in ended])[ended]
        obs = self._slot_obs() if ended.size else final.copy()
        return obs, final, rewards, terminated, truncated, ended

    def _slot_infos(self, b: int, terminated: bool, truncated: bool) -> list[dict]:
        infos = self.core.agent_infos(b)
        for i, info in enumerate(infos):
            info["platoon"] = b
            info["agent"] = self.agent_names[i]
            # SB3's marker of a time-limit end (bootstrapped from the terminal observation)
            info["TimeLimit.truncated"] = bool(truncated and not terminated)
        return infos

    def _restart(self, b: int) -> None:
        self.core.reset_platoon(int(b), self._rngs[b])


def _sb3_vec_base():
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError:  # pragma: no cover - the train/dev extras bring SB3

        class VecEnv:  # the Gymnasium front below stays usable without SB3
            def __init__(self, *args, **kwargs):
                raise ImportError("FollowerVecEnv needs Stable-Baselines3: pip install -e '.[train]'")

    return VecEnv


class FollowerVecEnv(_FollowerSlots, _sb3_vec_base()):
    """Stable-Baselines3 ``VecEnv`` of B platoons x N followers (one slot each); see the module
    docstring.

    Args:
        n_platoons: B (>= 1); ``num_envs`` is ``B * n_followers``.
        seed: seed of the first reset (platoon b: ``seed + b``); :meth:`seed` sets the next one.
        config / keyword arguments: the environment configuration (as the parallel env's).
    """

    def __init__(
        self,
        n_platoons: int = 1,
        *,
        config: PlatoonEnvConfig | None = None,
        seed: int | None = None,
        observe_law_action: bool = False,
        **kwargs,
    ) -> None:
        self._setup(n_platoons, config, kwargs, observe_law_action)
        self.render_mode = None
        super().__init__(self.n_slots, self.slot_observation_space, self.slot_action_space)
        self._next_seeds = self._platoon_seeds(seed)
        self._actions = None

    # ------------------------------------------------------------------ VecEnv API
    def seed(self, seed: int | None = None) -> list:
        """Seeds of the next reset: platoon b gets ``seed + b`` (returned once per slot)."""
        if seed is None:
            # as SB3's VecEnv.seed: from NumPy's global state, which SB3's set_random_seed seeds
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))  # noqa: NPY002
        self._next_seeds = self._platoon_seeds(int(seed))
        return [s for s in self._next_seeds for _ in range(self.n_followers)]

    def reset(self) -> np.ndarray:
        self._reset_all(self._next_seeds)
        self._next_seeds = [None] * self.n_platoons
        self.reset_infos = [info for b in range(self.n_platoons) for info in self._slot_infos(b, False, False)]
        return self._slot_obs()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError(f"{type(self).__name__}.step_wait called without step_async")
        actions, self._actions = self._actions, None
        n = self.n_followers
        infos = []

        def collect():
            for b in range(self.n_platoons):
                infos.extend(self._slot_infos(b, bool(self.core.terminated[b]), bool(self.core.truncated[b])))

        obs, final, rewards, terminated, truncated, ended = self._advance(actions, collect)
        for b in ended:
            sl = slice(b * n, (b + 1) * n)
            for k in range(b * n, (b + 1) * n):
                infos[k]["terminal_observation"] = final[k].copy()
            self.reset_infos[sl] = self._slot_infos(b, False, False)
        dones = terminated | truncated
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list:
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        raise NotImplementedError(f"{type(self).__name__} does not render; render the parallel env instead")


class CarFollowerVecEnv(FollowerVecEnv):
    """Car platoons, one slot per follower (SB3 ``VecEnv``)."""

    config_class = CarPlatoonConfig


class TrainFollowerVecEnv(FollowerVecEnv):
    """Train platoons, one slot per follower train (SB3 ``VecEnv``)."""

    config_class = TrainPlatoonConfig


def _gym_vector_base():
    from gymnasium.vector import VectorEnv

    return VectorEnv


class FollowerGymVectorEnv(_FollowerSlots, _gym_vector_base()):
    """Gymnasium ``VectorEnv`` of B platoons x N followers (``num_envs = B * N``), autoreset mode
    ``SAME_STEP``: a slot whose episode ended returns the new episode's first observation, with
    the last one in ``infos["final_obs"]`` (mask ``infos["_final_obs"]``). ``infos`` carries per
    slot ``spacing_error_m``, ``gap_m``, ``collision`` and ``numerical_failure``."""

    def __init__(
        self, n_platoons: int = 1, *, config: PlatoonEnvConfig | None = None, observe_law_action: bool = False, **kwargs
    ) -> None:
        from gymnasium.vector import AutoresetMode
        from gymnasium.vector.utils import batch_space

        self._setup(n_platoons, config, kwargs, observe_law_action)
        self.num_envs = self.n_slots
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
        self.render_mode = None
        self.single_observation_space = self.slot_observation_space
        self.single_action_space = self.slot_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def _infos(self) -> dict:
        core = self.core
        ok = np.ones(self.num_envs, dtype=bool)
        n = self.n_followers
        return {
            "spacing_error_m": np.nan_to_num(core.spacing_error).reshape(-1).copy(),
            "_spacing_error_m": ok,
            "gap_m": np.nan_to_num(core.bumper_gap).reshape(-1).copy(),
            "_gap_m": ok,
            "collision": core.collided.reshape(-1).copy(),
            "_collision": ok,
            "numerical_failure": np.repeat(core.plant.status != 0, n),
            "_numerical_failure": ok,
        }

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        self._reset_all(self._platoon_seeds(seed))
        return self._slot_obs(), self._infos()

    def step(self, actions):
        before = {}
        obs, final, rewards, terminated, truncated, ended = self._advance(actions, lambda: before.update(self._infos()))
        if not ended.size:
            return obs, rewards, terminated, truncated, before
        infos = self._infos()  # the new episodes where a platoon restarted
        n = self.n_followers
        final_obs = np.empty(self.num_envs, dtype=object)
        mask = np.zeros(self.num_envs, dtype=bool)
        for b in ended:
            for k in range(b * n, (b + 1) * n):
                final_obs[k] = final[k].copy()
                mask[k] = True
        infos["final_obs"], infos["_final_obs"] = final_obs, mask
        infos["final_info"], infos["_final_info"] = before, mask
        return obs, rewards, terminated, truncated, infos


class CarFollowerGymVectorEnv(FollowerGymVectorEnv):
    """Car platoons, one slot per follower (Gymnasium ``VectorEnv``)."""

    config_class = CarPlatoonConfig


class TrainFollowerGymVectorEnv(FollowerGymVectorEnv):
    """Train platoons, one slot per follower train (Gymnasium ``VectorEnv``)."""

    config_class = TrainPlatoonConfig


__all__ = [
    "CarFollowerGymVectorEnv",
    "CarFollowerVecEnv",
    "FollowerGymVectorEnv",
    "FollowerVecEnv",
    "TrainFollowerGymVectorEnv",
    "TrainFollowerVecEnv",
]
