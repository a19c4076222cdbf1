"""``platoon train --backend rllib`` for real on a local Ray: the env wrapper under RLlib's own
checker, a PPO iteration with its checkpoint, resume, a checkpoint that restores to the same
actions, and an evaluation row through ``platoon evaluate``'s Python API.

They need the rllib extra and skip without it; CI's extras environment sets
``PLATOON_REQUIRE_RLLIB=1``, where a missing extra fails instead."""

import json
import math
import os

import numpy as np
import pytest

REQUIRED = os.environ.get("PLATOON_REQUIRE_RLLIB") == "1"
if REQUIRED:
    import ray.rllib  # noqa: F401
else:
    pytest.importorskip("ray.rllib", reason="the RLlib tests need the [rllib] extra (ray[rllib])")

from platoon_env import car_platoon_v0  # noqa: E402
from platoon_env._validation import ParameterError  # noqa: E402
from platoon_env.training import config as tc  # noqa: E402
from platoon_env.training import rllib_backend as rb  # noqa: E402

N_FOLLOWERS = 3
SMOKE = {
    "family": "car",
    "algorithm": "PPO",
    "backend": "rllib",
    "seed": 3,
    "total_timesteps": 200,
    "n_platoons": 2,
    "progress_bar": False,
    "env": {"n_followers": N_FOLLOWERS, "episode_length_s": 2.0, "action_mode": "residual"},
    "algo": {"n_steps": 25, "batch_size": 50, "n_epochs": 2, "policy_kwargs": {"net_arch": [8, 8]}},
    "normalize": {"obs": False, "reward": False},
    "eval": {"every_steps": 0, "episodes": 2},
    "checkpoint": {"every_steps": 100},
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One PPO iteration (50 env steps, 150 agent steps) with a shared module, then Ray stops."""
    import ray

    out = tmp_path_factory.mktemp("rllib") / "ppo"
    cfg = tc.resolve({**SMOKE, "out": str(out)})
    log = rb.train(cfg, quiet=True)
    yield out, cfg, log
    ray.shutdown()


def test_wrapper_passes_rllib_checker_seeds_and_returns_final_observations():
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    from platoon_env.training.rllib_env import PlatoonMultiAgentEnv

    env_cfg = tc.env_config(tc.resolve({**SMOKE, "out": "unused"}))
    env = PlatoonMultiAgentEnv({"family": "car", "config": env_cfg})
    check_multiagent_environments(env)
    obs_a, _ = env.reset(seed=11)
    obs_b, _ = PlatoonMultiAgentEnv({"family": "car", "config": env_cfg}).reset(seed=11)
    assert all(np.array_equal(obs_a[a], obs_b[a]) for a in obs_a)
    # the same episode as the PettingZoo env itself, step for step, to the truncation
    par = car_platoon_v0.parallel_env(config=env_cfg)
    par_obs, _ = par.reset(seed=11)
    rng = np.random.default_rng(0)
    steps = 0
    while True:
        act = {a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(act)
        p_obs, p_rew, _, _, _ = par.step(act)
        steps += 1
        assert set(obs) == set(p_obs) and all(np.array_equal(obs[a], p_obs[a]) for a in obs)
        assert rew == p_rew
        if term["__all__"] or trunc["__all__"]:
            break
    assert steps == round(env_cfg.episode_length_s / env_cfg.control_period_s)
    assert trunc["__all__"] and not term["__all__"]
    # every agent that acted gets its final observation and reward at the truncation
    assert set(obs) == set(rew) == set(env.possible_agents) and env.agents == []
    assert infos == {}  # dropped in training (RLlib copies infos into its episodes)


def test_one_iteration_writes_checkpoints_logs_and_an_evaluation(run):
    out, cfg, log = run
    assert log["agent_steps"] >= 150 and log["agents"] == N_FOLLOWERS
    it = log["iterations"][0]
    assert all(math.isfinite(v) for v in it["losses"]["shared"].values()) and it["losses"]["shared"]
    assert (out / "checkpoint" / rb.METADATA).is_file()
    assert (out / "checkpoints" / f"steps_{log['agent_steps']}" / rb.METADATA).is_file()
    assert tc.load(out / "config.toml") == cfg  # the resolved config repeats the run
    ev = json.loads((out / "evaluations.json").read_text())[-1]["envs"]["default"]
    # the same evaluation row as the SB3 path: the policy, the law beside it, the first seed
    assert set(ev) == {"policy", "adaptive_law", "first_seed"} and ev["policy"]["spacing_rms_m"] > 0


def test_checkpoint_restores_to_the_same_actions(run):
    """The evaluation the trainer ran with its live modules, repeated with the modules read back
    from the checkpoint (deterministic actions), gives the same metrics to the last digit."""
    out, cfg, _ = run
    actor, meta = rb.load_actor(out)
    assert meta["module_ids"] == ["shared"] and meta["module_of_rank"] == ["shared"] * N_FOLLOWERS
    history: list = []
    rb.evaluate_actor(cfg, actor, history, {}, 0, 0.0, quiet=True)
    saved = json.loads((out / "evaluations.json").read_text())[-1]
    assert history[0]["envs"]["default"]["policy"] == saved["envs"]["default"]["policy"]
    # the sampled actions differ from the mean ones: deterministic is not a constant
    obs = np.random.default_rng(1).uniform(-1, 1, (6, actor.modules["shared"].observation_space.shape[0]))
    ranks = np.arange(6) % N_FOLLOWERS
    assert np.array_equal(actor.actions(obs, ranks), actor.actions(obs, ranks))
    assert not np.array_equal(actor.actions(obs, ranks), actor.actions(obs, ranks, deterministic=False))


def test_resume_continues_from_a_checkpoint(run, tmp_path):
    out, cfg, log = run
    resumed = {**cfg, "out": str(out), "total_timesteps": log["agent_steps"] + 100}
    log2 = rb.train(resumed, resume=out / "checkpoint", quiet=True)
    assert log2["agent_steps"] > log["agent_steps"] and log2["resumed_from"] == str(out / "checkpoint")
    assert log2["agent_steps_this_run"] == log2["agent_steps"] - log["agent_steps"]


def test_evaluation_row_through_platoon_evaluate(run):
    from agents.resolve import make_policy
    from agents.rllib_policy import RLlibPolicy
    from platoon_env.scenarios import SUITES
    from platoon_env.scenarios.evaluate import evaluate, parse_policy_args

    out, _, _ = run
    scenario = SUITES["car-nominal"].scenarios("held-out")[:1]
    rows, skipped = evaluate(scenario, parse_policy_args([f"ppo=rllib:{out}", "adaptive"]), 1, episode_length_s=2.0)
    assert not skipped and [r["policy"] for r in rows] == ["ppo", "adaptive"]
    row = rows[0]
    assert row["steps"] == 20 and math.isfinite(row["spacing_rms_m"]) and row["policy_spec"] == f"rllib:{out}"
    # the shared module drives any platoon length: the suite's 5 followers, trained on 3
    env = scenario[0].make_env(episode_length_s=2.0)
    assert isinstance(make_policy(f"rllib:{out}", env), RLlibPolicy) and env.config.n_followers != N_FOLLOWERS


def test_bad_rllib_training_key_names_it():
    cfg = tc.resolve({**SMOKE, "out": "unused", "rllib": {"training": {"no_such_key": 1}}})
    with pytest.raises(ParameterError, match="no_such_key"):
        rb.algorithm_config(cfg)


def test_per_rank_policy_needs_the_same_followers(run, tmp_path):
    from agents.rllib_policy import load_rllib_policy

    out, _, _ = run
    ckpt = out / "checkpoint"
    meta = json.loads((ckpt / rb.METADATA).read_text())
    meta.update(policies="per_rank", module_of_rank=["shared"] * N_FOLLOWERS)
    fake = tmp_path / "ckpt"
    fake.mkdir()
    (fake / rb.METADATA).write_text(json.dumps(meta))
    (fake / "learner_group").symlink_to(ckpt / "learner_group")
    with pytest.raises(ParameterError, match="one module per rank"):
        load_rllib_policy(fake, car_platoon_v0.parallel_env(n_followers=N_FOLLOWERS + 1))


CLUSTER_HOST = """
import sys
import ray
ctx = ray.init(num_cpus=2, include_dashboard=False)
print(ctx.address_info["gcs_address"], flush=True)
sys.stdin.read()  # until the test closes stdin; ray.init's processes end with this one
"""


def test_platoon_train_joins_a_running_ray_cluster(tmp_path):
    """``platoon train --address`` joins a Ray cluster started by another process (here: a
    ray.init() host on this machine) and runs its env runner actor there."""
    import subprocess
    import sys

    host = subprocess.Popen(
        [sys.executable, "-c", CLUSTER_HOST], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        address = host.stdout.readline().strip()
        assert address, "the Ray host printed no address"
        cfg = tmp_path / "cluster.toml"
        cfg.write_text(
            tc.dumps(
                {
                    k: v
                    for k, v in {
                        **SMOKE,
                        "out": str(tmp_path / "run"),
                        "checkpoint": {"every_steps": 0},
                        "rllib": {"num_env_runners": 1},
                    }.items()
                }
            )
        )
        done = subprocess.run(
            [sys.executable, "-m", "platoon_env.cli", "train", str(cfg), "--address", address, "--quiet"],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr[-2000:]
        log = json.loads((tmp_path / "run" / "train_log.json").read_text())
        assert log["address"] == address and log["num_env_runners"] == 1 and log["agent_steps"] >= 150
    finally:
        host.stdin.close()
        host.wait(timeout=60)


def test_seeded_training_repeats(run):
    """Two builds of the same seeded config sample and learn the same first iteration."""
    _, cfg, log = run
    import torch

    torch.set_num_threads(1)
    results = []
    for _ in range(2):
        algo = rb.build_algorithm(cfg)
        try:
            r = algo.train()
        finally:
            algo.stop()
        results.append((r["env_runners"]["episode_return_mean"], r["learners"]["shared"]["total_loss"]))
    assert results[0] == results[1]
    assert results[0][0] == log["iterations"][0]["episode_return_mean"]
