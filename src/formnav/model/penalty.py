r"""Inter-vehicle penalty on velocities -- Eqs. (22)-(23) in [P1] (SPEC §7.3).

Each vehicle i scales its speed by ``ψ_i = min_j ψ_i^j`` (or the product, an
option), where ``ψ_i^j`` uses vehicle i's own ``R_int,i`` and the common
``R_ext``.  Distances are between rear-axle reference points.  Only pairs
closer than ``R_ext`` matter (ψ = 1 beyond): up to ``DENSE_MAX_N`` vehicles
every pair is visited, above that the vehicles are sorted by their ``R_ext``
grid cell and only neighbouring cells are searched (``O(N log N)``).

The reduction is written once, in loop form (:func:`fleet_penalty_into`, one
fleet); the time loop calls it per member and :func:`inter_vehicle_penalty`
runs it over a batch of ``(B, N)`` arrays.
"""

from __future__ import annotations

import numpy as np

from formnav._jit import jit
from formnav._kern import asf, kernel, maximum, minimum, where
from formnav._typing import ArrayOrFloat, FloatArray
from formnav.model.geometry import grid_column, grid_sort_into, norm

#: Fleets up to this size use the dense O(N²) distance matrix.
DENSE_MAX_N = 48

COMBINE_MIN, COMBINE_PRODUCT = 0, 1
SCOPE_ALL, SCOPE_FRONT = 0, 1


@kernel
def penalty_factor(d: ArrayOrFloat, r_int: ArrayOrFloat, r_ext: ArrayOrFloat) -> FloatArray:
    r"""Velocity penalty of vehicle i w.r.t. vehicle j -- Eq. (22) in [P1].

    .. math::
        \psi_i^j = \begin{cases} 1 & d_{ij} \ge R_{ext}\\
        (d_{ij} - R_{int,i})/(R_{ext} - R_{int,i}) & R_{int,i} < d_{ij} < R_{ext}\\
        0 & d_{ij} \le R_{int,i}\end{cases}

    using vehicle *i*'s own ``R_int`` (SPEC §7.3 index resolution); continuous
    and piecewise linear.

    Examples
    --------
    >>> [float(penalty_factor(d, 2.0, 2.7)) for d in (1.0, 2.35, 3.0)]
    [0.0, 0.5, 1.0]
    """
    ratio = (asf(d) - r_int) / (r_ext - r_int)
    return asf(minimum(maximum(ratio, 0.0), 1.0))


#: Relative slack of the squared-distance pre-tests: a pair within it of the threshold
#: takes the exact test, so the shortcut never changes a result.
SLACK = 1e-9


@jit(inline=True)
def pair_factors(
    dx: float,
    dy: float,
    th_i: float,
    th_j: float,
    r_i: float,
    r_j: float,
    r_ext: float,
    front: bool,
) -> tuple[float, float, float]:
    """``(ψ_i^j, ψ_j^i, d_ij)`` of one pair (Eq. (22)); ``(1, 1, inf)`` beyond ``R_ext``.

    ``(dx, dy) = p_j − p_i``.  The squared pre-test skips the square root for far pairs.
    """
    if dx * dx + dy * dy > r_ext * r_ext * (1.0 + SLACK):
        return 1.0, 1.0, np.inf
    d = float(norm(dx, dy))
    f_i = float(penalty_factor(d, r_i, r_ext))
    f_j = float(penalty_factor(d, r_j, r_ext))
    if front:
        if not dx * np.cos(th_i) + dy * np.sin(th_i) > 0.0:
            f_i = 1.0
        if not -dx * np.cos(th_j) - dy * np.sin(th_j) > 0.0:
            f_j = 1.0
    return f_i, f_j, d


@jit(inline=True)
def fold_pair(
    psi_i: float,
    psi_j: float,
    near_i: float,
    near_j: float,
    f_i: float,
    f_j: float,
    d: float,
    r_ext: float,
    product: bool,
) -> tuple[float, float, float, float]:
    """``(ψ_i, ψ_j, nearest_i, nearest_j)`` after folding in a pair closer than ``R_ext``.

    Scalars in, scalars out: the hot loop of :func:`fleet_penalty_into` passes no arrays,
    and calls it only for pairs within ``R_ext`` (``d < inf``).
    """
    if d < r_ext:
        near_i = min(near_i, d)
        near_j = min(near_j, d)
    if product:
        return psi_i * f_i, psi_j * f_j, near_i, near_j
    return min(psi_i, f_i), min(psi_j, f_j), near_i, near_j


