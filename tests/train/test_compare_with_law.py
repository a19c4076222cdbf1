"""train/compare_with_law.py: the policy and the law on the same seeded episodes, ratios of means."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
SCRIPT = Path(__file__).resolve().parents[2] / "train" / "compare_with_law.py"


def test_compare_with_law_on_a_tiny_run(tmp_path):
    from platoon_env.cli import main as cli_main
    from platoon_env.envs import CarPlatoonConfig
    from platoon_env.training.trainer import adaptive_law_metrics

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        f'n_platoons = 1\ntotal_timesteps = 100\nprogress_bar = false\nout = "{(tmp_path / "run").as_posix()}"\n'
        '[env]\nn_followers = 2\nepisode_length_s = 1.0\naction_mode = "residual"\n'
        "[algo]\nn_steps = 25\nbatch_size = 50\nn_epochs = 1\n"
        '[eval]\nepisodes = 1\nenvs = [{name = "nominal"}, {name = "lossy", packet_loss = 0.3}]\n'
        "[checkpoint]\nevery_steps = 0\n"
    )
    assert cli_main(["train", str(cfg), "--quiet"]) == 0
    spec = importlib.util.spec_from_file_location("compare_with_law", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.main([str(tmp_path / "run"), "--episodes", "3", "--seed", "77", "--episode-length", "1.5"])
    assert res == json.loads((tmp_path / "run" / "model_vs_law.json").read_text())
    assert set(res["envs"]) == {"nominal", "lossy"}
    for name, over in (("nominal", {}), ("lossy", {"packet_loss": 0.3})):
        row = res["envs"][name]
        law = adaptive_law_metrics(
            "car", CarPlatoonConfig(n_followers=2, episode_length_s=1.5, action_mode="residual", **over), 3, 77
        )
        assert row["adaptive_law"]["spacing_rms_m"] == law["spacing_rms_m"]
        assert row["policy"]["steps"] == [15, 15, 15]
        p, b = row["policy"], row["adaptive_law"]
        assert row["spacing_ratio"] == pytest.approx(np.mean(p["spacing_rms_m"]) / np.mean(b["spacing_rms_m"]))
        lo, hi = p["jerk_rms_ci95_mps3"]
        assert lo <= p["jerk_rms_mean_mps3"] <= hi
