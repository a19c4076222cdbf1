"""``platoon train CONFIG.toml --backend rllib``: multi-agent PPO / SAC on Ray RLlib's new API stack.

The same configuration file as the Stable-Baselines3 path (:mod:`.config`), with
``backend = "rllib"`` (or ``--backend rllib``) and an optional ``[rllib]`` table of RLlib-only keys
(:data:`RLLIB_DEFAULTS`)::

    [rllib]
    address = ""              # "" a local Ray; "auto" or "HOST:6379": join a running cluster
    num_env_runners = 0        # 0: sample in the driver; K: K remote EnvRunner actors
    num_learners = 0           # 0: learn in the driver; K: K remote Learner actors
    num_cpus_per_env_runner = 1
    policies = "shared"        # one network for every follower; "per_rank": one per follower rank
    rollout_fragment_length = "auto"
    training = {}              # extra keyword arguments of AlgorithmConfig.training (RLlib names)

Every follower of every platoon is one agent of a :class:`PlatoonMultiAgentEnv` (a thin
``MultiAgentEnv`` around the PettingZoo parallel env ``car_platoon_v0`` / ``train_platoon_v0``);
each env runner steps ``n_platoons`` platoons (``num_envs_per_env_runner``). The shared keys of
``[algo]`` (SB3 names) are translated to RLlib's (:data:`PPO_KEYS`, :data:`SAC_KEYS`); a key
that has no RLlib counterpart is an error naming it. ``[normalize]`` and ``observe_law_action``
are SB3-path features (RLlib trains on the env's scaled observations) and are rejected when set.

A run directory ``OUT`` receives ``config.toml`` (the resolved configuration), ``checkpoint/``
(the final RLlib checkpoint; ``platoon evaluate --policy rllib:OUT`` loads it),
``checkpoints/steps_<n>/`` every ``checkpoint.every_steps`` agent steps (``--resume`` takes one),
``tb/`` (TensorBoard: episode return, losses, agent steps/s), ``evaluations.json`` (the periodic
evaluations on ``eval.envs``, with the adaptive law on the same episodes, as on the SB3 path) and
``train_log.json``. Ray is imported only here, and only when a run starts.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import ParameterError, check_choice, check_range

#: RLlib-only keys of the ``[rllib]`` table and their defaults
RLLIB_DEFAULTS: dict[str, Any] = {
    "address": "",
    "num_env_runners": 0,
    "num_learners": 0,
    "num_cpus_per_env_runner": 1,
    "policies": "shared",
    "rollout_fragment_length": "auto",
    "training": {},
}
POLICY_LAYOUTS = ("shared", "per_rank")

#: SB3 key of ``[algo]`` -> RLlib ``training()`` keyword (PPO). ``n_steps`` (rollout steps per
#: platoon, as in SB3) sets ``train_batch_size_per_learner``: an iteration samples ``n_steps``
#: control steps of each of the ``n_platoons`` platoons of every env runner (RLlib counts env
#: steps; agent steps are ``n_followers`` times more).
PPO_KEYS = {
    "learning_rate": "lr",
    "gamma": "gamma",
    "gae_lambda": "lambda_",
    "clip_range": "clip_param",
    "ent_coef": "entropy_coeff",
    "vf_coef": "vf_loss_coeff",
    "max_grad_norm": "grad_clip",
    "n_epochs": "num_epochs",
    "batch_size": "minibatch_size",
    "n_steps": None,
}
#: SAC: one learning rate for actor, critic and temperature as in SB3; ``batch_size`` is the
#: sampled minibatch; ``buffer_size`` the replay capacity (agent steps)
SAC_KEYS = {
    "learning_rate": None,
    "gamma": "gamma",
    "tau": "tau",
    "batch_size": "train_batch_size_per_learner",
    "buffer_size": None,
    "learning_starts": "num_steps_sampled_before_learning_starts",
}
#: SB3 defaults of .config.ALGO_DEFAULTS that RLlib's runs do not take (train_freq/gradient_steps
#: of SAC: RLlib's SAC trains once per sampled fragment at its own replay ratio)
_SB3_ONLY_DEFAULTS = {"train_freq", "gradient_steps"}
POLICY_KWARGS = ("net_arch", "log_std_init")


def resolve_rllib(cfg: dict, raw: dict) -> None:
    """Checks of a config whose ``backend`` is ``"rllib"`` (``cfg`` resolved by
    :func:`.config.resolve`, ``raw`` as read); fills in ``cfg["rllib"]``. Imports no ray."""
    owner = "training config"
    user = copy.deepcopy(cfg["rllib"])
    extra = sorted(set(user) - set(RLLIB_DEFAULTS))
    if extra:
        raise ParameterError(
            f"{owner}.rllib: unknown key(s) {', '.join(map(repr, extra))}; allowed: {', '.join(sorted(RLLIB_DEFAULTS))}"
        )
    rl = {**copy.deepcopy(RLLIB_DEFAULTS), **user}
    if not isinstance(rl["address"], str):
        raise ParameterError(
            f'{owner}.rllib.address must be a string ("", "auto" or "HOST:PORT"), got {rl["address"]!r}'
        )
    for k, lo, hi in (("num_env_runners", 0, 1024), ("num_learners", 0, 256), ("num_cpus_per_env_runner", 1, 64)):
        v = rl[k]
        if isinstance(v, bool) or not isinstance(v, int):
            raise ParameterError(f"{owner}.rllib.{k} = {v!r} must be an integer")
        check_range(f"{owner}.rllib", k, v, lo, hi)
    check_choice(f"{owner}.rllib", "policies", rl["policies"], POLICY_LAYOUTS)
    frag = rl["rollout_fragment_length"]
    if frag != "auto" and (isinstance(frag, bool) or not isinstance(frag, int) or frag < 1):
        raise ParameterError(f'{owner}.rllib.rollout_fragment_length = {frag!r} must be "auto" or an integer >= 1')
    if not isinstance(rl["training"], dict):
        raise ParameterError(f"{owner}.rllib.training must be a table of AlgorithmConfig.training arguments")
    cfg["rllib"] = rl
    if cfg["n_processes"] != 1:
        raise ParameterError(
            f"{owner}.n_processes = {cfg['n_processes']} applies to the sb3 backend; on rllib "
            "the env runners (rllib.num_env_runners) are the processes"
        )
    if cfg.get("train_suites"):
        raise ParameterError(
            f"{owner}.train_suites = {cfg['train_suites']!r} applies to the sb3 backend (its mixture "
            "vector env); on rllib train on [env] and evaluate on eval.suites"
        )
    if cfg["observe_law_action"]:
        raise ParameterError(
            f"{owner}.observe_law_action = true is not available on the rllib backend "
            "(the PettingZoo envs observe what the env documents)"
        )
    norm = raw.get("normalize", {}) if isinstance(raw.get("normalize"), dict) else {}
    for k in ("obs", "reward"):
        if norm.get(k):
            raise ParameterError(
                f"{owner}.normalize.{k} = true is an sb3-backend feature (VecNormalize); the rllib "
                "backend trains on the env's scaled observations and rewards: set it false"
            )
    cfg["normalize"] = {**cfg["normalize"], "obs": False, "reward": False}
    # [algo]: only the keys with an RLlib counterpart (and the SB3 defaults we do not take)
    keys = PPO_KEYS if cfg["algorithm"] == "PPO" else SAC_KEYS
    user_algo = raw.get("algo", {}) if isinstance(raw.get("algo"), dict) else {}
    bad = sorted(k for k in user_algo if k not in keys and k != "policy_kwargs")
    if bad:
        raise ParameterError(
            f"{owner}.algo: {', '.join(map(repr, bad))} has no RLlib counterpart; the rllib "
            f"backend takes {', '.join(sorted(keys))} and policy_kwargs ({', '.join(POLICY_KWARGS)})"
            " here, and RLlib's own names in [rllib.training]"
        )
    pk = user_algo.get("policy_kwargs", {})
    bad = sorted(set(pk) - set(POLICY_KWARGS)) if isinstance(pk, dict) else ["policy_kwargs"]
    if bad:
        raise ParameterError(
            f"{owner}.algo.policy_kwargs: {', '.join(map(repr, bad))} not taken by the rllib "
            f"backend; allowed: {', '.join(POLICY_KWARGS)}"
        )
    net = cfg["algo"]["policy_kwargs"].get("net_arch", [64, 64])
    if not isinstance(net, list) or not net or not all(isinstance(n, int) and n >= 1 for n in net):
        raise ParameterError(f"{owner}.algo.policy_kwargs.net_arch = {net!r} must be a list of layer sizes (>= 1)")
    cfg["algo"] = {k: v for k, v in cfg["algo"].items() if k not in _SB3_ONLY_DEFAULTS}
    for k in ("n_steps", "batch_size", "n_epochs", "buffer_size", "learning_starts"):
        if k in cfg["algo"]:
            v = cfg["algo"][k]
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if k == "learning_starts" else 1):
                raise ParameterError(
                    f"{owner}.algo.{k} = {v!r} must be an integer >= {0 if k == 'learning_starts' else 1}"
                )


# ------------------------------------------------------------------------------------------
# the env
# ------------------------------------------------------------------------------------------


def make_multi_agent_env(env_config: dict):
    """RLlib env creator: ``env_config = {"family": "car"|"train", "config": <Car|TrainPlatoonConfig>}``
    (see :class:`.rllib_env.PlatoonMultiAgentEnv`)."""
    from .rllib_env import PlatoonMultiAgentEnv

    return PlatoonMultiAgentEnv(env_config)


# ------------------------------------------------------------------------------------------
# the algorithm configuration
# ------------------------------------------------------------------------------------------


def module_ids(policies: str, agents: list[str]) -> list[str]:
    """RLModule ids: ``["shared"]``, or one per follower rank (the agent names)."""
    return ["shared"] if policies == "shared" else list(agents)


def policy_mapping(policies: str):
    """``policy_mapping_fn`` of a layout (a module-level function each, so it pickles)."""
    return _map_shared if policies == "shared" else _map_per_rank


def _map_shared(agent_id, episode=None, **kwargs):
    return "shared"


def _map_per_rank(agent_id, episode=None, **kwargs):
    return agent_id


def training_kwargs(cfg: dict, n_followers: int) -> dict:
    """``AlgorithmConfig.training`` keywords from ``[algo]`` (SB3 names) and ``[rllib.training]``."""
    algo = cfg["algo"]
    out: dict[str, Any] = {}
    if cfg["algorithm"] == "PPO":
        for sb3, name in PPO_KEYS.items():
            if name is not None and sb3 in algo:
                out[name] = algo[sb3]
        if "n_steps" in algo:
            # RLlib counts env steps (count_steps_by="env_steps"): one iteration = n_steps control
            # steps of every platoon of every env runner, shared out over the learners
            rl = cfg["rllib"]
            total = int(algo["n_steps"]) * cfg["n_platoons"] * max(1, rl["num_env_runners"])
            out["train_batch_size_per_learner"] = max(1, total // max(1, rl["num_learners"]))
    else:
        for sb3, name in SAC_KEYS.items():
            if name is not None and sb3 in algo:
                out[name] = algo[sb3]
        if "learning_rate" in algo:
            out.update(actor_lr=algo["learning_rate"], critic_lr=algo["learning_rate"], alpha_lr=algo["learning_rate"])
        if "buffer_size" in algo:
            out["replay_buffer_config"] = {
                "type": "MultiAgentEpisodeReplayBuffer",
                "capacity": int(algo["buffer_size"]),
            }
    out.update(cfg["rllib"]["training"])
    return out


def algorithm_config(cfg: dict):
    """The RLlib ``AlgorithmConfig`` (PPO or SAC, new API stack) of a resolved config."""
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from . import config as tc
    from .rllib_env import PlatoonMultiAgentEnv

    env_cfg = tc.env_config(cfg)
    rl = cfg["rllib"]
    probe = make_multi_agent_env({"family": cfg["family"], "config": env_cfg})
    agents = list(probe.possible_agents)
    probe.close()
    if cfg["algorithm"] == "PPO":
        from ray.rllib.algorithms.ppo import PPOConfig as Config
    else:
        from ray.rllib.algorithms.sac import SACConfig as Config
    net = list(cfg["algo"]["policy_kwargs"].get("net_arch", [64, 64]))
    if cfg["algorithm"] == "PPO":
        # SB3's PPO: tanh MLP, a state-independent log std (initialised in build_algorithm)
        model = DefaultModelConfig(fcnet_hiddens=net, fcnet_activation="tanh", free_log_std=True, vf_share_layers=False)
    else:
        model = DefaultModelConfig(fcnet_hiddens=net, fcnet_activation="relu")
    ids = module_ids(rl["policies"], agents)
    config = (
        Config()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .environment(
            env=PlatoonMultiAgentEnv, env_config={"family": cfg["family"], "config": env_cfg}, disable_env_checking=True
        )
        .framework("torch")
        .env_runners(
            num_env_runners=rl["num_env_runners"],
            num_envs_per_env_runner=cfg["n_platoons"],
            num_cpus_per_env_runner=rl["num_cpus_per_env_runner"],
            rollout_fragment_length=rl["rollout_fragment_length"],
        )
        .learners(num_learners=rl["num_learners"])
        .multi_agent(policies=set(ids), policy_mapping_fn=policy_mapping(rl["policies"]), policies_to_train=list(ids))
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(rl_module_specs={m: RLModuleSpec() for m in ids}), model_config=model
        )
        .debugging(seed=cfg["seed"], log_level="ERROR")
        .reporting(metrics_num_episodes_for_smoothing=20)
    )
    try:
        config = config.training(**training_kwargs(cfg, len(agents)))
    except TypeError as e:
        raise ParameterError(f"training config.rllib.training: {e} (RLlib's AlgorithmConfig.training names)") from None
    return config


# ------------------------------------------------------------------------------------------
# inference: the trained modules on observation rows (training's evaluations, agents.rllib)
# ------------------------------------------------------------------------------------------


class ModuleActor:
    """Deterministic (mean) or sampled actions of RLlib modules for observation rows.

    ``modules``: module id -> RLModule; ``module_of_rank``: the module id of each follower rank.
    """

    def __init__(self, modules: dict, module_of_rank: list[str]) -> None:
        self.modules = modules
        self.module_of_rank = list(module_of_rank)

    def actions(self, obs: np.ndarray, ranks: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions in [-1, 1], one per row of ``obs`` (row ``k`` is follower rank ``ranks[k]``, 0-based)."""
        import torch
        from ray.rllib.core.columns import Columns

        obs = np.asarray(obs, dtype=np.float32)
        out = np.zeros(len(obs))
        ranks = np.asarray(ranks)
        for mid in dict.fromkeys(self.module_of_rank):
            rows = np.flatnonzero(np.isin(ranks, [r for r, m in enumerate(self.module_of_rank) if m == mid]))
            if not len(rows):
                continue
            module = self.modules[mid]
            with torch.no_grad():
                fwd = module.forward_inference({Columns.OBS: torch.from_numpy(obs[rows])})
                dist = module.get_inference_action_dist_cls().from_logits(fwd[Columns.ACTION_DIST_INPUTS])
                if deterministic:
                    dist = dist.to_deterministic()
                a = dist.sample()
            out[rows] = a.numpy().reshape(len(rows))
        return np.clip(out, -1.0, 1.0)


