"""The opt-in actuator-state observation (``observe_actuator``)."""

import numpy as np
import pytest

from platoon_env import car_platoon_v0


def _rollout(**kwargs):
    env = car_platoon_v0.parallel_env(n_followers=2, observe_actuator=True, **kwargs)
    obs, _ = env.reset(seed=3)
    names = env.unwrapped.core.observation_names()
    rows = []
    rng = np.random.default_rng(0)
    for _ in range(6):
        obs, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents})
        rows.append((obs, infos))
    return env, names, rows


def test_layout_appends_two_columns_and_default_layout_is_kept():
    plain = car_platoon_v0.parallel_env(n_followers=2)
    env, names, _ = _rollout()
    assert names[-2:] == ["accel_command", "accel_delivered"]
    assert names[:-2] == plain.unwrapped.core.observation_names()
    assert env.observation_space("follower_1").shape == (len(names),)


def test_columns_are_the_actuator_command_and_its_lagged_output():
    env, names, rows = _rollout(actuator_lag_s=0.3, jerk_limit=True)
    scale = env.unwrapped.core.cfg.accel_scale_mps2
    c_cmd, c_out = names.index("accel_command"), names.index("accel_delivered")
    prev_out = np.zeros(2)
    for obs, infos in rows:
        for i, agent in enumerate(("follower_1", "follower_2")):
            cmd = infos[agent]["accel_command_mps2"]
            assert obs[agent][c_cmd] == pytest.approx(cmd / scale, rel=1e-5, abs=1e-6)
            out = obs[agent][c_out] * scale
            # a first-order lag moves its output towards the command, never past it
            lo, hi = sorted((prev_out[i], cmd))
            assert lo - 1e-4 <= out <= hi + 1e-4
            assert abs(out - cmd) > 1e-3 or abs(prev_out[i] - cmd) < 1e-3  # lagged, not at once
            prev_out[i] = out


def test_without_lag_the_delivered_entry_equals_the_command():
    _, names, rows = _rollout()
    c_cmd, c_out = names.index("accel_command"), names.index("accel_delivered")
    for obs, _ in rows:
        for agent in ("follower_1", "follower_2"):
            assert obs[agent][c_out] == pytest.approx(obs[agent][c_cmd], abs=1e-6)
