"""Planar geometry helpers shared by the kernels.

All functions are pure and broadcast over any leading axes.
"""

from __future__ import annotations

from formnav._kern import asf, kernel, wrap_angle
from formnav._typing import ArrayOrFloat, FloatArray

X, Y, THETA = 0, 1, 2


@kernel
def wrap_to_pi(angle: ArrayOrFloat) -> FloatArray:
    """Wrap angles into ``(-π, π]``.

    Parameters
    ----------
    angle : (...) float array
        Angles [rad].

    Returns
    -------
    (...) float array
        ``angle`` wrapped into ``(-π, π]``.

    Examples
    --------
    >>> import numpy as np
    >>> float(wrap_to_pi(3 * np.pi / 2))
    -1.5707963267948966
    >>> float(wrap_to_pi(-np.pi))
    3.141592653589793
    """
    return asf(wrap_angle(angle))
