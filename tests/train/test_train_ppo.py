"""train/train_ppo.py end to end on a tiny budget: SB3 PPO in subprocess envs, saved, evaluated."""
import importlib.util
import json
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[2] / "train" / "train_ppo.py"


def _load():
    spec = importlib.util.spec_from_file_location("train_ppo", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_ppo_trains_in_subprocesses_saves_and_evaluates_against_the_adaptive_law(tmp_path):
    mod = _load()
    out = tmp_path / "ppo"
    result = mod.main(["--timesteps", "64", "--n-envs", "2", "--episode-length", "3", "--eval-episodes", "1",
                       "--out", str(out)])
    assert (out / "model.zip").stat().st_size > 0
    assert json.loads((out / "evaluation.json").read_text()) == result
    for who in ("ppo", "adaptive_law"):
        assert np.isfinite(result[who]["mean_return"]) and len(result[who]["max_abs_spacing_error_m"]) == 1
    # the baseline holds the platoon together over the short episode (random initial errors <= 0.25 m)
    assert result["adaptive_law"]["max_abs_spacing_error_m"][0] < 1.0

    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip", device="cpu")
    assert model.predict(np.zeros(model.observation_space.shape, np.float32))[0].shape == (5,)