@jit(nrt=False)
def fleet_penalty_into(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    r_int: np.ndarray,
    r_ext: float,
    combine: int,
    scope: int,
    psi: np.ndarray,
    nearest: np.ndarray,
    keys: np.ndarray,
    order: np.ndarray,
) -> None:
    """Eq. (23) for one fleet ``(N,)``: ψ and the nearest neighbour into ``psi, nearest``.

    Up to ``DENSE_MAX_N`` vehicles every pair is visited; above, the vehicles are
    sorted by the key of their ``R_ext`` grid cell (``O(N log N)``) and each one
    visits the 3 × 3 cells around its own, so only pairs closer than ``R_ext``
    (whose factor may differ from 1) are formed.  ``keys``/``order`` are ``(N,)``
    work arrays.
    """
    n = x.shape[0]
    product = combine == COMBINE_PRODUCT
    front = scope == SCOPE_FRONT
    for i in range(n):
        psi[i] = 1.0
        nearest[i] = np.inf
    if n < 2:
        return
    if n <= DENSE_MAX_N:
        for i in range(n):
            for j in range(i + 1, n):
                f_i, f_j, d = pair_factors(
                    x[j] - x[i], y[j] - y[i], theta[i], theta[j], r_int[i], r_int[j], r_ext, front
                )
                if d < np.inf:
                    psi[i], psi[j], nearest[i], nearest[j] = fold_pair(
                        psi[i], psi[j], nearest[i], nearest[j], f_i, f_j, d, r_ext, product
                    )
        return
    # Grid of R_ext cells, sorted from the previous step's order (nearly sorted: O(N) in
    # practice; O(N log N) for the searches below)
    rows = grid_sort_into(x, y, r_ext, keys, order)
    for i in range(n):
        for ddx in range(-1, 2):
            lo, hi = grid_column(keys, order, rows, i, ddx)
            for p in range(lo, hi):
                j = order[p]
                if j > i:
                    f_i, f_j, d = pair_factors(
                        x[j] - x[i], y[j] - y[i], theta[i], theta[j], r_int[i], r_int[j], r_ext,
                        front,
                    )  # fmt: skip
                    if d < np.inf:
                        psi[i], psi[j], nearest[i], nearest[j] = fold_pair(
                            psi[i], psi[j], nearest[i], nearest[j], f_i, f_j, d, r_ext, product
                        )


def inter_vehicle_penalty(
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    r_int: FloatArray,
    r_ext: float,
    combine: int = COMBINE_MIN,
    scope: int = SCOPE_ALL,
) -> tuple[FloatArray, FloatArray]:
    r"""Penalty factor of every vehicle -- Eq. (23) in [P1]: ``v̄_i = ψ_i v_i``.

    .. math:: \psi_i = \min_{j \ne i} \psi_i^j \quad(\text{or } \prod_{j\ne i}\psi_i^j)

    ``scope = SCOPE_FRONT`` counts only vehicles ahead of i
    (``(p_j − p_i)·(cos θ_i, sin θ_i) > 0``).  :func:`fleet_penalty_into` per member.

    Parameters
    ----------
    x, y, theta : (B, N) float arrays
        Poses at ``t_k``.
    r_int : (B, N) float array
        ``R_int,i`` of each vehicle [m].
    r_ext : float
        ``R_ext`` [m], larger than every ``R_int``.
    combine, scope : int
        ``COMBINE_MIN``/``COMBINE_PRODUCT``; ``SCOPE_ALL``/``SCOPE_FRONT``.

    Returns
    -------
    tuple of (B, N) float arrays
        ``(psi, nearest)``: the factor in ``[0, 1]`` and the distance to the
        nearest other vehicle within ``R_ext`` (``inf`` if none).

    Examples
    --------
    Two vehicles 2.1 m apart with R_int 2.2 and 2.0: only the first stops (SPEC C14).

    >>> x = np.array([[0.0, 2.1]]); z = np.zeros((1, 2))
    >>> psi, near = inter_vehicle_penalty(x, z, z, np.array([[2.2, 2.0]]), 2.7)
    >>> psi.round(6).tolist(), near.round(6).tolist()
    ([[0.0, 0.142857]], [[2.1, 2.1]])
    """
    x, y = np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64)
    theta = np.ascontiguousarray(np.broadcast_to(theta, x.shape), dtype=np.float64)
    r_int = np.ascontiguousarray(np.broadcast_to(r_int, x.shape), dtype=np.float64)
    b_size, n = x.shape
    psi, nearest = np.ones((b_size, n)), np.full((b_size, n), np.inf)
    keys, order = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    for b in range(b_size):
        fleet_penalty_into(
            x[b], y[b], theta[b], r_int[b], float(r_ext), int(combine), int(scope), psi[b],
            nearest[b], keys, order,
        )  # fmt: skip
    return psi, nearest


