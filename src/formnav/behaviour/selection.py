"""Behaviour stage: the leader's action selection and the limit-cycle set-point.

Composes the kernels of :mod:`formnav.behaviour.rules` (detection, hindering,
direction, deactivation) and :mod:`formnav.model.limitcycle` (Eqs. (6)-(11)) for a
batch, and raises the obstacle-driven formation switches of SPEC §6.6:
``F → Fn`` when the leader activates avoidance, ``Fn → F`` once it has
deactivated it *and* the last follower has passed the obstacle
(``min_i x'_i > max(a_lc, b_lc)`` in the obstacle→goal frame).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from formnav._jit import jit
from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.behaviour.ellipse import (
    ellipse_signed_distance,
    growth_room,
    row5,
    select_obstacle,
    way_blocked,
)
from formnav.behaviour.rules import avoidance_direction, obstacle_frame
from formnav.model.geometry import norm
from formnav.model.limitcycle import cycle_target, drivable_growth


class AvoidState(NamedTuple):
    """Avoidance state of each batch member's leader, ``(B,)``-shaped arrays.

    A named record of arrays: both engines pass it as it
    is; the per-member stages below update member ``b`` in place.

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
    f_active, f_m, f_cycle, f_alpha, f_id : (B, N) arrays (``f_cycle`` ``(B, N, 5)``)
        The same for each follower's own avoidance (``safety.follower_avoidance``,
        :func:`follower_member`; column 0, the leader's, unused).
    turning : (B, N) bool array
        Each vehicle turning towards a target out of its reach
        (:func:`formnav.model.control.forward_steering`, ``safety.reverse: turn``).
    backing : (B, N) bool array
        Each follower backing off out of a wait (``safety.deadlock: back_off``,
        :func:`formnav.model.penalty.fleet_back_offs_into`).
    link_ring, link_last : (B, D + 1, 7) and (B, 7) float arrays
        The leader's states sent in the last ``D + 1`` steps and the newest one the
        followers received, as ``(t, x, y, θ, v, c, ċ)`` (``faults.leader_link``;
        ``t = −inf``: none yet).
    loc_noise : (B, N, 3) float array
        Each vehicle's normalised pose-estimate error (``faults.localization``; NaN
        before the first step).
    cmd : (B, N, 2) float array
        Each vehicle's last speed and steering *commands* under actuator lags
        (``faults.actuator``; NaN: none yet, the applied values stand for them).
    activation_point : (B, 2) float array
        Where the leader was when it took up the avoided obstacle (NaN before any
        avoidance): the side is judged from there as the ellipse grows
        (``safety.stable_side``).
    f_activation : (B, N, 2) float array
        The same for each follower's own avoidance.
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
    f_active: BoolArray
    f_m: FloatArray
    f_cycle: FloatArray
    f_alpha: FloatArray
    f_id: IntArray
    turning: BoolArray
    backing: BoolArray
    link_ring: FloatArray
    link_last: FloatArray
    loc_noise: FloatArray
    cmd: FloatArray
    activation_point: FloatArray
    f_activation: FloatArray

    @staticmethod
    def initial(b_size: int, n: int, link_slots: int = 1) -> AvoidState:
        """Nobody avoiding (``n`` vehicles per member, ``link_slots`` states in the link)."""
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
            f_active=np.zeros((b_size, n), dtype=bool),
            f_m=np.ones((b_size, n)),
            f_cycle=np.full((b_size, n, 5), np.nan),
            f_alpha=np.zeros((b_size, n)),
            f_id=np.full((b_size, n), -1, dtype=np.int64),
            turning=np.zeros((b_size, n), dtype=bool),
            backing=np.zeros((b_size, n), dtype=bool),
            link_ring=np.full((b_size, link_slots, 7), -np.inf),
            link_last=np.full((b_size, 7), -np.inf),
            loc_noise=np.full((b_size, n, 3), np.nan),
            cmd=np.full((b_size, n, 2), np.nan),
            activation_point=np.full((b_size, 2), np.nan),
            f_activation=np.full((b_size, n, 2), np.nan),
        )

    def copy(self) -> AvoidState:
        """A copy of every array (the loop updates its packed records in place)."""
        return self._replace(**{k: v.copy() for k, v in self._asdict().items()})


