"""Reference rollouts of the shipped trained policies (``agents/pretrained/<name>/``).

``python train/pretrained_reference.py NAME`` writes ``NAME/reference_rollout.json``: the spacing
errors and actions of the policy (:func:`agents.load_trained_policy`) driving the parallel env
in absolute mode for a short seeded episode. ``tests/train/test_pretrained.py`` replays it: a
shipped policy must load and reproduce its reference.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1] / "agents" / "pretrained"
#: the reference scenario (short, so that the test is fast)
SCENARIO = {"seed": 5, "episode_length_s": 3.0}


def rollout(name: str) -> dict:
    from agents import load_trained_policy
    from platoon_env import car_platoon_v0, train_platoon_v0
    from platoon_env.training.config import read_toml

    run = HERE / name
    family = read_toml(run / "config.toml")["family"]
    make = car_platoon_v0 if family == "car" else train_platoon_v0
    env = make.parallel_env(episode_length_s=SCENARIO["episode_length_s"])
    pol = load_trained_policy(run, env)
    if pol.env_overrides:  # observation entries the policy was trained with (observe_actuator, ..)
        env = make.parallel_env(episode_length_s=SCENARIO["episode_length_s"], **pol.env_overrides)
        pol = load_trained_policy(run, env)
    obs, _ = env.reset(seed=SCENARIO["seed"])
    pol.reset(SCENARIO["seed"])
    errors, actions = [], []
    while env.agents:
        act = pol.act(obs)
        obs, _, _, _, infos = env.step(act)
        actions.append([float(act[a][0]) for a in env.possible_agents])
        errors.append([infos[a]["spacing_error_m"] for a in env.possible_agents])
    return {
        "scenario": SCENARIO,
        "family": family,
        "actions": actions,
        "spacing_error_m": errors,
        "max_abs_spacing_error_m": float(np.max(np.abs(errors))),
    }


if __name__ == "__main__":
    for name in sys.argv[1:]:
        (HERE / name / "reference_rollout.json").write_text(json.dumps(rollout(name), indent=1))
        print(f"wrote {HERE / name / 'reference_rollout.json'}")