def _log_std_init(module, value: float) -> None:
    import torch

    with torch.no_grad():
        for name, p in module.named_parameters():
            if name.endswith("log_std"):
                p.fill_(float(value))


METADATA = "platoon_policy.json"


def write_metadata(path: Path, cfg: dict, ids: list[str], agents: list[str], agent_steps: int) -> None:
    """What :func:`load_actor` and ``agents.rllib`` need beside an RLlib checkpoint."""
    from . import config as tc

    rl = cfg["rllib"]
    meta = {
        "backend": "rllib",
        "algorithm": cfg["algorithm"],
        "family": cfg["family"],
        "policies": rl["policies"],
        "module_ids": ids,
        "agents": agents,
        "module_of_rank": [policy_mapping(rl["policies"])(a) for a in agents],
        "action_mode": tc.env_config(cfg).action_mode,
        "residual_scale_mps2": tc.env_config(cfg).residual_scale_mps2,
        "agent_steps": int(agent_steps),
    }
    (Path(path) / METADATA).write_text(json.dumps(meta, indent=1))


def find_checkpoint(path) -> Path:
    """The RLlib checkpoint directory of a run directory (its ``checkpoint/``) or of a checkpoint."""
    p = Path(path)
    if (p / METADATA).is_file():
        return p
    if (p / "checkpoint" / METADATA).is_file():
        return p / "checkpoint"
    raise ParameterError(
        f"rllib checkpoint {str(p)!r}: no {METADATA} there nor in {str(p / 'checkpoint')!r} "
        "(give a run directory of platoon train --backend rllib or one of its checkpoints)"
    )


