"""Reference motions of a target: static, straight line, circle.

These are the set-points the leader (or a single vehicle) tracks.  A target is
described by a :class:`TargetTrack` of ``(..., N)`` arrays so that one call
evaluates every vehicle of every batch member, whatever their kinds.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from formnav._typing import FloatArray, IntArray
from formnav.config import CircleTarget, LineTarget, StaticTarget
from formnav.geometry import wrap_to_pi

STATIC, LINE, CIRCLE = 0, 1, 2
KIND_CODES = {"static": STATIC, "line": LINE, "circle": CIRCLE}


class TargetTrack(NamedTuple):
    """Parameters of target motions, each a ``(..., N)`` array.

    ``kind`` holds ``STATIC``, ``LINE`` or ``CIRCLE``.  ``x0, y0, theta0`` is the
    pose at t = 0 for static and line targets; circles use ``cx, cy, radius,
    phase`` and ``turn`` (+1 counter-clockwise, −1 clockwise).
    """

    kind: IntArray
    x0: FloatArray
    y0: FloatArray
    theta0: FloatArray
    speed: FloatArray
    cx: FloatArray
    cy: FloatArray
    radius: FloatArray
    phase: FloatArray
    turn: FloatArray


class TargetState(NamedTuple):
    """Target pose, speed ``vT ≥ 0`` and signed curvature ``cT`` at one instant."""

    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v: FloatArray
    c: FloatArray


def track_from_configs(
    targets: Sequence[Sequence[StaticTarget | LineTarget | CircleTarget]],
) -> TargetTrack:
    """Stack target configurations, indexed ``[b][i]``, into a ``(B, N)`` track."""
    rows = []
    for member in targets:
        row: list[tuple[float, ...]] = []
        for tgt in member:
            values: tuple[float, ...]
            if isinstance(tgt, CircleTarget):
                turn = 1.0 if tgt.direction == "left" else -1.0
                values = (CIRCLE, 0, 0, 0, tgt.speed, *tgt.center, tgt.radius, tgt.phase, turn)
            elif isinstance(tgt, LineTarget):
                values = (LINE, tgt.x, tgt.y, tgt.theta, tgt.speed, 0, 0, 1.0, 0, 1.0)
            else:
                values = (STATIC, tgt.x, tgt.y, tgt.theta, 0.0, 0, 0, 1.0, 0, 1.0)
            row.append(values)
        rows.append(row)
    arr = np.asarray(rows, dtype=np.float64)  # (B, N, 10)
    fields = [arr[..., j] for j in range(arr.shape[-1])]
    return TargetTrack(fields[0].astype(np.int64), *fields[1:])


def target_state(track: TargetTrack, t: float) -> TargetState:
    r"""Pose, speed and curvature of each target at time ``t``.

    Line: :math:`p(t) = p_0 + v t (\cos\theta_0, \sin\theta_0)`, :math:`c_T = 0`.
    Circle: polar angle :math:`\varphi = \varphi_0 + s\,v t/R`, heading
    :math:`\varphi + s\pi/2`, :math:`c_T = s/R` with turn sign ``s``.

    Examples
    --------
    >>> tr = track_from_configs([[LineTarget(x=0, y=0, theta=0, speed=2)]])
    >>> float(target_state(tr, 1.5).x[0, 0])
    3.0
    """
    is_line = track.kind == LINE
    is_circle = track.kind == CIRCLE
    travelled = track.speed * t
    x_line = track.x0 + is_line * travelled * np.cos(track.theta0)
    y_line = track.y0 + is_line * travelled * np.sin(track.theta0)
    phi = track.phase + track.turn * travelled / track.radius
    x = np.where(is_circle, track.cx + track.radius * np.cos(phi), x_line)
    y = np.where(is_circle, track.cy + track.radius * np.sin(phi), y_line)
    theta = np.where(is_circle, wrap_to_pi(phi + track.turn * (np.pi / 2)), track.theta0)
    v = np.where(track.kind == STATIC, 0.0, track.speed)
    c = np.where(is_circle, track.turn / track.radius, 0.0)
    return TargetState(x, y, theta, v, c)
