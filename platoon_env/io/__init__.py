"""Recorded runs (HDF5) and run summaries."""

from .records import read_run_hdf5, unit_of, write_run_hdf5

__all__ = ["write_run_hdf5", "read_run_hdf5", "unit_of"]
