"""Bad actions, bad configuration, collisions and numerical failures."""

import gymnasium as gym
import numpy as np
import pytest

import platoon_env  # noqa: F401
from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env._validation import ParameterError
from platoon_env.envs import CarPlatoonConfig, TrainPlatoonConfig


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_agent(bad):
    env = car_platoon_v0.parallel_env(n_followers=3, episode_length_s=1.0)
    env.reset(seed=0)
    acts = {a: np.zeros(1, np.float32) for a in env.agents}
    acts["follower_2"] = np.array([bad], np.float32)
    with pytest.raises(ValueError, match="follower_2"):
        env.step(acts)
    genv = gym.make("platoon_env/CarPlatoon-v0", n_followers=3, episode_length_s=1.0)
    genv.reset(seed=0)
    with pytest.raises(ValueError, match="follower_3"):
        genv.step(np.array([0.0, 0.0, bad], np.float32))


def test_out_of_range_actions_are_clipped():
    kw = dict(n_followers=2, episode_length_s=1.0)
    e1, e2 = car_platoon_v0.parallel_env(**kw), car_platoon_v0.parallel_env(**kw)
    e1.reset(seed=3), e2.reset(seed=3)
    for _ in range(3):
        o1, r1, *_ = e1.step({"follower_1": np.array([7.0]), "follower_2": np.array([-3.0])})
        o2, r2, *_ = e2.step({"follower_1": np.array([1.0]), "follower_2": np.array([-1.0])})
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
    assert o1["follower_1"][e1.observation_names.index("prev_action")] == 1.0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(n_followers=0), "n_followers"),
        (dict(topology="STAR"), "topology"),
        (dict(control_period_s=0.10005), "control_period_s"),
        (dict(spacing_policy="ttc"), "spacing_policy"),
        (dict(irregularity="Z"), "irregularity"),
        (dict(friction="ice"), "friction"),
        (dict(packet_loss=1.0), "packet_loss"),
        (dict(mass_factor=(1.2, 0.9)), "mass_factor"),
        (dict(drive_mode="ludicrous"), "drive_mode"),
        (dict(w_jerk=-1.0), "w_jerk"),
        (dict(colour="red"), "unknown argument 'colour'"),
    ],
)
def test_bad_config_names_field_and_allowed(kwargs, field):
    with pytest.raises(ParameterError, match=field) as err:
        car_platoon_v0.parallel_env(**kwargs)
    msg = str(err.value)
    assert "allowed" in msg or "must be" in msg


def test_train_config_choices():
    with pytest.raises(ParameterError, match="irregularity.*'low', 'high'"):
        TrainPlatoonConfig(irregularity="B")
    with pytest.raises(ParameterError, match="drive_mode"):
        TrainPlatoonConfig(drive_mode="sport")
    with pytest.raises(ParameterError, match=r"leader_drive_modes\[1\].*allowed values \('normal',\)"):
        TrainPlatoonConfig(leader_drive_modes=("normal", "fast"))
    assert TrainPlatoonConfig(drive_mode="fast", leader_drive_modes=("normal", "fast")).drive_mode == "fast"
    with pytest.raises(ParameterError, match="learning_follower"):
        gym.make("platoon_env/TrainPlatoonSingleFollower-v0", learning_follower=3)
    assert CarPlatoonConfig().spacing_m == 12.0 and TrainPlatoonConfig().spacing_m == 49.0


def test_collision_terminates_everyone_with_penalty():
    env = car_platoon_v0.parallel_env(n_followers=2, randomize=False, episode_length_s=30.0)
    env.reset(seed=0)
    for _ in range(300):
        obs, rew, term, trunc, infos = env.step({"follower_1": np.array([-1.0]), "follower_2": np.array([1.0])})
        if not env.agents:
            break
    assert term == {"follower_1": True, "follower_2": True} and not any(trunc.values())
    assert infos["follower_2"]["collision"] and not infos["follower_1"]["collision"]
    assert infos["follower_2"]["gap_m"] < env.config.min_gap_m
    assert rew["follower_2"] <= -env.config.collision_penalty
    assert rew["follower_1"] > -env.config.collision_penalty
    # crashing never pays: the penalty covers every remaining step at the largest per-step cost
    steps_left = env.core.max_steps - int(env.core.steps[0])
    assert rew["follower_2"] <= -(env.config.collision_penalty + steps_left * env.config.max_step_cost)


def test_ramming_the_leader_scores_worse_than_doing_nothing():
    """A constant full-traction follower hits the leader within seconds; its return must be below
    that of a follower that never acts (whose spacing cost saturates at the per-step cap)."""

    def episode_return(action):
        env = car_platoon_v0.parallel_env(n_followers=1, randomize=False, episode_length_s=30.0)
        env.reset(seed=0)
        total, collided = 0.0, False
        while env.agents:
            obs, rew, term, trunc, infos = env.step({"follower_1": np.array([action])})
            total += rew["follower_1"]
            collided |= infos["follower_1"]["collision"]
        return total, collided

    ram, ram_collided = episode_return(1.0)
    idle, idle_collided = episode_return(0.0)
    assert ram_collided and not idle_collided
    assert ram < idle


@pytest.mark.parametrize("mod", [car_platoon_v0, train_platoon_v0])
def test_numerical_failure_truncates_with_finite_observations(mod):
    env = mod.parallel_env(n_followers=2, episode_length_s=2.0)
    env.reset(seed=0)
    env.step({a: np.zeros(1) for a in env.agents})
    env.core.plant.sim.state[:, 0, -1] = np.nan  # a blown-up vehicle
    obs, rew, term, trunc, infos = env.step({a: np.zeros(1) for a in env.agents})
    # a solver failure is no end of the task: truncated, flagged, and not a collision
    assert all(trunc.values()) and not any(term.values())
    assert all(i["numerical_failure"] for i in infos.values())
    assert not any(i["collision"] for i in infos.values())
    assert "non-finite" in infos["follower_1"]["failure_message"]
    assert all(np.isfinite(o).all() for o in obs.values())
    assert all(np.isfinite(r) for r in rew.values())
    assert np.isfinite(env.state()).all()
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=1)
    assert env.core.plant.status[0] == 0
