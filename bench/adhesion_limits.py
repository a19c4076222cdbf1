"""Braking and traction at the adhesion limit, wet and dry, with and without slip protection.

Cars: one car, the full friction brake (``max_friction_brake_force_n`` at the wheels) and 1.5
times it from 25 m/s on a level road, and 1.5 times the drive force from standstill (3 s).
Trains: one metro train (T-M-M-M-M-T), the emergency brake from 20 m/s (the dynamic brake at
its envelope and the friction brake at its load-weighed limit on every carriage), a 300 kN
friction brake on every carriage (beyond wet adhesion everywhere), and full and 2.5 times full
traction from standstill (10 s). Prints stopping distance, mean deceleration (v0^2 / 2 d), the
axle (wheelset) time spent locked at speed, summed over axles, the largest slip, and the achieved
force against ``adhesion_force_limit_n`` (cars: static loads, trains: the stop limited by
``mu(v) g``, the integral of v / (mu(v) g)).

    .venv/bin/python bench/adhesion_limits.py            # protection as in the parameters (on)
    .venv/bin/python bench/adhesion_limits.py --compare  # also with the protection switched off
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from platoon_env.dynamics import CarParams, CarPlatoonDynamics
from platoon_env.dynamics.rail_params import TrainParams
from platoon_env.dynamics.slip_control import SlipControlParams
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
from platoon_env.dynamics.tyre import MagicFormulaParams
from platoon_env.route import Route

PERIOD_S = 0.01
G = 9.81


def _car(surface: str, protected: bool) -> CarParams:
    return CarParams(
        tyre=MagicFormulaParams.mf52(surface),
        slip_control=SlipControlParams.car() if protected else SlipControlParams.off(),
    )


def car_brake(surface: str, protected: bool, v0: float = 25.0, factor: float = 1.0) -> dict:
    p = _car(surface, protected)
    sim = CarPlatoonDynamics(p, n_cars=1, routes=Route.uniform(3000.0, 40.0, name="flat"))
    sim.reset(x_m=[[50.0]], v_mps=v0)
    x0 = sim.positions_m[0, 0]
    torque = factor * p.max_friction_brake_force_n * p.wheel_radius_m
    locked_s, t, min_slip = 0.0, 0.0, 0.0
    while sim.speeds_mps[0, 0] > 0.05 and t < 20.0:
        r = sim.advance(0.0, torque, PERIOD_S)
        t += PERIOD_S
        v = r.channel("v_mps")[0, 0]
        for axle in ("front", "rear"):
            w = r.channel(f"omega_{axle}_radps")[0, 0] * p.wheel_radius_m
            locked_s += np.sum((w < 0.05 * v) & (v > 2.5)) * sim.record_interval_s
            min_slip = min(min_slip, r.channel(f"slip_{axle}")[0, 0].min())
    d = sim.positions_m[0, 0] - x0
    return dict(
        distance_m=d,
        time_s=t,
        mean_decel_mps2=v0**2 / (2 * d),
        wheel_locked_s=locked_s,
        min_slip=min_slip,
        limit_mps2=p.adhesion_force_limit_n(surface, braking=True) / p.mass_kg,
    )


def car_traction(surface: str, protected: bool, force_n: float, duration_s: float = 3.0) -> dict:
    p = _car(surface, protected)
    sim = CarPlatoonDynamics(p, n_cars=1, routes=Route.uniform(3000.0, 40.0, name="flat"))
    sim.reset(x_m=[[50.0]], v_mps=0.0)
    recs = [sim.advance(force_n * p.wheel_radius_m, 0.0, PERIOD_S) for _ in range(int(round(duration_s / PERIOD_S)))]
    slip = np.concatenate([r.channel("slip_front")[0, 0] for r in recs])
    fx = np.concatenate([r.channel("tyre_fx_front_n")[0, 0] + r.channel("tyre_fx_rear_n")[0, 0] for r in recs])
    v = sim.speeds_mps[0, 0]
    return dict(
        speed_mps=v,
        mean_accel_mps2=v / duration_s,
        max_slip=slip.max(),
        final_slip=slip[-20:].mean(),
        mean_force_n=fx[len(fx) // 3 :].mean(),
        limit_n=p.adhesion_force_limit_n(surface),
    )


def _train(rail: str, protected: bool) -> TrainParams:
    return TrainParams(rail=rail, slip_control=SlipControlParams.train() if protected else SlipControlParams.off())


def train_brake(rail: str, protected: bool, v0: float = 20.0, friction_brake_n: float | None = None) -> dict:
    tp = _train(rail, protected)
    sim = TrainPlatoonDynamics(
        tp, n_trains=1, routes=Route.uniform(3000.0, 30.0, kind="track", name="level"), rail=rail
    )
    sim.reset(v_mps=v0)
    x0 = sim.state[0, 0].mean()
    locked_s, t, min_creep = 0.0, 0.0, 0.0
    while sim.train_speeds_mps()[0, 0] > 0.05 and t < 60.0:
        if friction_brake_n is None:
            trac, fric, _ = sim.distribute(-1e9)
        else:
            trac, fric = 0.0, friction_brake_n
        r = sim.advance(trac, fric, PERIOD_S)
        t += PERIOD_S
        v = r.channel("v_mps")[0]
        creep = np.stack([r.channel(f"creepage_{j}")[0] for j in range(1, 5)])
        locked_s += np.sum((creep < -0.95) & (v[None] > 2.0)) * sim.record_interval_s
        min_creep = min(min_creep, creep.min())
    d = sim.state[0, 0].mean() - x0
    # the adhesion-limited stop: the integral of v / (mu(v) g)
    speeds = np.linspace(0.0, v0, 81)
    mu = np.array([tp.adhesion_coefficient(rail, v) for v in speeds])
    ideal = float(np.trapezoid(speeds / (mu * tp.carriage.gravity_mps2), speeds))
    return dict(
        distance_m=d,
        time_s=t,
        mean_decel_mps2=v0**2 / (2 * d),
        wheelset_locked_s=locked_s,
        min_creepage=min_creep,
        adhesion_limited_distance_m=ideal,
    )


def train_traction(rail: str, protected: bool, factor: float = 1.0, duration_s: float = 10.0) -> dict:
    tp = _train(rail, protected)
    sim = TrainPlatoonDynamics(
        tp, n_trains=1, routes=Route.uniform(3000.0, 30.0, kind="track", name="level"), rail=rail
    )
    sim.reset(v_mps=0.0)
    motors = np.array([c == "M" for c in tp.layout])
    per_motor = factor * tp.traction.max_force_n
    recs = [
        sim.advance(np.where(motors, per_motor, 0.0)[None], 0.0, PERIOD_S)
        for _ in range(int(round(duration_s / PERIOD_S)))
    ]
    creep = np.concatenate(
        [np.stack([r.channel(f"creepage_{j}")[0, motors] for j in range(1, 5)]) for r in recs], axis=-1
    )
    fx = np.concatenate([sum(r.channel(f"wr_fx_{j}_n")[0, motors].sum(axis=0) for j in range(1, 5)) for r in recs])
    v_train = np.concatenate([r.channel("v_mps")[0].mean(axis=0) for r in recs])
    late = slice(len(fx) // 10, None, 50)  # after the first tenth, every half second
    limit = np.array([tp.adhesion_force_limit_n(rail, speed_mps=v) for v in v_train[late]])
    v = sim.train_speeds_mps()[0, 0]
    # slip speed |Omega r - v| (creepage times max(|v|, v_floor), carbody speed) after the first second
    v_car = np.concatenate([r.channel("v_mps")[0, motors] for r in recs], axis=-1)
    first = int(round(1.0 / sim.record_interval_s))
    slip_speed = np.abs(creep[..., first:]) * np.maximum(np.abs(v_car[None, :, first:]), 0.05)
    return dict(
        speed_mps=v,
        mean_accel_mps2=v / duration_s,
        max_slip_speed_after_1s_mps=slip_speed.max(),
        force_over_adhesion_limit=float(np.mean(fx[late] / limit)),
    )


def _show(name: str, res: dict) -> None:
    print(f"{name:44s} " + "  ".join(f"{k} {v:.4g}" for k, v in res.items()), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="also run with the protection switched off")
    args = ap.parse_args()
    t0 = time.perf_counter()
    modes = (True, False) if args.compare else (True,)
    for protected in modes:
        tag = "protected" if protected else "unprotected"
        for surface in ("dry", "wet"):
            _show(f"car full brake 25 m/s, {surface}, {tag}", car_brake(surface, protected))
            _show(f"car 1.5 x full brake 25 m/s, {surface}, {tag}", car_brake(surface, protected, factor=1.5))
        _show(
            f"car 1.5 x full drive force, wet, {tag}",
            car_traction("wet", protected, 1.5 * CarParams().max_drive_force_n),
        )
        _show(f"car full drive force, snow, {tag}", car_traction("snow", protected, CarParams().max_drive_force_n))
        for rail in ("dry", "wet"):
            _show(f"train emergency brake 20 m/s, {rail}, {tag}", train_brake(rail, protected))
        _show(f"train 300 kN/carriage brake 20 m/s, wet, {tag}", train_brake("wet", protected, friction_brake_n=300e3))
        _show(f"train full traction, wet, {tag}", train_traction("wet", protected))
        _show(f"train 2.5 x full traction, wet, {tag}", train_traction("wet", protected, 2.5))
    print(f"wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
