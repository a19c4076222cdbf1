"""Keep numba's on-disk kernel cache consistent with the sources it was compiled from.

numba invalidates a cached kernel only when the kernel's own source file changes, not when an
inlined helper in another module does (``fastmath.py``, ``tyre.py``, ``polach.py``, ...). This
guard stamps the cache folder with a hash of every source file of this package; when the hash
changes (an edit, or a new version installed over an old one), the stale ``*.nbi``/``*.nbc``
files are removed before any kernel is compiled or loaded.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_STAMP = "kernel-sources.sha256"


def refresh_kernel_cache() -> None:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(here.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    cache = here / "__pycache__"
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
