"""A seeded sweep of random env configurations (topology, size, action mode, integration step,
control period, actuation, V2V, surfaces, masses, hard routes, emergency brake, joins and
leaves, observation options): every configuration either is refused at construction with a
ParameterError, or resets and steps with observations inside the observation space, finite
rewards and no exception. Found the train env's reset failures at ``dt_s="training"`` (see
``tests/dynamics/test_steps.py``)."""

import numpy as np
import pytest

from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env._validation import ParameterError
from platoon_env.route.examples import hard_road, hard_track


def random_config(rng: np.random.Generator) -> tuple[bool, dict]:
    def pick(xs):
        return xs[int(rng.integers(len(xs)))]

    train = bool(rng.random() < 0.35)
    n = int(rng.integers(1, 4 if train else 7))
    kw = dict(
        n_followers=n,
        topology=pick(["PF", "PLF", "BD", "BDL", "TPF", "TPLF"]),
        episode_length_s=float(pick([1.0, 2.0])),
        control_period_s=float(pick([0.05, 0.1, 0.2])),
        action_mode=pick(["absolute", "residual"]),
        dt_s=pick(["training", "paper", 5e-4]),
        actuator_lag_s=float(pick([0.0, 0.1, 0.7])),
        jerk_limit=bool(rng.random() < 0.5),
        delay_s=float(pick([0.0, 0.1, 0.3])),
        packet_loss=float(pick([0.0, 0.3])),
        observe_emergency=bool(rng.random() < 0.5),
        observe_actuator=bool(rng.random() < 0.5),
        randomize=bool(rng.random() < 0.8),
        mass_factor=pick([(0.9, 1.2), (0.8, 1.0), (1.2, 1.5)]),
        friction=pick(["dry", "wet"]),
        drive_mode=pick(["normal", "fast"] if train else ["normal", "sport"]),
        spacing_policy=pick(["constant", "cth"]),
    )
    if rng.random() < 0.3:
        kw["route"] = hard_track() if train else hard_road()
    if rng.random() < 0.3:
        kw["leader_emergency_brake_s"] = 0.5
    if n >= 2 and rng.random() < 0.4:
        leave = ((0.5, "leave", int(rng.integers(1, n + 1))),)
        kw["membership_events"] = pick([leave, ((0.3, "leave", 1), (0.8, "join", n))])
    return train, kw


@pytest.mark.parametrize("seed", range(16))
def test_a_random_configuration_is_refused_by_name_or_runs_cleanly(seed):
    rng = np.random.default_rng(1000 + seed)
    train, kw = random_config(rng)
    module = train_platoon_v0 if train else car_platoon_v0
    try:
        env = module.parallel_env(**kw)
    except ParameterError as e:  # refused: the message names the config class and a field
        assert "Config." in str(e) or "Config:" in str(e), e
        return
    obs, infos = env.reset(seed=seed)
    steps = 0
    while env.agents and steps < 25:
        actions = {a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), (a, o, kw)
        assert all(np.isfinite(r) for r in rewards.values()), kw
        assert set(rewards) == set(terminations) == set(truncations) == set(infos) == set(obs)
    assert steps >= 1
