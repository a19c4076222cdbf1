"""Behaviour cloning of the PD feed-forward teacher (platoon_env.training.imitation and
train/behaviour_clone.py): the teacher is the formula on the env's own quantities, the cloned
policy reproduces it, and `platoon train --resume` fine-tunes the clone."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
SCRIPT = Path(__file__).resolve().parents[2] / "train" / "behaviour_clone.py"


def test_teacher_is_pd_with_the_predecessors_acceleration_fed_forward():
    from platoon_env.envs import CarFollowerVecEnv
    from platoon_env.training.imitation import pd_feedforward_actions

    # ideal V2V, so that the received accelerations are the vehicles' own
    env = CarFollowerVecEnv(2, seed=3, n_followers=4, randomize_delay=False, packet_loss=0.0, delay_s=0.0)
    obs = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(15):
        obs, *_ = env.step(rng.uniform(-0.5, 0.5, (8, 1)).astype(np.float32))
    core = env.core
    kp, kv = 0.3, 0.9
    got = pd_feedforward_actions(obs, env.observation_names, env.config, kp, kv).reshape(2, 4)
    a_pred = core.plant.accel[:, :-1]  # each follower's predecessor, the leader first
    demand = a_pred + kp * core.spacing_error + kv * core.gap_rate
    want = np.clip(np.where(demand >= 0, demand / 1.5, demand / 3.0), -1, 1)  # the normal drive mode
    assert np.abs(want).max() > 0.01
    np.testing.assert_allclose(got, want, atol=2e-5)


def test_teacher_refuses_a_residual_env():
    from platoon_env._validation import ParameterError
    from platoon_env.envs import CarFollowerVecEnv
    from platoon_env.training.imitation import pd_feedforward_actions

    env = CarFollowerVecEnv(1, seed=0, action_mode="residual")
    with pytest.raises(ParameterError, match="action_mode = 'residual'"):
        pd_feedforward_actions(env.reset(), env.observation_names, env.config)


def test_cloned_policy_reproduces_the_teacher_and_resumes(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from agents import load_trained_policy
    from platoon_env import car_platoon_v0
    from platoon_env.training import config as tc
    from platoon_env.training.imitation import pd_feedforward_actions
    from platoon_env.training.trainer import train

    cfg_file = tmp_path / "bc.toml"
    cfg_file.write_text(
        "n_platoons = 2\ntotal_timesteps = 200\nprogress_bar = false\n"
        "[env]\nn_followers = 3\nepisode_length_s = 5.0\nobserve_actuator = true\n"
        "[algo]\nn_steps = 25\nbatch_size = 50\nn_epochs = 1\n[algo.policy_kwargs]\nnet_arch = [32, 32]\n"
        "[eval]\nepisodes = 1\nevery_steps = 0\n[checkpoint]\nevery_steps = 0\n"
    )
    spec = importlib.util.spec_from_file_location("behaviour_clone", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    init = tmp_path / "init"
    assert mod.main([str(cfg_file), "--out", str(init), "--steps", "20000", "--epochs", "20"]) == 0
    log = json.loads((init / "clone_log.json").read_text())
    assert log["teacher_steps"] == 19998 and np.isfinite(log["value_mse"])
    # the clone drives as the teacher on an episode it never saw (parallel env, another seed)
    env = car_platoon_v0.parallel_env(n_followers=3, episode_length_s=5.0, observe_actuator=True)
    pol = load_trained_policy(init, env)
    obs, _ = env.reset(seed=77)
    pol.reset(77)
    names = env.observation_names
    err, size = [], []
    for _ in range(40):
        act = pol.act(obs)
        m = np.stack([obs[a] for a in env.possible_agents])
        teach = pd_feedforward_actions(m, names, env.config).ravel()
        err.append(np.abs(np.array([act[a][0] for a in env.possible_agents]) - teach))
        size.append(np.abs(teach))
        obs, *_ = env.step(act)
    # an untrained network is off by about the actions' own size; the clone by a small part of it
    assert np.median(err) < 0.1 and np.mean(err) < 0.25 * np.mean(size), (np.median(err), np.mean(size))
    # and PPO fine-tunes it (the resume path of platoon train)
    cfg = tc.load(cfg_file, {"out": str(tmp_path / "run")})
    out = train(cfg, resume=init, quiet=True)
    assert out["agent_steps"] >= 200 and out["resumed_from"] == str(init)
    before = PPO.load(init / "model.zip").policy.state_dict()
    after = PPO.load(tmp_path / "run" / "model.zip").policy.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_teacher_leader_terms_only_where_the_leader_is_read_beyond_the_predecessor():
    from platoon_env.envs import CarFollowerVecEnv
    from platoon_env.training.imitation import pd_feedforward_actions

    env = CarFollowerVecEnv(2, seed=5, n_followers=4, topology="PLF", randomize_delay=False, delay_s=0.2)
    obs = env.reset()
    rng = np.random.default_rng(1)
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-0.5, 0.5, (8, 1)).astype(np.float32))
    names, cfg = env.observation_names, env.config
    base = pd_feedforward_actions(obs, names, cfg, 1.0, 2.0)
    both = pd_feedforward_actions(obs, names, cfg, 1.0, 2.0, 0.5, 1.5)
    c = {n: names.index(n) for n in names}
    first = obs[:, c["rank-1_mask"]] < 0.5  # follower 1: its predecessor is the leader
    np.testing.assert_array_equal(both[first], base[first])
    # the rest: kpl e_L + kvl de_L/dt on the leader's data extrapolated over its age
    o = obs[~first].astype(float)
    age = o[:, c["leader_age"]] * cfg.age_scale_s
    assert age.max() > 0.1
    a0 = o[:, c["leader_accel"]] * cfg.accel_scale_mps2
    dv = o[:, c["leader_relative_speed"]] * cfg.relative_speed_scale_mps
    v0 = o[:, c["speed"]] * cfg.speed_scale_mps + dv
    e0 = o[:, c["leader_position_error"]] * cfg.position_scale_m + v0 * age + 0.5 * a0 * age**2
    a_pred = o[:, c["rank-1_accel"]] * cfg.accel_scale_mps2
    demand = a_pred + o[:, c["spacing_error"]] * cfg.position_scale_m + 2.0 * o[:, c["gap_rate"]] * 5.0
    demand += 0.5 * e0 + 1.5 * (dv + a0 * age)
    want = np.clip(np.where(demand >= 0, demand / 1.5, demand / 3.0), -1, 1)
    np.testing.assert_allclose(both[~first].ravel(), want, atol=2e-5)


def test_bc_term_in_the_ppo_loss(tmp_path):
    """[bc] coef > 0: PPO with the behaviour-cloning term trains, logs it, and saves a model
    that loads as plain PPO; the config refuses it where the teacher cannot drive."""
    from stable_baselines3 import PPO

    from platoon_env._validation import ParameterError
    from platoon_env.training import config as tc
    from platoon_env.training.trainer import train

    raw = {
        "n_platoons": 2,
        "total_timesteps": 200,
        "progress_bar": False,
        "out": str(tmp_path / "run"),
        "env": {"n_followers": 3, "episode_length_s": 5.0, "action_mode": "absolute"},
        "algo": {"n_steps": 25, "batch_size": 50, "n_epochs": 1, "policy_kwargs": {"net_arch": [16, 16]}},
        "eval": {"episodes": 1, "every_steps": 0},
        "checkpoint": {"every_steps": 0},
        "bc": {"coef": 10.0, "kp": 1.0, "kv": 2.0},
    }
    cfg = tc.resolve(raw)
    out = train(cfg, quiet=True)
    assert out["agent_steps"] >= 200
    PPO.load(tmp_path / "run" / "model.zip")
    with pytest.raises(ParameterError, match="absolute actions"):
        tc.resolve({**raw, "env": {**raw["env"], "action_mode": "residual"}})
    with pytest.raises(ParameterError, match="needs algorithm = 'PPO'"):
        tc.resolve({**raw, "algorithm": "SAC", "algo": {}})
    with pytest.raises(ParameterError, match="bc.coef"):
        tc.resolve({**raw, "bc": {"coef": -1.0}})
