"""Training configurations of ``platoon train CONFIG.toml``: read, validated, resolved, written back.

A configuration is a TOML file (layout in ``train/configs/README.md``; shipped recipes in
``train/configs/``)::

    family = "car"                 # "car" | "train"
    algorithm = "PPO"              # "PPO" | "SAC"
    seed = 0
    total_timesteps = 1_000_000    # agent steps (one follower, one control step)
    n_platoons = 16                # platoons stepped together (B); slots = B x n_followers
    n_processes = 1                # processes the platoons are split over (1: this process)
    observe_law_action = false     # the adaptive law's demand as one more observation entry
    train_suites = []              # train under the conditions of these suites' train split ("env": [env] itself)
    out = "runs/train/car-ppo"     # run directory (relative: to the current directory)

    [env]          # any CarPlatoonConfig / TrainPlatoonConfig field
    [algo]         # keyword arguments of the SB3 algorithm (policy_kwargs as a sub-table)
    [normalize]    # VecNormalize: obs, reward, clip_obs, clip_reward (gamma: the algorithm's)
    [eval]         # every_steps, episodes, seed, deterministic, envs = [{name = ..., <env overrides>}, ...],
                   # suites = ["car-v2v", ...], split = "validation" (each condition of each suite is one
                   # eval env: its conditions over [env], its split's first seeds)
    [checkpoint]   # every_steps
    [bc]           # PPO: coef (0: off), kp, kv, kpl, kvl of a behaviour-cloning term towards the
                   # PD feed-forward teacher (platoon_env.training.imitation)

Every key is checked: an unknown one is a :class:`~platoon_env._validation.ParameterError`
listing the allowed ones, a bad value names the key and the allowed range. The resolved
configuration (defaults filled in) is written as ``OUT/config.toml``, so that
``platoon train OUT/config.toml`` repeats the run.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
from pathlib import Path
from typing import Any

from .._validation import ParameterError, check_choice, check_range

FAMILIES = ("car", "train")
ALGORITHMS = ("PPO", "SAC")
BACKENDS = ("sb3", "rllib")
#: the suite splits periodic evaluation may use (the held-out split is for the final comparison)
EVAL_SPLITS = ("validation", "train")

#: defaults of the top-level keys and of each table
DEFAULTS: dict[str, Any] = {
    "family": "car",
    "algorithm": "PPO",
    "seed": 0,
    "total_timesteps": 1_000_000,
    "n_platoons": 16,
    "n_processes": 1,
    "out": "runs/train/run",
    "device": "cpu",
    "torch_threads": 1,
    "progress_bar": True,
    #: append the adaptive law's demand to every observation (FollowerVecEnv's observe_law_action)
    "observe_law_action": False,
    #: scenario suites whose conditions (train split) the training platoons are spread over
    #: (as evenly as possible, in order; each condition's fields over [env]); the name "env" stands
    #: for [env] itself (e.g. its randomised V2V); empty: every platoon runs [env]
    "train_suites": [],
    "env": {},
    "algo": {},
    "normalize": {"obs": True, "reward": True, "clip_obs": 10.0, "clip_reward": 10.0},
    #: eval.envs: hand-written eval envs (seeds eval.seed ..); eval.suites: scenario suites whose
    #: conditions (on eval.split, seeds from the split's list) are eval envs too; neither given:
    #: one env, the training env ("default")
    "eval": {
        "every_steps": 200_000,
        "episodes": 4,
        "seed": 1_000_000,
        "deterministic": True,
        "envs": [],
        "suites": [],
        "split": "validation",
    },
    "checkpoint": {"every_steps": 200_000},
    #: PPO only: a behaviour-cloning term coef * mean((mean action - teacher action)^2) in the
    #: loss, the teacher being the PD feed-forward law of .imitation with these gains (coef 0: off)
    "bc": {"coef": 0.0, "kp": 1.0, "kv": 2.0, "kpl": 0.0, "kvl": 0.0},
    #: "sb3" (this process, Stable-Baselines3) or "rllib" (Ray RLlib, see .rllib_backend)
    "backend": "sb3",
    #: RLlib-only keys (env runners, learners, policies, cluster address): .rllib_backend.RLLIB_DEFAULTS
    "rllib": {},
}

#: the algorithms' defaults we change (SB3's own apply to everything else): small networks,
#: a start close to the mean action (the residual mode then starts from the adaptive law)
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "PPO": {
        "learning_rate": 3e-4,
        "n_steps": 128,
        "batch_size": 1024,
        "n_epochs": 5,
        "gamma": 0.98,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.5},
    },
    "SAC": {
        "learning_rate": 3e-4,
        "buffer_size": 200_000,
        "batch_size": 256,
        "gamma": 0.98,
        "tau": 0.01,
        "learning_starts": 2_000,
        "train_freq": 1,
        "gradient_steps": 1,
        "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.5},
    },
}


def _check_int(owner: str, name: str, value, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f"{owner}.{name} = {value!r} must be an integer")
    check_range(owner, name, value, lo, hi)
    return int(value)


def _unknown(owner: str, table: dict, allowed) -> None:
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise ParameterError(
            f"{owner}: unknown key(s) {', '.join(map(repr, extra))}; allowed: {', '.join(sorted(allowed))}"
        )


def _check_algo_keys(owner: str, algorithm: str, algo: dict) -> None:
    """The ``[algo]`` keys must be keyword arguments of the SB3 algorithm's constructor (checked
    when SB3 is installed; its own checks of the values run when the model is built)."""
    try:
        import stable_baselines3 as sb3
    except ImportError:  # resolving a config needs no SB3; training does
        return
    params = inspect.signature(getattr(sb3, algorithm).__init__).parameters
    set_by_trainer = {"self", "policy", "env", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model"}
    allowed = set(params) - set_by_trainer
    _unknown(owner, algo, allowed)


def env_config_class(family: str):
    from ..envs import CarPlatoonConfig, TrainPlatoonConfig

    return CarPlatoonConfig if family == "car" else TrainPlatoonConfig


def read_toml(path) -> dict:
    """Parse a TOML file (tomllib on Python 3.11+, tomli before)."""
    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"training config {str(p)!r} does not exist")
    with p.open("rb") as f:
        try:
            return tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise ParameterError(f"training config {str(p)!r} is not valid TOML: {e}") from None


def resolve(raw: dict, overrides: dict | None = None) -> dict:
    """Defaults filled in and every key validated; ``overrides`` (top-level keys) win."""
    owner = "training config"
    cfg = copy.deepcopy(DEFAULTS)
    raw = {**copy.deepcopy(raw), **(overrides or {})}
    _unknown(owner, raw, DEFAULTS)
    for k, v in raw.items():
        if isinstance(DEFAULTS[k], dict) and k not in ("env", "algo", "rllib"):
            if not isinstance(v, dict):
                raise ParameterError(f"{owner}.{k} must be a table, got {v!r}")
            _unknown(f"{owner}.{k}", v, DEFAULTS[k])
            cfg[k].update(v)
        else:
            cfg[k] = v
    check_choice(owner, "family", cfg["family"], FAMILIES)
    check_choice(owner, "algorithm", cfg["algorithm"], ALGORITHMS)
    check_choice(owner, "backend", cfg["backend"], BACKENDS)
    _check_int(owner, "seed", cfg["seed"], 0)
    _check_int(owner, "total_timesteps", cfg["total_timesteps"], 1)
    _check_int(owner, "n_platoons", cfg["n_platoons"], 1, 4096)
    _check_int(owner, "n_processes", cfg["n_processes"], 1, 64)
    _check_int(owner, "torch_threads", cfg["torch_threads"], 1, 64)
    if cfg["n_platoons"] % cfg["n_processes"]:
        raise ParameterError(
            f"{owner}.n_platoons = {cfg['n_platoons']} must be a multiple of n_processes = "
            f"{cfg['n_processes']} (each process steps as many platoons)"
        )
    if not isinstance(cfg["out"], str) or not cfg["out"]:
        raise ParameterError(f"{owner}.out must be a directory path (string), got {cfg['out']!r}")
    check_choice(owner, "device", cfg["device"], ("cpu", "auto", "cuda"))
    for k in ("progress_bar", "observe_law_action"):
        if not isinstance(cfg[k], bool):
            raise ParameterError(f"{owner}.{k} must be true or false, got {cfg[k]!r}")
    # env: every field must be one of the env config's, and valid (the config checks the values)
    if not isinstance(cfg["env"], dict):
        raise ParameterError(f"{owner}.env must be a table")
    cls = env_config_class(cfg["family"])
    env_fields = {f.name for f in dataclasses.fields(cls)}
    _unknown(f"{owner}.env", cfg["env"], env_fields)
    cls(**_env_kwargs(cfg["env"]))
    train_conditions(cfg, owner)
    # algo: the SB3 defaults we change, then the file's
    algo = copy.deepcopy(ALGO_DEFAULTS[cfg["algorithm"]])
    user = copy.deepcopy(cfg["algo"])
    if not isinstance(user, dict):
        raise ParameterError(f"{owner}.algo must be a table")
    pk = user.pop("policy_kwargs", {})
    algo.update(user)
    algo["policy_kwargs"] = {**algo["policy_kwargs"], **pk}
    for k in ("seed", "env", "policy", "device", "verbose", "tensorboard_log"):
        if k in algo:
            raise ParameterError(f"{owner}.algo.{k} is set by the trainer (top-level seed/device, out for the logs)")
    _check_algo_keys(f"{owner}.algo", cfg["algorithm"], algo)
    cfg["algo"] = algo
    nz = cfg["normalize"]
    for k in ("obs", "reward"):
        if not isinstance(nz[k], bool):
            raise ParameterError(f"{owner}.normalize.{k} must be true or false")
    check_range(f"{owner}.normalize", "clip_obs", nz["clip_obs"], 0.0, None, lo_open=True)
    check_range(f"{owner}.normalize", "clip_reward", nz["clip_reward"], 0.0, None, lo_open=True)
    ev = cfg["eval"]
    _check_int(f"{owner}.eval", "every_steps", ev["every_steps"], 0)
    _check_int(f"{owner}.eval", "episodes", ev["episodes"], 1, 256)
    _check_int(f"{owner}.eval", "seed", ev["seed"], 0)
    if not isinstance(ev["deterministic"], bool):
        raise ParameterError(f"{owner}.eval.deterministic must be true or false")
    if not isinstance(ev["envs"], list):
        raise ParameterError(f"{owner}.eval.envs must be a list of tables {{name = ..., <env fields>}}")
    if not isinstance(ev["suites"], list) or not all(isinstance(s, str) for s in ev["suites"]):
        raise ParameterError(f"{owner}.eval.suites must be a list of suite names, got {ev['suites']!r}")
    # model selection must not see the held-out split (routes and seeds kept for the final comparison)
    check_choice(f"{owner}.eval", "split", ev["split"], EVAL_SPLITS)
    if not ev["envs"] and not ev["suites"]:
        ev["envs"] = [{"name": "default"}]
    names = set()
    for k, e in enumerate(ev["envs"]):
        if not isinstance(e, dict) or not isinstance(e.get("name"), str):
            raise ParameterError(f"{owner}.eval.envs[{k}] must be a table with a string 'name'")
        if e["name"] in names:
            raise ParameterError(f"{owner}.eval.envs[{k}].name = {e['name']!r} is used twice")
        names.add(e["name"])
        over = {kk: vv for kk, vv in e.items() if kk != "name"}
        _unknown(f"{owner}.eval.envs[{k}]", over, env_fields)
        cls(**_env_kwargs({**cfg["env"], **over}))
    for e in _suite_eval_envs(cfg, owner):
        if e["name"] in names:
            raise ParameterError(f"{owner}.eval.envs: the name {e['name']!r} is also a condition of eval.suites")
        names.add(e["name"])
    _check_int(f"{owner}.checkpoint", "every_steps", cfg["checkpoint"]["every_steps"], 0)
    bc = cfg["bc"]
    for k in ("coef", "kp", "kv", "kpl", "kvl"):
        if isinstance(bc[k], bool) or not isinstance(bc[k], (int, float)):
            raise ParameterError(f"{owner}.bc.{k} = {bc[k]!r} must be a number")
        check_range(f"{owner}.bc", k, bc[k], 0.0, None)
    if bc["coef"] > 0 and (cfg["algorithm"] != "PPO" or cfg["backend"] != "sb3"):
        raise ParameterError(f"{owner}.bc.coef > 0 needs algorithm = 'PPO' on the sb3 backend")
    if bc["coef"] > 0 and cls(**_env_kwargs(cfg["env"])).action_mode != "absolute":
        raise ParameterError(f"{owner}.bc.coef > 0: the PD feed-forward teacher drives absolute actions")
    if not isinstance(cfg["rllib"], dict):
        raise ParameterError(f"{owner}.rllib must be a table")
    if cfg["backend"] == "rllib":  # its own checks and translation of the shared keys (no ray import)
        from .rllib_backend import resolve_rllib

        resolve_rllib(cfg, raw)
    return cfg


def _suite_eval_envs(cfg: dict, owner: str = "training config") -> list[dict]:
    """The eval envs of ``eval.suites``: one per condition of each suite on ``eval.split``, named
    ``<suite>/<condition>``, the condition's env fields over the training ``[env]`` (so the reward,
    action mode, step and episode length stay the training's), seeded from the split's list."""
    from ..scenarios.suites import get_suite

    ev = cfg["eval"]
    cls = env_config_class(cfg["family"])
    out = []
    for name in ev["suites"]:
        suite = get_suite(name)
        if suite.family != cfg["family"]:
            raise ParameterError(
                f"{owner}.eval.suites: {name!r} is a {suite.family} suite, the run trains family = {cfg['family']!r}"
            )
        for sc in suite.scenarios(ev["split"]):
            where = f"{owner}.eval.suites: {sc.name}"
            missing = sc.missing_fields()
            if missing:
                raise ParameterError(f"{where} needs env field(s) {', '.join(missing)}, not in this version")
            if ev["episodes"] > len(sc.seeds):
                raise ParameterError(
                    f"{where}: eval.episodes = {ev['episodes']} is more than its {len(sc.seeds)} seeds"
                )
            over = sc.env_kwargs()
            try:
                cls(**_env_kwargs({**cfg["env"], **over}))
            except ParameterError as e:  # e.g. a leader event after the end of the training episode
                raise ParameterError(f"{where} with the training [env]: {e}") from None
            out.append(
                {"name": f"{sc.suite}/{sc.condition}", "overrides": over, "seed": sc.seeds.start, "scenario": sc.name}
            )
    return out


def train_conditions(cfg: dict, owner: str = "training config") -> list[dict]:
    """The training conditions of ``train_suites`` (entries ``"env"``, a suite name for all of its
    conditions or ``"<suite>/<condition>"`` for one; empty: none, every platoon runs ``[env]``):
    ``{"name", "overrides", "n_platoons"}`` each, the platoons split as evenly as possible, in order."""
    from ..scenarios.suites import get_suite

    names = cfg["train_suites"]
    if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
        raise ParameterError(f"{owner}.train_suites must be a list of suite names, got {names!r}")
    if len(set(names)) != len(names):
        raise ParameterError(f"{owner}.train_suites = {names!r} names a suite twice")
    cls = env_config_class(cfg["family"])
    conds = []
    for name in names:
        if name == "env":
            conds.append({"name": "env", "overrides": {}})
            continue
        # "<suite>" takes every condition of the suite, "<suite>/<condition>" one of them
        suite_name, _, only = name.partition("/")
        suite = get_suite(suite_name)
        if suite.family != cfg["family"]:
            raise ParameterError(
                f"{owner}.train_suites: {name!r} is a {suite.family} suite, the run trains family = {cfg['family']!r}"
            )
        scenarios = suite.scenarios("train")
        if only:
            allowed = tuple(sc.condition for sc in scenarios)
            if only not in allowed:
                raise ParameterError(
                    f"{owner}.train_suites: condition {only!r} of {suite_name!r} is not one of the "
                    f"allowed values {allowed}"
                )
            scenarios = tuple(sc for sc in scenarios if sc.condition == only)
        for sc in scenarios:
            missing = sc.missing_fields()
            if missing:
                raise ParameterError(
                    f"{owner}.train_suites: {sc.name} needs env field(s) {', '.join(missing)}, not in this version"
                )
            over = sc.env_kwargs()
            try:
                cls(**_env_kwargs({**cfg["env"], **over}))
            except ParameterError as e:
                raise ParameterError(f"{owner}.train_suites: {sc.name} with the training [env]: {e}") from None
            conds.append({"name": f"{sc.suite}/{sc.condition}", "overrides": over})
    seen = [c["name"] for c in conds]
    if len(set(seen)) != len(seen):
        raise ParameterError(f"{owner}.train_suites = {names!r} names a condition twice")
    if conds and cfg["n_platoons"] < len(conds):
        raise ParameterError(
            f"{owner}.n_platoons = {cfg['n_platoons']} must be >= the {len(conds)} conditions of "
            f"train_suites (one platoon each at least)"
        )
    if conds and cfg["n_processes"] != 1:
        raise ParameterError(f"{owner}.train_suites needs n_processes = 1 (the mixture runs in this process)")
    n, c = cfg["n_platoons"], len(conds)
    for k, cond in enumerate(conds):
        cond["n_platoons"] = n // c + (1 if k < n % c else 0)
    return conds


def eval_envs(cfg: dict) -> list[dict]:
    """Every periodic-evaluation env of a resolved config, in order: ``eval.envs`` (seeds
    ``eval.seed ..``), then the conditions of ``eval.suites``; each ``{"name", "overrides",
    "seed"}`` (and ``"scenario"`` for a suite's), episode b seeded ``seed + b``."""
    ev = cfg["eval"]
    hand = [
        {"name": e["name"], "overrides": {k: v for k, v in e.items() if k != "name"}, "seed": ev["seed"]}
        for e in ev["envs"]
    ]
    return hand + _suite_eval_envs(cfg)


def _env_kwargs(table: dict) -> dict:
    """TOML arrays become the tuples the env configs expect for ranges."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}


def env_config(cfg: dict, overrides: dict | None = None):
    """The env configuration of a resolved training config (plus one eval env's overrides)."""
    over = {k: v for k, v in (overrides or {}).items() if k != "name"}
    return env_config_class(cfg["family"])(**_env_kwargs({**cfg["env"], **over}))


def load(path, overrides: dict | None = None) -> dict:
    return resolve(read_toml(path), overrides)


# ------------------------------------------------------------------------------------------
# writing (the resolved config next to the model): the TOML subset the configs use
# ------------------------------------------------------------------------------------------


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ParameterError(f"training config: {v!r} cannot be written")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    if v is None:
        raise ParameterError("training config: None has no TOML form (leave the key out for the default)")
    raise ParameterError(f"training config: a {type(v).__name__} ({v!r}) cannot be written to TOML")


def dumps(cfg: dict) -> str:
    """TOML text of a resolved config (top-level scalars, then one table per section)."""
    lines = []
    tables = []
    for k, v in cfg.items():
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_value(v)}")
    for name, table in tables:
        lines.append("")
        lines.append(f"[{name}]")
        for k, v in table.items():
            if v is None:
                continue  # None means "the default" in the env configs
            lines.append(f"{k} = {_value(v)}")
    return "\n".join(lines) + "\n"


def write(cfg: dict, path) -> Path:
    p = Path(path)
    p.write_text(dumps(cfg))
    return p


__all__ = [
    "ALGORITHMS",
    "ALGO_DEFAULTS",
    "BACKENDS",
    "DEFAULTS",
    "EVAL_SPLITS",
    "FAMILIES",
    "dumps",
    "env_config",
    "eval_envs",
    "load",
    "train_conditions",
    "read_toml",
    "resolve",
    "write",
]
