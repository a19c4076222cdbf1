"""Keep numba's on-disk kernel cache consistent with the sources it was compiled from.

numba invalidates a cached kernel only when the kernel's own source file changes, not when an
inlined helper in another module does (``fastmath.py``, ``tyre.py``, ``polach.py``, ...). This
guard stamps each kernel folder's cache with a hash of every source file its kernels may
inline (the control kernels inline the dynamics' envelopes and ``fastmath`` helpers and may
inline the route's queries, so their stamp covers the three folders; the env step kernels call
all of them); when the hash changes
(an edit, or a new version installed over an old one), that folder's stale ``*.nbi``/``*.nbc``
files are removed before any kernel is compiled or loaded. The package's ``__init__`` runs it
at import, before any module with kernels is loaded, whichever subpackage is imported first.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_STAMP = "kernel-sources.sha256"

#: folder of the package with compiled kernels -> the folders whose sources its kernels inline
KERNEL_SOURCE_DIRS = {
    # the package root: the plant's period kernel composes the dynamics, route and control ones
    ".": (".", "dynamics", "route", "control"),
    "dynamics": ("dynamics",),
    "route": ("dynamics", "route"),
    "control": ("dynamics", "route", "control"),
    "envs": ("dynamics", "route", "control", "envs"),
}


def _refresh(package: Path, folder: str, sources: tuple[str, ...]) -> None:
    digest = hashlib.sha256()
    for source in sources:
        for path in sorted((package / source).glob("*.py")):
            digest.update(f"{source}/{path.name}".encode())
            digest.update(path.read_bytes())
    cache = package / folder / "__pycache__"
    stamp = cache / _STAMP
    try:
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        cache.mkdir(exist_ok=True)
        for stale in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            stale.unlink(missing_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        # a read-only install: numba then caches elsewhere (NUMBA_CACHE_DIR) or not at all
        pass


def refresh_kernel_cache(package: Path | None = None) -> None:
    """Clear each kernel folder's cache whose sources changed (``package``: the package root,
    default this one's)."""
    package = Path(__file__).resolve().parent if package is None else Path(package)
    for folder, sources in KERNEL_SOURCE_DIRS.items():
        _refresh(package, folder, sources)
