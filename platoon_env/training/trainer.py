"""``platoon train CONFIG.toml``: Stable-Baselines3 PPO / SAC with parameter sharing.

Every follower of every platoon is one slot of a
:class:`~platoon_env.envs.follower_vec.FollowerVecEnv` (in this process) or of a
:class:`~platoon_env.training.subproc.SubprocFollowerVecEnv` (``n_processes > 1``), so one
shared network drives all followers; ``VecMonitor`` records the episode returns and
``VecNormalize`` normalises observations and rewards. A run directory ``OUT`` receives:

* ``config.toml`` - the resolved configuration (``platoon train OUT/config.toml`` repeats the run);
* ``model.zip`` and ``vecnormalize.pkl`` - the final policy and its normalisation statistics
  (:func:`agents.trained.load_trained_policy` loads both);
* ``checkpoints/model_<steps>_steps.zip`` with ``model_vecnormalize_<steps>_steps.pkl`` (and the
  replay buffer for SAC) every ``checkpoint.every_steps`` agent steps (``--resume`` takes one);
* ``tb/`` - TensorBoard logs (SB3's losses, ``rollout/ep_rew_mean``, ``time/fps`` = agent
  steps per second, and ``eval/<env>/...``);
* ``evaluations.json`` - the periodic evaluations on the ``eval.envs`` (seeds ``eval.seed ..``)
  and on every condition of the ``eval.suites`` (named ``<suite>/<condition>``, the split's
  seeds, by default the validation split), with the adaptive law on the same episodes;
* ``train_log.json`` - wall time, agent steps, throughput, the last evaluation.
"""

from __future__ import annotations

import json
import time
import zipfile
from pathlib import Path

import numpy as np

from .._validation import ParameterError
from . import config as tc


def make_train_env(cfg: dict, seed: int | None):
    """The (unnormalised, monitored) training VecEnv of a resolved config."""
    from stable_baselines3.common.vec_env import VecMonitor

    env_cfg = tc.env_config(cfg)
    conditions = tc.train_conditions(cfg)
    if conditions:
        from .mixture import MixtureFollowerVecEnv

        parts = [(tc.env_config(cfg, c["overrides"]), c["n_platoons"]) for c in conditions]
        venv = MixtureFollowerVecEnv(cfg["family"], parts, seed=seed, observe_law_action=cfg["observe_law_action"])
    elif cfg["n_processes"] == 1:
        from ..envs import CarFollowerVecEnv, TrainFollowerVecEnv

        cls = CarFollowerVecEnv if cfg["family"] == "car" else TrainFollowerVecEnv
        venv = cls(cfg["n_platoons"], config=env_cfg, seed=seed, observe_law_action=cfg["observe_law_action"])
    else:
        from .subproc import SubprocFollowerVecEnv

        venv = SubprocFollowerVecEnv(
            cfg["family"],
            cfg["n_platoons"],
            cfg["n_processes"],
            env_cfg,
            seed=seed,
            observe_law_action=cfg["observe_law_action"],
        )
    return VecMonitor(venv)


