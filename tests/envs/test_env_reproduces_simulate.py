"""The adaptive-law policy driving the parallel env reproduces the simulation driver's spacing errors.

Same scenario in both: the built-in route with its class B (cars) / low (trains) irregularity and
seed, start from standstill at the nominal spacing, PF topology, no randomisation, control period
0.1 s in both, no jerk limit or actuator lag on the followers' demands (the default of both), and
the same with a lag (and the jerk limit).
"""

import numpy as np
import pytest

from agents import AdaptiveLawPolicy
from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon


def _env_errors(env):
    policy = AdaptiveLawPolicy(env)
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    errs = []
    while env.agents:
        obs, _, term, _, infos = env.step(policy.act(obs))
        assert not any(term.values())
        errs.append([infos[a]["spacing_error_m"] for a in env.possible_agents])
    return np.array(errs).T  # (followers, steps)


def _driver_errors(records_summary_fn, n_followers, duration_s, out_dir):
    import h5py

    records_summary_fn(out_dir)
    with h5py.File(out_dir / "records.h5", "r") as f:
        grp = f["platoon"]
        errs = np.array([grp[f"spacing_error_{i + 1}_m"][()] for i in range(n_followers)])
    # records at 100 Hz (t = 0.01 k, k >= 1): the env's steps end at t = 0.1 j
    return errs[:, 9::10]


@pytest.mark.parametrize(
    "kind, lag_s, jerk_limit", [("car", 0.0, False), ("train", 0.0, False), ("car", 0.3, False), ("train", 0.7, True)]
)
def test_adaptive_policy_reproduces_simulation_driver(kind, lag_s, jerk_limit, tmp_path):
    # with an actuator lag and the jerk limit too: one actuation function serves both
    act = dict(actuator_lag_s=lag_s, jerk_limit=jerk_limit)
    if kind == "car":
        n, duration = 5, 20.0
        env = car_platoon_v0.parallel_env(
            n_followers=n, topology="PF", randomize=False, episode_length_s=duration, control_period_s=0.1, **act
        )

        def run(out):
            return simulate_car_platoon(
                out,
                n_cars=n + 1,
                topology="PF",
                controller="adaptive",
                duration_s=duration,
                control_period_s=0.1,
                progress=False,
                **act,
            )
    else:
        n, duration = 2, 10.0
        env = train_platoon_v0.parallel_env(
            n_followers=n, topology="PF", randomize=False, episode_length_s=duration, control_period_s=0.1, **act
        )

        def run(out):
            return simulate_train_platoon(
                out,
                n_trains=n + 1,
                topology="PF",
                controller="adaptive",
                duration_s=duration,
                control_period_s=0.1,
                progress=False,
                **act,
            )

    got = _env_errors(env)
    want = _driver_errors(run, n, duration, tmp_path)
    assert got.shape == want.shape
    scale = np.abs(want).max()
    assert scale > 0.01  # a non-trivial transient
    # the only difference: the policy rebuilds the law's inputs from float32 observations
    # (measured: 3e-8 m on the car case); behind a lag the law oscillates with errors of metres
    # and amplifies that round-off (measured: 3e-5 m with errors up to 8 m), hence relative to the scale
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5 * max(1.0, scale))
