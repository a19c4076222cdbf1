"""Recorded runs as HDF5 files (h5py), readable with h5py or pandas-free tooling.

Layout of a run file::

    /time_s                      (n,) float64, simulation time of each sample [s]
    /<group>/<channel>           (n,) float64, e.g. /car_0/tyre_fz_front_n
    attrs of /                   "metadata": JSON text (parameters, seed, versions, ...)
    attrs of each dataset        "unit": SI unit parsed from the channel name suffix

Channel names end with their unit (``_m``, ``_mps``, ``_n`` ...), so a reader needs no schema.
"""

from __future__ import annotations

import json
import platform
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

_UNIT_SUFFIXES = {
    "_m": "m",
    "_mps": "m/s",
    "_mps2": "m/s^2",
    "_rad": "rad",
    "_radps": "rad/s",
    "_radps2": "rad/s^2",
    "_n": "N",
    "_nm": "N m",
    "_s": "s",
    "_j": "J",
    "_w": "W",
    "_kg": "kg",
}


def unit_of(name: str) -> str:
    """SI unit from a channel name's suffix ('' for dimensionless channels such as slip)."""
    for suffix in sorted(_UNIT_SUFFIXES, key=len, reverse=True):
        if name.endswith(suffix):
            return _UNIT_SUFFIXES[suffix]
    return "1"


def software_versions() -> dict[str, str]:
    """Versions of the packages that determine a run's numbers."""
    import numba

    from .. import __version__

    return {
        "platoon_env": __version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
    }


def write_run_hdf5(
    path: str | Path, time_s: np.ndarray, groups: Mapping[str, Mapping[str, np.ndarray]], metadata: Mapping
) -> Path:
    """Write one run. ``groups[group][channel]`` are 1-D arrays as long as ``time_s``."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    time_s = np.asarray(time_s, dtype=float)
    with h5py.File(path, "w") as f:
        f.attrs["metadata"] = json.dumps(metadata, default=_json_default, sort_keys=True)
        f.attrs["format"] = "platoon_env run v1"
        ds = f.create_dataset("time_s", data=time_s)
        ds.attrs["unit"] = "s"
        for group, channels in groups.items():
            g = f.create_group(group)
            for name, values in channels.items():
                values = np.asarray(values, dtype=float)
                if values.shape != time_s.shape:
                    raise ValueError(f"channel {group}/{name} has shape {values.shape}, expected {time_s.shape}")
                d = g.create_dataset(name, data=values, compression="gzip", compression_opts=4, shuffle=True)
                d.attrs["unit"] = unit_of(name)
    return path


def read_run_hdf5(path: str | Path) -> tuple[np.ndarray, dict[str, dict[str, np.ndarray]], dict]:
    """Inverse of :func:`write_run_hdf5`: ``(time_s, groups, metadata)``."""
    import h5py

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no run file at {path}")
    with h5py.File(path, "r") as f:
        time_s = f["time_s"][...]
        groups = {name: {ch: g[ch][...] for ch in g} for name, g in f.items() if isinstance(g, h5py.Group)}
        metadata = json.loads(f.attrs["metadata"])
    return time_s, groups, metadata


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if hasattr(obj, "__dataclass_fields__"):
        import dataclasses

        return dataclasses.asdict(obj)
    return str(obj)
