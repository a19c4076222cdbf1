"""train/train_ppo.py is `platoon train` on the shipped car recipe (or the config given)."""

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
SCRIPT = Path(__file__).resolve().parents[2] / "train" / "train_ppo.py"


def _load():
    spec = importlib.util.spec_from_file_location("train_ppo", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_wrapper_forwards_to_platoon_train(tmp_path):
    mod = _load()
    assert mod.DEFAULT_CONFIG.is_file()
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        "n_platoons = 1\ntotal_timesteps = 100\nprogress_bar = false\n"
        "[env]\nn_followers = 2\nepisode_length_s = 1.0\n"
        "[algo]\nn_steps = 25\nbatch_size = 50\nn_epochs = 1\n"
        "[eval]\nepisodes = 1\n[checkpoint]\nevery_steps = 0\n"
    )
    assert mod.main([str(cfg), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    log = json.loads((tmp_path / "run" / "train_log.json").read_text())
    assert log["algorithm"] == "PPO" and log["agent_steps"] == 100 and (tmp_path / "run" / "model.zip").is_file()
