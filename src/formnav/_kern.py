"""Kernels that run both vectorised (numpy) and compiled on scalars (numba).

A *kernel* is one paper equation written once, with numpy operations that
broadcast over leading axes.  The numpy calls that would allocate a 0-d
array on scalars inside compiled code are spelled through this module instead:

* :func:`asf` — ``np.asarray(x, dtype=float64)``; identity on a compiled scalar;
* :func:`where` — ``np.where(c, a, b)``; a branch on compiled scalars;
* :func:`wrap_angle` — angles into ``(-π, π]`` (``np.mod`` only where needed);
* :func:`sinc` — ``np.sinc``, without numpy's array round trip on a scalar;
* :func:`maximum`, :func:`minimum`, :func:`arctan2` — the ufuncs, without their cost on scalars.

:func:`kernel` only marks a function (no registry, nothing imported here).
Compiling a function that calls them (:func:`formnav._jit.jit`) registers the
marked functions with numba, so that compiled code calls the very same source on scalars; plain
Python callers are not affected and numba is never imported by the numpy path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from formnav._typing import FloatArray

F = TypeVar("F", bound=Callable[..., Any])

#: Attribute set on every kernel function.
KERNEL_MARK = "__formnav_kernel__"


def kernel(fn: F) -> F:
    """Mark ``fn`` as a kernel: compiled code may call it on scalars."""
    setattr(fn, KERNEL_MARK, True)
    return fn


#: Scalar types that the interpreted engine's fast paths take as they are (``np.float64``
#: keeps numpy's floating-point semantics: a division by zero gives ``inf``, not an error).
_FLOAT_SCALARS = (float, np.float64)
_BOOLS = (bool, np.bool_)


def asf(x: npt.ArrayLike) -> FloatArray:
    """``np.asarray(x, dtype=float64)``; compiled on a scalar: ``float(x)``.

    A float scalar comes back as ``np.float64`` (the same value and arithmetic as the
    0-d array, without its cost; the interpreted engine calls this on every scalar).

    Examples
    --------
    >>> asf(3).dtype
    dtype('float64')
    """
    if type(x) in _FLOAT_SCALARS:
        return np.float64(x)  # type: ignore[return-value, arg-type]
    return np.asarray(x, dtype=np.float64)


def where(cond: Any, a: Any, b: Any) -> Any:
    """``np.where(cond, a, b)``; compiled on scalars: ``a if cond else b`` as a float.

    Examples
    --------
    >>> where(np.array([True, False]), 1.0, 2.0).tolist()
    [1.0, 2.0]
    """
    if type(a) in _FLOAT_SCALARS and type(b) in _FLOAT_SCALARS and type(cond) in _BOOLS:
        return np.float64(a if cond else b)  # scalars: the same value, without the array
    return np.where(cond, a, b)


def maximum(a: Any, b: Any) -> Any:
    """``np.maximum(a, b)``; on float scalars the same comparison without the ufunc.

    The scalar path is compiled code's rule, NaN from either side propagating:
    ``a`` where ``a ≥ b`` or ``a`` is NaN, else ``b``.

    Examples
    --------
    >>> float(maximum(1.0, 2.0)), bool(np.isnan(maximum(1.0, np.nan)))
    (2.0, True)
    """
    if type(a) in _FLOAT_SCALARS and type(b) in _FLOAT_SCALARS:
        return np.float64(a if (a >= b or a != a) else b)
    return np.maximum(a, b)


def minimum(a: Any, b: Any) -> Any:
    """``np.minimum(a, b)``; on float scalars the same comparison without the ufunc.

    The scalar path is compiled code's rule, NaN from either side propagating:
    ``a`` where ``a ≤ b`` or ``a`` is NaN, else ``b``.

    Examples
    --------
    >>> float(minimum(1.0, 2.0)), bool(np.isnan(minimum(np.nan, 1.0)))
    (1.0, True)
    """
    if type(a) in _FLOAT_SCALARS and type(b) in _FLOAT_SCALARS:
        return np.float64(a if (a <= b or a != a) else b)
    return np.minimum(a, b)


def arctan2(y: Any, x: Any) -> Any:
    """``np.arctan2(y, x)``; on float scalars ``math.atan2`` (the same C library function).

    Examples
    --------
    >>> float(arctan2(1.0, 1.0)) == float(np.arctan2(1.0, 1.0))
    True
    """
    if type(y) in _FLOAT_SCALARS and type(x) in _FLOAT_SCALARS:
        return np.float64(math.atan2(y, x))
    return np.arctan2(y, x)


def sinc(x: Any) -> Any:
    """``np.sinc(x)`` = sin(πx)/(πx); on a float scalar the same formula without the arrays.

    numpy's own ``sinc`` turns a scalar into arrays and back (about ten times the cost of
    the formula); the scalar path takes the same steps (``x = 0`` as ``1e-20``), so the
    value is the same to the bit, as is compiled code's ``np.sinc``.

    Examples
    --------
    >>> float(sinc(0.0)), float(sinc(0.5)) == float(np.sinc(0.5))
    (1.0, True)
    """
    if type(x) in _FLOAT_SCALARS:
        y = np.pi * np.float64(1.0e-20 if x == 0.0 else x)
        return np.sin(y) / y
    return np.sinc(np.asarray(x, dtype=np.float64))


def wrap_angle(angle: npt.ArrayLike) -> FloatArray:
    """Angles wrapped into ``(-π, π]``; angles already inside are returned unchanged.

    ``π − mod(π − a, 2π)`` outside; compiled on a scalar, the same formula behind
    a branch (the floating-point ``mod`` is the costliest operation of a step).  Just
    above π, ``mod`` of the tiny negative ``π − a`` rounds to 2π and the formula gives −π,
    outside the interval: that case returns π.

    Examples
    --------
    >>> wrap_angle(np.array([0.5, 3 * np.pi / 2, -np.pi])).round(6).tolist()
    [0.5, -1.570796, 3.141593]
    """
    if type(angle) in _FLOAT_SCALARS:  # a scalar: the same formula, without the arrays
        s = np.float64(angle)  # type: ignore[arg-type]
        if -np.pi < s <= np.pi:
            return s  # type: ignore[return-value]
        r = np.pi - np.mod(np.pi - s, 2.0 * np.pi)
        return np.float64(np.pi) if r <= -np.pi else r  # type: ignore[return-value]
    a = np.asarray(angle, dtype=np.float64)
    inside = (a > -np.pi) & (a <= np.pi)
    r = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return np.asarray(np.where(inside, a, np.where(r <= -np.pi, np.pi, r)))
