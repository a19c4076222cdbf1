"""Cases run under ``mpiexec`` by tests/parallel/test_mpi.py (not collected by pytest).

``python mpi_cases.py CASE OUT_DIR``: rank 0 writes ``OUT_DIR/result.json``; the other ranks
serve. Cases: ``equivalence`` (both case studies, serial against parallel, and a two-platoon
car batch), ``raise`` and ``die`` (rank 1 raises / exits on its 30th control step), ``raise0``
(rank 0's own block raises on its 30th), ``split`` (trains split across the ranks: the train
case and a two-platoon batch, serial against parallel) and ``split_raise`` (rank 1's block of
a split train raises in its 6th control step).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from platoon_env.dynamics import CarPlatoonDynamics
from platoon_env.parallel import mpi

FAULT_STEP = 30


def _compare(a: dict, b: dict) -> dict:
    """Channel by channel: bit-identical, and the largest difference relative to the channel's range."""
    identical, worst = True, 0.0
    for group in a:
        for name in a[group]:
            x, y = np.asarray(a[group][name]), np.asarray(b[group][name])
            if x.shape != y.shape:
                return {"identical": False, "max_rel_diff": float("inf"), "where": f"{group}/{name} shape"}
            if not np.array_equal(x, y, equal_nan=True):
                identical = False
                scale = max(float(np.nanmax(np.abs(x))), 1e-300)
                worst = max(worst, float(np.nanmax(np.abs(x - y))) / scale)
    return {"identical": identical, "max_rel_diff": worst}


def equivalence(out: Path) -> dict:
    from platoon_env.io import read_run_hdf5
    from platoon_env.route import default_road
    from platoon_env.simulate import simulate_car_platoon, simulate_train_platoon

    result = {"ranks": mpi.size()}
    for name, run in (("car", simulate_car_platoon), ("train", simulate_train_platoon)):
        groups = []
        for parallel in (None, "mpi"):
            d = out / f"{name}_{parallel}"
            summary = run(d, duration_s=2.0, progress=False, parallel=parallel)
            groups.append(read_run_hdf5(d / "records.h5")[1])
        result[name] = {**_compare(*groups), "numerical_failure": summary["numerical_failure"]}
    # two platoons of five cars under different torques, straight on the class's interface
    kw = dict(n_cars=5, n_platoons=2, routes=default_road(), irregularity_seeds=7)
    serial = CarPlatoonDynamics(**kw)
    proxy = mpi.MPIPlatoonDynamics(CarPlatoonDynamics, **kw)
    drive = np.array([[300.0, 250.0, 200.0, 150.0, 100.0], [0.0, 50.0, 400.0, 20.0, 10.0]])
    same = True
    for sim in (serial, proxy):
        sim.reset(v_mps=12.0)
    for k in range(50):
        r1 = serial.advance(drive * (k % 3), 40.0, 0.01)
        r2 = proxy.advance(drive * (k % 3), 40.0, 0.01)
        same &= bool(np.array_equal(r1.data, r2.data) and np.array_equal(r1.time_s, r2.time_s))
        same &= bool(np.array_equal(serial.centre_of_mass_speed_mps(), proxy.centre_of_mass_speed_mps()))
        same &= bool(np.array_equal(serial.status, proxy.status))
    result["batch"] = {
        "identical": same,
        "time_s": proxy.time_s,
        "assignment": proxy.assignment,
        "steps": proxy.timings["steps"],
        "exchange_s": proxy.measure_exchange(repeats=20),
    }
    mpi.shutdown()  # releases the workers and drops the record streams the drivers' records replace
    result["streams_left"] = sorted(str(p.relative_to(out)) for p in out.rglob("records.partial.h5"))
    return result


