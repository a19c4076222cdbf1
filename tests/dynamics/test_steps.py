"""Named integration steps (``platoon_env.dynamics.steps``) and their use in the env configs."""

import dataclasses

import numpy as np
import pytest

from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env._validation import ParameterError
from platoon_env.dynamics import CarParams
from platoon_env.dynamics.car_params import CAR_PAPER_STEP_S, CAR_TRAINING_STEP_S
from platoon_env.dynamics.rail_params import (
    RAIL_PAPER_STEP_S,
    RAIL_TRAINING_STEP_S,
    TrainParams,
    carriage_step_bound_s,
    check_rail_step,
)
from platoon_env.dynamics.steps import resolve_step_s
from platoon_env.envs.config import CarPlatoonConfig, TrainPlatoonConfig


def test_named_steps_resolve_per_family():
    assert resolve_step_s("x", "dt_s", "paper", "car") == CAR_PAPER_STEP_S == 1e-4
    assert resolve_step_s("x", "dt_s", "training", "car") == CAR_TRAINING_STEP_S
    assert resolve_step_s("x", "dt_s", "paper", "train") == RAIL_PAPER_STEP_S == 1e-4
    assert resolve_step_s("x", "dt_s", "training", "train") == RAIL_TRAINING_STEP_S == 6.25e-4
    assert resolve_step_s("x", "dt_s", 2.5e-4, "car") == 2.5e-4
    assert CarPlatoonConfig(dt_s="training").dt_s == CAR_TRAINING_STEP_S
    assert TrainPlatoonConfig(dt_s="training", randomize_mass=False).dt_s == RAIL_TRAINING_STEP_S
    assert CarPlatoonConfig(dt_s="paper").dt_s == 1e-4 and isinstance(CarPlatoonConfig(dt_s="paper").dt_s, float)


def test_training_steps_divide_the_control_periods_and_are_stable():
    for step in (CAR_TRAINING_STEP_S, RAIL_TRAINING_STEP_S):
        for period in (0.01, 0.1):  # the driver's and the envs' control periods
            assert abs(round(period / step) * step - period) < 1e-12
    assert CAR_TRAINING_STEP_S <= CarParams().stability_step_bound_s()[0]
    check_rail_step(TrainParams(), RAIL_TRAINING_STEP_S)  # raises beyond the bound


@pytest.mark.parametrize("bad", ["fast", "Paper", True, None, [1e-4]])
def test_other_values_name_the_field_and_the_choices(bad):
    with pytest.raises(ParameterError, match=r"CarPlatoonConfig\.dt_s = .*(paper|'training')"):
        CarPlatoonConfig(dt_s=bad)


def test_a_step_beyond_the_cars_stability_bound_is_refused():
    with pytest.raises(ParameterError, match=r"dt_s = 0.002 s is outside the allowed range"):
        CarPlatoonConfig(dt_s=2e-3)
    with pytest.raises(ParameterError, match=r"TrainPlatoonConfig\.dt_s"):
        TrainPlatoonConfig(dt_s=1.25e-3)


def test_env_at_the_training_step_stays_close_to_the_paper_step():
    # the adaptive law (residual mode, action 0) on the same episode at both steps, 3 s
    runs = {}
    for dt in ("paper", "training"):
        env = car_platoon_v0.parallel_env(
            dt_s=dt, action_mode="residual", randomize=False, episode_length_s=3.0, n_followers=3
        )
        env.reset(seed=0)
        errs, speeds = [], []
        while env.agents:
            _, _, _, _, infos = env.step({a: np.zeros(1) for a in env.agents})
            errs.append([infos[a]["spacing_error_m"] for a in sorted(infos)])
            speeds.append([infos[a]["speed_mps"] for a in sorted(infos)])
        runs[dt] = (np.array(errs), np.array(speeds))
        assert not infos["follower_1"]["numerical_failure"]
    (e0, v0), (e1, v1) = runs["paper"], runs["training"]
    assert e0.shape == e1.shape and np.abs(e0).max() > 0.01  # the law has something to correct
    assert np.abs(v1 - v0).max() < 0.01 * np.abs(v0).max() + 1e-3
    assert np.abs(e1 - e0).max() < 0.02 * np.abs(e0).max() + 2e-3


def test_the_training_step_fits_the_mass_range_that_episodes_draw():
    # a lighter carbody speeds up the coupler lock-up mode: 0.625 ms is beyond the bound of a
    # 0.9x train, so "training" becomes the largest whole fraction of the period within it
    light = dataclasses.replace(TrainParams().carriage, carbody_mass_kg=0.9 * TrainParams().carriage.carbody_mass_kg)
    bound = carriage_step_bound_s(light, TrainParams().coupler)[0]
    assert bound < RAIL_TRAINING_STEP_S
    cfg = TrainPlatoonConfig(dt_s="training")  # mass_factor (0.9, 1.2) by default
    n = round(cfg.control_period_s / cfg.dt_s)
    assert abs(n * cfg.dt_s - cfg.control_period_s) < 1e-12
    assert cfg.dt_s <= bound < cfg.control_period_s / (n - 1)
    # with comfort records every 10 ms the step divides the record interval too
    rec = TrainPlatoonConfig(dt_s="training", record_interval_s=0.01)
    m = round(0.01 / rec.dt_s)
    assert abs(m * rec.dt_s - 0.01) < 1e-15 and rec.dt_s <= bound < 0.01 / (m - 1)
    # every reset works, the light draws too (before, about half of them raised)
    env = train_platoon_v0.parallel_env(dt_s="training", n_followers=2, episode_length_s=1.0)
    factors = []
    for seed in range(12):
        env.reset(seed=seed)
        factors.extend(env.core.episode[0]["mass_factor"])
    assert min(factors) < 0.95
    # cars: a heavier car stiffens the tyre carcass; the car training step holds over 0.8-1.5x
    assert CarPlatoonConfig(dt_s="training", mass_factor=(0.8, 1.5)).dt_s == CAR_TRAINING_STEP_S


def test_a_number_beyond_the_bound_of_a_drawn_mass_is_refused_naming_mass_factor():
    want = r"TrainPlatoonConfig\.dt_s = 0.000625 s is above .*mass_factor = \(0.9, 1.2\)"
    with pytest.raises(ParameterError, match=want):
        TrainPlatoonConfig(dt_s=6.25e-4)
    assert TrainPlatoonConfig(dt_s=6.25e-4, randomize_mass=False).dt_s == 6.25e-4
    assert TrainPlatoonConfig(dt_s=6.25e-4, mass_factor=(1.0, 1.2)).dt_s == 6.25e-4