class AvoidParams(NamedTuple):
    """Constant avoidance inputs of a batch (``avoidance.*`` of the scenario).

    ``during``/``after`` are shape indices per member (−1: no switch);
    ``formation_margin`` is NaN where R_f follows the shape in force;
    ``corridor_need`` ``(B, S)`` is the free width each shape needs (its lateral
    span + the vehicle width + twice ``avoidance.corridor.margin``).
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
    corridor_need: FloatArray
    corridor_during: IntArray
    corridor_after: IntArray


@jit(inline=True)
def find_obstacle(obs_ids: IntArray, n_obs: int, obstacle_id: int) -> int:
    """Row of the obstacle ``obstacle_id`` among the ``n_obs`` in view (``-1``: not in view)."""
    for q in range(n_obs):
        if obs_ids[q] == obstacle_id:
            return q
    return -1


@jit(inline=True)
def enlarge_into(cycle: FloatArray, ellipse: FloatArray, enlargement: float) -> None:
    """``cycle[:] = ellipse`` with both semi-axes enlarged by ``enlargement`` [m]."""
    for j in range(5):
        cycle[j] = ellipse[j]
    cycle[2] += enlargement
    cycle[3] += enlargement


#: ``safety.stable_side``: the side may change only while the leader is farther than this
#: many times the cycle's semi-major axis from its centre (it has not yet committed).
SIDE_COMMIT = 1.5


@jit(inline=True)
def settle_side(
    x: float,
    y: float,
    gx: float,
    gy: float,
    cycle: FloatArray,
    m: float,
    alpha: float,
    x0: float,
    y0: float,
    side_band: float,
) -> tuple[float, float]:
    """``safety.stable_side``: the side ``(m, alpha)`` judged again on the latest ellipse.

    A perceived (LIDAR) ellipse starts as a fit of the near face, its centre off the
    obstacle's, and grows as more of it is seen.  Until the vehicle at ``(x, y)`` comes
    within :data:`SIDE_COMMIT` times the semi-major axis of ``cycle`` (``(5,)``, the
    latest enlarged ellipse) of its centre, the side is judged again from where the
    vehicle took up the obstacle, ``(x0, y0)``, in the frame of that ellipse (towards the
    goal ``(gx, gy)``); it changes only when that point is more than ``side_band`` [m] on
    the other side (hysteresis), so a centre that wavers near the line does not flip it.
    The frame ``alpha`` follows the side.  With an ellipse that does not change (oracle
    perception), nothing changes.  Returns ``(m, alpha)``, changed or not.
    """
    cx, cy = cycle[0], cycle[1]
    if norm(x - cx, y - cy) <= SIDE_COMMIT * max(cycle[2], cycle[3]):
        return m, alpha
    a_new = np.arctan2(gy - cy, gx - cx)
    _, yp = obstacle_frame(x0, y0, cx, cy, a_new)
    side = float(avoidance_direction(yp))
    if abs(yp) > side_band and side != m:
        return side, float(a_new)
    return m, alpha


@jit(inline=True)
def select_member(
    b: int,
    gx: float,
    gy: float,
    x: FloatArray,
    y: FloatArray,
    obs: FloatArray,
    obs_ids: IntArray,
    n_obs: int,
    l_cur: FloatArray,
    shape: int,
    active: BoolArray,
    m: FloatArray,
    cycle: FloatArray,
    obstacle: FloatArray,
    alpha: FloatArray,
    return_pending: BoolArray,
    obstacle_id: IntArray,
    during: IntArray,
    after: IntArray,
    margin: float,
    formation_margin: float,
    detect_range: float,
    near: FloatArray,
    dist: FloatArray,
    r_turn: float,
    activation_point: FloatArray,
    side_band: float,
) -> int:
    """The leader's action selection for member ``b`` (SPEC §6.3, §6.6); its switch request or −1.

    ``x, y`` ``(B, N)`` poses at ``t`` (leader in column 0), ``(gx, gy)`` the leader's
    goal at ``t``; ``obs[:n_obs]`` the perceived ellipses with their stable ids
    ``obs_ids``; ``l_cur`` ``(B, N)`` the lateral coordinates in force (for R_f);
    ``near``/``dist`` ``(≥ n_obs,)`` work arrays.  The fields of :class:`AvoidState`
    (``active`` … ``obstacle_id``, updated at ``b``) and of :class:`AvoidParams`
    (``during``, ``after``, ``margin``, ``formation_margin``, ``detect_range``) come by
    name: in the compiled loop, a call passing the records themselves costs more than
    the selection (measured: 1.40M against 1.65M steps/s on the matched 3-car world).
    ``r_turn > 0`` (``safety.drivable_cycles``): the cycle grows further until its
    tightest bend is that turning radius (:func:`~formnav.model.limitcycle.drivable_growth`),
    no further than the other obstacles leave room
    (:func:`~formnav.behaviour.ellipse.growth_room`), and obstacles are looked for that
    much earlier.
    """
    request = -1
    xl, yl = x[b, 0], y[b, 0]
    during_b, after_b = during[b], after[b]
    if active[b]:
        # A perceived obstacle grows as more of it is seen (lidar): follow its latest
        # ellipse, with the enlargement and direction frozen at activation.
        same = find_obstacle(obs_ids, n_obs, obstacle_id[b])
        if same >= 0:
            growth = cycle[b, 2] - obstacle[b, 2]
            enlarge_into(obstacle[b], obs[same], 0.0)
            enlarge_into(cycle[b], obs[same], growth)
            if side_band >= 0.0:
                m[b], alpha[b] = settle_side(
                    xl, yl, gx, gy, cycle[b], m[b], alpha[b], activation_point[b, 0],
                    activation_point[b, 1], side_band,
                )  # fmt: skip
        # deactivation: x' > 0 (past the obstacle) and [leader, goal] clear of the cycle
        xp, _ = obstacle_frame(xl, yl, cycle[b, 0], cycle[b, 1], alpha[b])
        if xp > 0.0 and not way_blocked(xl, yl, gx, gy, row5(cycle, b), 0.0):
            active[b] = False
            return_pending[b] = after_b >= 0
    else:
        r_f = formation_margin
        if np.isnan(r_f):
            r_f = 0.0
            if l_cur.shape[1] > 1:
                for i in range(l_cur.shape[1]):
                    r_f = max(r_f, abs(l_cur[b, i]))
        enlargement = margin + r_f
        reach = float(detect_range)
        if r_turn > 0.0:  # look early enough for the largest drivable cycle in view
            for q in range(n_obs):
                g = drivable_growth(obs[q, 2] + enlargement, obs[q, 3] + enlargement, r_turn)
                reach = max(reach, detect_range + float(g))
        k = select_obstacle(xl, yl, gx, gy, obs, n_obs, reach, enlargement, near, dist)
        if k >= 0 and r_turn > 0.0:  # as far as the other obstacles leave room
            a_k, b_k = obs[k, 2] + enlargement, obs[k, 3] + enlargement
            grow = float(drivable_growth(a_k, b_k, r_turn))
            room = float(growth_room(obs, n_obs, k, obs[k, 0], obs[k, 1], a_k, b_k, margin))
            enlargement += min(grow, room)
        if k >= 0:
            again = obs_ids[k] == obstacle_id[b]
            active[b] = True
            enlarge_into(obstacle[b], obs[k], 0.0)
            enlarge_into(cycle[b], obs[k], enlargement)
            if not again:
                # direction and frame are chosen once per obstacle: re-activating on the
                # same obstacle (its ellipse grew) keeps going round the same way
                alpha[b] = np.arctan2(gy - obs[k, 1], gx - obs[k, 0])
                _, yp = obstacle_frame(xl, yl, obs[k, 0], obs[k, 1], alpha[b])
                m[b] = avoidance_direction(yp)
                activation_point[b, 0] = xl
                activation_point[b, 1] = yl
            obstacle_id[b] = obs_ids[k]
            return_pending[b] = False
            if during_b >= 0 and shape != during_b:
                request = during_b
    if return_pending[b] and not active[b]:
        # back to the wide shape once the last follower has passed the obstacle
        n = x.shape[1]
        x_min = np.inf
        for i in range(1, n):
            xp, _ = obstacle_frame(x[b, i], y[b, i], cycle[b, 0], cycle[b, 1], alpha[b])
            x_min = min(x_min, float(xp))
        if n == 1 or x_min > max(cycle[b, 2], cycle[b, 3]):
            return_pending[b] = False
            if shape != after_b:
                request = after_b
    return request


@jit(inline=True)
def corridor_member(
    b: int,
    width: float,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    shape: int,
    avoid: AvoidState,
    params: AvoidParams,
) -> int:
    """The corridor trigger (:class:`formnav.config.CorridorConfig`) for member ``b``.

    ``width`` is the free width ahead of the leader [m]; returns the shape to switch
    to, or −1.  Enters the corridor shape when the width is below what the shape in
    force needs; leaves it once the width fits the wide shape again *and* every
    follower has passed the leader's pose where it first did.
    """
    avoid.free_width[b] = width
    during, after = params.corridor_during[b], params.corridor_after[b]
    request = -1
    if not params.corridor or during < 0:
        return request
    need = params.corridor_need
    exit_pose = avoid.corridor_exit
    if not avoid.corridor[b]:
        if width < need[b, shape]:
            avoid.corridor[b] = True
            exit_pose[b, 0] = exit_pose[b, 1] = exit_pose[b, 2] = np.nan
            if shape != during:
                request = during
    elif np.isnan(exit_pose[b, 0]):
        if width >= need[b, after]:
            exit_pose[b, 0], exit_pose[b, 1], exit_pose[b, 2] = x[b, 0], y[b, 0], theta[b, 0]
    elif width < need[b, after]:
        exit_pose[b, 0] = exit_pose[b, 1] = exit_pose[b, 2] = np.nan  # narrow again
    else:
        ex, ey, eth = exit_pose[b, 0], exit_pose[b, 1], exit_pose[b, 2]
        along = np.inf
        for i in range(1, x.shape[1]):
            along = min(along, float((x[b, i] - ex) * np.cos(eth) + (y[b, i] - ey) * np.sin(eth)))
        if x.shape[1] == 1 or along > 0.0:
            avoid.corridor[b] = False
            exit_pose[b, 0] = exit_pose[b, 1] = exit_pose[b, 2] = np.nan
            if shape != after:
                request = after
    return request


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
    """:func:`select_member` for every batch member; returns the new state and the requests.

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
    requests = np.full(b_size, -1, dtype=np.int64)
    if not params.enabled:
        return avoid, requests
    new = avoid.copy()
    x, y = np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64)
    l_nominal = np.ascontiguousarray(l_nominal, dtype=np.float64)
    for b in range(b_size):
        obs = np.ascontiguousarray(obstacles[b], dtype=np.float64).reshape(-1, 5)
        ids = np.ascontiguousarray(obstacle_ids[b], dtype=np.int64)
        work = np.zeros(obs.shape[0])
        requests[b] = select_member(
            b, float(goal_x[b]), float(goal_y[b]), x, y, obs, ids, obs.shape[0], l_nominal,
            int(shape[b]), new.active, new.m, new.cycle, new.obstacle, new.alpha,
            new.return_pending, new.obstacle_id, params.during, params.after, params.margin,
            params.formation_margin, params.detect_range, work, work.copy(), 0.0,
            new.activation_point, -1.0,
        )  # fmt: skip
    return new, requests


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
    theta_d, c_t = cycle_target(
        x, y, cx, cy, a, b, om, avoid.m[:, None], params.mu0, params.literal,
        params.curvature_feedforward,
    )  # fmt: skip
    return theta_d, np.asarray(params.speed_factor * v_max), np.asarray(c_t)


