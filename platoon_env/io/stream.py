"""Records streamed to an HDF5 file while a run goes on, so that a run that dies keeps them.

The simulation driver writes its ``records.h5`` at the end of a run. A run whose process is
killed (an MPI job is torn down as a whole when one of its processes dies) would lose
everything; :class:`RecordStream` appends the records to a second file at most once per
``flush_interval_s`` of wall time, opening and closing the file each time, so that between two
appends the file on disk is complete and readable. A kill during an append itself (a few
milliseconds per second of wall time) can still leave that append unreadable.

Layout::

    /time_s     (n,) float64, simulation time of each sample [s]
    /records    (n, B, N, C) float64: sample, platoon, vehicle, channel
    attrs of /  "channels": JSON list of the C channel names (unit suffixes as in records.py);
                "metadata": JSON text; "failure": JSON text, present when the run failed
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .records import _json_default


class RecordStream:
    """Append ``(B, N, n, C)`` record blocks to ``path`` (created or truncated on construction)."""

    def __init__(
        self,
        path: str | Path,
        channels: Sequence[str],
        shape: tuple[int, int],
        metadata: Mapping,
        flush_interval_s: float = 1.0,
    ) -> None:
        import h5py

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.channels = tuple(channels)
        self.shape = (int(shape[0]), int(shape[1]))
        self.flush_interval_s = float(flush_interval_s)
        self._time: list[np.ndarray] = []
        self._data: list[np.ndarray] = []
        self._last_flush = time.perf_counter()
        n_b, n_v = self.shape
        with h5py.File(self.path, "w") as f:
            f.attrs["format"] = "platoon_env record stream v1"
            f.attrs["channels"] = json.dumps(list(self.channels))
            f.attrs["metadata"] = json.dumps(metadata, default=_json_default, sort_keys=True)
            f.create_dataset("time_s", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
            chunk = max(1, min(1024, 2**20 // max(1, 8 * n_b * n_v * len(self.channels))))
            f.create_dataset(
                "records",
                shape=(0, n_b, n_v, len(self.channels)),
                maxshape=(None, n_b, n_v, len(self.channels)),
                dtype="f8",
                chunks=(chunk, n_b, n_v, len(self.channels)),
            )

    def append(self, time_s: np.ndarray, data: np.ndarray) -> None:
        """Queue one call's records (``data`` (B, N, n, C)); write when the interval has passed."""
        if data.shape[:2] != self.shape or data.shape[3] != len(self.channels):
            raise ValueError(
                f"record block of shape {data.shape} does not fit the stream's {self.shape + ('n', len(self.channels))}"
            )
        if time_s.size:
            self._time.append(np.asarray(time_s, dtype=float))
            self._data.append(np.moveaxis(data, 2, 0))
        if time.perf_counter() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self, failure: Mapping | None = None) -> None:
        """Write what is queued (and, if given, the failure record) and close the file."""
        import h5py

        with h5py.File(self.path, "a") as f:
            if self._time:
                t = np.concatenate(self._time)
                d = np.concatenate(self._data, axis=0)
                n0 = f["time_s"].shape[0]
                f["time_s"].resize((n0 + t.size,))
                f["time_s"][n0:] = t
                f["records"].resize((n0 + t.size,) + f["records"].shape[1:])
                f["records"][n0:] = d
            if failure is not None:
                f.attrs["failure"] = json.dumps(failure, default=_json_default, sort_keys=True)
        self._time.clear()
        self._data.clear()
        self._last_flush = time.perf_counter()


def read_record_stream(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict, dict | None]:
    """``(time_s, channels, metadata, failure)`` of a stream file; ``channels[name]`` is (B, N, n)."""
    import h5py

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no record stream at {path}")
    with h5py.File(path, "r") as f:
        time_s = f["time_s"][...]
        data = f["records"][...]
        names = json.loads(f.attrs["channels"])
        metadata = json.loads(f.attrs["metadata"])
        failure = json.loads(f.attrs["failure"]) if "failure" in f.attrs else None
    return time_s, {name: np.moveaxis(data[..., k], 0, -1) for k, name in enumerate(names)}, metadata, failure