@kernel
def braking_cap(
    v: ArrayOrFloat,
    v_prev: ArrayOrFloat,
    gap: ArrayOrFloat,
    a_max: ArrayOrFloat,
    dt: float,
) -> FloatArray:
    r"""Speed capped by the stopping distance left before ``R_int`` (``safety.braking``).

    A vehicle moving at ``v`` over the next step and braking at ``a_max`` after it
    covers :math:`v\,dt + v^2/(2a_{max})`.  Keeping that within the distance
    ``gap`` it may still close (:func:`fleet_gaps_into`: its share of
    :math:`d_{ij} - R_{int,i}` to the nearest vehicle it closes on) gives the
    largest admissible speed

    .. math:: v_{cap} = -a_{max}dt + \sqrt{(a_{max}dt)^2 + 2a_{max}\max(gap, 0)}

    The cap never asks for more than the acceleration limit: the result is
    ``min(v, max(v_cap, v_prev − a_max dt, 0))``.

    Parameters
    ----------
    v : (...) float array
        Speed after the penalty and the acceleration limit [m/s].
    v_prev : (...) float array
        Speed of the previous step [m/s].
    gap : (...) float array
        Distance the vehicle may still close [m] (``inf``: nobody in reach).
    a_max : (...) float array
        Deceleration available [m/s²].
    dt : float
        Step [s].

    Examples
    --------
    >>> round(float(braking_cap(1.5, 1.0, 0.5, 1.0, 0.01)), 4)
    0.99
    >>> float(braking_cap(1.5, 1.5, 0.5, 1.0, 0.01))  # no harder than a_max
    1.49
    >>> float(braking_cap(1.5, 1.5, np.inf, 1.0, 0.01))
    1.5
    """
    s = maximum(asf(gap), 0.0)
    adt = a_max * dt
    cap = np.sqrt(adt * adt + 2.0 * a_max * s) - adt
    floor = maximum(v_prev - adt, 0.0)
    return asf(minimum(v, maximum(cap, floor)))


def braking_reach(r_int_max: float, v_max: float, a_max: float, dt: float) -> float:
    """Distance within which a neighbour can matter to the braking cap [m].

    Two vehicles at ``v_max`` need ``2 (v_max dt + v_max²/(2 a_max))`` to stop.
    """
    return float(r_int_max + 2.0 * (v_max * dt + v_max * v_max / (2.0 * a_max)) + v_max * dt)


@jit(nrt=False)
def fleet_gaps_into(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    r_int: np.ndarray,
    reach: float,
    ahead_only: bool,
    gap: np.ndarray,
) -> None:
    r"""The braking cap's gaps of one fleet ``(N,)`` (``safety.braking``) into ``gap``.

    Paper's penalty: every neighbour within ``reach`` counts, and each vehicle of a
    pair takes half of :math:`d - R_{int,i}` (both may close on each other), so two
    vehicles that both keep their caps stop at least
    :math:`(R_{int,i} + R_{int,j})/2 \ge \min R_{int}` apart, whatever their
    directions.  ``ahead_only`` (``safety.deadlock: yield``): only a neighbour
    ahead counts (:func:`is_ahead`), with the whole gap when i is not ahead of it
    (only i closes on the other) and half when both are ahead of each other.
    ``O(N²)``.
    """
    n = x.shape[0]
    for i in range(n):
        gap[i] = np.inf
    for i in range(n):
        for j in range(n):
            if j == i:
                continue
            dx, dy = x[j] - x[i], y[j] - y[i]
            if dx * dx + dy * dy > reach * reach:
                continue
            d = norm(dx, dy)
            share = 0.5
            if ahead_only:
                if not is_ahead(dx, dy, theta[i]):
                    continue
                if not is_ahead(-dx, -dy, theta[j]):
                    share = 1.0
            gap[i] = min(gap[i], share * (d - r_int[i]))