def rollout_metrics(family: str, env_cfg, episodes: int, seed: int, act, observe_law_action: bool = False) -> dict:
    """One episode in each of ``episodes`` platoons seeded ``seed, seed + 1, ..`` driven by
    ``act(obs (slots, D)) -> actions (slots, 1)``; per episode: spacing RMS / max |error| [m],
    jerk RMS [m/s^3] over the followers and steps, collision, return per follower."""
    from ..envs import CarFollowerVecEnv, TrainFollowerVecEnv

    cls = CarFollowerVecEnv if family == "car" else TrainFollowerVecEnv
    env = cls(episodes, config=env_cfg, seed=seed, observe_law_action=observe_law_action)
    n = env.n_followers
    obs = env.reset()
    live = np.ones(episodes, dtype=bool)
    e2 = np.zeros(episodes)
    j2 = np.zeros(episodes)
    emax = np.zeros(episodes)
    steps = np.zeros(episodes)
    ret = np.zeros(episodes)
    coll = np.zeros(episodes, dtype=bool)
    while live.any():
        obs, rew, dones, infos = env.step(act(obs))
        err = np.array([i["spacing_error_m"] for i in infos]).reshape(episodes, n)
        jerk = np.array([i["jerk_mps3"] for i in infos]).reshape(episodes, n)
        c = np.array([i["collision"] for i in infos]).reshape(episodes, n).any(axis=1)
        m = live
        e2[m] += (err[m] ** 2).mean(axis=1)
        j2[m] += (jerk[m] ** 2).mean(axis=1)
        emax[m] = np.maximum(emax[m], np.abs(err[m]).max(axis=1))
        ret[m] += rew.reshape(episodes, n)[m].mean(axis=1)
        coll[m] |= c[m]
        steps[m] += 1
        live = live & ~dones.reshape(episodes, n)[:, 0]
    return {
        "spacing_rms_m": np.sqrt(e2 / steps).tolist(),
        "spacing_max_m": emax.tolist(),
        "jerk_rms_mps3": np.sqrt(j2 / steps).tolist(),
        "collision": coll.tolist(),
        "return_per_follower": ret.tolist(),
        "steps": steps.astype(int).tolist(),
    }


def adaptive_law_metrics(family: str, env_cfg, episodes: int, seed: int) -> dict:
    """:func:`rollout_metrics` of the adaptive law (residual mode, action 0) on the same episodes."""
    import dataclasses

    law_cfg = dataclasses.replace(env_cfg, action_mode="residual")
    return rollout_metrics(family, law_cfg, episodes, seed, lambda obs: np.zeros((len(obs), 1), np.float32))


def summarize(m: dict) -> dict:
    """Means over episodes (and the collision count)."""
    return {
        "spacing_rms_m": float(np.mean(m["spacing_rms_m"])),
        "spacing_max_m": float(np.max(m["spacing_max_m"])),
        "jerk_rms_mps3": float(np.mean(m["jerk_rms_mps3"])),
        "collisions": int(np.sum(m["collision"])),
        "return_per_follower": float(np.mean(m["return_per_follower"])),
    }


def _policy_act(model, vecnorm, deterministic: bool):
    def act(obs):
        o = vecnorm.normalize_obs(obs) if vecnorm is not None else obs
        return model.predict(o, deterministic=deterministic)[0].reshape(len(obs), 1)

    return act


