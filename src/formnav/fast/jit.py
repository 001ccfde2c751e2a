"""Registration of the dual-use kernels with numba (see :mod:`formnav._kern`).

:func:`register_kernels` makes every function marked with
:func:`formnav._kern.kernel` callable from compiled code, where it is compiled
from its own source on scalar arguments, and gives :func:`formnav._kern.asf` and
:func:`formnav._kern.where` their allocation-free scalar forms.  It runs once,
the first time the compiled engine is used; importing formnav compiles nothing.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba import types
from numba.extending import overload, register_jitable

from formnav import (
    _kern,
    behaviour,
    control,
    formation,
    geometry,
    limitcycle,
    penalty,
    targets,
    vehicle,
)

#: Modules whose marked functions are registered.
KERNEL_MODULES: tuple[ModuleType, ...] = (
    geometry,
    control,
    vehicle,
    formation,
    penalty,
    limitcycle,
    behaviour,
    targets,
)

#: Options of every compiled function of the engine: machine code cached on disk.
JIT_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}


def _is_scalar(t: Any) -> bool:
    return isinstance(t, types.Number | types.Boolean)


@functools.cache
def register_kernels() -> tuple[str, ...]:
    """Register the kernels with numba once; returns their qualified names."""

    @overload(_kern.asf, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _asf(x):  # type: ignore[no-untyped-def]  # numba needs the bare signature
        if _is_scalar(x):
            return lambda x: float(x)
        return lambda x: np.asarray(x, dtype=np.float64)

    @overload(_kern.where, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _where(cond, a, b):  # type: ignore[no-untyped-def]
        if _is_scalar(cond) and _is_scalar(a) and _is_scalar(b):
            return lambda cond, a, b: float(a) if cond else float(b)
        return lambda cond, a, b: np.where(cond, a, b)

    @overload(_kern.wrap_angle, jit_options=JIT_OPTIONS)  # type: ignore[arg-type]
    def _wrap(angle):  # type: ignore[no-untyped-def]
        if _is_scalar(angle):

            def wrap_scalar(angle):  # type: ignore[no-untyped-def]
                a = float(angle)
                if a > -np.pi and a <= np.pi:
                    return a
                return np.pi - np.mod(np.pi - a, 2.0 * np.pi)

            return wrap_scalar
        return lambda angle: np.where(
            (angle > -np.pi) & (angle <= np.pi), angle, np.pi - np.mod(np.pi - angle, 2.0 * np.pi)
        )

    names = []
    for module in KERNEL_MODULES:
        for name, fn in inspect.getmembers(module, inspect.isfunction):
            if getattr(fn, _kern.KERNEL_MARK, False) and fn.__module__ == module.__name__:
                register_jitable(**JIT_OPTIONS)(fn)
                names.append(f"{module.__name__}.{name}")
    return tuple(names)


F = TypeVar("F", bound=Callable[..., Any])


def njit(fn: F) -> F:
    """``numba.njit`` with the engine's options, compiled lazily (first call)."""
    return cast(F, numba.njit(**JIT_OPTIONS)(fn))


def njit_parallel(fn: F) -> F:
    """:func:`njit` with ``parallel=True`` (``numba.prange`` loops run on all cores)."""
    return cast(F, numba.njit(parallel=True, **JIT_OPTIONS)(fn))


def inline(fn: F) -> F:
    """``numba.njit(inline="always")``: merged into its caller at numba IR level.

    For the small helpers that take arrays: a compiled call passing arrays pays
    an atomic reference-count increment and decrement per array (tens of ns per
    call); inlined, the pairs are pruned.
    """
    return cast(F, numba.njit(inline="always", **JIT_OPTIONS)(fn))
