"""Baseline policies for the PettingZoo platoon environments.

One interface: ``policy = Policy(env)`` (a ``platoon_env.car_platoon_v0`` or ``train_platoon_v0``
parallel env), ``policy.reset(seed)`` at the start of every episode, and
``actions = policy.act(observations)`` every step (``observations``: the env's dict agent -> array;
``actions``: dict agent -> ``float32`` array of shape (1,)).

What a policy may use: the observations (per follower, as the env documents them), and the env's
static configuration, which a deployed controller would also know: the topology, the spacing
policy, the observation scales and layout (``env.observation_names``) and the action scaling (the
drive mode's maximum acceleration and deceleration). Nothing else: no true state, no infos.

The classical controllers (:mod:`platoon_env.control`) take a
:class:`~platoon_env.control.Received`; :func:`received_from_observations` rebuilds it from the
observations in each follower's own frame (its own position taken as 0: the controllers only use
position differences), so they run unchanged. Their acceleration demand becomes the action
``a / max_accel`` (``a >= 0``) or ``a / max_decel`` (clipped to [-1, 1]).
"""

from __future__ import annotations

import numpy as np

from platoon_env.control import (
    ACC,
    AdaptiveLawParams,
    AdaptiveSpacingLaw,
    ConstantSpacing,
    ConstantTimeHeadway,
    PathCACC,
    PloegCACC,
    Received,
)


class Policy:
    """Base class: the observation decoding shared by every baseline."""

    name = "policy"

    def __init__(self, env) -> None:
        env = getattr(env, "unwrapped", env)
        if not hasattr(env, "core") or not hasattr(env, "possible_agents"):
            raise TypeError(f"{type(self).__name__} needs a platoon_env parallel env, got {type(env).__name__}")
        self.env = env
        core = env.core
        self.agents = list(env.possible_agents)
        self.n = len(self.agents)
        self.topology = core.topology
        self.policy = core.policy  # spacing policy on the controller coordinate
        self.gap_policy = core.gap_policy  # spacing policy of the observed spacing error
        self.cfg = env.config
        self.dt = self.cfg.control_period_s
        self.max_accel, self.max_decel = core.max_accel, core.max_decel
        self.names = env.observation_names
        self._col = {k: i for i, k in enumerate(self.names)}
        self.slot_offsets = core.slot_offsets
        self.rng = np.random.default_rng()

    #: mixed into the seed, so that a policy seeded like its env draws a stream of its own
    #: (``default_rng(seed)`` is the very stream the env's ``np_random`` draws from)
    SEED_TAG = 0x504F4C

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(None if seed is None else [int(seed), self.SEED_TAG])

    def act(self, observations: dict) -> dict:
        raise NotImplementedError

    # ------------------------------------------------------------------ helpers
    def _matrix(self, observations: dict) -> np.ndarray:
        """(N, D) float64 observation matrix in rank order (zeros for absent agents)."""
        d = len(self.names)
        m = np.zeros((self.n, d))
        for i, a in enumerate(self.agents):
            if a in observations:
                m[i] = np.asarray(observations[a], dtype=float)
        return m

    def _actions(self, accel, observations: dict) -> dict:
        a = np.asarray(accel, dtype=float)
        act = np.clip(np.where(a >= 0.0, a / self.max_accel, a / self.max_decel), -1.0, 1.0)
        act = np.nan_to_num(act)
        return {ag: np.array([act[i]], dtype=np.float32) for i, ag in enumerate(self.agents) if ag in observations}

    def received(self, observations: dict) -> Received:
        return received_from_observations(self, self._matrix(observations))


