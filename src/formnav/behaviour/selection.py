"""Behaviour stage: the leader's action selection and the limit-cycle set-point.

Composes the kernels of :mod:`formnav.behaviour.rules` (detection, hindering,
direction, deactivation) and :mod:`formnav.model.limitcycle` (Eqs. (6)-(11)) for a
batch, and raises the obstacle-driven formation switches of SPEC §6.6:
``F → Fn`` when the leader activates avoidance, ``Fn → F`` once it has
deactivated it *and* the last follower has passed the obstacle
(``min_i x'_i > max(a_lc, b_lc)`` in the obstacle→goal frame).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.behaviour.rules import (
    avoidance_direction,
    ellipse_signed_distance,
    enlarge,
    obstacle_frame,
    select_obstacle,
    should_deactivate,
)
from formnav.model.limitcycle import (
    ellipse_coefficients,
    field_curvature,
    field_heading,
    field_scales,
    limit_cycle_field,
)


@dataclass(frozen=True, slots=True)
class AvoidState:
    """Avoidance state of each batch member's leader, ``(B,)``-shaped arrays.

    Attributes
    ----------
    active : (B,) bool array
        CI_O selected.
    m : (B,) float array
        Direction, frozen at activation (+1 clockwise).
    cycle : (B, 5) float array
        Enlarged ellipse followed ``[cx, cy, a_lc, b_lc, Ω]`` (NaN when never active).
    obstacle : (B, 5) float array
        The avoided obstacle's ellipse.
    alpha : (B,) float array
        Obstacle→goal direction frozen at activation [rad].
    return_pending : (B,) bool array
        Waiting for the last follower to pass before switching back (SPEC §6.6).
    obstacle_id : (B,) int array
        Identity of the avoided (or last avoided) obstacle: its index (oracle) or its
        track id (lidar); −1 before any avoidance.
    free_width : (B,) float array
        Last measured free width ahead of the leader (corridor trigger) [m].
    corridor : (B,) bool array
        The formation is in its corridor shape.
    corridor_exit : (B, 3) float array
        Leader pose where the width ahead fitted the wide shape again (NaN if none yet).
    """

    active: BoolArray
    m: FloatArray
    cycle: FloatArray
    obstacle: FloatArray
    alpha: FloatArray
    return_pending: BoolArray
    obstacle_id: IntArray
    free_width: FloatArray
    corridor: BoolArray
    corridor_exit: FloatArray

    @staticmethod
    def initial(b_size: int) -> AvoidState:
        """Nobody avoiding."""
        return AvoidState(
            active=np.zeros(b_size, dtype=bool),
            m=np.ones(b_size),
            cycle=np.full((b_size, 5), np.nan),
            obstacle=np.full((b_size, 5), np.nan),
            alpha=np.zeros(b_size),
            return_pending=np.zeros(b_size, dtype=bool),
            obstacle_id=np.full(b_size, -1, dtype=np.int64),
            free_width=np.full(b_size, np.inf),
            corridor=np.zeros(b_size, dtype=bool),
            corridor_exit=np.full((b_size, 3), np.nan),
        )


@dataclass(frozen=True, slots=True)
class AvoidParams:
    """Constant avoidance inputs of a batch.

    ``during``/``after`` are shape indices per member (−1: no switch);
    ``formation_margin`` is NaN where R_f follows the shape in force.
    """

    enabled: bool
    margin: float
    formation_margin: float
    literal: bool
    mu0: float
    speed_factor: float
    curvature_feedforward: bool
    detect_range: float
    during: IntArray
    after: IntArray
    corridor: bool
    corridor_lookahead: float
    corridor_probe: float
    corridor_margin: float
    corridor_during: IntArray
    corridor_after: IntArray
    vehicle_width: float


def select(
    avoid: AvoidState,
    x: FloatArray,
    y: FloatArray,
    goal_x: FloatArray,
    goal_y: FloatArray,
    obstacles: list[FloatArray],
    obstacle_ids: list[IntArray],
    l_nominal: FloatArray,
    shape: IntArray,
    params: AvoidParams,
) -> tuple[AvoidState, IntArray]:
    """Update every leader's behaviour; return the new state and formation switch requests.

    Parameters
    ----------
    avoid : AvoidState
    x, y : (B, N) float arrays
        Poses at ``t`` (leader in column 0).
    goal_x, goal_y : (B,) float arrays
        Leader goal (its target position at ``t``).
    obstacles : list of (K_b, 5) float arrays
        Perceived obstacle ellipses of each batch member.
    obstacle_ids : list of (K_b,) int arrays
        Their identities (stable across steps).
    l_nominal : (B, N) float array
        Lateral coordinates of the shape in force (for R_f).
    shape : (B,) int array
        Shape in force.
    params : AvoidParams

    Returns
    -------
    tuple
        ``(AvoidState, requests)`` where ``requests[b]`` is the shape to switch to, or −1.
    """
    b_size = x.shape[0]
    active, m = avoid.active.copy(), avoid.m.copy()
    cycle, obstacle = avoid.cycle.copy(), avoid.obstacle.copy()
    alpha, pending = avoid.alpha.copy(), avoid.return_pending.copy()
    ident = avoid.obstacle_id.copy()
    requests = np.full(b_size, -1, dtype=np.int64)
    if not params.enabled:
        return avoid, requests
    for b in range(b_size):
        xl, yl, gx, gy = float(x[b, 0]), float(y[b, 0]), float(goal_x[b]), float(goal_y[b])
        obs, ids = obstacles[b], obstacle_ids[b]
        if active[b]:
            # A perceived obstacle grows as more of it is seen (lidar): follow its latest
            # ellipse, with the enlargement and direction frozen at activation.
            same = np.flatnonzero(ids == ident[b])
            if same.size:
                growth = cycle[b, 2] - obstacle[b, 2]
                obstacle[b] = obs[same[0]]
                cycle[b] = enlarge(obs[same[0]], growth)
            if should_deactivate(xl, yl, gx, gy, cycle[b], float(alpha[b])):
                active[b] = False
                pending[b] = params.after[b] >= 0
        else:
            r_f = params.formation_margin
            if np.isnan(r_f):
                r_f = float(np.abs(l_nominal[b]).max()) if l_nominal.shape[1] > 1 else 0.0
            enlargement = params.margin + r_f
            dist = _boundary_distance(xl, yl, obs, params.detect_range)
            k = select_obstacle(xl, yl, gx, gy, obs, dist, params.detect_range, enlargement)
            if k >= 0:
                again = ids[k] == ident[b]
                active[b] = True
                obstacle[b] = obs[k]
                cycle[b] = enlarge(obs[k], enlargement)
                if not again:
                    # direction and frame are chosen once per obstacle: re-activating on
                    # the same obstacle (its ellipse grew) keeps going round the same way
                    alpha[b] = np.arctan2(gy - obs[k, 1], gx - obs[k, 0])
                    _, yp = obstacle_frame(xl, yl, obs[k, 0], obs[k, 1], alpha[b])
                    m[b] = float(avoidance_direction(yp))
                ident[b] = ids[k]
                pending[b] = False
                if params.during[b] >= 0 and shape[b] != params.during[b]:
                    requests[b] = params.during[b]
        if pending[b] and not active[b]:
            xp, _ = obstacle_frame(x[b, 1:], y[b, 1:], cycle[b, 0], cycle[b, 1], alpha[b])
            if xp.size == 0 or float(xp.min()) > max(cycle[b, 2], cycle[b, 3]):
                pending[b] = False
                if shape[b] != params.after[b]:
                    requests[b] = params.after[b]
    new = replace(
        avoid,
        active=active,
        m=m,
        cycle=cycle,
        obstacle=obstacle,
        alpha=alpha,
        return_pending=pending,
        obstacle_id=ident,
    )
    return new, requests


def corridor_update(
    avoid: AvoidState,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    width: FloatArray,
    shape_l: FloatArray,
    shape: IntArray,
    params: AvoidParams,
) -> tuple[AvoidState, IntArray]:
    """The corridor trigger (see :class:`formnav.config.CorridorConfig`) for every member.

    Parameters
    ----------
    avoid : AvoidState
    x, y, theta : (B, N) float arrays
    width : (B,) float array
        Free width ahead of each leader [m].
    shape_l : (B, S, N) float array
        Lateral node coordinates of every shape (for the width each shape needs).
    shape : (B,) int array
        Shape in force.
    params : AvoidParams

    Returns
    -------
    tuple
        ``(AvoidState, requests)``: requests[b] is a shape index or −1.
    """
    b_size = x.shape[0]
    requests = np.full(b_size, -1, dtype=np.int64)
    if not params.corridor:
        return replace(avoid, free_width=width), requests
    inside, exit_pose = avoid.corridor.copy(), avoid.corridor_exit.copy()
    for b in range(b_size):
        during, after = int(params.corridor_during[b]), int(params.corridor_after[b])
        if during < 0:
            continue
        spans = shape_l[b].max(axis=-1) - shape_l[b].min(axis=-1)
        need = spans + params.vehicle_width + 2.0 * params.corridor_margin  # (S,)
        if not inside[b]:
            if width[b] < need[shape[b]]:
                inside[b] = True
                exit_pose[b] = np.nan
                if shape[b] != during:
                    requests[b] = during
        else:
            if np.isnan(exit_pose[b, 0]):
                if width[b] >= need[after]:
                    exit_pose[b] = (x[b, 0], y[b, 0], theta[b, 0])
            elif width[b] < need[after]:
                exit_pose[b] = np.nan  # narrow again before the fleet got out
            else:
                ex, ey, eth = exit_pose[b]
                along = (x[b, 1:] - ex) * np.cos(eth) + (y[b, 1:] - ey) * np.sin(eth)
                if along.size == 0 or float(along.min()) > 0.0:
                    inside[b] = False
                    exit_pose[b] = np.nan
                    if shape[b] != after:
                        requests[b] = after
    return replace(avoid, free_width=width, corridor=inside, corridor_exit=exit_pose), requests


def _boundary_distance(x: float, y: float, obs: FloatArray, detect_range: float) -> FloatArray:
    """Distance to each obstacle boundary (0 inside); ``inf`` when surely beyond range.

    ``|p − c| − a_max`` bounds the distance from below, so the exact (Newton)
    distance is only computed for obstacles that may be within ``detect_range``.
    """
    out = np.full(obs.shape[0], np.inf)
    if obs.shape[0] == 0:
        return out
    lower = np.hypot(x - obs[:, 0], y - obs[:, 1]) - np.maximum(obs[:, 2], obs[:, 3])
    near = lower <= detect_range
    if near.any():
        out[near] = np.maximum(ellipse_signed_distance(x, y, obs[near]), 0.0)
    return out


def cycle_setpoint(
    x: FloatArray,
    y: FloatArray,
    v_max: FloatArray,
    avoid: AvoidState,
    params: AvoidParams,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Orientation-only target of the limit cycle (SPEC §6.4) for leaders ``(B, 1)``.

    Returns ``(θd, vT, cT)``: Eq. (11) heading, ``speed_factor·v_max`` and the
    field's curvature (0 if ``curvature_feedforward`` is off).  Meaningful where
    ``avoid.active``; finite everywhere.
    """
    cyc = np.where(np.isnan(avoid.cycle), np.array([0.0, 0.0, 1.0, 1.0, 0.0]), avoid.cycle)
    cx, cy, a, b, om = (cyc[:, j : j + 1] for j in range(5))
    coef = ellipse_coefficients(a, b, om)
    k_tan, mu = field_scales(a, b, params.mu0, params.literal)
    xs, ys = x - cx, y - cy
    m = avoid.m[:, None]
    fx, fy = limit_cycle_field(xs, ys, coef, m, k_tan, mu)
    theta_d = field_heading(fx, fy)
    c_t = field_curvature(xs, ys, coef, m, k_tan, mu) if params.curvature_feedforward else 0 * xs
    return theta_d, np.asarray(params.speed_factor * v_max), np.asarray(c_t)
