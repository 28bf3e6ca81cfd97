"""Keep numba's on-disk cache in step with the kernel's sources.

numba (``cache=True``) checks only the stamp of the file that defines a compiled function.  The
kernel's functions read compile-time constants from other files (``layout.py`` declares every
index), so after an edit of ``layout.py`` alone numba would load machine code built with the old
indices: silently wrong numbers.  So on import of :mod:`musclepipe.numerics` this module hashes
the sources of the package's compiled modules and of the model layer they read; when the hash
differs from the one stamped beside the cache, the cache files of those modules are deleted
(numba then compiles afresh) and the new hash is stamped.

Only documented cache locations are touched: ``__pycache__`` next to the sources, and the
``NUMBA_CACHE_DIR`` tree when that variable is set (numba's docs, "Cache sharing").  Failing to
read or write them (a read-only install) is not an error: numba then falls back as it does.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
#: Modules whose compiled functions numba caches (their cache files start with the stem).
JIT_MODULES = ("kernel", "lanes", "lane_paths", "output", "parts", "working", "layout", "statecode", "warmup")
STAMP = "musclepipe-kernel-sources.sha256"


def source_files() -> list[Path]:
    """What compiled code may read: every module of this package and of the model layer."""
    return sorted(_HERE.glob("*.py")) + sorted((_HERE.parent / "model").glob("*.py"))


def sources_digest() -> str:
    h = hashlib.sha256()
    for path in source_files():
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def cache_dirs() -> list[Path]:
    dirs = [_HERE / "__pycache__"]
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:  # numba's UserProvidedCacheLocator: <dir>/<parent name>_<sha1 of the source dir>
        dirs.append(Path(user) / f"{_HERE.name}_{hashlib.sha1(str(_HERE).encode()).hexdigest()}")
    return dirs


def invalidate_stale() -> list[Path]:
    """Delete the cache files of the compiled modules where the stamped digest is not today's;
    returns the files deleted."""
    digest = sources_digest()
    removed: list[Path] = []
    for d in cache_dirs():
        stamp = d / STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass  # no stamp yet: unknown cache, clear it
        try:
            for stem in JIT_MODULES:
                for f in list(d.glob(f"{stem}.*.nbi")) + list(d.glob(f"{stem}.*.nbc")):
                    f.unlink(missing_ok=True)
                    removed.append(f)
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f".{STAMP}.{os.getpid()}"
            tmp.write_text(digest)
            os.replace(tmp, stamp)
        except OSError:
            continue
    return removed
