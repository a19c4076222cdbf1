"""Speed supervision, the overspeed reward term, the leader's emergency brake and route
feasibility in the environments."""

import numpy as np
import pytest

from agents import AdaptiveLawPolicy
from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env._validation import ParameterError
from platoon_env.control.cruise import CAR_DRIVE_MODES
from platoon_env.control.supervision import SpeedSupervision
from platoon_env.route import Route

FLAT_ROAD = Route.uniform(3000.0, 5.0, name="flat 18 km/h", kind="road")


def _full_throttle(supervision: bool):
    """One follower that asks for full acceleration every step, behind a leader at its limit."""
    env = car_platoon_v0.parallel_env(
        n_followers=1,
        route=FLAT_ROAD,
        randomize=False,
        irregularity=None,
        episode_length_s=40.0,
        speed_supervision=supervision,
    )
    env.reset(seed=0)
    over, col = [], False
    while env.agents and not col:
        _, rewards, term, _, infos = env.step({"follower_1": np.array([1.0], dtype=np.float32)})
        over.append(infos["follower_1"]["overspeed_mps"])
        terms = infos["follower_1"]["reward_terms"]
        col = infos["follower_1"]["collision"]
    return np.array(over), terms


def test_supervision_keeps_a_full_throttle_follower_within_its_limit():
    over_sup, _ = _full_throttle(True)
    tol = SpeedSupervision.for_mode(CAR_DRIVE_MODES["normal"]).tolerance_mps
    assert over_sup.max() <= tol
    over_free, terms = _full_throttle(False)
    assert over_free.max() > 1.0  # without it, the follower runs over the limit (towards the leader)
    assert terms["overspeed"] < 0.0  # and the reward penalises it


@pytest.mark.parametrize("kind", ["car", "train"])
def test_leader_emergency_brake_in_the_env(kind):
    mod = car_platoon_v0 if kind == "car" else train_platoon_v0
    env = mod.parallel_env(
        n_followers=2,
        randomize=False,
        irregularity=None,
        episode_length_s=40.0,
        leader_emergency_brake_s=20.0,
        randomize_start=False,
        observe_emergency=True,
    )
    policy = AdaptiveLawPolicy(env)
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    col = env.observation_names.index("emergency")
    flags, speed_1, cmd = [], [], []
    while env.agents:
        flags.append(obs["follower_1"][col])
        obs, _, term, _, infos = env.step(policy.act(obs))
        assert not any(term.values())  # no collision
        speed_1.append(infos["follower_1"]["speed_mps"])
        cmd.append(infos["follower_2"]["accel_command_mps2"])
        if infos["follower_1"]["time_s"] > 20.0:
            assert infos["follower_1"]["emergency"]
    flags = np.array(flags)
    k = int(np.argmax(flags > 0))
    assert flags[:200].max() == 0.0 and k == 200  # the observation at 20 s shows it: the step from 20 s brakes
    assert abs(speed_1[-1]) < 0.05  # the platoon stands
    mode_decel = 3.0 if kind == "car" else 0.8
    assert min(cmd) < -1.5 * mode_decel  # the followers brake beyond the service deceleration


def test_emergency_observation_is_optional_and_last():
    plain = car_platoon_v0.parallel_env(n_followers=2)
    flagged = car_platoon_v0.parallel_env(n_followers=2, observe_emergency=True)
    assert flagged.observation_names == plain.observation_names + ["emergency"]
    assert flagged.observation_space("follower_1").shape == (len(plain.observation_names) + 1,)


def test_emergency_action_minus_one_is_the_full_brake():
    env = car_platoon_v0.parallel_env(
        n_followers=1, randomize=False, episode_length_s=10.0, leader_emergency_brake_s=0.0
    )
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"follower_1": np.array([-1.0], dtype=np.float32)})
    # the command is the full brake, capped by the car's 20 kN brake: far beyond 3 m/s^2
    assert infos["follower_1"]["accel_command_mps2"] < -10.0
    assert infos["follower_1"]["emergency"]


def test_env_refuses_infeasible_route_and_bad_emergency_time():
    steep = Route(
        name="wall",
        distance_m=[0.0, 500.0, 1000.0, 4000.0],
        elevation_m=[0.0, 0.0, 300.0, 300.0],
        speed_limit_start_m=[0.0],
        speed_limit_mps=[20.0],
        kind="road",
    )
    with pytest.raises(
        ParameterError, match=r"CarPlatoonConfig.route: route 'wall' is infeasible: grade \d+\.\d\d % at station"
    ):
        car_platoon_v0.parallel_env(route=steep)
    with pytest.raises(ParameterError, match="leader_emergency_brake_s"):
        car_platoon_v0.parallel_env(episode_length_s=10.0, leader_emergency_brake_s=11.0)
