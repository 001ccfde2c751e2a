r"""Hierarchical action selection between target reaching and avoidance (SPEC §6.3).

The leader switches from the target-reaching controller (CI_T) to obstacle
avoidance (CI_O) as soon as a *detected* obstacle *hinders* its way to the
goal, and back once it has passed the obstacle (SPEC §6.3 items 1-6):

1. detected: the obstacle boundary is within ``D_max`` of the leader;
2. hindering: the segment [leader, goal] crosses the obstacle's *enlarged*
   ellipse (semi-axes + ``Mv`` + ``R_f``), tested exactly in normalised
   coordinates as a segment–unit-circle intersection (from inside the
   ellipse: only a way that goes deeper, :func:`way_blocked`);
3. activation: the closest hindering obstacle is chosen;
4. direction: ``m = +1`` (clockwise) if the leader is left of the
   obstacle→goal axis (``y' ≥ 0``), else ``−1``; frozen until deactivation;
5. deactivation: ``x' > 0`` (past the obstacle along that axis) and the segment
   no longer crosses the enlarged ellipse.

Followers never avoid: the formation width is already in the leader's cycle.
"""

from __future__ import annotations

import numpy as np

from formnav._kern import asf, kernel, where
from formnav._typing import ArrayOrFloat, FloatArray


@kernel
def obstacle_frame(
    px: ArrayOrFloat, py: ArrayOrFloat, cx: ArrayOrFloat, cy: ArrayOrFloat, alpha: ArrayOrFloat
) -> tuple[FloatArray, FloatArray]:
    """Coordinates ``(x', y')`` in the frame centred on the obstacle, x' towards the goal.

    ``alpha = atan2(y_goal − cy, x_goal − cx)`` (SPEC §6.3 item 4).
    """
    c, s = np.cos(alpha), np.sin(alpha)
    dx, dy = px - cx, py - cy
    return asf(c * dx + s * dy), asf(-s * dx + c * dy)


@kernel
def avoidance_direction(y_prime: ArrayOrFloat) -> FloatArray:
    """``m = +1`` (clockwise) when ``y' ≥ 0``, else ``−1`` (SPEC §6.3 item 4; tie → +1).

    Examples
    --------
    >>> avoidance_direction(np.array([0.5, 0.0, -0.1])).tolist()
    [1.0, 1.0, -1.0]
    """
    return asf(where(asf(y_prime) >= 0.0, 1.0, -1.0))


def free_width_ahead(
    x_local: FloatArray, y_local: FloatArray, lookahead: float, probe_width: float
) -> FloatArray:
    """Free width ahead from scan returns in the vehicle frame (corridor trigger).

    Among the returns with ``0 ≤ x' ≤ lookahead`` and ``|y'| ≤ probe_width``
    (NaN entries are no return), the nearest on the left (``y' > 0``) and on
    the right (``y' < 0``); the width is their sum, ``inf`` when a side is open.

    Parameters
    ----------
    x_local, y_local : (..., R) float arrays
        Returns in the vehicle frame [m].

    Returns
    -------
    (...) float array

    Examples
    --------
    >>> xs = np.array([2.0, 3.0, 4.0, 20.0]); ys = np.array([1.5, -2.0, np.nan, 0.1])
    >>> float(free_width_ahead(xs, ys, 10.0, 10.0))
    3.5
    """
    band = (x_local >= 0.0) & (x_local <= lookahead) & (np.abs(y_local) <= probe_width)
    left = np.where(band & (y_local > 0.0), y_local, np.inf).min(axis=-1)
    right = np.where(band & (y_local < 0.0), -y_local, np.inf).min(axis=-1)
    return np.asarray(left + right)
