"""Policies by name: ``make_policy(spec, env)`` for ``platoon evaluate`` and scripts.

``spec`` is one of

* a baseline: ``adaptive``, ``acc``, ``path``, ``ploeg``, ``random`` (:mod:`agents.policies`);
* a path to a trained model (a file or directory that exists);
* ``pretrained:NAME``: a policy shipped with the package under ``agents/pretrained/``
  (:func:`list_pretrained` lists them).

Trained models and pretrained policies are loaded by ``agents.trained.load_trained_policy(path,
env)``; a clear error says so if that loader is not installed. A loaded policy that needs env
settings of its own (e.g. the action mode it was trained with) lists them as a dict attribute
``env_overrides``; ``platoon evaluate`` then rebuilds the scenario's env with them.
"""

from __future__ import annotations

from pathlib import Path

from .policies import ACCPolicy, AdaptiveLawPolicy, PathCACCPolicy, PloegCACCPolicy, Policy, RandomPolicy

#: the baselines by the names the command line uses
BASELINES: dict[str, type[Policy]] = {
    "adaptive": AdaptiveLawPolicy,
    "acc": ACCPolicy,
    "path": PathCACCPolicy,
    "ploeg": PloegCACCPolicy,
    "random": RandomPolicy,
}

#: where shipped trained policies live: ``pretrained:NAME`` is the entry ``NAME`` (a file
#: ``NAME.<ext>`` or a directory ``NAME``) of this directory
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"

PRETRAINED_PREFIX = "pretrained:"

#: ``rllib:PATH``: a run directory or checkpoint of ``platoon train --backend rllib``
RLLIB_PREFIX = "rllib:"


class PolicySpecError(ValueError):
    """A policy specification that names nothing loadable (the message says what is allowed)."""


def list_pretrained() -> list[str]:
    """Names usable as ``pretrained:NAME`` (sorted; empty if none is shipped)."""
    if not PRETRAINED_DIR.is_dir():
        return []
    # a run directory (with its model.zip) or a model file
    return sorted(
        {
            p.name.split(".", 1)[0]
            for p in PRETRAINED_DIR.iterdir()
            if not p.name.startswith((".", "_")) and ((p / "model.zip").is_file() or p.suffix == ".zip")
        }
    )


def pretrained_path(name: str) -> Path:
    """The file or directory of ``pretrained:NAME``."""
    hits = (
        sorted(p for p in PRETRAINED_DIR.glob(f"{name}*") if p.name.split(".", 1)[0] == name)
        if PRETRAINED_DIR.is_dir()
        else []
    )
    if not hits:
        have = list_pretrained()
        raise PolicySpecError(
            f"no pretrained policy {name!r}; available: {', '.join(have) if have else 'none shipped'}"
        )
    return hits[0]


def _load_trained(path: Path, env) -> Policy:
    try:
        from .trained import load_trained_policy
    except ImportError as e:
        raise PolicySpecError(
            f"cannot load the trained model {str(path)!r}: agents.trained.load_trained_policy is not "
            f"available in this installation ({e})"
        ) from None
    return load_trained_policy(path, env)


def make_policy(spec: str, env) -> Policy:
    """The policy ``spec`` names, built for the parallel env ``env`` (see the module docstring).

    Raises :class:`PolicySpecError` for a spec that names nothing; a baseline that cannot run on
    the env's configuration (e.g. ``path`` without a leader link) raises the controller's
    :class:`~platoon_env._validation.ParameterError`.
    """
    if not isinstance(spec, str) or not spec:
        raise PolicySpecError(f"policy must be a non-empty string, got {spec!r}")
    if spec in BASELINES:
        return BASELINES[spec](env)
    if spec.startswith(PRETRAINED_PREFIX):
        return _load_trained(pretrained_path(spec[len(PRETRAINED_PREFIX) :]), env)
    if spec.startswith(RLLIB_PREFIX):
        path = Path(spec[len(RLLIB_PREFIX) :])
        if not path.exists():
            raise PolicySpecError(
                f"policy {spec!r}: {str(path)!r} does not exist (rllib:RUN_DIR or "
                "rllib:CHECKPOINT_DIR of platoon train --backend rllib)"
            )
        from .rllib_policy import load_rllib_policy

        return load_rllib_policy(path, env)
    path = Path(spec)
    if path.exists():
        return _load_trained(path, env)
    raise PolicySpecError(
        f"policy {spec!r} is neither a baseline ({', '.join(BASELINES)}), nor "
        f"'pretrained:NAME' (available: {', '.join(list_pretrained()) or 'none shipped'}), "
        "nor an existing model path"
    )


__all__ = [
    "BASELINES",
    "PRETRAINED_DIR",
    "RLLIB_PREFIX",
    "PolicySpecError",
    "list_pretrained",
    "make_policy",
    "pretrained_path",
]