def received_from_observations(p: Policy, obs: np.ndarray) -> Received:
    """Rebuild :class:`~platoon_env.control.Received` (N followers) from the observation matrix.

    Each follower's row is in its own frame: own position 0, the leader and neighbours at
    ``position error + desired offset``; entries without a link are NaN; ``gap_m`` is the
    range-sensor gap (observed spacing error + desired gap), ``age_s`` the data ages.
    """
    cfg, c = p.cfg, p._col
    ps, vs, rvs, acs, ags = (
        cfg.position_scale_m,
        cfg.speed_scale_mps,
        cfg.relative_speed_scale_mps,
        cfg.accel_scale_mps2,
        cfg.age_scale_s,
    )
    n = obs.shape[0]  # p.n, or the members (rank order) under joins and leaves
    v = obs[:, c["speed"]] * vs
    a = obs[:, c["accel"]] * acs
    own = np.stack([np.zeros(n), v, a], axis=1)
    gap = obs[:, c["spacing_error"]] * ps + p.gap_policy.desired_gap(v)
    gap_rate = obs[:, c["gap_rate"]] * rvs
    rank = np.arange(1, n + 1, dtype=float)
    leader = np.full((n, 3), np.nan)
    age = np.full((n, n + 1), np.nan)
    pin = obs[:, c["leader_mask"]] > 0.5
    off = p.policy.offset_behind_leader(rank, v)
    leader[pin, 0] = obs[pin, c["leader_position_error"]] * ps + off[pin]
    leader[pin, 1] = v[pin] + obs[pin, c["leader_relative_speed"]] * rvs
    leader[pin, 2] = obs[pin, c["leader_accel"]] * acs
    age[pin, 0] = obs[pin, c["leader_age"]] * ags
    nb = np.full((n, n, 3), np.nan)
    for o in p.slot_offsets:
        key = f"rank{o:+d}_"
        ok = obs[:, c[key + "mask"]] > 0.5
        i = np.flatnonzero(ok)
        j = i + o
        rel_v = obs[i, c[key + "relative_speed"]] * rvs
        v_rear = v[i] if o < 0 else v[i] + rel_v
        d = p.policy.pair_offset(np.full(i.size, -float(o)), v_rear)
        nb[i, j, 0] = obs[i, c[key + "position_error"]] * ps + d
        nb[i, j, 1] = v[i] + rel_v
        nb[i, j, 2] = obs[i, c[key + "accel"]] * acs
        age[i, j + 1] = obs[i, c[key + "age"]] * ags
    return Received(own=own, neighbours=nb, leader=leader, gap_m=gap, gap_rate_mps=gap_rate, age_s=age)


class _ControllerPolicy(Policy):
    """A :mod:`platoon_env.control` follower controller driven from the observations."""

    def __init__(self, env) -> None:
        super().__init__(env)
        if self.cfg.action_mode != "absolute":
            from platoon_env._validation import ParameterError

            raise ParameterError(
                f"{type(self).__name__} drives absolute demands: the env's action_mode must be "
                f"'absolute', got {self.cfg.action_mode!r} (in residual mode action 0 is the "
                "adaptive law)"
            )
        self.controller = self._make()

    def _make(self):
        raise NotImplementedError

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.controller = self._make()
        self._by_rank = None

    def accel(self, observations: dict) -> np.ndarray:
        """Acceleration demands (N,) [m/s^2] (before the action scaling)."""
        if self.cfg.membership_events or self.cfg.random_membership:
            return self._member_accel(observations)
        return self.controller.step(self.received(observations), self.dt)

    def _member_accel(self, observations: dict) -> np.ndarray:
        """With joins and leaves: the members' rows in rank order (each agent's ``rank``
        observation; a follower outside has a zero row), the controller of the members (its
        ``remove_follower`` / ``insert_follower`` at each change, as the simulation driver's:
        a joiner gets fresh state, every other follower keeps its own), the demands back to the
        agents; followers outside get 0."""
        full = self._matrix(observations)
        rank = np.rint(full[:, self._col["rank"]] * self.n).astype(int)  # 0: outside (a zero row)
        by_rank = sorted((i for i in range(self.n) if rank[i] > 0), key=lambda i: rank[i])
        ctl = self.controller
        cur = getattr(self, "_by_rank", None)
        if cur is None:  # the first step: the controller of the members at the start
            cur = list(range(self.n))
            for i in range(self.n - 1, -1, -1):
                if i not in by_rank:
                    ctl.remove_follower(i)
                    cur.remove(i)
        for i in [i for i in cur if i not in by_rank]:  # leavers
            ctl.remove_follower(cur.index(i))
            cur.remove(i)
        for r, i in enumerate(by_rank):  # joiners, at their rank
            if i not in cur:
                ctl.insert_follower(r)
                cur.insert(r, i)
        self._by_rank = cur
        u_rank = ctl.step(received_from_observations(self, full[by_rank]), self.dt)
        u = np.zeros(self.n)
        u[by_rank] = u_rank
        return u

    def act(self, observations: dict) -> dict:
        return self._actions(self.accel(observations), observations)