@jit(inline=True)
def follower_growth(
    b: int,
    i: int,
    avoid: AvoidState,
    obs: FloatArray,
    obs_ids: IntArray,
    n_obs: int,
    r_turn: float,
    margin: float,
) -> float:
    """How far follower ``i``'s own cycle grows to be drivable (``safety.drivable_cycles``).

    The least growth that brings the cycle's tightest bend to the turning radius
    ``r_turn`` (:func:`~formnav.model.limitcycle.drivable_growth`), no further than the
    other obstacles leave room (:func:`~formnav.behaviour.ellipse.growth_room`), and no
    further than the point where the follower took the obstacle up: growing both
    semi-axes by ``g`` moves no point of the ellipse by more than ``g``, so a follower
    that was outside the enlarged ellipse at activation starts on or outside the grown
    one, never deep inside it, where the field spirals round the obstacle tighter than
    it can turn.
    """
    fc = avoid.f_cycle[b, i]
    grow: float = min(
        float(drivable_growth(fc[2], fc[3], r_turn)),
        growth_room(
            obs, n_obs, find_obstacle(obs_ids, n_obs, avoid.f_id[b, i]),
            fc[0], fc[1], fc[2], fc[3], margin,
        ),
    )  # fmt: skip
    outside = ellipse_signed_distance(
        avoid.f_activation[b, i, 0], avoid.f_activation[b, i, 1],
        (fc[0], fc[1], fc[2], fc[3], fc[4]), True,
    )  # fmt: skip
    return min(grow, max(float(outside), 0.0))


