"""Splitting trains across ranks (platoon_env.parallel.split) without MPI: the layout of blocks,
ghosts and cuts, the options, and the property the scheme rests on (checked in one process)."""

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
from platoon_env.parallel import MPIOptions, platoon_dynamics
from platoon_env.parallel.mpi import assign_blocks
from platoon_env.parallel.split import CarriageGroupDynamics, split_layout


def _coupled(n_trains):
    return TrainPlatoonDynamics(n_trains=n_trains).coupled


def test_cuts_inside_trains_get_ghosts_and_train_boundaries_do_not():
    coupled = _coupled(3)
    layout = split_layout(assign_blocks(18, 2), coupled, 1)
    assert layout.owned == ((0, 9), (9, 18)) and layout.extended == ((0, 10), (8, 18))
    assert layout.front == (None, 0) and layout.rear == (1, None) and layout.n_cuts == 1
    # 3 ranks: blocks 0-5, 6-11, 12-17 end at the trains' ends: nothing to exchange
    layout = split_layout(assign_blocks(18, 3), coupled, 4)
    assert layout.n_cuts == 0 and layout.extended == layout.owned
    # 4 ranks: 4/4/5/5 carriages, three cuts inside trains; a middle rank has ghosts on both sides
    layout = split_layout(assign_blocks(18, 4), coupled, 3)
    assert layout.owned == ((0, 4), (4, 8), (8, 13), (13, 18))
    assert layout.extended == ((0, 7), (1, 11), (5, 16), (10, 18)) and layout.every == 3
    assert layout.front == (None, 0, 1, 2) and layout.rear == (1, 2, 3, None)


def test_ghost_width_is_clamped_to_the_smallest_block_at_a_cut():
    # the ghosts come from the neighbour's own block: 4 carriages at most here
    layout = split_layout(assign_blocks(18, 4), _coupled(3), 50)
    assert layout.every == 4 and layout.extended[1] == (0, 12)
    # idle ranks (more ranks than carriages) take no part
    layout = split_layout(assign_blocks(3, 5), _coupled(1)[:, :3], 2)
    assert layout.owned[3:] == ((3, 3), (3, 3)) and layout.every == 1 and layout.n_cuts == 2


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(grouping="trains"), "grouping"),
        (dict(exchange_every=0), "exchange_every"),
        (dict(exchange_every=101), "exchange_every"),
        (dict(exchange_every=2.0), "exchange_every"),
    ],
)
def test_options_name_the_bad_field(kwargs, field):
    with pytest.raises(ParameterError, match=f"MPIOptions.{field}"):
        MPIOptions(**kwargs)


def test_carriage_group_range_is_checked():
    with pytest.raises(ParameterError, match="first = 4, stop = 19"):
        CarriageGroupDynamics(first=4, stop=19, n_trains=3)


def test_ghost_carriages_reproduce_the_whole_train_bit_for_bit():
    """What the MPI split rests on: carriages integrated with g ghosts per cut side, the ghosts
    overwritten by the neighbour's states every g substeps, equal the whole train exactly
    (the kernel's results do not depend on where a carriage sits in its arrays)."""
    kw = dict(n_trains=3, n_platoons=2, irregularity_seeds=3)
    whole = TrainPlatoonDynamics(**kw)
    whole.reset(v_mps=9.0)
    g = 3
    layout = split_layout(assign_blocks(18, 2), whole.coupled, g)
    parts = [CarriageGroupDynamics(first=a, stop=b, **kw) for a, b in layout.extended]
    for part, (a, b) in zip(parts, layout.extended, strict=True):
        part.state[...] = whole.state[:, :, a:b]
    rng = np.random.default_rng(4)
    for _ in range(15):
        trac = rng.uniform(-4e4, 6e4, (2, 18))
        fric = rng.uniform(0.0, 3e4, (2, 18)) * (trac < 0.0)
        ref = whole.advance(trac, fric, 0.01)
        done, pieces = 0, []  # 33 calls of 3 substeps and one of 1
        while done < 100:
            k = min(g, 100 - done)
            recs = [
                p.advance(trac[:, a:b], fric[:, a:b], k * whole.dt_s)
                for p, (a, b) in zip(parts, layout.extended, strict=True)
            ]
            pieces.append(np.concatenate([recs[0].data[:, :9], recs[1].data[:, g:]], axis=1))
            parts[0].state[:, :, 9:] = parts[1].state[:, :, g : 2 * g]  # rank 0's rear ghosts
            parts[1].state[:, :, :g] = parts[0].state[:, :, 9 - g : 9]  # rank 1's front ghosts
            done += k
        assert np.array_equal(np.concatenate(pieces, axis=2), ref.data)
    assert np.array_equal(np.concatenate([parts[0].state[:, :, :9], parts[1].state[:, :, g:]], axis=2), whole.state)
    # without the exchange the cut's coupler is open: the blocks drift apart from the whole train
    loose = CarriageGroupDynamics(first=0, stop=9, **kw)
    loose.state[...] = whole.state[:, :, :9]
    whole.advance(5e4, 0.0, 0.01)
    loose.advance(5e4, 0.0, 0.01)
    assert not np.array_equal(loose.state, whole.state[:, :, :9])


def test_split_is_for_trains_only():
    # checked before MPI is touched: no mpi4py needed
    from platoon_env.dynamics import CarPlatoonDynamics

    with pytest.raises(ParameterError, match="MPIOptions.grouping = 'carriages' applies to trains"):
        platoon_dynamics(MPIOptions("carriages"), CarPlatoonDynamics, n_cars=2)


def test_cli_grouping_options_need_the_mpi_backend(capsys):
    from platoon_env.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "train", "--mpi-grouping", "carriages", "--quiet"])
    assert exc.value.code == 2
    assert "--mpi-grouping and --mpi-exchange-every apply with --parallel mpi" in capsys.readouterr().err
