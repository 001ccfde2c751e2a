"""Formation switches (SFR, Eqs. (20)-(21)): scheduled, behaviour-requested, applied once.

:func:`switch_member` applies one reconfiguration of one batch member and
:func:`scheduled_member` the scheduled ones due at ``t``; the compiled loop calls
them per member (in :mod:`formnav.sim.loop`, the one composition of a step).
:func:`assigned_nodes` relabels the nodes first when ``formation.assignment`` is
``optimal``.  At a switch time ``t_r`` the former coordinates are the
*current* ones ``h_i(t_r)`` (SPEC §7.2), the new ones the nominal nodes of the new
shape; ``e_h = h^n − h^f`` and ``l`` steps to ``l^n``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from formnav._jit import jit
from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.model.formation import node_position, sfr_lateral, sfr_longitudinal
from formnav.model.penalty import BACK_OFF_STANDING
from formnav.model.shapes import optimal_assignment


class FormationState(NamedTuple):
    """Formation coordinates of each vehicle during SFR (Eqs. (20)-(21)).

    A named record of arrays, passed as it is to both engines.

    Attributes
    ----------
    h_new, l : (B, N) float arrays
        Nominal coordinates of the shape in force (the leader's are 0) [m].
    e_h : (B, N) float array
        ``e_h = h_new − h_former`` of the last switch (0 before any) [m].
    e_l : (B, N) float array
        ``e_l = l − l_former`` of the last switch with ``formation.sfr.smooth_l``
        (:func:`~formnav.model.formation.sfr_lateral`); 0 otherwise: ``l`` steps [m].
    t_switch : (B, 1) float array
        Time of the last switch ``t_r`` [s].
    shape : (B,) int array
        Index of the shape in force.
    next_switch : (B,) int array
        Index of the next scheduled switch.
    switches : (B,) int array
        Number of reconfigurations applied so far.
    """

    h_new: FloatArray
    l: FloatArray
    e_h: FloatArray
    e_l: FloatArray
    t_switch: FloatArray
    shape: IntArray
    next_switch: IntArray
    switches: IntArray

    def copy(self) -> FormationState:
        """A copy of every array (the loop updates its packed records in place)."""
        return self._replace(**{k: v.copy() for k, v in self._asdict().items()})


@jit(inline=True)
def switch_member(
    b: int, nodes: FloatArray, t: float, k_r: float, smooth_l: bool, fs: FormationState
) -> None:
    """Reconfigure member ``b`` at ``t`` to the nodes ``(N, 2)`` of its new shape (SFR).

    ``smooth_l``: the lateral coordinates move as :func:`sfr_lateral` (else they step).
    The shape index is set by the caller (:func:`apply_switch`).
    """
    for i in range(fs.h_new.shape[1]):
        elapsed = t - fs.t_switch[b, 0]
        h_now, _ = sfr_longitudinal(fs.h_new[b, i], fs.e_h[b, i], k_r, elapsed)
        l_now, _ = sfr_lateral(fs.l[b, i], fs.e_l[b, i], k_r, elapsed)
        fs.h_new[b, i] = nodes[i, 0]
        fs.l[b, i] = nodes[i, 1]
        fs.e_h[b, i] = fs.h_new[b, i] - h_now
        fs.e_l[b, i] = fs.l[b, i] - l_now if smooth_l else 0.0
    fs.t_switch[b, 0] = t
    fs.switches[b] += 1


@jit(inline=True)
def apply_switch(
    b: int,
    to: int,
    t: float,
    shape_nodes: FloatArray,
    k_r: float,
    smooth_l: bool,
    fs: FormationState,
) -> None:
    """Switch member ``b`` to shape ``to`` (nodes in their label order) at ``t``."""
    switch_member(b, shape_nodes[b, to], t, k_r, smooth_l, fs)
    fs.shape[b] = to


#: ``safety.swap_nodes``: the least fall of the pair's summed squared distances to their
#: nodes for which two followers trade nodes [m²].
SWAP_GAIN = 1.0


@jit(inline=True)
def nominal_node(
    b: int, q: int, fs: FormationState, xl: float, yl: float, thl: float
) -> tuple[float, float]:
    """Position of follower ``q``'s nominal node in the shape in force (Eq. (15)).

    Where its node ends once the SFR transition of the last switch (Eqs. (20)-(21))
    has settled: ``(h_new, l)``.
    """
    nx, ny = node_position(xl, yl, thl, fs.h_new[b, q], fs.l[b, q])
    return float(nx), float(ny)


@jit(inline=True)
def swap_pair(
    b: int, fs: FormationState, x: FloatArray, y: FloatArray,
    theta: FloatArray, v: FloatArray, stopped: BoolArray, cycling: BoolArray, r_ext: float,
    xl: float, yl: float, thl: float,
) -> tuple[int, int]:  # fmt: skip
    """Two followers of member ``b`` that trade nodes (``safety.swap_nodes``), or ``(-1, -1)``.

    A follower ``i`` that stands (not at rest by its own stop rule) behind a follower
    ``j`` at rest on its node (``stopped``, standing, within ``R_ext`` in ``i``'s forward
    half-plane) waits for good when its node lies beyond ``j``: ``j`` never moves, and
    backing off only brings ``i`` back to the same place.  When trading nodes lowers the
    pair's summed squared distance to their nominal nodes (:func:`nominal_node`, those
    :func:`swap_member` hands over) by more than :data:`SWAP_GAIN`, they trade: ``j``
    (now bound for the far node) drives on and ``i`` takes ``j``'s.  So a column whose
    order the followers do not keep sorts itself, one trade at a time.
    ``x, y, theta, v, stopped`` ``(N,)`` (the poses the controllers see); ``cycling``
    ``(N,)``: followers on their own limit cycle take no part.  The first pair in the
    fleet's order; one per step.
    """
    n = x.shape[0]
    for i in range(1, n):
        if stopped[i] or cycling[i] or abs(v[i]) >= BACK_OFF_STANDING:
            continue
        ci, si = np.cos(theta[i]), np.sin(theta[i])
        for j in range(1, n):
            if j == i or not stopped[j] or cycling[j] or abs(v[j]) >= BACK_OFF_STANDING:
                continue
            dx, dy = x[j] - x[i], y[j] - y[i]
            if dx * dx + dy * dy >= r_ext * r_ext or dx * ci + dy * si <= 0.0:
                continue
            nix, niy = nominal_node(b, i, fs, xl, yl, thl)
            njx, njy = nominal_node(b, j, fs, xl, yl, thl)
            now = (nix - x[i]) ** 2 + (niy - y[i]) ** 2 + (njx - x[j]) ** 2 + (njy - y[j]) ** 2
            traded = (njx - x[i]) ** 2 + (njy - y[i]) ** 2 + (nix - x[j]) ** 2 + (niy - y[j]) ** 2
            if traded < now - SWAP_GAIN:
                return i, j
    return -1, -1


@jit(inline=True)
def swap_member(b: int, i: int, j: int, fs: FormationState) -> None:
    """Followers ``i`` and ``j`` of member ``b`` trade nodes (``safety.swap_nodes``).

    Each takes the other's nominal coordinates at once, without the SFR transition
    (Eqs. (20)-(21)) that smooths a change of shape: the trade happens while the fleet
    stands, and a node still moving after it would let the stop rule (which holds while
    the target's speed is 0) latch a vehicle short of its node.  The other nodes, the
    shape index and the count of reconfigurations (``fs.switches``) do not change.
    """
    hi, li = fs.h_new[b, i], fs.l[b, i]
    fs.h_new[b, i], fs.l[b, i] = fs.h_new[b, j], fs.l[b, j]
    fs.h_new[b, j], fs.l[b, j] = hi, li
    fs.e_h[b, i] = fs.e_h[b, j] = 0.0
    fs.e_l[b, i] = fs.e_l[b, j] = 0.0


@jit(inline=True)
def scheduled_member(
    b: int,
    t: float,
    switch_times: FloatArray,
    switch_to: IntArray,
    shape_nodes: FloatArray,
    k_r: float,
    smooth_l: bool,
    fs: FormationState,
) -> None:
    """The scheduled switches (``formation.switches``) of member ``b`` due at ``t``."""
    while switch_due(b, t, switch_times, fs):
        apply_switch(b, switch_to[b, fs.next_switch[b]], t, shape_nodes, k_r, smooth_l, fs)
        fs.next_switch[b] += 1


@jit(inline=True)
def switch_due(b: int, t: float, switch_times: FloatArray, fs: FormationState) -> bool:
    """Whether member ``b`` has a scheduled switch due at ``t``."""
    return t + SWITCH_TIME_TOL >= next_switch_time(b, switch_times, fs)


@jit(inline=True)
def next_switch_time(b: int, switch_times: FloatArray, fs: FormationState) -> float:
    """Time of member ``b``'s next scheduled switch (``inf`` when none is left) [s].

    The compiled loop keeps it as a scalar and calls :func:`scheduled_member` only when
    it is due (a call passing the records costs more than the test).
    """
    if fs.next_switch[b] < switch_times.shape[1]:
        return float(switch_times[b, fs.next_switch[b]])
    return np.inf


#: A scheduled switch is due when its time is within this of the step's time [s].
SWITCH_TIME_TOL = 1e-9


@jit
def assigned_nodes(
    b: int, x: FloatArray, y: FloatArray, theta: FloatArray, shape_nodes: FloatArray
) -> FloatArray:
    """``shape_nodes`` with member ``b``'s followers optimally assigned in every shape.

    ``formation.assignment: optimal``: at a switch, each shape's follower nodes are
    relabelled for the minimum total squared distance between the followers' current
    positions in the leader frame and the nodes
    (:func:`formnav.model.shapes.optimal_assignment`, SciPy).  Returns a new table;
    ``x, y, theta`` are the ``(B, N)`` poses at the switch.
    """
    nodes = shape_nodes.copy()
    n = nodes.shape[2]
    if n <= 2:
        return nodes
    c, s = np.cos(theta[b, 0]), np.sin(theta[b, 0])
    local = np.empty((n - 1, 2))
    for k in range(1, n):
        dx, dy = x[b, k] - x[b, 0], y[b, k] - y[b, 0]
        local[k - 1, 0] = c * dx + s * dy
        local[k - 1, 1] = -s * dx + c * dy
    for to in range(nodes.shape[1]):
        followers = shape_nodes[b, to, 1:].copy()
        perm = _assignment(local, followers)
        for k in range(n - 1):
            nodes[b, to, 1 + k, 0] = followers[perm[k], 0]
            nodes[b, to, 1 + k, 1] = followers[perm[k], 1]
    return nodes


@jit(python=True)
def _assignment(positions: FloatArray, followers: FloatArray) -> IntArray:
    """:func:`~formnav.model.shapes.optimal_assignment` (SciPy) called from compiled code."""
    with numba.objmode(perm="int64[:]"):
        perm = optimal_assignment(positions, followers)
    return perm