def _inject(kind: str) -> None:
    """On a worker: make the car dynamics' advance raise, or the process die, at FAULT_STEP."""
    calls = {"n": 0}
    original = CarPlatoonDynamics.advance

    def advance(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == FAULT_STEP + 1:  # call 1 is the kernel's warm-up when the block is built
            if kind == "raise":
                raise RuntimeError("injected fault in the car kernel")
            os._exit(3)
        return original(self, *args, **kwargs)

    CarPlatoonDynamics.advance = advance


def fault(out: Path) -> dict:
    from platoon_env.io.stream import read_record_stream
    from platoon_env.simulate import simulate_car_platoon

    mpi.STREAM_FLUSH_S = 0.0  # stream every control step: the kill leaves no time to flush
    try:
        simulate_car_platoon(out / "run", duration_s=2.0, progress=False, parallel="mpi")
    except mpi.WorkerError as exc:
        message = str(exc)
    else:
        message = None
    time_s, channels, metadata, failure = read_record_stream(out / "run" / "records.partial.h5")
    return {
        "message": message,
        "n_samples": int(time_s.size),
        "last_time_s": float(time_s[-1]),
        "x_m_shape": list(channels["x_m"].shape),
        "finite": bool(np.isfinite(channels["x_m"]).all()),
        "assignment": metadata["assignment"],
        "failure": failure,
    }


def split(out: Path) -> dict:
    """Trains split across the ranks (carriage blocks, cuts inside trains) against one process."""
    from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
    from platoon_env.io import read_run_hdf5
    from platoon_env.parallel import MPIOptions
    from platoon_env.simulate import simulate_train_platoon

    result = {"ranks": mpi.size()}
    groups = []
    for parallel in (None, MPIOptions("carriages", 1)):
        d = out / f"train_{'split' if parallel else 'serial'}"
        summary = simulate_train_platoon(d, duration_s=0.3, progress=False, parallel=parallel)
        groups.append(read_run_hdf5(d / "records.h5")[1])
    result["train"] = {
        **_compare(*groups),
        "numerical_failure": summary["numerical_failure"],
        "assignment": mpi.active_dynamics().assignment,
    }
    # two platoons of 3 x 6 carriages under varying traction and brakes, exchanging every 3 substeps
    kw = dict(n_trains=3, n_platoons=2, irregularity_seeds=5)
    serial = TrainPlatoonDynamics(**kw)
    proxy = mpi.MPIPlatoonDynamics(TrainPlatoonDynamics, options=MPIOptions("carriages", 3), **kw)
    rng = np.random.default_rng(1)
    same = True
    for sim in (serial, proxy):
        sim.reset(v_mps=8.0)
    for _ in range(20):
        trac = rng.uniform(-3e4, 5e4, (2, 18))
        fric = rng.uniform(0.0, 2e4, (2, 18)) * (trac < 0.0)
        r1 = serial.advance(trac, fric, 0.01)
        r2 = proxy.advance(trac, fric, 0.01)
        same &= bool(np.array_equal(r1.data, r2.data) and np.array_equal(r1.time_s, r2.time_s))
        same &= bool(np.array_equal(serial.state, proxy.state) and np.array_equal(serial.status, proxy.status))
    layout = proxy.layout
    result["batch"] = {
        "identical": same,
        "time_s": proxy.time_s,
        "every": layout.every,
        "cuts": layout.n_cuts,
        "extended": [list(e) for e in layout.extended],
        "cut_exchange_s": {str(r): t for r, t in proxy.measure_cut_exchange(20).items()},
        "exchanges": proxy.timings["master_exchanges"],
    }
    mpi.shutdown()
    return result


def _inject_split(after_calls: int) -> None:
    """On a worker: make its block of a split train raise in kernel call ``after_calls + 1``."""
    from platoon_env.parallel.split import CarriageGroupDynamics

    calls = {"n": 0}
    original = CarriageGroupDynamics.integrate_substeps

    def integrate_substeps(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == after_calls + 1:
            raise RuntimeError("injected fault in a split train's block")
        return original(self, *args, **kwargs)

    CarriageGroupDynamics.integrate_substeps = integrate_substeps


def split_fault(out: Path) -> dict:
    from platoon_env.io.stream import read_record_stream
    from platoon_env.parallel import MPIOptions
    from platoon_env.simulate import simulate_train_platoon

    mpi.STREAM_FLUSH_S = 0.0
    try:
        simulate_train_platoon(out / "run", duration_s=1.0, progress=False, parallel=MPIOptions("carriages", 5))
    except mpi.WorkerError as exc:
        message = str(exc)
    else:
        message = None
    time_s, channels, metadata, failure = read_record_stream(out / "run" / "records.partial.h5")
    return {
        "message": message,
        "n_samples": int(time_s.size),
        "x_m_shape": list(channels["x_m"].shape),
        "finite": bool(np.isfinite(channels["x_m"]).all()),
        "assignment": metadata["assignment"],
    }


def main() -> int:
    case, out = sys.argv[1], Path(sys.argv[2])
    if case == "raise0" and mpi.rank() == 0:  # the master's own block
        _inject("raise")
    if mpi.is_worker():
        if case in ("raise", "die") and mpi.rank() == 1:
            _inject(case)
        if case == "split_raise" and mpi.rank() == 1:
            # call 1 is the warm-up (advance calls integrate_substeps); then 20 calls of 5
            # substeps per control step: 5 steps pass
            _inject_split(1 + 5 * 20)
        mpi.serve()
        return 0
    out.mkdir(parents=True, exist_ok=True)
    cases = {"equivalence": equivalence, "split": split, "split_raise": split_fault}
    result = cases.get(case, fault)(out)
    (out / "result.json").write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
