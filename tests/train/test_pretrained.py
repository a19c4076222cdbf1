"""The shipped trained policies load and reproduce their reference rollouts (spacing errors
within 1e-6 m, actions within 1e-5)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
ROOT = Path(__file__).resolve().parents[2] / "agents" / "pretrained"
REFERENCE = Path(__file__).resolve().parents[2] / "train" / "pretrained_reference.py"
NAMES = sorted(p.parent.name for p in ROOT.glob("*/model.zip"))


def _reference_module():
    spec = importlib.util.spec_from_file_location("pretrained_reference", REFERENCE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_car_and_a_train_policy_are_shipped_and_resolve_by_name():
    from agents.resolve import list_pretrained, pretrained_path
    from platoon_env.training.config import read_toml

    assert {"car", "train"} <= set(NAMES) and list_pretrained() == NAMES
    for name in ("car", "train"):
        assert pretrained_path(name) == ROOT / name
        # each is its family's policy (the loader builds the env's observation from it)
        assert read_toml(ROOT / name / "config.toml")["family"] == name


@pytest.mark.parametrize("name", NAMES)
def test_pretrained_policy_reproduces_its_reference(name):
    ref = json.loads((ROOT / name / "reference_rollout.json").read_text())
    got = _reference_module().rollout(name)
    assert got["scenario"] == ref["scenario"] and got["family"] == ref["family"]
    np.testing.assert_allclose(got["actions"], ref["actions"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(got["spacing_error_m"], ref["spacing_error_m"], rtol=0, atol=1e-6)
