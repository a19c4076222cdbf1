"""Training under a mixture of conditions (``train_suites``): the mixture VecEnv equals its
parts' FollowerVecEnvs step for step (through an episode end), and the config spreads the
platoons over the suites' train-split conditions."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from platoon_env._validation import ParameterError  # noqa: E402
from platoon_env.envs import CarFollowerVecEnv, CarPlatoonConfig  # noqa: E402
from platoon_env.scenarios.suites import get_suite  # noqa: E402
from platoon_env.training import config as tc  # noqa: E402
from platoon_env.training.mixture import MixtureFollowerVecEnv  # noqa: E402

BASE = dict(n_followers=3, episode_length_s=0.5, action_mode="residual")


def test_mixture_equals_its_parts_step_for_step():
    from stable_baselines3.common.vec_env import VecNormalize

    nominal = CarPlatoonConfig(**BASE)
    lagged = CarPlatoonConfig(
        **BASE, actuator_lag_s=0.2, jerk_limit=True, delay_s=0.2, packet_loss=0.3, randomize_delay=False
    )
    mix = MixtureFollowerVecEnv("car", [(nominal, 2), (lagged, 1)], seed=11, observe_law_action=True)
    parts = [
        CarFollowerVecEnv(2, config=nominal, seed=11, observe_law_action=True),
        CarFollowerVecEnv(1, config=lagged, seed=13, observe_law_action=True),
    ]
    assert mix.num_envs == 9 and mix.n_platoons == 3
    obs = mix.reset()
    np.testing.assert_array_equal(obs, np.concatenate([p.reset() for p in parts]))
    rng = np.random.default_rng(0)
    ended = False
    for _ in range(8):  # 5 steps per episode: one autoreset inside
        act = rng.uniform(-1, 1, (9, 1)).astype(np.float32)
        o, r, d, i = mix.step(act)
        ref = [p.step(act[s]) for p, s in zip(parts, (slice(0, 6), slice(6, 9)), strict=True)]
        np.testing.assert_array_equal(o, np.concatenate([x[0] for x in ref]))
        np.testing.assert_array_equal(r, np.concatenate([x[1] for x in ref]))
        np.testing.assert_array_equal(d, np.concatenate([x[2] for x in ref]))
        assert [k["spacing_error_m"] for k in i] == [k["spacing_error_m"] for k in ref[0][3] + ref[1][3]]
        if d.any():
            ended = True
            k = int(np.flatnonzero(d)[0])
            assert "terminal_observation" in i[k]
    assert ended
    # the slots of the lagged part really run its conditions
    assert mix.get_attr("config", [0])[0].actuator_lag_s == 0.0
    assert mix.get_attr("config", [8])[0].actuator_lag_s == 0.2 and mix.configs == [nominal, lagged]
    vn = VecNormalize(mix)  # SB3's wrappers accept it
    assert vn.reset().shape == (9, len(mix.observation_names))


def test_mixture_refuses_different_observation_layouts():
    a = CarPlatoonConfig(**BASE)
    b = CarPlatoonConfig(**BASE, observe_emergency=True)  # one more entry: "emergency"
    with pytest.raises(ParameterError, match="observation layout differs"):
        MixtureFollowerVecEnv("car", [(a, 1), (b, 1)])


def test_train_suites_spread_the_platoons_over_the_train_split_conditions():
    cfg = tc.resolve(
        {"family": "car", "n_platoons": 8, "train_suites": ["env", "car-v2v"], "env": dict(BASE, w_jerk=0.05)}
    )
    conds = tc.train_conditions(cfg)
    assert [c["name"] for c in conds] == ["env"] + [f"car-v2v/{c}" for c, _ in get_suite("car-v2v").conditions]
    assert [c["n_platoons"] for c in conds] == [2, 2, 2, 2]
    ec = tc.env_config(cfg, conds[3]["overrides"])
    assert (ec.delay_s, ec.packet_loss, ec.w_jerk, ec.episode_length_s) == (0.3, 0.3, 0.05, 0.5)
    from platoon_env.training.trainer import make_train_env

    venv = make_train_env(cfg, seed=0)
    assert venv.num_envs == 8 * 3
    assert [e.config.delay_s for e in venv.venv.envs] == [0.0, 0.1, 0.2, 0.3]
    with pytest.raises(ParameterError, match="n_platoons = 3 must be >= the 4 conditions"):
        tc.resolve({"family": "car", "n_platoons": 3, "train_suites": ["env", "car-v2v"]})
    with pytest.raises(ParameterError, match="'train-v2v' is a train suite"):
        tc.resolve({"family": "car", "train_suites": ["train-v2v"]})
    with pytest.raises(ParameterError, match="names a suite twice"):
        tc.resolve({"family": "car", "train_suites": ["car-v2v", "car-v2v"]})
    with pytest.raises(ParameterError, match="train_suites needs n_processes = 1"):
        tc.resolve({"family": "car", "n_processes": 2, "train_suites": ["car-v2v"]})


def test_train_suites_take_single_conditions():
    cfg = tc.resolve(
        {"family": "car", "n_platoons": 5, "train_suites": ["env", "car-actuator/lag0.1", "car-v2v"], "env": BASE}
    )
    conds = tc.train_conditions(cfg)
    assert [c["name"] for c in conds] == ["env", "car-actuator/lag0.1"] + [
        f"car-v2v/{c}" for c, _ in get_suite("car-v2v").conditions
    ]
    ec = tc.env_config(cfg, conds[1]["overrides"])
    assert (ec.actuator_lag_s, ec.jerk_limit) == (0.1, False)
    allowed = r"condition 'lag9' of 'car-actuator' is not one of the allowed values \('lag0.1'"
    with pytest.raises(ParameterError, match=allowed):
        tc.resolve({"family": "car", "train_suites": ["car-actuator/lag9"]})
    with pytest.raises(ParameterError, match="names a condition twice"):
        tc.resolve({"family": "car", "train_suites": ["car-actuator", "car-actuator/lag0.1"]})
