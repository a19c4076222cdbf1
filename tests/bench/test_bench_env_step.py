"""Smoke test of ``bench/bench_env_step.py --quick``: the script runs and prints issue 11's
ratios, the multi-process vector env's among them (a few steps each; no figure is checked)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_bench_env_step_quick_runs():
    out = subprocess.run(
        [sys.executable, str(REPO / "bench" / "bench_env_step.py"), "--quick"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "car vector env B=64, n_processes=2" in out.stdout
    assert "async vector env on 2 processes: " in out.stdout and "(target >= 1.7)" in out.stdout
    assert "async / sync make_vec on 2 processes" in out.stdout