def load_actor(path) -> tuple[ModuleActor, dict]:
    """The trained modules of an RLlib checkpoint (run directory or checkpoint) and its metadata."""
    from ray.rllib.core.rl_module.rl_module import RLModule

    ckpt = find_checkpoint(path)
    meta = json.loads((ckpt / METADATA).read_text())
    root = ckpt / "learner_group" / "learner" / "rl_module"
    if not root.is_dir():
        raise ParameterError(f"rllib checkpoint {str(ckpt)!r} has no learner_group/learner/rl_module")
    modules = {mid: RLModule.from_checkpoint(root / mid) for mid in meta["module_ids"]}
    for m in modules.values():
        m.eval()
    return ModuleActor(modules, meta["module_of_rank"]), meta


# ------------------------------------------------------------------------------------------
# training
# ------------------------------------------------------------------------------------------


def init_ray(address: str, quiet: bool = True) -> None:
    """``ray.init`` on a local Ray (address "") or joining the cluster at ``address`` ("auto",
    "HOST:PORT"); nothing if Ray is already initialised."""
    import ray

    if ray.is_initialized():
        return
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": not quiet,
        "configure_logging": True,
        "logging_level": "ERROR",
    }
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(**kwargs)


def build_algorithm(cfg: dict, resume=None):
    """The RLlib Algorithm of a resolved config (restored from ``resume`` if given)."""
    config = algorithm_config(cfg)
    try:
        config.validate()
    except ValueError as e:  # RLlib's own consistency checks (e.g. minibatch larger than the batch)
        raise ParameterError(f"training config (rllib backend): {str(e).splitlines()[0]}") from None
    algo = config.build_algo()
    if resume is not None:
        ckpt = find_checkpoint(resume)
        algo.restore_from_path(str(ckpt))
    elif cfg["algorithm"] == "PPO":
        init = cfg["algo"]["policy_kwargs"].get("log_std_init")
        if init is not None:
            algo.learner_group.foreach_learner(
                lambda learner, v=float(init): [_log_std_init(learner.module[m], v) for m in learner.module.keys()]
            )
            algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group)
    return algo