@jit(inline=True)
def is_ahead(dx: float, dy: float, theta: float) -> bool:
    """Whether ``(dx, dy) = p_j − p_i`` lies in the forward half-plane of heading ``theta``.

    The only place a forward-only motion of i can close on (to first order).
    """
    return bool(dx * np.cos(theta) + dy * np.sin(theta) > 0.0)


@jit(nrt=False)
def fleet_ahead_into(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    r_int: np.ndarray,
    r_ext: float,
    psi: np.ndarray,
    nearest: np.ndarray,
) -> None:
    """Eq. (23) counting only the vehicles ahead (``safety.deadlock: yield``), one fleet ``(N,)``.

    ψ_i is the minimum of Eq. (22) over the vehicles j in i's forward half-plane
    (:func:`is_ahead`); a vehicle beside or behind cannot be closed on by i's own
    forward motion, so it no longer holds i back, and of two vehicles that wait
    on each other the one with the other behind it drives off.  Two vehicles
    facing each other still both wait (distinct ``R_int`` make the larger one stop
    first, as in the paper).  ``nearest``: the nearest vehicle within ``R_ext``,
    ahead or not.  Every pair is visited (``O(N²)``).
    """
    n = x.shape[0]
    for i in range(n):
        psi[i] = 1.0
        nearest[i] = np.inf
    for i in range(n):
        for j in range(n):
            if j == i:
                continue
            dx, dy = x[j] - x[i], y[j] - y[i]
            f, _, d = pair_factors(dx, dy, theta[i], theta[j], r_int[i], r_int[j], r_ext, False)
            if d < r_ext:
                nearest[i] = min(nearest[i], d)
            if is_ahead(dx, dy, theta[i]):
                psi[i] = min(psi[i], f)


#: The side-step reaches full lock this many times faster than ψ falls (half-way into
#: the band: the vehicle still has half its speed to turn with).
SIDE_STEP_GAIN = 2.0
#: The side-step has its full weight while the other vehicle lies within
#: ``arccos(SIDE_STEP_COS)`` ≈ 75.5° of the heading, and fades to 0 at 90°.
SIDE_STEP_COS = 0.25


@jit(nrt=False)
def fleet_side_steps_into(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    r_int: np.ndarray,
    r_ext: float,
    step: np.ndarray,
) -> None:
    r"""The side-steps of one fleet ``(N,)`` (``safety.deadlock: side_step``) into ``step``.

    A pair in which each vehicle lies in the other's forward half-plane
    (:func:`is_ahead`) is a mutual wait in the making: under the yield rule
    neither can drive on without closing on the other, and once both stand at
    ``R_int`` no forward motion gets them out (the turning circle is wider than
    ``R_int``).  So each turns away while it is still moving, with the weight

    .. math::
        w_{ij} = \min\bigl(g\,(1 - \psi_i^j), 1\bigr)\;
                 \min\bigl(\cos\beta_i / c, 1\bigr)\;\min\bigl(\cos\beta_j / c, 1\bigr),
        \quad g = 2,\ c = \tfrac14

    where :math:`\psi_i^j` is Eq. (22) and :math:`\beta_i` the bearing of j from
    i's heading (:math:`\beta_j` of i from j's).  The first factor grows from 0 at
    ``R_ext`` to 1 half-way into the band, so the turn starts with the speed
    penalty and is complete while the vehicle still has half its speed; the bearing
    factors make the weight fade to 0 as either vehicle leaves the other's
    half-plane, so the steering is continuous in the poses (a switch on the
    half-plane alone chatters from one step to the next).  The neighbour of the
    largest weight sets :math:`s_i = \mp w_{ij}`: negative (turn right) when j lies
    on i's left or dead ahead, positive on its right; 0 without one.  The speeds
    are untouched: ψ and the braking cap keep their guarantees.  ``O(N²)``.
    """
    n = x.shape[0]
    for i in range(n):
        step[i] = 0.0
        best = 0.0
        ci, si = np.cos(theta[i]), np.sin(theta[i])
        for j in range(n):
            if j == i:
                continue
            dx, dy = x[j] - x[i], y[j] - y[i]
            f, _, d = pair_factors(dx, dy, theta[i], theta[j], r_int[i], r_int[j], r_ext, False)
            if np.isinf(d):
                continue  # beyond R_ext
            cos_i = (dx * ci + dy * si) / d
            cos_j = -(dx * np.cos(theta[j]) + dy * np.sin(theta[j])) / d
            if cos_i <= 0.0 or cos_j <= 0.0:
                continue
            w = min(SIDE_STEP_GAIN * (1.0 - f), 1.0)
            w *= min(cos_i / SIDE_STEP_COS, 1.0) * min(cos_j / SIDE_STEP_COS, 1.0)
            if w > best:
                best = w
                step[i] = -w if ci * dy - si * dx >= 0.0 else w


