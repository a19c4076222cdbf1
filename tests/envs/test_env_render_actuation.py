"""Rendering (rgb_array) and the actuation chain (action scaling, jerk limit)."""

import gymnasium as gym
import numpy as np

import platoon_env  # noqa: F401
from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env.control.actuators import car_actuation, car_actuation_batch
from platoon_env.dynamics import CarParams


def test_rgb_array_rendering():
    for mod in (car_platoon_v0, train_platoon_v0):
        env = mod.parallel_env(n_followers=2, episode_length_s=1.0, render_mode="rgb_array")
        env.reset(seed=0)
        env.step({a: np.zeros(1) for a in env.agents})
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
        env.close()
    genv = gym.make("platoon_env/CarPlatoon-v0", render_mode="rgb_array", episode_length_s=1.0)
    genv.reset(seed=0)
    assert genv.render().shape[2] == 3
    assert car_platoon_v0.parallel_env().render() is None  # no render_mode


def test_action_scaling_and_jerk_limit():
    env = car_platoon_v0.parallel_env(n_followers=2, randomize=False, jerk_limit=True, episode_length_s=2.0)
    env.reset(seed=0)
    mode = env.core.mode
    cmds = []
    for a in (1.0, 1.0, -1.0, -1.0, -1.0, 0.5):
        _, _, _, _, infos = env.step({"follower_1": np.array([a]), "follower_2": np.array([a])})
        cmds.append(infos["follower_1"]["accel_command_mps2"])
    step = mode.max_jerk_mps3 * env.config.control_period_s
    assert np.all(np.abs(np.diff([0.0] + cmds)) <= step + 1e-12)
    env = car_platoon_v0.parallel_env(n_followers=1, randomize=False, episode_length_s=2.0)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"follower_1": np.array([-0.5])})
    assert infos["follower_1"]["accel_command_mps2"] == -0.5 * mode.max_decel_mps2
    _, _, _, _, infos = env.step({"follower_1": np.array([0.5])})
    assert infos["follower_1"]["accel_command_mps2"] == 0.5 * mode.max_accel_mps2


def test_vectorised_car_actuation_equals_scalar():
    p = CarParams(max_regen_brake_force_n=3000.0, max_regen_brake_power_w=40e3)
    rng = np.random.default_rng(1)
    force = rng.uniform(-25e3, 9e3, 200)
    speed = rng.uniform(-1.0, 40.0, 200)
    got = car_actuation_batch(
        force,
        speed,
        wheel_radius_m=p.wheel_radius_m,
        max_drive_force_n=p.max_drive_force_n,
        max_drive_power_w=p.max_drive_power_w,
        max_friction_brake_force_n=p.max_friction_brake_force_n,
        max_regen_brake_force_n=p.max_regen_brake_force_n,
        max_regen_brake_power_w=p.max_regen_brake_power_w,
    )
    for k in range(force.size):
        a = car_actuation(p, float(force[k]), float(speed[k]))
        want = (a.drive_torque_nm, a.brake_torque_nm, a.traction_n, a.regen_brake_n, a.friction_brake_n)
        assert tuple(float(g[k]) for g in got) == want


def test_human_rendering_headless():
    import warnings

    import matplotlib
    import matplotlib.pyplot as plt

    matplotlib.use("Agg")  # no display here: the human mode draws into a non-interactive figure
    plt.close("all")
    env = car_platoon_v0.parallel_env(n_followers=2, episode_length_s=0.5, render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        env.reset(seed=0)
        while env.agents:
            env.step({a: np.zeros(1) for a in env.agents})
        frame = env.render()
    assert frame is None and plt.get_fignums()  # drawn into a pyplot figure, nothing returned
    env.close()
    assert not plt.get_fignums()
