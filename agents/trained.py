"""Trained policies (``platoon train`` runs) behind the :class:`~agents.policies.Policy` interface.

``policy = load_trained_policy(path, env)`` takes a run directory (``model.zip``,
``vecnormalize.pkl``, ``config.toml``) or a model ``.zip`` (a checkpoint: its VecNormalize file
next to it) and a PettingZoo parallel env of the same family; ``policy.act(observations)``
applies the ONE shared network to every follower's observation (normalised with the training
statistics), deterministically.

Action modes: a policy trained in residual mode outputs a correction of the adaptive law. On an
env in residual mode its actions are passed as they are; on an env in absolute mode (e.g. the
evaluation suites) the policy runs the adaptive law itself from the observations
(:class:`~agents.policies.AdaptiveLawPolicy`) and returns the absolute action of
``law + residual_scale_mps2 * action``, which drives the env exactly as the residual env would
(the law in the env and from the observations agree to 3e-8 m). A policy trained in absolute
mode needs an absolute env. A policy trained with an opt-in observation entry
(``observe_actuator``, ``observe_emergency``) lists it in ``env_overrides``, and refuses to act on
an env without it (``platoon evaluate`` rebuilds the scenario's env with it). A policy trained
with ``observe_law_action`` gets the law's demand (run here from the observations) as its last
observation entry, as in training.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import numpy as np

from platoon_env._validation import ParameterError

from .policies import AdaptiveLawPolicy, Policy


class _LawFromObservations(AdaptiveLawPolicy):
    """The adaptive law run from the observations for a trained policy (its demands only, so the
    env may be in either action mode)."""

    def __init__(self, env) -> None:
        Policy.__init__(self, env)
        self.params = _law_params()
        self.controller = self._make()


def _law_params():
    from platoon_env.control import MULTIBODY_LAW_PARAMS

    return MULTIBODY_LAW_PARAMS


class TrainedPolicy(Policy):
    """A Stable-Baselines3 model shared by every follower; see the module docstring."""

    name = "trained"

    def __init__(
        self,
        env,
        model,
        vecnormalize=None,
        action_mode: str = "absolute",
        residual_scale_mps2: float | None = None,
        family: str | None = None,
        deterministic: bool = True,
        observe_law_action: bool = False,
        env_overrides: dict | None = None,
    ) -> None:
        super().__init__(env)
        #: env settings the policy's observation layout needs (e.g. ``observe_actuator``);
        #: ``platoon evaluate`` rebuilds a scenario's env with them
        self.env_overrides = dict(env_overrides or {})
        wrong = {k: v for k, v in self.env_overrides.items() if getattr(self.cfg, k, None) != v}
        #: why this policy cannot drive ``env`` (None: it can); :meth:`act` raises it
        self.unusable = (
            None
            if not wrong
            else "load_trained_policy: the policy was trained with "
            + ", ".join(f"{k} = {v!r}" for k, v in wrong.items())
            + "; build the env with these settings"
        )
        self.law = None
        if self.unusable:
            return
        shape = tuple(model.observation_space.shape)
        want = (len(self.names) + (1 if observe_law_action else 0),)
        if shape != want:
            raise ParameterError(
                f"load_trained_policy: the model observes {shape}, the env gives "
                f"{want} per follower: train and evaluate with the same topology"
            )
        self.observe_law_action = observe_law_action
        env_family = "train" if type(self.cfg).__name__.startswith("Train") else "car"
        if family is not None and family != env_family:
            raise ParameterError(f"load_trained_policy: a {family} policy on a {env_family} env")
        self.model = model
        self.vecnormalize = vecnormalize
        self.action_mode = action_mode
        self.deterministic = deterministic
        self.scale = self.cfg.residual_scale_mps2 if residual_scale_mps2 is None else float(residual_scale_mps2)
        env_mode = self.cfg.action_mode
        if action_mode == "absolute" and env_mode != "absolute":
            raise ParameterError(
                "load_trained_policy: a policy trained in absolute mode needs an env with "
                f"action_mode='absolute', got {env_mode!r}"
            )
        if action_mode == "residual" and env_mode == "residual" and self.scale != self.cfg.residual_scale_mps2:
            raise ParameterError(
                f"load_trained_policy: trained with residual_scale_mps2 = {self.scale}, the env "
                f"has {self.cfg.residual_scale_mps2}"
            )
        # residual policy on an absolute env, or a policy that observes the law: the law runs
        # here, from the observations
        self.compose = action_mode == "residual" and env_mode == "absolute"
        self.law = _LawFromObservations(env) if self.compose or observe_law_action else None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        if self.law is not None:
            self.law.reset(seed)

    def raw_actions(self, obs: np.ndarray) -> np.ndarray:
        """The network's actions (rows of ``obs``: one follower each) in [-1, 1]."""
        o = np.asarray(obs, dtype=np.float32)
        if self.vecnormalize is not None:
            o = self.vecnormalize.normalize_obs(o)
        a, _ = self.model.predict(o, deterministic=self.deterministic)
        return np.clip(np.asarray(a, dtype=float).reshape(len(o)), -1.0, 1.0)

    def act(self, observations: dict) -> dict:
        if self.unusable:
            raise ParameterError(self.unusable)
        live = [i for i, a in enumerate(self.agents) if a in observations]
        m = self._matrix(observations)
        law = self.law.accel(observations) if self.law is not None else None
        if self.observe_law_action:
            m = np.concatenate([m, self.env.core.accel_to_action(law)[:, None]], axis=1)
        raw = np.zeros(self.n)
        if live:
            raw[live] = self.raw_actions(m[live])
        if not self.compose:
            return {a: np.array([raw[i]], dtype=np.float32) for i, a in enumerate(self.agents) if a in observations}
        return self._actions(law + self.scale * raw, observations)


