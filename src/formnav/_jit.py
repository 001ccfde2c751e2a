"""The one entry point of formnav's compiled code (numba).

Every compiled function of formnav is made by :func:`jit`, with the same
options (:data:`JIT_OPTIONS`: ``error_model="numpy"`` everywhere, so a division
by zero gives ``inf``/NaN in every stage, as in numpy).  Nothing compiles at
import: a function compiles on its first call.

* :func:`jit` — a loop-form function compiled as a numba dispatcher (callable
  from Python and from other compiled functions); ``inline=True`` merges small
  helpers into their callers, ``parallel=True`` runs ``numba.prange`` loops on
  all cores.  The dual-use kernels its source refers to
  (:func:`formnav._kern.kernel`) are registered with numba at that moment, so
  compiled code calls the very same source on scalars.
* :func:`ready` — called when an engine is first used: points numba's on-disk
  cache at a folder named after a digest of formnav's sources and switches the
  cache on for every compiled function of :data:`COMPILED_MODULES`.  Before
  that (for example a test calling a compiled function directly) functions
  compile in memory only.

The cache folder is ``$NUMBA_CACHE_DIR`` or ``~/.cache/formnav/numba``, then
``src-<digest>`` (:func:`source_digest`, over the sources compiled code depends on):
numba keys a cached function on its own file only, so a change in a kernel it calls
(another file) would otherwise reuse stale machine code.
Each source version gets its own folder; nothing is deleted and concurrent
processes cannot race on a stale entry.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
from collections.abc import Callable
from pathlib import Path
from types import FunctionType
from typing import Any, TypeVar, cast, overload

import numba
import numpy as np
from numba import types
from numba.core.registry import CPUDispatcher
from numba.extending import overload as nb_overload
from numba.extending import register_jitable

from formnav import _kern

#: Options of every compiled function (machine code cached on disk once :func:`ready` ran).
JIT_OPTIONS: dict[str, Any] = {"nogil": True, "error_model": "numpy", "_nrt": True}

#: Modules holding compiled functions (the disk cache is switched on for each by :func:`ready`).
COMPILED_MODULES = (
    "formnav.sensing.contact",
    "formnav.sensing.lidar",
    "formnav.sensing.perception",
    "formnav.sensing.stage",
    "formnav.behaviour.ellipse",
    "formnav.behaviour.selection",
    "formnav.behaviour.switching",
    "formnav.model.geometry",
    "formnav.model.penalty",
    "formnav.sim.monitor",
    "formnav.sim.loop",
)

F = TypeVar("F", bound=Callable[..., Any])


def _is_scalar(t: Any) -> bool:
    return isinstance(t, types.Number | types.Boolean)


@functools.cache
def _register_spellings() -> None:
    """Compiled forms of the :mod:`formnav._kern` spellings (``asf``, ``where``, ``maximum``, …)."""

    @nb_overload(_kern.asf, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _asf(x):  # type: ignore[no-untyped-def]  # numba needs the bare signature
        if _is_scalar(x):
            return lambda x: float(x)
        return lambda x: np.asarray(x, dtype=np.float64)

    @nb_overload(_kern.where, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _where(cond, a, b):  # type: ignore[no-untyped-def]
        if _is_scalar(cond) and _is_scalar(a) and _is_scalar(b):
            return lambda cond, a, b: float(a) if cond else float(b)
        return lambda cond, a, b: np.where(cond, a, b)

    @nb_overload(_kern.maximum, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _maximum(a, b):  # type: ignore[no-untyped-def]
        return lambda a, b: np.maximum(a, b)

    @nb_overload(_kern.minimum, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _minimum(a, b):  # type: ignore[no-untyped-def]
        return lambda a, b: np.minimum(a, b)

    @nb_overload(_kern.arctan2, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _arctan2(y, x):  # type: ignore[no-untyped-def]
        return lambda y, x: np.arctan2(y, x)

    @nb_overload(_kern.sinc, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _sinc(x):  # type: ignore[no-untyped-def]
        return lambda x: np.sinc(x)

    @nb_overload(_kern.wrap_angle, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _wrap(angle):  # type: ignore[no-untyped-def]
        if _is_scalar(angle):

            def wrap_scalar(angle):  # type: ignore[no-untyped-def]
                a = float(angle)
                if a > -np.pi and a <= np.pi:
                    return a
                r = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
                return np.pi if r <= -np.pi else r

            return wrap_scalar

        def wrap_array(angle):  # type: ignore[no-untyped-def]
            r = np.pi - np.mod(np.pi - angle, 2.0 * np.pi)
            return np.where(
                (angle > -np.pi) & (angle <= np.pi), angle, np.where(r <= -np.pi, np.pi, r)
            )

        return wrap_array


_REGISTERED = "__formnav_registered__"


def _register_kernels(globals_: dict[str, Any]) -> None:
    """Register with numba every kernel reachable from a function's module globals."""
    _register_spellings()
    todo = [globals_]
    seen: set[int] = set()
    while todo:
        space = todo.pop()
        if id(space) in seen:
            continue
        seen.add(id(space))
        for value in list(space.values()):
            if not isinstance(value, FunctionType) or not getattr(value, _kern.KERNEL_MARK, False):
                continue
            if not getattr(value, _REGISTERED, False):
                register_jitable(**JIT_OPTIONS)(value)
                setattr(value, _REGISTERED, True)
            todo.append(value.__globals__)


