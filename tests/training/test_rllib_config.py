"""The rllib backend's configuration checks and its translation of the shared [algo] keys
(no ray needed: these run in the main environment too)."""

import pytest

from platoon_env._validation import ParameterError
from platoon_env.training import config as tc
from platoon_env.training.rllib_backend import training_kwargs

BASE = {
    "family": "car",
    "backend": "rllib",
    "n_platoons": 4,
    "normalize": {"obs": False, "reward": False},
    "env": {"n_followers": 3},
}


def _resolve(**over):
    raw = {**BASE, **over}
    return tc.resolve(raw)


def test_defaults_filled_and_normalisation_off():
    cfg = _resolve()
    assert cfg["rllib"]["policies"] == "shared" and cfg["rllib"]["num_env_runners"] == 0
    assert cfg["normalize"]["obs"] is False and cfg["normalize"]["reward"] is False
    # SAC's SB3-only defaults are dropped, not silently passed on
    assert "train_freq" not in _resolve(algorithm="SAC")["algo"]


def test_ppo_keys_translate_to_rllib_names():
    cfg = _resolve(
        algo={"n_steps": 50, "batch_size": 64, "n_epochs": 3, "learning_rate": 1e-3, "gae_lambda": 0.9},
        rllib={"num_env_runners": 2, "training": {"vf_loss_coeff": 0.5}},
    )
    kw = training_kwargs(cfg, 3)
    # 50 steps x 4 platoons x 2 env runners (RLlib counts env steps)
    assert kw["train_batch_size_per_learner"] == 400
    assert (kw["minibatch_size"], kw["num_epochs"], kw["lr"], kw["lambda_"]) == (64, 3, 1e-3, 0.9)
    assert kw["vf_loss_coeff"] == 0.5  # [rllib.training] passes RLlib names through


def test_sac_keys_translate():
    cfg = _resolve(algorithm="SAC", algo={"learning_rate": 1e-3, "buffer_size": 5000, "learning_starts": 10})
    kw = training_kwargs(cfg, 3)
    assert kw["actor_lr"] == kw["critic_lr"] == kw["alpha_lr"] == 1e-3
    assert kw["replay_buffer_config"]["capacity"] == 5000
    assert kw["num_steps_sampled_before_learning_starts"] == 10


@pytest.mark.parametrize(
    "over, field",
    [
        ({"rllib": {"num_env_runner": 1}}, "num_env_runner"),
        ({"rllib": {"num_env_runners": -1}}, "num_env_runners"),
        ({"rllib": {"policies": "each"}}, "policies"),
        ({"rllib": {"address": 6379}}, "address"),
        ({"rllib": {"rollout_fragment_length": 0}}, "rollout_fragment_length"),
        ({"n_processes": 2}, "n_processes"),
        ({"observe_law_action": True}, "observe_law_action"),
        ({"normalize": {"obs": True}}, "normalize.obs"),
        ({"algo": {"target_kl": 0.01}}, "target_kl"),
        ({"algo": {"policy_kwargs": {"activation_fn": "relu"}}}, "activation_fn"),
        ({"algo": {"policy_kwargs": {"net_arch": []}}}, "net_arch"),
        ({"backend": "jax"}, "backend"),
    ],
)
def test_bad_keys_name_the_field(over, field):
    with pytest.raises(ParameterError, match=field):
        _resolve(**over)


def test_sb3_backend_ignores_the_rllib_table():
    cfg = tc.resolve({"family": "car", "rllib": {"num_env_runners": 2}})
    assert cfg["backend"] == "sb3" and cfg["rllib"] == {"num_env_runners": 2}


def test_resolved_config_round_trips(tmp_path):
    cfg = _resolve(rllib={"num_env_runners": 1, "training": {"vf_loss_coeff": 0.5}})
    p = tc.write(cfg, tmp_path / "config.toml")
    assert tc.load(p) == cfg


def test_shipped_rllib_recipe_resolves_and_sb3_recipes_name_what_rllib_lacks():
    from pathlib import Path

    configs = Path(__file__).resolve().parents[2] / "train" / "configs"
    cfg = tc.load(configs / "car_ppo_rllib.toml")
    assert cfg["backend"] == "rllib" and cfg["rllib"]["policies"] == "shared"
    assert training_kwargs(cfg, 5)["train_batch_size_per_learner"] == 128 * 4
    # the SB3 recipe observes the law's demand: --backend rllib says so instead of dropping it
    with pytest.raises(ParameterError, match="observe_law_action"):
        tc.load(configs / "car_ppo_residual.toml", {"backend": "rllib"})


def test_address_needs_the_rllib_backend(tmp_path, capsys):
    from platoon_env.cli import main

    p = tmp_path / "sb3.toml"
    p.write_text('family = "car"\n')
    assert main(["train", str(p), "--address", "auto"]) == 2
    assert "--address" in capsys.readouterr().err