def _metric(result: dict, *path, default=float("nan")):
    d: Any = result
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _actor_of(algo, ids: list[str], module_of_rank: list[str]) -> ModuleActor:
    # the env runners' modules: the learners' weights are synced to them after every iteration
    # (from the local env runner, or fetched from remote env runner 1)
    return ModuleActor({m: algo.get_module(m) for m in ids}, module_of_rank)


def evaluate_actor(
    cfg: dict, actor: ModuleActor, history: list, baseline: dict, steps: int, t0: float, quiet: bool
) -> dict:
    """One evaluation row as on the SB3 path (same episodes, same metrics, the law beside it)."""
    from . import config as tc
    from .trainer import adaptive_law_metrics, rollout_metrics, summarize

    ev = cfg["eval"]
    row = {"timesteps": int(steps), "wall_s": time.perf_counter() - t0, "envs": {}}
    for e in tc.eval_envs(cfg):  # the hand-written eval envs, then the suites' conditions (as on the SB3 path)
        env_cfg = tc.env_config(cfg, e["overrides"])
        n = env_cfg.n_followers

        def act(obs, n=n):
            ranks = np.arange(len(obs)) % n  # slots: platoon-major, follower rank within
            return actor.actions(obs, ranks, ev["deterministic"]).reshape(len(obs), 1).astype(np.float32)

        name = e["name"]
        if name not in baseline:
            baseline[name] = summarize(adaptive_law_metrics(cfg["family"], env_cfg, ev["episodes"], e["seed"]))
        pol = summarize(rollout_metrics(cfg["family"], env_cfg, ev["episodes"], e["seed"], act))
        row["envs"][name] = {
            "policy": pol,
            "adaptive_law": baseline[name],
            "first_seed": e["seed"],
            **({"scenario": e["scenario"]} if "scenario" in e else {}),
        }
        if not quiet:
            b = baseline[name]
            print(
                f"[eval {row['timesteps']:>9d} steps] {name}: spacing RMS {pol['spacing_rms_m']:.3f} m "
                f"(law {b['spacing_rms_m']:.3f}), jerk RMS {pol['jerk_rms_mps3']:.3f} m/s^3 "
                f"(law {b['jerk_rms_mps3']:.3f}), collisions {pol['collisions']}/{ev['episodes']}",
                flush=True,
            )
    history.append(row)
    return row