def _callbacks(cfg: dict, out: Path, quiet: bool):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class _Progress(BaseCallback):
        """A tqdm bar over the agent steps (SB3's own needs the rich package)."""

        def _on_training_start(self) -> None:
            import sys

            from tqdm.auto import tqdm

            # a log file gets a line every 30 s, a terminal a live bar
            tty = hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
            self.bar = tqdm(
                total=cfg["total_timesteps"],
                initial=self.model.num_timesteps,
                unit="agent steps",
                dynamic_ncols=True,
                mininterval=0.5 if tty else 30.0,
                disable=quiet or not cfg["progress_bar"],
            )

        def _on_step(self) -> bool:
            self.bar.update(self.model.num_timesteps - self.bar.n)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class _Eval(BaseCallback):
        """Every ``eval.every_steps``: the policy and the adaptive law on the eval envs
        (:func:`platoon_env.training.config.eval_envs`)."""

        def __init__(self) -> None:
            super().__init__()
            self.every = cfg["eval"]["every_steps"]
            self.next = self.every
            self.history: list = []
            self.baseline: dict = {}
            self.t0 = time.perf_counter()
            path = out / "evaluations.json"
            if path.is_file():
                self.history = json.loads(path.read_text())

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            while self.every and self.next <= self.model.num_timesteps:
                self.next += self.every

        def _on_step(self) -> bool:
            if self.every and self.model.num_timesteps >= self.next:
                self.next += self.every
                self.run()
            return True

        def run(self) -> dict:
            ev = cfg["eval"]
            act = _policy_act(self.model, self.model.get_vec_normalize_env(), ev["deterministic"])
            logging = getattr(self.model, "_logger", None) is not None  # set up by learn()
            row = {"timesteps": int(self.model.num_timesteps), "wall_s": time.perf_counter() - self.t0, "envs": {}}
            for e in tc.eval_envs(cfg):
                env_cfg = tc.env_config(cfg, e["overrides"])
                name = e["name"]
                if name not in self.baseline:
                    self.baseline[name] = summarize(
                        adaptive_law_metrics(cfg["family"], env_cfg, ev["episodes"], e["seed"])
                    )
                pol = summarize(
                    rollout_metrics(cfg["family"], env_cfg, ev["episodes"], e["seed"], act, cfg["observe_law_action"])
                )
                row["envs"][name] = {
                    "policy": pol,
                    "adaptive_law": self.baseline[name],
                    "first_seed": e["seed"],
                    **({"scenario": e["scenario"]} if "scenario" in e else {}),
                }
                if logging:
                    for k, v in pol.items():
                        self.logger.record(f"eval/{name}/{k}", v)
                    for k in ("spacing_rms_m", "jerk_rms_mps3"):
                        self.logger.record(f"eval/{name}/{k}_vs_law", pol[k] / max(self.baseline[name][k], 1e-12))
                if not quiet:
                    b = self.baseline[name]
                    print(
                        f"[eval {row['timesteps']:>9d} steps] {name}: spacing RMS {pol['spacing_rms_m']:.3f} m "
                        f"(law {b['spacing_rms_m']:.3f}), jerk RMS {pol['jerk_rms_mps3']:.3f} m/s^3 "
                        f"(law {b['jerk_rms_mps3']:.3f}), collisions {pol['collisions']}/{ev['episodes']}",
                        flush=True,
                    )
            if logging:
                self.logger.dump(self.model.num_timesteps)
            self.history.append(row)
            (out / "evaluations.json").write_text(json.dumps(self.history, indent=1))
            return row

    callbacks = [_Progress(), _Eval()]
    every = cfg["checkpoint"]["every_steps"]
    if every:
        n_slots = cfg["n_platoons"] * tc.env_config(cfg).n_followers
        callbacks.append(
            CheckpointCallback(
                save_freq=max(every // n_slots, 1),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=True,
                save_replay_buffer=cfg["algorithm"] == "SAC",
            )
        )
    return callbacks


def checkpoint_files(path) -> dict:
    """The model zip and its companions (VecNormalize statistics, replay buffer) of a checkpoint
    or a run directory."""
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    if not p.is_file():
        raise ParameterError(f"checkpoint {str(p)!r} does not exist (give a model .zip or a run directory)")
    if not zipfile.is_zipfile(p):
        raise ParameterError(f"checkpoint {str(p)!r} is not a Stable-Baselines3 model (not a zip archive)")
    stem = p.name[: -len(".zip")] if p.name.endswith(".zip") else p.name
    if stem == "model":
        vn, rb = p.parent / "vecnormalize.pkl", p.parent / "replay_buffer.pkl"
    else:  # SB3's CheckpointCallback names: model_<n>_steps.zip, model_vecnormalize_<n>_steps.pkl
        prefix, _, rest = stem.partition("_")
        vn = p.parent / f"{prefix}_vecnormalize_{rest}.pkl"
        rb = p.parent / f"{prefix}_replay_buffer_{rest}.pkl"
    return {"model": p, "vecnormalize": vn if vn.is_file() else None, "replay_buffer": rb if rb.is_file() else None}


def new_model(cfg: dict, venv, tensorboard_log: str | None = None, algo_cls=None):
    """A fresh SB3 model of a resolved config on ``venv`` (:func:`make_train_env`), wrapped in
    ``VecNormalize`` as the config's ``[normalize]`` says (``algo_cls``: a subclass of the
    config's algorithm to build instead)."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecNormalize

    nz = cfg["normalize"]
    if nz["obs"] or nz["reward"]:
        venv = VecNormalize(
            venv,
            norm_obs=nz["obs"],
            norm_reward=nz["reward"],
            clip_obs=nz["clip_obs"],
            clip_reward=nz["clip_reward"],
            gamma=cfg["algo"].get("gamma", 0.99),
        )
    algo_cls = algo_cls or {"PPO": PPO, "SAC": SAC}[cfg["algorithm"]]
    try:
        return algo_cls(
            "MlpPolicy",
            venv,
            seed=cfg["seed"],
            device=cfg["device"],
            verbose=0,
            tensorboard_log=tensorboard_log,
            **cfg["algo"],
        )
    except (ValueError, TypeError, AssertionError) as e:
        # SB3 and torch check the values (a negative learning rate, a batch size that does not
        # fit the rollout, a wrong type): name the table they came from
        raise ParameterError(f"training config.algo ({cfg['algorithm']}): {e}") from e


def train(cfg: dict, resume=None, quiet: bool = False) -> dict:
    """Train on a resolved config (:func:`platoon_env.training.config.resolve`); returns the
    train log (also written to ``OUT/train_log.json``)."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(cfg["torch_threads"])
    algo_cls = {"PPO": PPO, "SAC": SAC}[cfg["algorithm"]]
    bc = cfg["bc"]
    if bc["coef"] > 0:
        from .imitation import bc_regularized_ppo_class

        algo_cls = bc_regularized_ppo_class()
    out = Path(cfg["out"])
    out.mkdir(parents=True, exist_ok=True)
    tc.write(cfg, out / "config.toml")
    venv = make_train_env(cfg, cfg["seed"])
    nz = cfg["normalize"]
    if resume is not None:
        files = checkpoint_files(resume)
        if files["vecnormalize"] is not None:
            venv = VecNormalize.load(str(files["vecnormalize"]), venv)
            venv.training = True
        elif nz["obs"] or nz["reward"]:
            raise ParameterError(
                f"--resume {resume}: no VecNormalize statistics next to it "
                f"(expected {files['model'].parent}/..vecnormalize..pkl)"
            )
        model = algo_cls.load(str(files["model"]), env=venv, device=cfg["device"], tensorboard_log=str(out / "tb"))
        if files["replay_buffer"] is not None and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(str(files["replay_buffer"]))
        reset = False
    else:
        model = new_model(cfg, venv, tensorboard_log=str(out / "tb"), algo_cls=algo_cls)
        venv = model.get_env()
        reset = True
    if bc["coef"] > 0:
        from .imitation import pd_feedforward_actions

        env_cfg, names = tc.env_config(cfg), venv.get_attr("observation_names", [0])[0]
        model.bc_coef = float(bc["coef"])
        model.bc_teacher = lambda raw: pd_feedforward_actions(
            raw, names, env_cfg, bc["kp"], bc["kv"], bc["kpl"], bc["kvl"]
        )
    remaining = cfg["total_timesteps"] - (0 if reset else model.num_timesteps)
    t_start = time.perf_counter()
    steps0 = model.num_timesteps
    callbacks = _callbacks(cfg, out, quiet)
    if remaining > 0:
        model.learn(
            total_timesteps=remaining, callback=callbacks, reset_num_timesteps=reset, tb_log_name=cfg["algorithm"]
        )
    wall = time.perf_counter() - t_start
    model.save(out / "model.zip")
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(out / "vecnormalize.pkl"))
    if remaining <= 0:
        callbacks[1].init_callback(model)
    final = callbacks[1].run()
    steps = model.num_timesteps - steps0
    log = {
        "algorithm": cfg["algorithm"],
        "family": cfg["family"],
        "seed": cfg["seed"],
        "n_platoons": cfg["n_platoons"],
        "n_processes": cfg["n_processes"],
        "slots": int(venv.num_envs),
        "agent_steps": int(model.num_timesteps),
        "agent_steps_this_run": int(steps),
        "wall_s": wall,
        "agent_steps_per_s": steps / wall if wall > 0 else float("nan"),
        "resumed_from": None if resume is None else str(resume),
        "final_evaluation": final,
    }
    (out / "train_log.json").write_text(json.dumps(log, indent=1))
    venv.close()
    if not quiet:
        print(
            f"trained {steps} agent steps in {wall:.0f} s ({log['agent_steps_per_s']:.0f} agent steps/s); "
            f"model: {out / 'model.zip'}",
            flush=True,
        )
    return log


__all__ = [
    "adaptive_law_metrics",
    "checkpoint_files",
    "make_train_env",
    "new_model",
    "rollout_metrics",
    "summarize",
    "train",
]
