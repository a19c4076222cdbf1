"""Backend choice and the grouping of vehicles over ranks (no MPI needed)."""

import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics import CarPlatoonDynamics
from platoon_env.parallel import platoon_dynamics
from platoon_env.parallel.mpi import assign_blocks


@pytest.mark.parametrize("n_units, n_ranks", [(6, 1), (6, 2), (6, 4), (3, 2), (3, 4), (64, 3), (10, 4), (1, 2)])
def test_blocks_are_contiguous_even_and_cover_every_vehicle_once(n_units, n_ranks):
    blocks = assign_blocks(n_units, n_ranks)
    assert len(blocks) == n_ranks
    sizes = [u1 - u0 for u0, u1 in blocks]
    assert blocks[0][0] == 0 and all(
        b[1] == a[0] for b, a in zip(blocks, blocks[1:], strict=False)
    )  # contiguous, in order
    assert sum(sizes) == n_units
    active = sizes[: min(n_ranks, n_units)]
    assert max(active) - min(active) <= 1 and min(active) >= 1
    # the larger blocks go to the last ranks: the master also runs the controllers
    assert active == sorted(active)
    assert all(s == 0 for s in sizes[len(active) :])  # ranks beyond the vehicles stay idle


def test_paper_cases_grouping():
    assert assign_blocks(3, 2) == [(0, 1), (1, 3)]  # trains: the master integrates one train, rank 1 two
    assert assign_blocks(6, 4) == [(0, 1), (1, 2), (2, 4), (4, 6)]


def test_backend_choice():
    sim = platoon_dynamics(None, CarPlatoonDynamics, n_cars=2)
    assert type(sim) is CarPlatoonDynamics and sim.n_cars == 2
    with pytest.raises(
        ParameterError, match=r"simulate\.parallel = 'openmp' is not one of the allowed values \('mpi',\)"
    ):
        platoon_dynamics("openmp", CarPlatoonDynamics, n_cars=2)


def test_mpi_backend_without_mpi4py_says_what_to_install(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_mpi4py(name, *args, **kwargs):
        if name == "mpi4py" or name.startswith("mpi4py."):
            raise ImportError("No module named 'mpi4py'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_mpi4py)
    with pytest.raises(
        ImportError, match=r"parallel='mpi' needs mpi4py: install the extra, pip install -e '\.\[mpi\]'"
    ):
        platoon_dynamics("mpi", CarPlatoonDynamics, n_cars=2)


def test_cli_parallel_option_is_for_the_platoon_cases(tmp_path, capsys):
    from platoon_env.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "single-car", "--parallel", "mpi", "--out", str(tmp_path), "--quiet"])
    assert exc.value.code == 2 and "--parallel applies to the car and train cases" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", "car", "--parallel", "threads", "--out", str(tmp_path)])
    assert "argument --parallel: invalid choice: 'threads'" in capsys.readouterr().err
