"""Reference paths made of straight lines and circular fillets (a leader's route).

A :class:`Path` is built from waypoints: every interior corner is rounded by a
circular arc of radius ``turn_radius`` tangent to both legs, so the heading is
continuous and the curvature piecewise constant (0 on legs, ``±1/R`` on
arcs).  :func:`path_pose` gives the pose and curvature at an arc length.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formnav._typing import FloatArray


class PathError(ValueError):
    """Waypoints that cannot be joined with the requested turn radius."""


@dataclass(frozen=True)
class Path:
    """Pieces of a path, each a line (curvature 0) or an arc.

    Attributes
    ----------
    s0, length : (P,) float arrays
        Arc length at the start of each piece and its length [m].
    x0, y0, theta0 : (P,) float arrays
        Pose at the start of each piece.
    curvature : (P,) float array
        Signed curvature of each piece [1/m] (> 0 turns left).
    """

    s0: FloatArray
    length: FloatArray
    x0: FloatArray
    y0: FloatArray
    theta0: FloatArray
    curvature: FloatArray

    @property
    def total_length(self) -> float:
        """Length of the whole path [m]."""
        return float(self.s0[-1] + self.length[-1])


def fillet_path(waypoints: Sequence[tuple[float, float]], turn_radius: float) -> Path:
    """Path through ``waypoints`` with every corner rounded by an arc of ``turn_radius``.

    Raises
    ------
    PathError
        If two waypoints coincide, or a corner's arc does not fit in its legs
        (the message names the waypoint index).

    Examples
    --------
    >>> p = fillet_path([(0, 0), (10, 0), (10, 10)], 2.0)
    >>> round(p.total_length, 6) == round(8 + math.pi + 8, 6)
    True
    """
    pts = np.asarray(waypoints, dtype=np.float64)
    legs = np.diff(pts, axis=0)
    lengths = np.hypot(legs[:, 0], legs[:, 1])
    if np.any(lengths <= 1e-9):
        k = int(np.argmax(lengths <= 1e-9))
        raise PathError(f"waypoints {k} and {k + 1} coincide")
    heading = np.arctan2(legs[:, 1], legs[:, 0])
    trims = np.zeros(len(pts))  # tangent length cut from the legs at each waypoint
    turns = np.zeros(len(pts))
    for i in range(1, len(pts) - 1):
        turn = math.atan2(
            math.sin(heading[i] - heading[i - 1]), math.cos(heading[i] - heading[i - 1])
        )
        if abs(abs(turn) - math.pi) < 1e-9:
            raise PathError(
                f"waypoint {i} reverses the direction; a car cannot turn back on itself"
            )
        turns[i] = turn
        trims[i] = turn_radius * math.tan(abs(turn) / 2.0)
    for k in range(len(legs)):
        if trims[k] + trims[k + 1] > lengths[k] + 1e-9:
            raise PathError(
                f"the turns at waypoints {k} and {k + 1} need {trims[k] + trims[k + 1]:.2f} m "
                f"of the {lengths[k]:.2f} m leg between them; lower turn_radius or move them apart"
            )
    pieces: list[tuple[float, float, float, float, float]] = []  # length, x0, y0, th0, c
    for k in range(len(legs)):
        d = legs[k] / lengths[k]
        start = pts[k] + d * trims[k]
        straight = lengths[k] - trims[k] - trims[k + 1]
        if straight > 1e-12:
            pieces.append((straight, start[0], start[1], heading[k], 0.0))
        if k + 1 < len(pts) - 1 and turns[k + 1] != 0.0:
            arc_start = pts[k + 1] - d * trims[k + 1]
            c = math.copysign(1.0 / turn_radius, turns[k + 1])
            pieces.append(
                (abs(turns[k + 1]) * turn_radius, arc_start[0], arc_start[1], heading[k], c)
            )
    arr = np.asarray(pieces, dtype=np.float64)
    s0 = np.concatenate(([0.0], np.cumsum(arr[:-1, 0])))
    return Path(s0, arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4])


def path_pose(path: Path, s: float) -> tuple[float, float, float, float]:
    """Pose ``(x, y, θ)`` and curvature at arc length ``s`` (clamped to the path)."""
    s = min(max(s, 0.0), path.total_length)
    k = int(np.searchsorted(path.s0, s, side="right")) - 1
    u = s - float(path.s0[k])
    th0, c = float(path.theta0[k]), float(path.curvature[k])
    x0, y0 = float(path.x0[k]), float(path.y0[k])
    if c == 0.0:
        return x0 + u * math.cos(th0), y0 + u * math.sin(th0), th0, 0.0
    th = th0 + c * u
    x = x0 + (math.sin(th) - math.sin(th0)) / c
    y = y0 - (math.cos(th) - math.cos(th0)) / c
    return x, y, math.atan2(math.sin(th), math.cos(th)), c
