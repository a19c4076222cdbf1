"""Does the adaptive law cope with actuator lag and the jerk limit? (a scenario measured, not hidden)

The paper's adaptive spacing law is designed on a double integrator, without an actuator model.
This script runs it behind the followers' first-order powertrain/brake lag
(``actuator_lag_s``) and the drive mode's jerk limit, in the simulation driver (10 ms control
period) and in the RL environment (0.1 s), on the paper's scenarios (PF, built-in route with
its irregularity, start from standstill at the nominal spacing, no randomisation), and prints
per configuration the worst |spacing error| over the followers, the RMS error, and whether a
bumper gap fell below the collision threshold (``min_gap_m``: 0.5 m cars, 2 m trains).

    .venv/bin/python bench/actuator_lag.py [--duration 60]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _env_run(kind: str, lag_s: float, jerk: bool, duration_s: float):
    from agents import AdaptiveLawPolicy
    from platoon_env import car_platoon_v0, train_platoon_v0

    mod = car_platoon_v0 if kind == "car" else train_platoon_v0
    env = mod.parallel_env(randomize=False, episode_length_s=duration_s, actuator_lag_s=lag_s, jerk_limit=jerk)
    policy = AdaptiveLawPolicy(env)
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    errs, gaps = [], []
    while env.agents:
        obs, _, _, _, infos = env.step(policy.act(obs))
        errs.append([infos[a]["spacing_error_m"] for a in env.possible_agents])
        gaps.append([infos[a]["gap_m"] for a in env.possible_agents])
    errs, gaps = np.array(errs), np.array(gaps)
    t_end = errs.shape[0] * env.config.control_period_s
    return errs, float(gaps.min()) < env.config.min_gap_m, t_end


def _driver_run(kind: str, lag_s: float, jerk: bool, duration_s: float):
    """Spacing errors (followers, samples) of a driver run and the bumper gap at zero error [m]."""
    import tempfile
    from pathlib import Path

    import h5py

    from platoon_env.envs.config import CarPlatoonConfig, TrainPlatoonConfig
    from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon

    run, cfg = (
        (simulate_car_platoon, CarPlatoonConfig()) if kind == "car" else (simulate_train_platoon, TrainPlatoonConfig())
    )
    with tempfile.TemporaryDirectory() as tmp:
        s = run(Path(tmp), duration_s=duration_s, actuator_lag_s=lag_s, jerk_limit=jerk, progress=False)
        with h5py.File(Path(tmp) / "records.h5", "r") as f:
            g = f["platoon"]
            errs = np.array([g[f"spacing_error_{i + 1}_m"][()] for i in range(s["n_followers"])])
    return errs, s["spacing_m"] - cfg.vehicle_length_m, cfg.min_gap_m


def main(argv=None) -> None:
    from platoon_env.control.actuators import CAR_ACTUATOR_LAG_S, TRAIN_ACTUATOR_LAG_S

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated time per run [s]")
    args = ap.parse_args(argv)
    lags = {"car": (0.0, CAR_ACTUATOR_LAG_S, 0.3), "train": (0.0, 0.3, TRAIN_ACTUATOR_LAG_S)}
    print(f"adaptive law, PF, {args.duration:g} s, irregularity on, no randomisation")
    print("| vehicles | control period | lag [s] | jerk limit | max abs e [m] | RMS e [m] | collision | wall [s] |")
    print("|---|---:|---:|---|---:|---:|---|---:|")
    for kind in ("car", "train"):
        for lag in lags[kind]:
            for jerk in (False, True):
                t = time.perf_counter()
                errs, gap0, min_gap = _driver_run(kind, lag, jerk, args.duration)
                wall = time.perf_counter() - t
                # the driver has no contact between vehicles: a collision is an error that closes
                # the bumper gap below min_gap_m
                coll = errs.min() < min_gap - gap0
                print(
                    f"| {kind} | 0.01 s (driver) | {lag:g} | {'on' if jerk else 'off'} | {np.abs(errs).max():.3f} | "
                    f"{np.sqrt(np.mean(errs**2)):.3f} | {'yes' if coll else 'no'} | {wall:.1f} |",
                    flush=True,
                )
                t = time.perf_counter()
                errs, coll, t_end = _env_run(kind, lag, jerk, args.duration)
                wall = time.perf_counter() - t
                print(
                    f"| {kind} | 0.1 s (env) | {lag:g} | {'on' if jerk else 'off'} | {np.abs(errs).max():.3f} | "
                    f"{np.sqrt(np.mean(errs**2)):.3f} | {f'yes, at {t_end:.1f} s' if coll else 'no'} | "
                    f"{wall:.1f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