@jit(inline=True)
def follower_member(
    b: int,
    i: int,
    xi: float,
    yi: float,
    gx: float,
    gy: float,
    hx: float,
    hy: float,
    obs: FloatArray,
    obs_ids: IntArray,
    n_obs: int,
    avoid: AvoidState,
    margin: float,
    grow: float,
    detect_range: float,
    near: FloatArray,
    dist: FloatArray,
    side_band: float,
) -> bool:
    """Follower ``i``'s own avoidance (``safety.follower_avoidance``); whether it is active.

    The leader's mechanism (SPEC §6.3) run for one follower, on its way to the point
    ``(gx, gy)`` (its node, looked ahead along the node's heading) and on its own
    motion, the segment to ``(hx, hy)`` (the loop passes a point ahead along its
    heading, out to its braking distance and the look-ahead): it switches to the limit
    cycle of the nearest obstacle within ``detect_range`` whose ellipse, enlarged by
    the vehicle margin ``margin`` (and ``grow``, the drivable-cycle growth), hinders
    either, with the direction and the obstacle→node frame frozen at activation; it
    hands back once past the obstacle (``x' > 0``) with both clear of the cycle.  The
    motion matters for a follower far from its node: the straight way to the node can
    miss an obstacle that its turning path meets.  A perceived obstacle that grows is
    followed as for the leader: the cycle is its latest ellipse enlarged by
    ``margin + grow``, and with
    ``side_band >= 0`` (``safety.stable_side``) its side is judged again as for the
    leader (:func:`settle_side`).  The state is ``avoid``'s ``f_*`` fields at ``[b, i]``.
    """
    cyc = avoid.f_cycle[b, i]
    if avoid.f_active[b, i]:
        same = find_obstacle(obs_ids, n_obs, avoid.f_id[b, i])
        if same >= 0:
            enlarge_into(cyc, obs[same], margin + grow)
            if side_band >= 0.0:
                avoid.f_m[b, i], avoid.f_alpha[b, i] = settle_side(
                    xi, yi, gx, gy, cyc, avoid.f_m[b, i], avoid.f_alpha[b, i],
                    avoid.f_activation[b, i, 0], avoid.f_activation[b, i, 1], side_band,
                )  # fmt: skip
        xp, _ = obstacle_frame(xi, yi, cyc[0], cyc[1], avoid.f_alpha[b, i])
        ell = (cyc[0], cyc[1], cyc[2], cyc[3], cyc[4])
        blocked_now = way_blocked(xi, yi, gx, gy, ell, 0.0) or way_blocked(xi, yi, hx, hy, ell, 0.0)
        if xp > 0.0 and not blocked_now:
            avoid.f_active[b, i] = False
        return bool(avoid.f_active[b, i])
    k = select_obstacle(xi, yi, gx, gy, obs, n_obs, detect_range, margin + grow, near, dist)
    if k < 0:
        k = select_obstacle(xi, yi, hx, hy, obs, n_obs, detect_range, margin + grow, near, dist)
    if k < 0:
        return False
    avoid.f_active[b, i] = True
    enlarge_into(cyc, obs[k], margin + grow)
    if obs_ids[k] != avoid.f_id[b, i]:
        avoid.f_alpha[b, i] = np.arctan2(gy - obs[k, 1], gx - obs[k, 0])
        _, yp = obstacle_frame(xi, yi, obs[k, 0], obs[k, 1], avoid.f_alpha[b, i])
        avoid.f_m[b, i] = avoidance_direction(yp)
        # round the way it already turns: clockwise (m = +1) when its heading runs
        # clockwise about the centre; no U-turn beside the obstacle
        turn = (xi - obs[k, 0]) * (hy - yi) - (yi - obs[k, 1]) * (hx - xi)
        if turn != 0.0:
            avoid.f_m[b, i] = 1.0 if turn < 0.0 else -1.0
        avoid.f_activation[b, i, 0] = xi
        avoid.f_activation[b, i, 1] = yi
    avoid.f_id[b, i] = obs_ids[k]
    return True