@kernel
def side_step_steering(
    gamma: ArrayOrFloat, step: ArrayOrFloat, gamma_max: ArrayOrFloat
) -> FloatArray:
    r"""The steering blended towards full lock by a side-step ``s`` (:func:`fleet_side_steps_into`).

    .. math:: \gamma' = \gamma + |s| \,(\operatorname{sign}(s)\,\gamma_{max} - \gamma)

    ``s = 0`` keeps the law's steering, ``|s| = 1`` is full lock to the side of ``s``.

    Examples
    --------
    >>> [round(float(side_step_steering(0.1, s, 0.5)), 3) for s in (0.0, 0.5, -1.0)]
    [0.1, 0.3, -0.5]
    """
    s = asf(step)
    full = where(s < 0.0, -asf(gamma_max), asf(gamma_max))
    return asf(gamma + np.abs(s) * (full - gamma))


#: A vehicle slower than this stands, for the back-off rule [m/s].
BACK_OFF_STANDING = 0.01


@jit(inline=True)
def rear_clear(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    v: np.ndarray,
    stopped: np.ndarray,
    reach: float,
    reach_rest: float,
    i: int,
) -> bool:
    """Whether no other vehicle lies within ``reach`` in vehicle ``i``'s rear half-plane.

    Those are the only vehicles a reversing ``i`` can close on (to first order).  A
    vehicle at rest by its own stop rule (``stopped``, standing) does not come towards
    it: for those, ``reach_rest``.  The back-off passes ``reach`` for both; a vehicle
    reversing onto its node (``safety.reverse: back``) passes ``R_ext`` here, beyond
    ``R_int`` plus its own braking distance at ``back_off_speed``.
    """
    ci, si = np.cos(theta[i]), np.sin(theta[i])
    for j in range(x.shape[0]):
        if j == i:
            continue
        dx, dy = x[j] - x[i], y[j] - y[i]
        r = reach_rest if stopped[j] and abs(v[j]) < BACK_OFF_STANDING else reach
        if dx * dx + dy * dy < r * r and dx * ci + dy * si <= 0.0:
            return False
    return True


@jit(inline=True)
def ahead_backs(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    v: np.ndarray,
    stopped: np.ndarray,
    want: np.ndarray,
    r_ext: float,
    rear: float,
    j: int,
) -> bool:
    """Whether a vehicle within ``r_ext`` ahead of ``j`` wants to back off and can."""
    cj, sj = np.cos(theta[j]), np.sin(theta[j])
    for k in range(x.shape[0]):
        if k == j or not want[k]:
            continue
        dx, dy = x[k] - x[j], y[k] - y[j]
        ahead = dx * dx + dy * dy < r_ext * r_ext and dx * cj + dy * sj > 0.0
        if ahead and rear_clear(x, y, theta, v, stopped, rear, rear, k):
            return True
    return False


