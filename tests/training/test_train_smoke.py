"""``platoon train`` smoke runs per algorithm (a few thousand agent steps on short episodes and
tiny nets): finite losses in the TensorBoard logs, the resolved config, a checkpoint that reloads
to the same actions, resume, and the config's named errors."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from platoon_env._validation import ParameterError  # noqa: E402
from platoon_env.cli import main as cli_main  # noqa: E402
from platoon_env.training import config as tc  # noqa: E402

SMOKE = """
family = "car"
algorithm = "{algo}"
seed = 3
total_timesteps = {steps}
n_platoons = 2
out = "{out}"
progress_bar = false
[env]
n_followers = 3
episode_length_s = 2.0
action_mode = "residual"
[algo]
{algo_lines}
[algo.policy_kwargs]
net_arch = [8, 8]
[eval]
every_steps = 600
episodes = 2
envs = [{{name = "nominal"}}, {{name = "v2v", delay_s = 0.2, packet_loss = 0.2, randomize_delay = false}}]
[checkpoint]
every_steps = 600
"""
ALGO = {
    "PPO": ("n_steps = 50\nbatch_size = 100\nn_epochs = 2", ("train/value_loss", "train/policy_gradient_loss")),
    "SAC": ("batch_size = 32\nlearning_starts = 200", ("train/actor_loss", "train/critic_loss")),
}
LOSSES = {k: v[1] for k, v in ALGO.items()}


def _write(tmp_path: Path, algo: str, steps: int = 1500) -> Path:
    p = tmp_path / f"{algo}.toml"
    p.write_text(SMOKE.format(algo=algo, steps=steps, out=(tmp_path / algo).as_posix(), algo_lines=ALGO[algo][0]))
    return p


def _scalars(run: Path) -> dict:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = {}
    for events in run.glob("tb/*/events.out.tfevents.*"):
        acc = EventAccumulator(str(events))
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend(e.value for e in acc.Scalars(tag))
    return out


def _obs_batch():
    """Observations of a real rollout (one seeded parallel env reset), one row per follower."""
    from platoon_env import car_platoon_v0

    env = car_platoon_v0.parallel_env(n_followers=3, episode_length_s=2.0, action_mode="residual")
    obs, _ = env.reset(seed=8)
    return env, obs


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_train_smoke_run_writes_a_reloadable_model_with_finite_losses(tmp_path, algo):
    cfg_path = _write(tmp_path, algo)
    assert cli_main(["train", str(cfg_path), "--quiet"]) == 0
    run = tmp_path / algo
    log = json.loads((run / "train_log.json").read_text())
    assert log["agent_steps"] >= 1500 and log["slots"] == 6 and log["agent_steps_per_s"] > 0
    # the resolved config repeats the run: the same as resolving the file again
    assert tc.load(run / "config.toml") == tc.load(cfg_path)
    scalars = _scalars(run)
    for tag in LOSSES[algo]:
        assert scalars.get(tag), f"no {tag} logged"
        assert all(math.isfinite(v) for v in scalars[tag])
    assert "eval/v2v/spacing_rms_m" in scalars and "time/fps" in scalars
    evals = json.loads((run / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evals][:2] == [600, 1200]
    for e in evals:
        for name in ("nominal", "v2v"):
            r = e["envs"][name]
            assert r["policy"]["collisions"] == 0 and 0 < r["policy"]["spacing_rms_m"] < 1.0
            # the law on the same validation episodes, computed once
            assert r["adaptive_law"] == evals[0]["envs"][name]["adaptive_law"]
    # a checkpoint reloads to the same actions (SB3 + VecNormalize by hand, and the loader)
    from stable_baselines3 import PPO, SAC

    from agents import load_trained_policy
    from platoon_env.training.trainer import checkpoint_files

    ckpt = sorted((run / "checkpoints").glob("model_*_steps.zip"))[-1]
    files = checkpoint_files(ckpt)
    assert files["vecnormalize"] is not None and (files["replay_buffer"] is not None) == (algo == "SAC")
    env, obs = _obs_batch()
    pol = load_trained_policy(ckpt, env)
    import pickle

    model = {"PPO": PPO, "SAC": SAC}[algo].load(str(ckpt), device="cpu")
    with open(files["vecnormalize"], "rb") as f:
        vn = pickle.load(f)
    m = np.array([obs[a] for a in env.possible_agents])
    direct = model.predict(vn.normalize_obs(m), deterministic=True)[0].reshape(-1)
    got = pol.act(obs)
    np.testing.assert_allclose([got[a][0] for a in env.possible_agents], np.clip(direct, -1, 1), rtol=0, atol=1e-7)
    again = load_trained_policy(ckpt, env).act(obs)
    assert all(np.array_equal(got[a], again[a]) for a in got)
    # resume: continues the step count from the checkpoint, to the new total
    steps_ckpt = int(ckpt.stem.split("_")[1])
    assert (
        cli_main(
            [
                "train",
                str(cfg_path),
                "--quiet",
                "--resume",
                str(ckpt),
                "--total-timesteps",
                str(steps_ckpt + 300),
                "--out",
                str(tmp_path / "resumed"),
            ]
        )
        == 0
    )
    log2 = json.loads((tmp_path / "resumed" / "train_log.json").read_text())
    assert steps_ckpt + 300 <= log2["agent_steps"] < steps_ckpt + 300 + 300
    assert log2["agent_steps_this_run"] == log2["agent_steps"] - steps_ckpt


@pytest.mark.parametrize("observe_law", [False, True])
def test_residual_policy_on_an_absolute_env_drives_as_on_the_residual_env(tmp_path, observe_law):
    """A residual model evaluated on an absolute env (the law run from the observations)
    reproduces its rollout on the residual env."""
    from agents import load_trained_policy
    from platoon_env import car_platoon_v0

    cfg_path = _write(tmp_path, "PPO", steps=300)
    if observe_law:
        cfg_path.write_text("observe_law_action = true\n" + cfg_path.read_text())
    assert cli_main(["train", str(cfg_path), "--quiet"]) == 0
    kw = dict(n_followers=3, episode_length_s=2.0)
    res = car_platoon_v0.parallel_env(action_mode="residual", **kw)
    ab = car_platoon_v0.parallel_env(**kw)
    p_res = load_trained_policy(tmp_path / "PPO", res)
    p_ab = load_trained_policy(tmp_path / "PPO", ab)
    o_r, _ = res.reset(seed=2)
    o_a, _ = ab.reset(seed=2)
    p_res.reset(2), p_ab.reset(2)
    while ab.agents:
        o_r, *_, i_r = res.step(p_res.act(o_r))
        o_a, *_, i_a = ab.step(p_ab.act(o_a))
    np.testing.assert_allclose(
        [i_a[a]["spacing_error_m"] for a in ab.possible_agents],
        [i_r[a]["spacing_error_m"] for a in res.possible_agents],
        atol=1e-6,
    )


def test_training_config_errors_are_named(tmp_path, capsys):
    with pytest.raises(ParameterError, match="unknown key.*'n_platons'.*allowed"):
        tc.resolve({"n_platons": 4})
    with pytest.raises(ParameterError, match=r"algorithm = 'DQN' is not one of the allowed values \('PPO', 'SAC'\)"):
        tc.resolve({"algorithm": "DQN"})
    with pytest.raises(ParameterError, match=r"env: unknown key.*'spacing'"):
        tc.resolve({"env": {"spacing": 3.0}})
    with pytest.raises(ParameterError, match="action_mode"):
        tc.resolve({"env": {"action_mode": "delta"}})
    with pytest.raises(ParameterError, match="multiple of n_processes"):
        tc.resolve({"n_platoons": 3, "n_processes": 2})
    with pytest.raises(ParameterError, match=r"eval.envs\[1\].name = 'a' is used twice"):
        tc.resolve({"eval": {"envs": [{"name": "a"}, {"name": "a"}]}})
    with pytest.raises(ParameterError, match="algo.seed is set by the trainer"):
        tc.resolve({"algo": {"seed": 1}})
    # the [algo] keys are the SB3 algorithm's keyword arguments (PPO has no buffer_size)
    with pytest.raises(ParameterError, match=r"algo: unknown key.*'buffer_size'.*allowed: batch_size"):
        tc.resolve({"algo": {"buffer_size": 1000}})
    assert tc.resolve({"algorithm": "SAC", "algo": {"buffer_size": 1000}})["algo"]["buffer_size"] == 1000
    bad = tmp_path / "bad.toml"
    bad.write_text("family = car\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        tc.load(bad)
    # the command prints the named error (exit code 2), no traceback
    assert cli_main(["train", str(bad)]) == 2
    assert "platoon train: error: training config" in capsys.readouterr().err
    # a value SB3 or torch refuses when the model is built is named too
    lr = tmp_path / "lr.toml"
    lr.write_text(f'family = "car"\nn_platoons = 1\nout = "{tmp_path / "run"}"\n[algo]\nlearning_rate = -1.0\n')
    assert cli_main(["train", str(lr)]) == 2
    assert "platoon train: error: training config.algo (PPO): Invalid learning rate" in capsys.readouterr().err


def test_shipped_configs_resolve_and_round_trip(tmp_path):
    root = Path(__file__).resolve().parents[2] / "train" / "configs"
    files = sorted(root.glob("*.toml"))
    assert {f.stem for f in files} >= {"car_ppo_residual", "car_sac_residual", "train_ppo_residual"}
    for f in files:
        cfg = tc.load(f)
        tc.write(cfg, tmp_path / f.name)
        assert tc.load(tmp_path / f.name) == cfg


def test_train_family_smoke_run(tmp_path):
    """A train-platoon run (the rail model at a 0.5 ms step)."""
    cfg = tmp_path / "rail.toml"
    cfg.write_text(
        f'family = "train"\nn_platoons = 1\ntotal_timesteps = 120\nprogress_bar = false\n'
        f'out = "{(tmp_path / "rail").as_posix()}"\n'
        '[env]\nepisode_length_s = 1.0\naction_mode = "residual"\ndt_s = 5e-4\n'
        "[algo]\nn_steps = 20\nbatch_size = 40\nn_epochs = 1\n"
        "[eval]\nepisodes = 1\n[checkpoint]\nevery_steps = 0\n"
    )
    assert cli_main(["train", str(cfg), "--quiet"]) == 0
    log = json.loads((tmp_path / "rail" / "train_log.json").read_text())
    assert log["family"] == "train" and log["slots"] == 2 and log["agent_steps"] == 120
    ev = log["final_evaluation"]["envs"]["default"]
    assert ev["policy"]["collisions"] == 0 and np.isfinite(ev["policy"]["spacing_rms_m"])


def test_policy_trained_with_the_actuator_observed_asks_for_it_and_evaluates_as_a_direct_rollout(tmp_path):
    """A model trained with ``observe_actuator`` refuses an env without it (naming the field), lists
    it in ``env_overrides``, and ``platoon evaluate`` runs it on a rebuilt scenario env exactly as
    a rollout on an env with the field on."""
    from agents import load_trained_policy
    from platoon_env.scenarios import get_suite
    from platoon_env.scenarios.evaluate import COMFORT_RECORD_INTERVAL_S, evaluate, parse_policy_args, rollout

    cfg_path = _write(tmp_path, "PPO", steps=300)
    text = cfg_path.read_text().replace('action_mode = "residual"', 'action_mode = "residual"\nobserve_actuator = true')
    cfg_path.write_text("observe_law_action = true\n" + text)
    assert cli_main(["train", str(cfg_path), "--quiet"]) == 0
    sc = get_suite("car-actuator").scenarios("held-out")[2]  # lag with the jerk limit
    plain = sc.make_env(episode_length_s=1.0)
    p = load_trained_policy(tmp_path / "PPO", plain)
    assert p.env_overrides == {"observe_actuator": True}
    obs, _ = plain.reset(seed=1)
    with pytest.raises(ParameterError, match="observe_actuator = True"):
        p.act(obs)
    rows, skipped = evaluate([sc], parse_policy_args([f"m={tmp_path / 'PPO'}"]), 1, episode_length_s=1.0)
    assert not skipped and len(rows) == 1
    env = sc.make_env(episode_length_s=1.0, record_interval_s=COMFORT_RECORD_INTERVAL_S, observe_actuator=True)
    direct = rollout(env, load_trained_policy(tmp_path / "PPO", env), sc.seeds[0])
    assert rows[0]["spacing_rms_m"] == pytest.approx(direct["spacing_rms_m"], rel=1e-12)
    assert rows[0]["jerk_rms_mps3"] == pytest.approx(direct["jerk_rms_mps3"], rel=1e-12)
    # the network sees the actuator entries: shifting them changes its actions
    o, _ = env.reset(seed=1)
    pol = load_trained_policy(tmp_path / "PPO", env)
    m = np.array([o[a] for a in env.possible_agents])
    cols = [env.observation_names.index(n) for n in ("accel_command", "accel_delivered")]
    m2 = m.copy()
    m2[:, cols] += 1.0
    law = np.zeros((len(m), 1))
    assert not np.allclose(pol.raw_actions(np.hstack([m, law])), pol.raw_actions(np.hstack([m2, law])))
