"""Seeded ablations, policy random streams, the single-follower infos, baseline_action, config bounds."""

import gymnasium as gym
import numpy as np
import pytest

import platoon_env  # noqa: F401  (registers the ids)
from agents import RandomPolicy
from platoon_env import car_platoon_v0
from platoon_env._validation import ParameterError
from platoon_env.envs.config import CarPlatoonConfig

SHORT = {"episode_length_s": 3.0}


def _setup(**kw):
    env = car_platoon_v0.parallel_env(n_followers=3, **SHORT, **kw)
    env.reset(seed=1)
    return dict(env.core.episode[0])


@pytest.mark.parametrize(
    "switch", ["randomize_start", "randomize_friction", "randomize_mass", "randomize_speed_profile"]
)
def test_turning_one_randomisation_off_leaves_the_other_draws_of_a_seed_alone(switch):
    on, off = _setup(), _setup(**{switch: False})
    changed = {
        "randomize_start": {"start_m"},
        "randomize_friction": {"friction"},
        "randomize_mass": {"mass_factor"},
        "randomize_speed_profile": {"leader_drive_mode", "speed_limit_scale", "initial_speed_mps"},
    }[switch]
    for key in set(on) - changed - {"initial_speed_mps"}:  # the initial speed depends on where the start is
        assert on[key] == off[key], key


def test_random_policy_does_not_replay_the_envs_stream():
    env = car_platoon_v0.parallel_env(n_followers=2, **SHORT)
    policy = RandomPolicy(env)
    policy.reset(seed=0)
    env_stream = np.random.default_rng(0).uniform(-1.0, 1.0, 4)
    own = np.array([policy.rng.uniform(-1.0, 1.0) for _ in range(4)])
    assert not np.allclose(own, env_stream)
    policy.reset(seed=0)
    assert np.allclose([policy.rng.uniform(-1.0, 1.0) for _ in range(4)], own)  # still seeded


def test_single_follower_info_keeps_the_platoon_arrays_and_adds_the_learner():
    env = gym.make("platoon_env/CarPlatoonSingleFollower-v0", learning_follower=2, **SHORT)
    obs, info = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert np.shape(info["spacing_error_m"]) == (5,) and np.shape(info["gap_m"]) == (5,)
    assert info["learner"]["spacing_error_m"] == pytest.approx(info["spacing_error_m"][1])
    # the single-follower id is the platoon id with learning_follower set: the same class, registered with kwargs
    spec = gym.spec("platoon_env/CarPlatoonSingleFollower-v0")
    assert spec.kwargs == {"learning_follower": 1}
    assert spec.entry_point == gym.spec("platoon_env/CarPlatoon-v0").entry_point
    same = gym.make("platoon_env/CarPlatoon-v0", learning_follower=2, **SHORT)
    assert same.observation_space == env.observation_space and same.action_space == env.action_space
    with pytest.raises(ParameterError, match=r"learning_follower = 9 is outside the allowed range \[1, 5\]"):
        gym.make("platoon_env/CarPlatoon-v0", learning_follower=9)


def test_baseline_action_does_not_advance_the_law_twice():
    def gains(calls_per_step):
        env = gym.make("platoon_env/CarPlatoonSingleFollower-v0", randomize=False, episode_length_s=10.0)
        env.reset(seed=0)
        for _ in range(60):
            for _ in range(calls_per_step):
                a = env.unwrapped.baseline_action()
            env.step(a)
        law = env.unwrapped.core.law  # the batched law of the env's platoons
        return law.c[0].copy(), law.beta[0].copy()

    c1, b1 = gains(1)
    c3, b3 = gains(3)
    np.testing.assert_array_equal(c1, c3)
    np.testing.assert_array_equal(b1, b3)
    assert not np.allclose(c1, 3.0)  # the gains did adapt (the test compares something)


def test_desired_spacing_must_clear_the_safety_gap():
    with pytest.raises(
        ParameterError, match=r"CarPlatoonConfig\.spacing_m = 7 m is outside the allowed range \[7\.9, inf\) m"
    ):
        CarPlatoonConfig(spacing_m=7.0)
    with pytest.raises(ParameterError, match=r"standstill_m"):
        CarPlatoonConfig(standstill_m=6.0)


def test_a_missing_agent_action_is_an_error_naming_it():
    env = car_platoon_v0.parallel_env(n_followers=3, **SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action for follower_2"):
        env.step({"follower_1": np.zeros(1), "follower_3": np.zeros(1)})


def test_agent_infos_are_the_cores_arrays_in_the_documented_order():
    # the info dicts are built by a generated function (core._info_dict_builder): each entry must
    # be the core's / plant's array value of that follower, in the order of AGENT_INFO_KEYS
    from platoon_env.envs.core import TERM_KEYS, PlatoonCore

    env = car_platoon_v0.parallel_env(n_followers=3, leader_emergency_brake_s=0.3, **SHORT)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(5):
        _, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 1) for a in env.agents})
    core, plant = env.core, env.core.plant
    source = {
        "spacing_error_m": core.spacing_error[0],
        "gap_m": core.bumper_gap[0],
        "relative_speed_mps": core.gap_rate[0],
        "speed_mps": plant.speeds()[0, 1:],
        "accel_mps2": plant.accel[0, 1:],
        "accel_command_mps2": core.cmd[0],
        "accel_delivered_mps2": core.delivered[0],
        "force_demand_n": plant.force[0, 1:],
        "traction_power_w": plant.traction_power[0, 1:],
        "jerk_mps3": core.jerk[0],
        "overspeed_mps": core.overspeed[0, 1:],
    }
    assert tuple(source) == PlatoonCore.AGENT_INFO_KEYS
    for i, agent in enumerate(env.possible_agents):
        info = infos[agent]
        expected_keys = [*PlatoonCore.AGENT_INFO_KEYS, "reward_terms", "collision", "emergency"]
        assert list(info)[: len(expected_keys)] == expected_keys
        assert list(info["reward_terms"]) == list(TERM_KEYS)
        for key, values in source.items():
            assert info[key] == float(values[i]), key
        for key in TERM_KEYS:
            assert info["reward_terms"][key] == -float(core.terms[key][0, i]), key  # as rewards: signed
        assert info["emergency"] is True  # the leader brakes from 0.3 s on
        assert info["time_s"] == float(core.t[0]) and info["numerical_failure"] is False
        assert info["collision"] is bool(core.collided[0, i])
        if not info["collision"]:  # a collision adds its penalty
            assert sum(info["reward_terms"].values()) == pytest.approx(float(core.rewards[0, i]), rel=1e-12)
