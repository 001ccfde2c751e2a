"""Reference motions of a target: static, straight line, circle, sine, path.

These are the set-points the leader (or a single vehicle) tracks.  A target is
described by a :class:`TargetTrack` of ``(..., N)`` arrays so that one call
evaluates every vehicle of every batch member, whatever their kinds.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from formnav._kern import kernel, where
from formnav._typing import FloatArray, IntArray
from formnav.model.geometry import wrap_to_pi
from formnav.model.paths import Path, path_pose

STATIC, LINE, CIRCLE, SINE, PATH = 0, 1, 2, 3, 4
KIND_CODES = {"static": STATIC, "line": LINE, "circle": CIRCLE, "sine": SINE, "path": PATH}


class TargetTrack(NamedTuple):
    """Parameters of target motions, each a ``(..., N)`` array.

    ``kind`` holds ``STATIC``, ``LINE``, ``CIRCLE``, ``SINE`` or ``PATH`` (whose
    geometry is a :class:`~formnav.model.paths.Path`, built by
    :func:`formnav.sim.state.paths_from_configs`).  ``x0, y0,
    theta0`` is the pose at t = 0 for static, line and sine targets; circles use
    ``cx, cy, radius, phase`` and ``turn`` (+1 counter-clockwise, −1 clockwise);
    sine targets use ``radius`` as the amplitude and ``phase`` as the wavelength.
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


def target_state(
    track: TargetTrack,
    t: float | FloatArray,
    paths: tuple[tuple[Path | None, ...], ...] | None = None,
) -> TargetState:
    r"""Pose, speed and curvature of each target at time ``t`` (a scalar, or per target).

    Line: :math:`p(t) = p_0 + v t (\cos\theta_0, \sin\theta_0)`, :math:`c_T = 0`.
    Sine: axis coordinate :math:`s = v t`, lateral :math:`w = A\sin(2\pi s/\lambda)`,
    heading :math:`\theta_0 + \arctan w'`, speed :math:`v\sqrt{1 + w'^2}`,
    curvature :math:`w''/(1 + w'^2)^{3/2}`.  Path: the pose at arc length
    :math:`v t` along the rounded route (``paths``), static at its end.
    Circle: polar angle :math:`\varphi = \varphi_0 + s\,v t/R`, heading
    :math:`\varphi + s\pi/2`, :math:`c_T = s/R` with turn sign ``s``.

    Examples
    --------
    >>> one = lambda v: np.full((1, 1), float(v))
    >>> tr = TargetTrack(np.full((1, 1), LINE), *(one(v) for v in (0, 0, 0, 2, 0, 0, 1, 0, 1)))
    >>> float(target_state(tr, 1.5).x[0, 0])
    3.0
    """
    x, y, theta, v, c = motion_state(track, t)  # type: ignore[arg-type]  # broadcasts
    if paths is not None and np.any(track.kind == PATH):
        x, y, theta, v, c = (np.array(a, dtype=np.float64) for a in (x, y, theta, v, c))
        for b, i in zip(*np.nonzero(track.kind == PATH), strict=True):
            path = paths[b][i]
            assert path is not None
            t_bi = float(np.broadcast_to(np.asarray(t, dtype=np.float64), track.kind.shape)[b, i])
            s_now = float(track.speed[b, i]) * t_bi
            x[b, i], y[b, i], theta[b, i], c[b, i] = path_pose(path, s_now)
            moving = s_now < path.total_length
            v[b, i] = track.speed[b, i] if moving else 0.0
            c[b, i] = c[b, i] if moving else 0.0
    return TargetState(x, y, theta, v, c)


@kernel
def motion_state(track: TargetTrack, t: float) -> TargetState:
    """:func:`target_state` of the analytic kinds (static, line, circle, sine; not path)."""
    is_line = track.kind == LINE
    is_circle = track.kind == CIRCLE
    is_sine = track.kind == SINE
    travelled = track.speed * t
    # straight line (and the axis of a sine target)
    cos0, sin0 = np.cos(track.theta0), np.sin(track.theta0)
    along = np.logical_or(is_line, is_sine) * travelled
    # sine: lateral offset w = A sin(k s), slope w' and second derivative w''
    k_wave = 2.0 * np.pi / where(is_sine, track.phase, 1.0)
    amp = is_sine * track.radius
    w = amp * np.sin(k_wave * along)
    w1 = amp * k_wave * np.cos(k_wave * along)
    w2 = -amp * k_wave**2 * np.sin(k_wave * along)
    x_line = track.x0 + along * cos0 - w * sin0
    y_line = track.y0 + along * sin0 + w * cos0
    phi = track.phase + track.turn * travelled / track.radius
    x = where(is_circle, track.cx + track.radius * np.cos(phi), x_line)
    y = where(is_circle, track.cy + track.radius * np.sin(phi), y_line)
    theta_line = wrap_to_pi(track.theta0 + np.arctan(w1))
    theta = where(is_circle, wrap_to_pi(phi + track.turn * (np.pi / 2)), theta_line)
    stretch = np.sqrt(1.0 + w1 * w1)
    v = where(track.kind == STATIC, 0.0, track.speed * stretch)
    c = where(is_circle, track.turn / track.radius, w2 / stretch**3)
    return TargetState(x, y, theta, v, c)
