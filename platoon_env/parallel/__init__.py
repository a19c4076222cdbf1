"""Process-parallel backends of the vehicle dynamics (the paper's master-worker scheme).

:func:`platoon_dynamics` is the one place where a simulation driver chooses its backend:
``parallel=None`` gives the in-process :class:`~platoon_env.dynamics.CarPlatoonDynamics` /
:class:`~platoon_env.dynamics.train_platoon.TrainPlatoonDynamics`, ``parallel="mpi"`` the
:class:`~platoon_env.parallel.mpi.MPIPlatoonDynamics` proxy with the same public interface,
whose vehicles are integrated by the MPI ranks (see :mod:`platoon_env.parallel.mpi`), whole
cars or whole trains per rank; ``parallel=MPIOptions(grouping="carriages")`` splits trains
across the ranks (see :mod:`platoon_env.parallel.split`).
"""

from __future__ import annotations

from pathlib import Path

from .._validation import check_choice
from .split import MPIOptions

PARALLEL_BACKENDS = ("mpi",)


def platoon_dynamics(parallel: str | MPIOptions | None, cls, *args, out_dir: str | Path | None = None, **kwargs):
    """``cls(*args, **kwargs)``, or with ``parallel="mpi"`` (or an :class:`MPIOptions`) its MPI proxy.

    ``out_dir``: the run's output directory; the MPI proxy streams its records to
    ``out_dir/records.partial.h5`` so that a run that dies keeps them (None: no stream).
    """
    if parallel is None:
        return cls(*args, **kwargs)
    options = parallel if isinstance(parallel, MPIOptions) else None
    if options is None:
        check_choice("simulate", "parallel", parallel, PARALLEL_BACKENDS)
    from .mpi import MPIPlatoonDynamics

    stream = None if out_dir is None else Path(out_dir) / "records.partial.h5"
    return MPIPlatoonDynamics(cls, *args, stream_path=stream, options=options, **kwargs)


__all__ = ["platoon_dynamics", "PARALLEL_BACKENDS", "MPIOptions"]
