"""The MPI backend (platoon_env.parallel.mpi) run for real under MPICH's mpiexec.

Each test launches ``mpiexec -n K python mpi_cases.py CASE DIR`` (or the ``platoon`` command)
in a subprocess and checks what rank 0 wrote. They need mpi4py and the MPICH wheel (the
``[mpi]`` extra); without them they skip. CI runs them in a virtual environment with the extra.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# CI's MPI environment sets PLATOON_REQUIRE_MPI=1: there a missing extra fails instead of skipping
REQUIRED = os.environ.get("PLATOON_REQUIRE_MPI") == "1"
if REQUIRED:
    import mpi4py  # noqa: F401
else:
    pytest.importorskip("mpi4py", reason="the MPI tests need the [mpi] extra (mpi4py and the MPICH wheel)")

CASES = Path(__file__).with_name("mpi_cases.py")
BIN = Path(sys.executable).parent


def _mpiexec() -> str:
    exe = BIN / "mpiexec"
    if exe.exists():
        return str(exe)
    found = shutil.which("mpiexec")
    if found is None:
        if REQUIRED:
            pytest.fail("no mpiexec next to the interpreter or on PATH (pip install mpich)")
        pytest.skip("no mpiexec next to the interpreter or on PATH (pip install mpich)")
    return found


def _run(args, *, env=None, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout, env={**os.environ, **(env or {})})


def _case(tmp_path, case, n=2, launcher=(), env=None) -> tuple[subprocess.CompletedProcess, dict | None]:
    cmd = ([_mpiexec(), *launcher, "-n", str(n)] if n else []) + [sys.executable, str(CASES), case, str(tmp_path)]
    proc = _run(cmd, env=env)
    result = tmp_path / "result.json"
    return proc, (json.loads(result.read_text()) if result.exists() else None)


@pytest.mark.parametrize("n", [0, 2], ids=["singleton", "mpiexec-n2"])
def test_parallel_runs_equal_single_process_runs_bit_for_bit(tmp_path, n):
    proc, result = _case(tmp_path, "equivalence", n=n)
    assert proc.returncode == 0, proc.stderr
    assert result["ranks"] == max(n, 1)
    for case in ("car", "train"):
        assert result[case]["identical"], result[case]
        assert not result[case]["numerical_failure"]
    assert result["batch"]["identical"] and result["batch"]["time_s"] == pytest.approx(0.5)
    assert result["batch"]["steps"] == 50
    # a round trip of real messages with a worker; nothing to exchange without one
    assert (0.0 < result["batch"]["exchange_s"] < 1.0) if n else result["batch"]["exchange_s"] == 0.0
    if n == 2:  # two platoons of five cars: the master takes the smaller block of every platoon
        assert result["batch"]["assignment"] == {"0": "cars 0-1 of every platoon", "1": "cars 2-4 of every platoon"}
    # the drivers wrote their records.h5, so the streams kept for a run that dies are gone
    assert result["streams_left"] == []


@pytest.mark.parametrize(
    "case, who",
    [("raise", "MPI rank 1 (cars 3-5)"), ("raise0", "MPI rank 0 (cars 0-2)")],
    ids=["worker", "master's block"],
)
def test_worker_that_raises_ends_the_run_naming_its_vehicles(tmp_path, case, who):
    proc, result = _case(tmp_path, case)
    assert proc.returncode == 0, proc.stderr
    message = result["message"]
    assert message.startswith(f"{who} raised in the control step to t = 0.30 s")
    assert "RuntimeError: injected fault in the car kernel" in message
    # the 29 control steps before the fault, every car, readable from the stream
    assert result["n_samples"] == 29 and result["last_time_s"] == pytest.approx(0.29)
    assert result["x_m_shape"] == [1, 6, 29] and result["finite"]
    assert "injected fault" in result["failure"]["message"]
    assert result["failure"]["control_step_to_s"] == pytest.approx(0.30)


def test_worker_that_dies_leaves_the_streamed_records_readable(tmp_path):
    from platoon_env.io.stream import read_record_stream

    # MPICH's default: the whole job is killed when the worker exits, the master included
    proc, result = _case(tmp_path, "die")
    assert proc.returncode == 3 and result is None
    assert "rank 1: cars 3-5" in proc.stderr  # the master's map from rank to vehicles
    time_s, channels, metadata, failure = read_record_stream(tmp_path / "run" / "records.partial.h5")
    assert time_s.size == 29 and np.allclose(np.diff(time_s), 0.01)
    assert np.isfinite(channels["v_mps"]).all() and channels["v_mps"].shape == (1, 6, 29)
    assert metadata["assignment"]["1"] == "cars 3-5" and failure is None


def test_dead_worker_is_named_by_the_master_when_the_job_survives_it(tmp_path):
    # with -disable-auto-cleanup MPICH leaves the master alive: it waits for the reply, names
    # the silent rank's vehicles, writes the stream and aborts the job
    proc, result = _case(tmp_path, "die", launcher=("-disable-auto-cleanup",), env={"PLATOON_MPI_REPLY_TIMEOUT_S": "3"})
    assert proc.returncode != 0
    assert result["message"].startswith(
        "MPI rank 1 (cars 3-5) gave no reply within 3 s in the control step to t = 0.30 s"
    )
    assert result["n_samples"] == 29 and "gave no reply" in result["failure"]["message"]


def test_cli_train_run_on_four_ranks_equals_the_one_process_run(tmp_path):
    from platoon_env.cli import main
    from platoon_env.io import read_run_hdf5

    # 3 trains on 4 ranks on this 2-core machine: oversubscribed, and rank 3 idle
    out = tmp_path / "mpi"
    common = ["--duration", "1", "--no-figures", "--no-compare", "--quiet"]
    proc = _run(
        [
            _mpiexec(),
            "-n",
            "4",
            str(BIN / "platoon"),
            "simulate",
            "train",
            "--parallel",
            "mpi",
            "--out",
            str(out),
            *common,
        ]
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)  # only the master prints
    assert summary == json.loads((out / "summary.json").read_text()) and not summary["numerical_failure"]
    assert (
        "rank 0: train 0 (carriages 0-5); rank 1: train 1 (carriages 6-11); "
        "rank 2: train 2 (carriages 12-17); rank 3: no vehicles"
    ) in proc.stderr
    assert not (out / "records.partial.h5").exists()
    assert main(["simulate", "train", "--out", str(tmp_path / "serial"), *common]) == 0
    time_mpi, groups_mpi, _ = read_run_hdf5(out / "records.h5")
    time_one, groups_one, _ = read_run_hdf5(tmp_path / "serial" / "records.h5")
    assert time_mpi.shape == (100,) and np.array_equal(time_mpi, time_one)
    assert groups_mpi.keys() == groups_one.keys()
    for group, channels in groups_one.items():
        for name, values in channels.items():
            assert np.array_equal(groups_mpi[group][name], values, equal_nan=True), f"{group}/{name}"


def test_readme_mpi_example_runs_under_mpiexec(tmp_path):
    import re

    readme = Path(__file__).resolve().parents[2] / "README.md"
    blocks = re.findall(r"```py\n(.*?)```", readme.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1 and "mpi.serve()" in blocks[0]
    script = tmp_path / "example.py"
    script.write_text(blocks[0])
    proc = subprocess.run(
        [_mpiexec(), "-n", "2", sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    errors = json.loads(proc.stdout.replace("'", '"'))  # rank 0's print of the two followers' errors
    assert len(errors) == 2 and all(0.0 <= e < 0.1 for e in errors)
    assert (tmp_path / "runs" / "train_mpi" / "records.h5").exists()


def test_an_error_on_rank_0_before_any_dynamics_releases_the_workers(tmp_path):
    # the route fails to load on rank 0 before a proxy exists: the job must end, not wait for ever
    proc = _run(
        [
            _mpiexec(),
            "-n",
            "2",
            str(BIN / "platoon"),
            "simulate",
            "train",
            "--parallel",
            "mpi",
            "--quiet",
            "--out",
            str(tmp_path),
            "--route",
            str(tmp_path / "missing.json"),
        ],
        timeout=120,
    )
    # the CLI reports the bad input in one line with exit status 2 (the workers exit 0)
    assert proc.returncode == 2
    assert "platoon: error: [Errno 2] route file not found" in proc.stderr and "missing.json" in proc.stderr


# ---- trains split across the ranks (platoon_env.parallel.split) ----
@pytest.mark.parametrize("n", [2, 4])
def test_split_train_equals_the_single_process_run_bit_for_bit(tmp_path, n):
    proc, result = _case(tmp_path, "split", n=n)
    assert proc.returncode == 0, proc.stderr
    assert result["ranks"] == n
    # the driver's train case (3 x 6 carriages), exchanging at the cuts every substep
    assert result["train"]["identical"], result["train"]
    assert not result["train"]["numerical_failure"]
    if n == 2:  # 9 + 9 carriages: the cut is inside train 1
        assert result["train"]["assignment"] == {"0": "carriages 0-8 (trains 0-1)", "1": "carriages 9-17 (trains 1-2)"}
    # two platoons, varying traction and friction brake, exchanging every 3 substeps
    batch = result["batch"]
    assert batch["identical"] and batch["time_s"] == pytest.approx(0.2)
    assert batch["every"] == 3 and batch["cuts"] == n - 1  # blocks 9/9 and 4/4/5/5: every cut inside a train
    first = batch["extended"][0]
    assert first == [0, 9 + 3] if n == 2 else first == [0, 4 + 3]  # the master's block and 3 ghosts
    # 20 control steps of 100 substeps, an exchange after every call of 3 substeps (34 calls a step)
    assert batch["exchanges"] == 20 * 34
    assert set(batch["cut_exchange_s"]) == {str(r) for r in range(n)}
    assert all(0.0 < t < 1.0 for t in batch["cut_exchange_s"].values())


def test_split_train_block_that_raises_ends_the_run_naming_its_carriages(tmp_path):
    # rank 1 raises; rank 0, its neighbour at the cut, gives up waiting for its states after 5 s
    proc, result = _case(tmp_path, "split_raise", env={"PLATOON_MPI_REPLY_TIMEOUT_S": "5"})
    assert proc.returncode == 0, proc.stderr
    message = result["message"]
    assert "MPI rank 1 (carriages 9-17 (trains 1-2)) raised in the control step to t = 0.06 s" in message
    assert "RuntimeError: injected fault in a split train's block" in message
    assert "no coupler-cut states from its neighbours (rank 1 (carriages 9-17 (trains 1-2)))" in message
    # the five control steps before the fault, every carriage, readable from the stream
    assert result["n_samples"] == 5 and result["x_m_shape"] == [1, 18, 5] and result["finite"]
    assert result["assignment"]["1"] == "carriages 9-17 (trains 1-2)"


def test_cli_split_train_on_two_ranks_equals_the_one_process_run(tmp_path):
    from platoon_env.cli import main
    from platoon_env.io import read_run_hdf5

    common = ["--duration", "0.2", "--no-figures", "--no-compare", "--quiet"]
    out = tmp_path / "mpi"
    proc = _run(
        [
            _mpiexec(),
            "-n",
            "2",
            str(BIN / "platoon"),
            "simulate",
            "train",
            "--parallel",
            "mpi",
            "--mpi-grouping",
            "carriages",
            "--mpi-exchange-every",
            "5",
            "--out",
            str(out),
            *common,
        ]
    )
    assert proc.returncode == 0, proc.stderr
    assert "rank 0: carriages 0-8 (trains 0-1); rank 1: carriages 9-17 (trains 1-2)" in proc.stderr
    assert main(["simulate", "train", "--out", str(tmp_path / "serial"), *common]) == 0
    _, groups_mpi, _ = read_run_hdf5(out / "records.h5")
    _, groups_one, _ = read_run_hdf5(tmp_path / "serial" / "records.h5")
    for group, channels in groups_one.items():
        for name, values in channels.items():
            assert np.array_equal(groups_mpi[group][name], values, equal_nan=True), f"{group}/{name}"
    # a car run has no carriages to split: a one-line error naming the option
    proc = _run(
        [
            _mpiexec(),
            "-n",
            "2",
            str(BIN / "platoon"),
            "simulate",
            "car",
            "--parallel",
            "mpi",
            "--mpi-grouping",
            "carriages",
            "--out",
            str(tmp_path / "car"),
            *common,
        ],
        timeout=120,
    )
    assert proc.returncode == 2 and "MPIOptions.grouping = 'carriages' applies to trains" in proc.stderr