def train(cfg: dict, resume=None, quiet: bool = False) -> dict:
    """Train on a resolved config whose backend is ``"rllib"``; returns the train log (also
    written to ``OUT/train_log.json``)."""
    try:
        import ray  # noqa: F401
        import ray.rllib  # noqa: F401
    except ImportError as e:
        raise ParameterError(
            f"training config.backend = 'rllib' needs the rllib extra (pip install 'platoon_env[rllib]'): {e}"
        ) from None
    import torch

    from . import config as tc

    torch.set_num_threads(cfg["torch_threads"])
    out = Path(cfg["out"]).resolve()
    out.mkdir(parents=True, exist_ok=True)
    tc.write(cfg, out / "config.toml")
    rl = cfg["rllib"]
    init_ray(rl["address"], quiet)
    env_cfg = tc.env_config(cfg)
    algo = build_algorithm(cfg, resume)
    probe = make_multi_agent_env({"family": cfg["family"], "config": env_cfg})
    agents = list(probe.possible_agents)
    probe.close()
    ids = module_ids(rl["policies"], agents)
    module_of_rank = [policy_mapping(rl["policies"])(a) for a in agents]
    writer = None
    try:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tb" / f"rllib_{cfg['algorithm']}"))
    except ImportError:  # tensorboard absent: the JSON logs only
        pass
    n_agents = len(agents)
    hist_path = out / "evaluations.json"
    history = json.loads(hist_path.read_text()) if hist_path.is_file() and resume is not None else []
    baseline: dict = {}
    iterations = []
    log_path = out / "train_log.json"
    steps0 = 0
    if resume is not None:  # the agent steps the checkpoint had trained
        steps0 = int(json.loads((find_checkpoint(resume) / METADATA).read_text()).get("agent_steps", 0))
    steps = steps0
    ev_every, ck_every = cfg["eval"]["every_steps"], cfg["checkpoint"]["every_steps"]
    next_ev = (steps // ev_every + 1) * ev_every if ev_every else None
    next_ck = (steps // ck_every + 1) * ck_every if ck_every else None
    t0 = time.perf_counter()
    bar = None
    if not quiet and cfg["progress_bar"]:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg["total_timesteps"], initial=steps, unit="agent steps", dynamic_ncols=True)
    try:
        while steps < cfg["total_timesteps"]:
            t_it = time.perf_counter()
            result = algo.train()
            env_steps = _metric(result, "env_runners", "num_env_steps_sampled", default=0)
            agent_steps = int(env_steps) * n_agents  # every follower acts at every env step
            steps += agent_steps
            wall = time.perf_counter() - t_it
            rec = {
                "iteration": len(iterations) + 1,
                "agent_steps": steps,
                "iteration_s": wall,
                "agent_steps_per_s": agent_steps / wall if wall > 0 else float("nan"),
                "episode_return_mean": _metric(result, "env_runners", "episode_return_mean"),
                "losses": {
                    m: {
                        k: float(v)
                        for k, v in _metric(result, "learners", m, default={}).items()
                        if k
                        in ("total_loss", "policy_loss", "vf_loss", "entropy", "qf_loss", "actor_loss", "alpha_loss")
                        and np.isscalar(v)
                    }
                    for m in ids
                },
            }
            iterations.append(rec)
            if writer is not None:
                writer.add_scalar("time/agent_steps_per_s", rec["agent_steps_per_s"], steps)
                if np.isfinite(rec["episode_return_mean"]):
                    writer.add_scalar("rollout/ep_rew_mean", rec["episode_return_mean"], steps)
                for m, losses in rec["losses"].items():
                    for k, v in losses.items():
                        writer.add_scalar(f"train/{m}/{k}", v, steps)
            if bar is not None:
                bar.update(min(steps, cfg["total_timesteps"]) - bar.n)
            if next_ck is not None and steps >= next_ck:
                p = out / "checkpoints" / f"steps_{steps}"
                algo.save_to_path(str(p))
                write_metadata(p, cfg, ids, agents, steps)
                while next_ck <= steps:
                    next_ck += ck_every
            if next_ev is not None and steps >= next_ev:
                evaluate_actor(cfg, _actor_of(algo, ids, module_of_rank), history, baseline, steps, t0, quiet)
                hist_path.write_text(json.dumps(history, indent=1))
                while next_ev <= steps:
                    next_ev += ev_every
        wall = time.perf_counter() - t0
        final_dir = out / "checkpoint"
        algo.save_to_path(str(final_dir))
        write_metadata(final_dir, cfg, ids, agents, steps)
        final = evaluate_actor(cfg, _actor_of(algo, ids, module_of_rank), history, baseline, steps, t0, quiet)
        hist_path.write_text(json.dumps(history, indent=1))
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
        algo.stop()
    done = steps - steps0
    log = {
        "backend": "rllib",
        "algorithm": cfg["algorithm"],
        "family": cfg["family"],
        "seed": cfg["seed"],
        "n_platoons": cfg["n_platoons"],
        "num_env_runners": rl["num_env_runners"],
        "num_learners": rl["num_learners"],
        "policies": rl["policies"],
        "address": rl["address"],
        "agents": n_agents,
        "agent_steps": int(steps),
        "agent_steps_this_run": int(done),
        "wall_s": wall,
        "agent_steps_per_s": done / wall if wall > 0 else float("nan"),
        "resumed_from": None if resume is None else str(resume),
        "iterations": iterations,
        "final_evaluation": final,
    }
    log_path.write_text(json.dumps(log, indent=1))
    if not quiet:
        print(
            f"trained {done} agent steps in {wall:.0f} s ({log['agent_steps_per_s']:.0f} agent steps/s); "
            f"checkpoint: {final_dir}",
            flush=True,
        )
    return log


__all__ = [
    "METADATA",
    "ModuleActor",
    "RLLIB_DEFAULTS",
    "algorithm_config",
    "build_algorithm",
    "find_checkpoint",
    "init_ray",
    "load_actor",
    "make_multi_agent_env",
    "resolve_rllib",
    "train",
    "training_kwargs",
]
