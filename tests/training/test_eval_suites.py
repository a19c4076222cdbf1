"""Periodic evaluation on scenario suites (``[eval] suites = [...]``, ``split``): every condition
of a suite is one eval env with the split's seeds, and its adaptive-law figures are those of the
suite's scenario driven directly through the parallel env."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from platoon_env._validation import ParameterError  # noqa: E402
from platoon_env.cli import main as cli_main  # noqa: E402
from platoon_env.scenarios.suites import VALIDATION_SEEDS, get_suite  # noqa: E402
from platoon_env.training import config as tc  # noqa: E402

ENV = {"n_followers": 3, "episode_length_s": 2.0, "action_mode": "residual", "w_spacing": 50.0}


def _cfg(**eval_keys):
    return tc.resolve({"family": "car", "env": dict(ENV), "eval": {"episodes": 2, **eval_keys}})


def test_suite_conditions_become_eval_envs_on_the_validation_seeds():
    cfg = _cfg(suites=["car-v2v", "car-actuator"], envs=[{"name": "nominal"}], seed=7)
    envs = tc.eval_envs(cfg)
    names = [e["name"] for e in envs]
    conds = [c for c, _ in get_suite("car-v2v").conditions] + [c for c, _ in get_suite("car-actuator").conditions]
    assert names == ["nominal"] + [f"car-v2v/{c}" for c in conds[:3]] + [f"car-actuator/{c}" for c in conds[3:]]
    assert envs[0]["seed"] == 7 and all(e["seed"] == VALIDATION_SEEDS.start for e in envs[1:])
    # the condition over the training env: reward, action mode and episode length kept
    ec = tc.env_config(cfg, envs[3]["overrides"])  # car-v2v/delay0.3-loss0.3
    assert (ec.delay_s, ec.packet_loss, ec.randomize_delay) == (0.3, 0.3, False)
    assert (ec.w_spacing, ec.action_mode, ec.episode_length_s, ec.n_followers) == (50.0, "residual", 2.0, 3)
    # the training split can be chosen too (its seeds start at 0)
    assert {e["seed"] for e in tc.eval_envs(_cfg(suites=["car-v2v"], split="train"))} == {0}
    # neither envs nor suites: the training env itself; suites alone: no default env
    assert [e["name"] for e in tc.eval_envs(_cfg())] == ["default"]
    assert "default" not in [e["name"] for e in tc.eval_envs(_cfg(suites=["car-v2v"]))]


def test_suite_eval_errors_are_named():
    with pytest.raises(ParameterError, match=r"eval.split = 'held-out' is not one of the allowed values"):
        _cfg(suites=["car-v2v"], split="held-out")
    with pytest.raises(ParameterError, match="unknown suite 'car-v3v'"):
        _cfg(suites=["car-v3v"])
    with pytest.raises(ParameterError, match="'train-v2v' is a train suite"):
        _cfg(suites=["train-v2v"])
    with pytest.raises(ParameterError, match="eval.episodes = 21 is more than its 20 seeds"):
        tc.resolve({"family": "car", "env": dict(ENV), "eval": {"episodes": 21, "suites": ["car-v2v"]}})
    # the emergency brake at 20 s is after the end of a 2 s training episode
    with pytest.raises(ParameterError, match=r"car-emergency/validation/brake20@builtin with the training \[env\]"):
        _cfg(suites=["car-emergency"])
    with pytest.raises(ParameterError, match="'car-v2v/delay0.1-loss0.1' is also a condition"):
        _cfg(suites=["car-v2v"], envs=[{"name": "car-v2v/delay0.1-loss0.1"}])


def test_training_evaluates_on_the_suite_as_a_direct_rollout_of_its_scenario(tmp_path):
    cfg_path = tmp_path / "suite.toml"
    cfg_path.write_text(
        f'family = "car"\nseed = 1\ntotal_timesteps = 120\nn_platoons = 2\nprogress_bar = false\n'
        f'out = "{(tmp_path / "run").as_posix()}"\n'
        '[env]\nn_followers = 3\nepisode_length_s = 2.0\naction_mode = "residual"\n'
        "[algo]\nn_steps = 20\nbatch_size = 60\nn_epochs = 1\n[algo.policy_kwargs]\nnet_arch = [8]\n"
        '[eval]\nevery_steps = 0\nepisodes = 2\nsuites = ["car-v2v"]\n[checkpoint]\nevery_steps = 0\n'
    )
    assert cli_main(["train", str(cfg_path), "--quiet"]) == 0
    final = json.loads((tmp_path / "run" / "train_log.json").read_text())["final_evaluation"]["envs"]
    sc = next(s for s in get_suite("car-v2v").scenarios("validation") if s.condition == "delay0.3-loss0.3")
    got = final["car-v2v/delay0.3-loss0.3"]
    assert got["scenario"] == sc.name and got["first_seed"] == sc.seeds[0]
    # the law on the suite's scenario, its first two validation seeds, through the parallel env
    env = sc.make_env(n_followers=3, episode_length_s=2.0, action_mode="residual")
    rms = []
    for seed in sc.seeds[:2]:
        env.reset(seed=seed)
        e2 = []
        while env.agents:
            *_, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
            e2.append(np.mean([infos[a]["spacing_error_m"] ** 2 for a in env.possible_agents]))
        rms.append(np.sqrt(np.mean(e2)))
    np.testing.assert_allclose(got["adaptive_law"]["spacing_rms_m"], np.mean(rms), rtol=1e-9)
    assert got["policy"]["collisions"] == 0 and np.isfinite(got["policy"]["jerk_rms_mps3"])