@overload
def jit(fn: F, /) -> F: ...
@overload
def jit(
    *, inline: bool = False, parallel: bool = False, python: bool = False, nrt: bool = True
) -> Callable[[F], F]: ...
def jit(
    fn: F | None = None,
    /,
    *,
    inline: bool = False,
    parallel: bool = False,
    python: bool = False,
    nrt: bool = True,
) -> F | Callable[[F], F]:
    """Compile ``fn`` with numba (lazily, on its first call) with :data:`JIT_OPTIONS`.

    Parameters
    ----------
    fn : callable
        A loop-form function on arrays and scalars.
    inline : bool
        Merge into compiled callers at numba IR level (small helpers taking arrays:
        a compiled call passing arrays pays reference counting per array).
    parallel : bool
        Run ``numba.prange`` loops on all cores.
    python : bool
        ``fn`` calls Python in a ``numba.objmode`` block (a SciPy routine that has no
        compiled form): compiled without ``nogil``, since that block holds the GIL.
    nrt : bool
        ``False``: compiled without reference counting (numba's runtime, NRT, off).
        With it, every array a compiled function binds — an argument, a view such as
        ``a[i]``, a record's field — may cost an atomic increment and decrement, and
        inside a time loop these took a third of the batch engine's time.  Without
        it the function borrows every array from its caller, which keeps them alive
        for the whole call; it may not allocate (numba refuses ``np.empty``, lists,
        … in it at compile time), nor may the helpers inlined into it.  Functions it
        calls that are not inlined keep their own setting (:data:`JIT_OPTIONS` sets
        it explicitly, so it is never inherited from the caller).
    """

    def wrap(f: F) -> F:
        _register_kernels(f.__globals__)
        opts = dict(JIT_OPTIONS)
        if inline:
            opts["inline"] = "always"
        if parallel:
            opts["parallel"] = True
        if python:
            opts.pop("nogil")
        opts["_nrt"] = nrt
        return cast(F, numba.njit(**opts)(f))

    return wrap(fn) if fn is not None else wrap


#: What compiled code can see: the layers holding compiled functions, the modules they
#: import, and the configuration (its values reach the records).  The source digest
#: covers exactly these, so a change in the results, plots, CLI or sweeps keeps the cache.
COMPILED_SOURCES = ("_jit.py", "_kern.py", "_typing.py", "config.py", "model", "behaviour",
                    "sensing", "sim")  # fmt: skip


def source_digest() -> str:
    """SHA-256 (16 hex digits) of the Python sources compiled code depends on.

    Every ``.py`` file of :data:`COMPILED_SOURCES` (files and subpackages of formnav).
    """
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    paths: list[Path] = []
    for name in COMPILED_SOURCES:
        where = package / name
        paths += sorted(where.rglob("*.py")) if where.is_dir() else [where]
    for path in paths:
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def prune_cache() -> tuple[int, int]:
    """Delete the cache folders of every other source version; return ``(folders, bytes)``.

    Each source version compiles into its own ``src-<digest>`` folder (:func:`cache_dir`)
    and none is ever deleted by a run, so the cache grows with every upgrade or edit.
    The current version's folder is kept; a version deleted here compiles again when it
    is next used.
    """
    import shutil

    current = cache_dir()
    base = current.parent
    folders = freed = 0
    if not base.is_dir():
        return folders, freed
    for path in sorted(base.glob("src-*")):
        if path == current or not path.is_dir():
            continue
        freed += sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
        shutil.rmtree(path, ignore_errors=True)
        folders += 1
    return folders, freed


def engine_cached() -> bool:
    """Whether this source version's disk cache holds the compiled time loop already."""
    return any(cache_dir().rglob("loop.run_members-*.nbi"))


def cache_dir() -> Path:
    """The on-disk cache folder of this source version."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache", "formnav", "numba"
    )
    return Path(base) / f"src-{source_digest()}"


@functools.cache
def ready() -> Path:
    """Switch the on-disk cache on for every compiled function; returns the cache folder.

    Runs once per process, when an engine is first used (not at import).
    """
    folder = cache_dir()
    numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]
    for name in COMPILED_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == name:
                value.enable_caching()
    return folder
