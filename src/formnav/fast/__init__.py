"""The compiled engine: the per-step pipeline and its time loop in machine code (numba).

Nothing here compiles at import; every kernel compiles on its first call and is
cached on disk.  :mod:`formnav.step` stays the readable reference engine.

The on-disk cache lives in a folder named after a digest of formnav's sources
of the modules it is built from, :data:`SOURCES` and ``fast/``
(``$NUMBA_CACHE_DIR`` or ``~/.cache/formnav/numba``, then ``src-<digest>``): numba
keys a cached function on its own file only, so a change in a kernel it calls
(another file) would otherwise reuse stale machine code.  Each source version
gets its own folder; nothing is deleted and concurrent processes cannot race.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

#: The modules whose source the compiled code is built from (kernels, constants, fast/).
SOURCES = ("_kern", "_typing", "behaviour", "control", "formation", "geometry", "lidar",
           "limitcycle", "params", "paths", "penalty", "perception", "sensing", "targets",
           "vehicle")  # fmt: skip


def _cache_dir() -> Path:
    package = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    files = [package / f"{name}.py" for name in SOURCES]
    for path in files + sorted(Path(__file__).resolve().parent.glob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache", "formnav", "numba"
    )
    return Path(base) / f"src-{digest.hexdigest()[:16]}"


numba.config.CACHE_DIR = str(_cache_dir())  # type: ignore[attr-defined]