#: env config switches that append observation entries: a policy trained with one needs it on
OBSERVATION_LAYOUT_FIELDS = ("observe_emergency", "observe_actuator")


def _read_run_config(directory: Path) -> dict:
    p = directory / "config.toml"
    if not p.is_file():
        return {}
    from platoon_env.training.config import read_toml

    return read_toml(p)


def load_trained_policy(path, env, deterministic: bool = True) -> TrainedPolicy:
    """A trained model as a :class:`~agents.policies.Policy` on ``env`` (a parallel env).

    ``path``: a run directory of ``platoon train`` or a model ``.zip`` (final or checkpoint);
    its VecNormalize statistics and ``config.toml`` are read from beside it (the algorithm,
    family and action mode come from the config; without one, PPO and absolute mode)."""
    from platoon_env.training.trainer import checkpoint_files

    files = checkpoint_files(path)
    run_dir = files["model"].parent
    cfg = _read_run_config(run_dir) or _read_run_config(run_dir.parent)
    algorithm = cfg.get("algorithm", "PPO")
    from stable_baselines3 import PPO, SAC

    algos = {"PPO": PPO, "SAC": SAC}
    if algorithm not in algos:
        raise ParameterError(f"load_trained_policy: algorithm {algorithm!r} is not one of {tuple(algos)}")
    # what SB3's loader raises for a file that is not its model (an assertion for a zip without data)
    not_a_model = (ValueError, KeyError, EOFError, RuntimeError, AssertionError)
    not_a_model += (zipfile.BadZipFile, pickle.UnpicklingError)
    try:
        model = algos[algorithm].load(str(files["model"]), device="cpu")
    except not_a_model as e:
        raise ParameterError(
            f"load_trained_policy: {str(files['model'])!r} is not a loadable {algorithm} model of "
            f"Stable-Baselines3 ({e})"
        ) from e
    vecnorm = None
    if files["vecnormalize"] is not None:
        with open(files["vecnormalize"], "rb") as f:
            vecnorm = pickle.load(f)
        vecnorm.training = False
    env_cfg = cfg.get("env", {})
    default_scale = None
    if "residual_scale_mps2" not in env_cfg and cfg.get("family"):
        from platoon_env.training.config import env_config_class

        default_scale = env_config_class(cfg["family"])().residual_scale_mps2
    return TrainedPolicy(
        env,
        model,
        vecnorm,
        action_mode=env_cfg.get("action_mode", "absolute"),
        residual_scale_mps2=env_cfg.get("residual_scale_mps2", default_scale),
        family=cfg.get("family"),
        deterministic=deterministic,
        observe_law_action=bool(cfg.get("observe_law_action", False)),
        env_overrides={k: True for k in OBSERVATION_LAYOUT_FIELDS if env_cfg.get(k, False)},
    )


__all__ = ["TrainedPolicy", "load_trained_policy"]