@jit(nrt=False)
def fleet_back_offs_into(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    v: np.ndarray,
    stopped: np.ndarray,
    free: np.ndarray,
    r_ext: float,
    rear: float,
    backing: np.ndarray,
    want: np.ndarray,
) -> None:
    r"""Which followers of one fleet ``(N,)`` back off (``safety.deadlock: back_off``), in place.

    ``backing`` holds last step's answer and receives this step's; ``want`` ``(N,)`` is
    scratch.  A forward-only vehicle that stands at ``R_int`` behind a vehicle that
    stands too can wait for good: no forward motion increases the distance to a vehicle
    in its forward half-plane (:func:`fleet_side_steps_into` turns a pair away while
    both still move; two that stand are past it).  Reversing does: every vehicle ahead
    of i lies in its forward half-plane, so backing i off increases its distance to
    each of them, to first order.

    ``free`` ``(N,)``: the vehicles the loop lets back off at all (followers driven by
    their own law, with a recent leader state, and either away from obstacles and off
    their own limit cycle or where reversing straight back moves the footprint away
    from every obstacle near, :func:`formnav.sensing.contact.backs_away`).  A free
    follower i that is not held by its own stop rule (``stopped``: it is not at rest on
    a static target) *wants* to back off when it
    stands (speed below :data:`BACK_OFF_STANDING`) and a standing vehicle j lies within
    ``R_ext`` in its forward half-plane that will not move first:

    * j is held by its stop rule (the leader at its goal, a follower at rest), or
    * the two hold each other (i lies in j's forward half-plane too) and i gives way:
      j is the leader, or i comes later in the fleet's order (``i > j``), or j cannot
      back off (not free, or something behind it).

    It also wants to when it stands *in the way* of one j that wants to: it lies within
    ``rear`` in j's rear half-plane, j in its own forward half-plane, and no vehicle
    within ``R_ext`` ahead of j that wants to back off can (:func:`ahead_backs`).  It
    makes room, so a pair held by a third vehicle behind them is freed from the back of
    the queue; applied until nothing changes, so down a whole queue.
    i *backs off* when it wants to and nothing lies within ``rear`` in its rear
    half-plane (:func:`rear_clear`; the loop passes the braking reach, so a vehicle
    coming from behind can still stop short of it).

    Of a pair that hold each other, one backs off whenever either can, and never both.
    i *keeps* wanting to while it is free and a vehicle lies within ``R_ext`` in its
    forward half-plane, or, when it makes room, while the one it makes room for still
    wants to and lies within ``rear + R_ext`` ahead (so it stays clear of that one's
    rear while both reverse); then the one it gave way to drives off (its ψ is 1 again),
    and i follows its own law.  ``O(N²)`` per pass, and ``O(N³)`` only over the
    standing pairs within ``R_ext``.
    """
    n = x.shape[0]
    backing[0] = False  # the leader never backs off
    want[0] = False
    for i in range(1, n):
        want[i] = False
        if not free[i]:
            continue
        ci, si = np.cos(theta[i]), np.sin(theta[i])
        held_ahead = False  # a vehicle within R_ext ahead of i
        gives_way = False
        may_start = not backing[i] and not stopped[i] and abs(v[i]) < BACK_OFF_STANDING
        for j in range(n):
            if j == i:
                continue
            dx, dy = x[j] - x[i], y[j] - y[i]
            if dx * dx + dy * dy >= r_ext * r_ext or dx * ci + dy * si <= 0.0:
                continue
            held_ahead = True
            if not may_start or abs(v[j]) >= BACK_OFF_STANDING:
                continue
            # j will not move first: it rests for good, or the two hold each other and
            # j is the leader, comes first in the fleet's order, or cannot back off
            mutual = is_ahead(-dx, -dy, theta[j])
            first = (
                j == 0
                or i > j
                or not free[j]
                or not rear_clear(x, y, theta, v, stopped, rear, rear, j)
            )
            gives_way = gives_way or stopped[j] or (mutual and first)
        want[i] = held_ahead and (backing[i] or gives_way)
    # who stands in the way of one that wants to back off makes room, down the queue
    changed = True
    passes = 0
    while changed and passes < n:
        changed = False
        passes += 1
        for i in range(1, n):
            if want[i] or not free[i]:
                continue
            if not (backing[i] or (not stopped[i] and abs(v[i]) < BACK_OFF_STANDING)):
                continue
            reach = rear + r_ext if backing[i] else rear
            ci, si = np.cos(theta[i]), np.sin(theta[i])
            for j in range(1, n):
                if j == i or not want[j]:
                    continue
                dx, dy = x[j] - x[i], y[j] - y[i]
                if not (
                    dx * dx + dy * dy < reach * reach
                    and dx * ci + dy * si > 0.0
                    and dx * np.cos(theta[j]) + dy * np.sin(theta[j]) >= 0.0
                ):
                    continue
                if not backing[j] and ahead_backs(x, y, theta, v, stopped, want, r_ext, rear, j):
                    continue  # j need not: one it holds backs off
                want[i] = True
                changed = True
                break
    for i in range(1, n):
        backing[i] = want[i] and rear_clear(x, y, theta, v, stopped, rear, rear, i)