class AdaptiveLawPolicy(_ControllerPolicy):
    """The paper's fully distributed adaptive spacing law
    (:class:`~platoon_env.control.AdaptiveSpacingLaw`, with the gains the simulation driver uses
    for the multibody vehicles, ``platoon_env.control.MULTIBODY_LAW_PARAMS``: double-integrator
    design) on the env's topology and spacing policy. Its adaptive
    gains ``c_i, beta_i`` are the policy's state (``reset`` restores them). Reads, per follower,
    its own speed, the leader slot (if pinned) and the neighbour slots the topology links, with
    their ages (delay compensation). Driving the env with it reproduces
    :func:`platoon_env.simulate.simulate_car_platoon` (tests/envs)."""

    name = "adaptive"

    def __init__(self, env, params: AdaptiveLawParams | None = None) -> None:
        if params is None:
            from platoon_env.control import MULTIBODY_LAW_PARAMS

            params = MULTIBODY_LAW_PARAMS
        if not isinstance(params, AdaptiveLawParams):
            raise TypeError(f"AdaptiveLawPolicy.params must be an AdaptiveLawParams, got {type(params).__name__}")
        self.params = params
        super().__init__(env)

    def _make(self):
        return AdaptiveSpacingLaw(self.topology, self.policy, self.params)

    @property
    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """Current adaptive gains ``(c, beta)`` per follower."""
        return self.controller.c.copy(), self.controller.beta.copy()


class ACCPolicy(_ControllerPolicy):
    """Adaptive cruise control (:class:`~platoon_env.control.ACC`): own range sensor only. Time
    headway: the env's CTH policy if it has one, else ``headway_s`` (1.2 s) with the env's spacing
    as standstill distance."""

    name = "acc"

    def __init__(self, env, headway_s: float = 1.2, lambda_per_s: float = 0.4) -> None:
        self.headway_s, self.lambda_per_s = headway_s, lambda_per_s
        super().__init__(env)

    def _make(self):
        g = self.gap_policy
        pol = (
            g
            if isinstance(g, ConstantTimeHeadway) and g.headway_s > 0
            else ConstantTimeHeadway(standstill_m=g.standstill_m, headway_s=self.headway_s)
        )
        return ACC(self.topology, pol, self.lambda_per_s)


class PathCACCPolicy(_ControllerPolicy):
    """California PATH CACC (:class:`~platoon_env.control.PathCACC`) at the env's constant spacing;
    needs a topology in which every follower receives from the leader (PLF, BDL, TPLF)."""

    name = "path"

    def _make(self):
        g = self.gap_policy
        spacing = g.spacing_m if isinstance(g, ConstantSpacing) else g.standstill_m
        return PathCACC(self.topology, ConstantSpacing(spacing))


class PloegCACCPolicy(_ControllerPolicy):
    """Ploeg's CACC (:class:`~platoon_env.control.PloegCACC`): time headway (the env's CTH policy,
    or ``headway_s`` = 0.7 s with the env's spacing as standstill distance), predecessor
    acceleration fed forward."""

    name = "ploeg"

    def __init__(self, env, headway_s: float = 0.7) -> None:
        self.headway_s = headway_s
        super().__init__(env)

    def _make(self):
        g = self.gap_policy
        pol = (
            g
            if isinstance(g, ConstantTimeHeadway) and g.headway_s > 0
            else ConstantTimeHeadway(standstill_m=g.standstill_m, headway_s=self.headway_s)
        )
        return PloegCACC(self.topology, pol)


class RandomPolicy(Policy):
    """Uniform random actions in [-1, 1] (seeded by ``reset(seed)``)."""

    name = "random"

    def act(self, observations: dict) -> dict:
        return {a: self.rng.uniform(-1.0, 1.0, size=1).astype(np.float32) for a in self.agents if a in observations}


__all__ = [
    "ACCPolicy",
    "AdaptiveLawPolicy",
    "PathCACCPolicy",
    "PloegCACCPolicy",
    "Policy",
    "RandomPolicy",
    "received_from_observations",
]
