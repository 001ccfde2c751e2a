"""The run monitor: outcomes and safety margins accumulated inside the time loop.

Every step, before the vehicles move, :func:`monitor_poses` looks at the poses at ``t``
(the poses the run log records): the distance of every pair of vehicles against the
pair's smaller ``R_int``, footprint contacts between vehicles and with the true
obstacles (exact tests, :mod:`formnav.sensing.contact`), and each reference point's
clearance to the obstacles' enclosing ellipses against the avoidance margin ``M_v``.
After the commands are known, :func:`monitor_progress` updates each vehicle's progress
(has it moved ``outcome.progress`` since it last did?), whether it is settled on its
goal (the leader) or node (a follower) within ``outcome.goal_tolerance`` /
``node_tolerance``, and the fleet's deadlock state: every vehicle settled or stalled
(not settled and without progress for ``outcome.deadlock_window``), at least one
stalled.  :func:`formnav.results.outcomes.classify` turns the final :class:`RunStats`
into the run's outcome.

Clearances are only computed where they can matter: each vehicle keeps the distance it
has travelled and what its footprint's corners can have swept (that distance plus
``fp_radius`` times its turn), and after a look at an obstacle it skips that obstacle
until it can have come within reach of ``M_v`` or of a contact, at every step
(:func:`monitor_poses`), or of its smallest clearances so far, once per block of
:data:`BLOCK_STEPS` steps whose poses wait (:func:`monitor_block`).  Within reach, bounds
from the last exact answer decide most steps, and a clearance is evaluated exactly only
where the bounds cannot rule a step out.
Pairs of vehicles in fleets above :data:`PAIR_VEHICLES_MAX` are skipped the same way, on
the sum of what both travelled.

The same loop accumulates every metric of ``metrics.json`` (:func:`tally_member`,
:func:`tally_vehicle`; :func:`formnav.results.metrics.run_metrics` reads them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from formnav._jit import jit
from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.behaviour.ellipse import ellipse_signed_distance, newton_point
from formnav.model.geometry import (
    NEWTON_ITERATIONS,
    grid_column,
    grid_sort_into,
    norm,
    wrap_to_pi,
)
from formnav.sensing.contact import (
    footprint_into,
    quad_ellipse_nearest,
    quad_hits_ellipse,
    quad_hits_polygon,
    quad_polygon_nearest,
    quads_gap,
)
from formnav.sensing.world import World

#: Newton steps of a clearance from the previous step's nearest point (the point moved
#: by at most ``v dt``; quadratic convergence from there).
WARM_ITERATIONS = 3

#: Obstacle primitive kinds in :attr:`MonitorWorld.prim` (column 0).
PRIM_ELLIPSE, PRIM_POLYGON = 0, 1

#: Convergence band of ``time_to_converge_s`` and the "after convergence" figures:
#: d < 0.1 m and |eθ| < 1°; ``settling_time_s`` uses the same distance.
CONVERGED_D_M = 0.1
CONVERGED_ETHETA_DEG = 1.0
#: Times at which ``d_at_s`` samples the distance error [s].
D_SAMPLE_TIMES_S = (5.0, 10.0, 20.0, 40.0)
#: Reconfiguration windows (settling times) and avoidance events kept per member.
EVENT_CAPACITY = 64
#: Fleets up to this size keep every pair's smallest distance (``metrics.json``'s
#: ``min_distance_m``); larger ones only the fleet's, and skip the pairs that cannot
#: have come close enough to matter (:func:`monitor_poses`).
PAIR_VEHICLES_MAX = 12
#: How much farther apart than what matters (the fleet's smallest distance, its smallest
#: margin to ``R_int``, ``R_int``, a contact) a large fleet lists its pairs: the pairs
#: listed are looked at every step, and the list is made again once some vehicle has
#: travelled half this since [m] (:func:`monitor_poses`).
PAIR_HORIZON_M = 1.0
#: Steps whose poses wait for one look at the smallest clearances (:func:`monitor_block`).
BLOCK_STEPS = 128
#: A step whose lower bound is within this of the smallest clearance so far is not
#: evaluated: the smallest clearances are exact to this [m] (a footprint edge parallel to
#: the obstacle's keeps one clearance for many steps, which no bound can tell from a lower
#: one by less than a rounding error).
TIE_M = 1e-12
#: Exact evaluations of one clearance in a block's walk back after which
#: :func:`monitor_block` takes the block's steps left best first.
BEST_FIRST_AFTER = 8
#: Entries of :attr:`RunStats.blk_work`: a flag and two exact answers' records.
WORK_SLOTS = 15


#: The per-vehicle metric fields of :attr:`RunStats.vehicle`: name, type and the
#: value before the first step.
VEHICLE_FIELDS: tuple[tuple[str, type, float], ...] = (
    ("last_d", np.float64, np.nan),  # the errors at the last step
    ("last_etheta", np.float64, np.nan),
    ("last_ey", np.float64, np.nan),
    ("max_d", np.float64, -np.inf),  # running extremes of d, |γ|, |Δγ| between steps, v, ψ
    ("max_gamma", np.float64, 0.0),
    ("max_gamma_step", np.float64, 0.0),
    ("max_v", np.float64, -np.inf),
    ("min_psi", np.float64, np.inf),
    ("prev_gamma", np.float64, np.nan),  # the last step's γ and position (NaN: no step yet)
    ("last_x", np.float64, np.nan),
    ("last_y", np.float64, np.nan),
    ("path", np.float64, 0.0),  # chord length between the positions of successive steps
    ("conv_from", np.float64, 0.0),  # the time after the last step outside the band
    ("stop_t", np.float64, np.inf),  # first time stopped (latched stop and v = 0)
    ("after_d2", np.float64, 0.0),  # from the first entry into the band on: sums of d²
    ("after_e2", np.float64, 0.0),  # and eθ², maxima of d and |eθ|
    ("after_dmax", np.float64, 0.0),
    ("after_emax", np.float64, 0.0),
    ("settle_from", np.float64, 0.0),  # after the last step with d ≥ CONVERGED_D_M (window)
    ("gamma_sat", np.int64, 0),  # steps with |γ_raw| ≥ γ_max
    ("v_sat", np.int64, 0),  # steps with v_raw at a speed limit
    ("psi_zero", np.int64, 0),  # steps with ψ = 0
    ("infeasible", np.int64, 0),  # steps with an infeasible node
    ("after_n", np.int64, 0),  # steps from the first entry into the band on
    ("inside", np.bool_, False),  # within the convergence band at the last step
    ("after", np.bool_, False),  # entered the band once
)
#: The record of one vehicle's metrics (aligned, so compiled code reads each field at a
#: fixed offset from one address).
VEHICLE_TALLY = np.dtype([(name, kind) for name, kind, _ in VEHICLE_FIELDS], align=True)


def vehicle_records(shape: tuple[int, ...]) -> np.ndarray:
    """Records of :data:`VEHICLE_TALLY` of ``shape``, each at its value before the first step."""
    out = np.zeros(shape, dtype=VEHICLE_TALLY)
    for name, _, initial in VEHICLE_FIELDS:
        out[name] = initial
    return out


class RunStats(NamedTuple):
    """What the monitor has accumulated for each batch member (updated in place).

    Times in seconds, distances in metres; ``inf`` stands for "never" (times) or
    "nothing seen" (distances).

    Attributes
    ----------
    t_non_finite, t_collision : (B,) float arrays
        First step time with a non-finite pose or command / with a footprint contact.
    t_deadlock : (B,) float array
        Time the fleet's current deadlock was detected (``inf``: not deadlocked now).
    deadlock_s, below_r_int_s, below_margin_s : (B,) float arrays
        Time deadlocked, time with some pair closer than the pair's smaller ``R_int``,
        time with some reference point closer than ``M_v`` to an obstacle's ellipse.
    min_pair_margin : (B,) float array
        Smallest ``d_ij − min(R_int,i, R_int,j)`` over pairs and steps.
    pair_min : (B, N, N) float array
        Smallest distance between the reference points of ``i < j`` (upper triangle;
        above :data:`PAIR_VEHICLES_MAX` vehicles, exact for the pairs that came closest
        and an upper bound for the others).
    min_pair : (B,) float array
        Smallest distance between any two reference points.
    pair_next : (B, N, N) float array
        Above :data:`PAIR_VEHICLES_MAX` vehicles: the sum of the pair's ``travelled``
        at which it is looked at again.
    pair_contacts : (B, N, N) int array
        Footprint contact episodes of each pair (upper triangle).
    pair_touching : (B, N, N) bool array
        Contact at the last step.
    obstacle_contacts : (B, N) int array
        Footprint contact episodes with the obstacles.
    touching : (B, N) bool array
        Contact with an obstacle at the last step.
    min_clearance : (B, N) float array
        Smallest signed distance of the reference point to an obstacle's enclosing ellipse.
    travelled : (B, N) float array
        Path length so far.
    next_check : (B, N, K, 2) float array
        When obstacle ``k`` is looked at again, for ``M_v`` and for a contact: when the
        corners can have swept this far (path length plus ``fp_radius`` times the turn).
    pair_list : (B, N (N − 1) / 2) int array
        Above :data:`PAIR_VEHICLES_MAX` vehicles: the pairs ``i n + j`` that were within
        reach of what matters plus :data:`PAIR_HORIZON_M` when the list was made, the only
        ones looked at until some vehicle has travelled half that since;
        ``pair_listed`` ``(B, 1)`` how many (−1: no list yet).
    pair_from : (B, N) float array
        Each vehicle's ``travelled`` when the list was made.
    pair_cells : (B, 2, N) int array
        Work arrays of the grid that makes the list (cell keys, and the order sorted by
        them, kept from one list to the next).
    sweep : (B, N, 4) float array
        The turn so far (sum of the heading's changes), the last heading (NaN: none), the
        first of the vehicle's ``next_check``, and what its corners can have swept: the
        path length plus ``fp_radius`` times the turn.
    pair_due : (B, N, N) float array
        When the pair's footprints are looked at again for a contact: once what the
        corners of both can have swept adds up to this.
    near_t : (B, N, K) float array
        The parameter of the nearest point of the obstacle's ellipse at the last look
        (NaN: none yet).
    near_k : (B, N, K) int array
        Step of that look.
    pc_dir, fp_dir : (B, N, K, 5), (B, N, K, 9) float arrays
        The last exact answer of the reference point's and of the footprint's clearance
        to each obstacle: the closest points' direction ``(ux, uy)``, the obstacle's
        support ``h`` along it and its closest point (NaN: none, inside or in contact);
        for the footprint also the pose of that answer and its corners' bound
        (:func:`anchor_pose`).
    next_min : (B, N, K) float array
        Path length from which obstacle ``k`` can lower the vehicle's smallest clearances.
    blk_pose, blk_trav : (B, N, BLOCK_STEPS, 3), (B, N, BLOCK_STEPS) float arrays
        The poses and path lengths of the steps not yet looked at for the smallest
        clearances (:func:`monitor_block`); ``blk_n`` ``(B, 1)`` how many.
    blk_work : (B, N, K, 15) float array
        Scratch of :func:`monitor_block`.
    progress_x, progress_y, progress_t : (B, N) float arrays
        Where and when the vehicle last made progress.
    stalled_s : (B, N) float array
        Time not settled and without progress for ``outcome.deadlock_window``.
    goal_d : (B, N) float array
        Last distance to the goal (leader) or node (follower).
    settled : (B, N) bool array
        ``goal_d`` within the tolerance at the last step.
    settled_t : (B, N) float array
        The end of the last step at which the vehicle was not settled (0: settled
        from the start): the time from which it stayed on its goal or node.

    The remaining fields are the run's metrics (:mod:`formnav.results.metrics`),
    accumulated at every step from the values the run log records:

    shape_prev, mode_prev : (B,) int arrays
        The shape in force and the leader's mode (1: avoiding) at the last step.
    avoid_s : (B,) float array
        Time the leader spent avoiding.
    window_t : (B,) float array
        Start of the open reconfiguration window (NaN: no reconfiguration yet).
    n_windows : (B,) int array
        Reconfiguration windows closed (at most :data:`EVENT_CAPACITY` are kept).
    settle : (B, W, N) float array
        Each follower's settling time in each closed window (NaN: not settled).
    n_events, event_t, event_on : (B,), (B, E), (B, E)
        The leader's avoidance switches: times and direction (on / off).
    vehicle : (B, N) structured array of :data:`VEHICLE_TALLY`
        One record per vehicle of the per-vehicle metrics (fields by name,
        :data:`VEHICLE_FIELDS`): stored together, a step's updates of one vehicle
        land in one record rather than in 26 arrays.
    d_at : (B, N, 4) float array
        ``d`` at the steps nearest :data:`D_SAMPLE_TIMES_S` (NaN: not reached).
    min_fp : (B, N) float array
        Smallest distance between the footprint and an obstacle (0: contact).
    """

    t_non_finite: FloatArray
    t_collision: FloatArray
    t_deadlock: FloatArray
    deadlock_s: FloatArray
    below_r_int_s: FloatArray
    below_margin_s: FloatArray
    min_pair_margin: FloatArray
    pair_min: FloatArray
    min_pair: FloatArray
    pair_next: FloatArray
    pair_list: IntArray
    pair_listed: IntArray
    pair_from: FloatArray
    pair_cells: IntArray
    pair_contacts: IntArray
    pair_touching: BoolArray
    obstacle_contacts: IntArray
    touching: BoolArray
    min_clearance: FloatArray
    travelled: FloatArray
    next_check: FloatArray
    near_t: FloatArray
    near_k: IntArray
    pc_dir: FloatArray
    fp_dir: FloatArray
    next_min: FloatArray
    sweep: FloatArray
    pair_due: FloatArray
    blk_pose: FloatArray
    blk_trav: FloatArray
    blk_n: IntArray
    blk_work: FloatArray
    progress_x: FloatArray
    progress_y: FloatArray
    progress_t: FloatArray
    stalled_s: FloatArray
    goal_d: FloatArray
    settled: BoolArray
    settled_t: FloatArray
    shape_prev: IntArray
    mode_prev: IntArray
    avoid_s: FloatArray
    window_t: FloatArray
    n_windows: IntArray
    settle: FloatArray
    n_events: IntArray
    event_t: FloatArray
    event_on: BoolArray
    vehicle: np.ndarray
    d_at: FloatArray
    min_fp: FloatArray

    @staticmethod
    def initial(x: FloatArray, y: FloatArray, n_obstacles: int) -> RunStats:
        """Nothing seen yet, for vehicles starting at ``x, y`` ``(B, N)`` among ``K`` obstacles."""
        b_size, n = x.shape
        inf_b = np.full(b_size, np.inf)
        shape = (b_size, n)
        return RunStats(
            t_non_finite=inf_b.copy(),
            t_collision=inf_b.copy(),
            t_deadlock=inf_b.copy(),
            deadlock_s=np.zeros(b_size),
            below_r_int_s=np.zeros(b_size),
            below_margin_s=np.zeros(b_size),
            min_pair_margin=inf_b.copy(),
            pair_min=np.full((b_size, n, n), np.inf),
            min_pair=inf_b.copy(),
            pair_next=np.zeros((b_size, n, n)),
            pair_list=np.zeros((b_size, max(n * (n - 1) // 2, 1)), dtype=np.int64),
            pair_listed=np.full((b_size, 1), -1, dtype=np.int64),
            pair_from=np.zeros((b_size, n)),
            pair_cells=np.full((b_size, 2, n), -1, dtype=np.int64),
            pair_contacts=np.zeros((b_size, n, n), dtype=np.int64),
            pair_touching=np.zeros((b_size, n, n), dtype=bool),
            obstacle_contacts=np.zeros((b_size, n), dtype=np.int64),
            touching=np.zeros((b_size, n), dtype=bool),
            min_clearance=np.full((b_size, n), np.inf),
            travelled=np.zeros((b_size, n)),
            next_check=np.zeros((b_size, n, max(n_obstacles, 1), 2)),
            sweep=np.stack(
                (np.zeros(shape), np.full(shape, np.nan), *([np.zeros(shape)] * 2)), axis=-1
            ),
            pair_due=np.zeros((b_size, n, n)),
            near_t=np.full((b_size, n, max(n_obstacles, 1)), np.nan),
            near_k=np.full((b_size, n, max(n_obstacles, 1)), -2, dtype=np.int64),
            pc_dir=np.full((b_size, n, max(n_obstacles, 1), 5), np.nan),
            fp_dir=np.full((b_size, n, max(n_obstacles, 1), 9), np.nan),
            next_min=np.zeros((b_size, n, max(n_obstacles, 1))),
            blk_pose=np.zeros((b_size, n, BLOCK_STEPS, 3)),
            blk_trav=np.zeros((b_size, n, BLOCK_STEPS)),
            blk_n=np.zeros((b_size, 1), dtype=np.int64),
            blk_work=np.zeros((b_size, n, max(n_obstacles, 1), WORK_SLOTS)),
            progress_x=np.array(x, dtype=np.float64),
            progress_y=np.array(y, dtype=np.float64),
            progress_t=np.zeros((b_size, n)),
            stalled_s=np.zeros((b_size, n)),
            goal_d=np.full((b_size, n), np.inf),
            settled=np.zeros((b_size, n), dtype=bool),
            settled_t=np.zeros((b_size, n)),
            shape_prev=np.full(b_size, -1, dtype=np.int64),
            mode_prev=np.zeros(b_size, dtype=np.int64),
            avoid_s=np.zeros(b_size),
            window_t=np.full(b_size, np.nan),
            n_windows=np.zeros(b_size, dtype=np.int64),
            settle=np.full((b_size, EVENT_CAPACITY, n), np.nan),
            n_events=np.zeros(b_size, dtype=np.int64),
            event_t=np.full((b_size, EVENT_CAPACITY), np.nan),
            event_on=np.zeros((b_size, EVENT_CAPACITY), dtype=bool),
            vehicle=vehicle_records(shape),
            d_at=np.full((b_size, n, len(D_SAMPLE_TIMES_S)), np.nan),
            min_fp=np.full(shape, np.inf),
        )

    def copy(self) -> RunStats:
        """A copy of every array."""
        return self._replace(**{k: v.copy() for k, v in self._asdict().items()})


class MonitorWorld(NamedTuple):
    """The true obstacles as the monitor sees them, per member.

    ``enclosing`` ``(B, K, 5)`` enclosing ellipses (``a ≥ b``; culling and clearances)
    with ``rot`` ``(B, K, 2)`` the cosine and sine of their orientation, ``count``
    ``(B,)``; ``prim`` ``(B, K, 3)`` the exact primitive of obstacle ``k``:
    kind (:data:`PRIM_ELLIPSE` / :data:`PRIM_POLYGON`), first index and count in
    ``ellipses`` ``(B, Me, 5)`` or ``edges`` ``(B, Ms, 4)``.
    """

    enclosing: FloatArray
    rot: FloatArray
    n_obstacles: IntArray
    prim: IntArray
    ellipses: FloatArray
    edges: FloatArray


class MonitorParams(NamedTuple):
    """The monitor's settings (``outcome.*``, the footprint and ``M_v``).

    ``conv_d``, ``conv_etheta``: the convergence band [m, rad]; ``d_at_k`` the steps
    at which ``d_at`` samples ``d`` (−1: after the run's end).
    """

    goal_tolerance: float
    node_tolerance: float
    deadlock_window: float
    progress: float
    margin: float
    length: float
    width: float
    rear_overhang: float
    fp_radius: float
    conv_d: float
    conv_etheta: float
    d_at_k: IntArray


def monitor_world(worlds: Sequence[World]) -> MonitorWorld:
    """The batch's obstacles as :class:`MonitorWorld` (zero-padded to the largest member)."""
    b_size = len(worlds)
    k_max = max([w.enclosing.shape[0] for w in worlds] + [1])
    e_max = max([w.ellipses.shape[0] for w in worlds] + [1])
    s_max = max([w.segments.shape[0] for w in worlds] + [1])
    enclosing = np.zeros((b_size, k_max, 5))
    enclosing[..., 2:4] = 1.0  # padding: unit circles, never read (count)
    prim = np.zeros((b_size, k_max, 3), dtype=np.int64)
    ellipses, edges = np.zeros((b_size, e_max, 5)), np.zeros((b_size, s_max, 4))
    for b, world in enumerate(worlds):
        n_k = world.enclosing.shape[0]
        enclosing[b, :n_k] = world.enclosing
        ellipses[b, : world.ellipses.shape[0]] = world.ellipses
        edges[b, : world.segments.shape[0]] = world.segments
        e_idx = 0
        for k in range(n_k):
            own = np.flatnonzero(world.segment_group == k)
            if own.size:  # a rectangle or polygon: its edges, in order
                prim[b, k] = (PRIM_POLYGON, own[0], own.size)
            else:  # a circle or ellipse: the next analytic ellipse
                prim[b, k] = (PRIM_ELLIPSE, e_idx, 1)
                e_idx += 1
    count = np.asarray([w.enclosing.shape[0] for w in worlds], dtype=np.int64)
    rot = np.stack((np.cos(enclosing[..., 4]), np.sin(enclosing[..., 4])), axis=-1)
    return MonitorWorld(enclosing, rot, count, prim, ellipses, edges)


@jit(inline=True)
def _quad(
    fp: FloatArray, fp_step: IntArray, k: int, i: int, x: float, y: float, th: float,
    mp: MonitorParams,
) -> np.ndarray:  # fmt: skip
    """Vehicle ``i``'s footprint at step ``k`` in ``fp[i]`` (computed once per step)."""
    if fp_step[i] != k:
        footprint_into(fp[i], x, y, th, mp.length, mp.width, mp.rear_overhang)
        fp_step[i] = k
    quad: np.ndarray = fp[i]
    return quad


@jit(inline=True)
def monitor_poses(
    k: int,
    t: float,
    dt: float,
    x: FloatArray,
    y: FloatArray,
    th: FloatArray,
    r_int: FloatArray,
    pair_min: FloatArray,
    pair_touching: BoolArray,
    pair_contacts: IntArray,
    touching: BoolArray,
    obstacle_contacts: IntArray,
    min_clearance: FloatArray,
    travelled: FloatArray,
    next_check: FloatArray,
    t_collision: float,
    below_r_int_s: float,
    below_margin_s: float,
    min_pair_margin: float,
    enclosing: FloatArray,
    rot: FloatArray,
    n_obs: int,
    prim: IntArray,
    ellipses: FloatArray,
    edges: FloatArray,
    mp: MonitorParams,
    fp: FloatArray,
    fp_step: IntArray,
    bounds: tuple[
        FloatArray,
        FloatArray,
        IntArray,
        FloatArray,
        FloatArray,
        FloatArray,
        tuple[FloatArray, FloatArray, IntArray, IntArray, FloatArray, IntArray],
        tuple[FloatArray, FloatArray, FloatArray, IntArray, FloatArray, FloatArray, FloatArray],
    ],
) -> tuple[float, float, float, float]:
    """Pairs, contacts and clearances of one member at the poses of step ``k`` (time ``t``).

    Every array is the member's row of a :class:`RunStats` / :class:`MonitorWorld` field
    (``x, y, th, r_int`` ``(N,)``, ``pair_*`` ``(N, N)``, …), taken by name: a compiled
    function reading record fields at every step pays for each access.  The member's
    scalar fields come in and go out as values: returns ``(t_collision, below_r_int_s,
    below_margin_s, min_pair_margin)``.  ``fp`` ``(N, 4, 2)`` / ``fp_step`` ``(N,)``
    hold this step's footprints.

    Contacts and the time below ``M_v`` are decided at every step; the smallest
    clearances wait for :func:`monitor_block`, which looks at the poses of
    :data:`BLOCK_STEPS` steps at once (this function stores each step's poses and calls
    it when the block is full).  Within reach of an obstacle, a supporting line of the
    (convex hull of the) obstacle along the direction of the closest points of the last
    exact answer bounds the clearance from below, and the distance to that answer's
    nearest obstacle point from above; an exact answer is computed only where the bounds
    cannot decide.  ``bounds = (min_fp, near_t, near_k, pc_dir, fp_dir, spare,
    pairs, block)`` (one argument: a call of more than 30 arguments cannot
    be inlined), ``min_fp`` ``(N,)`` the smallest footprint clearances; ``pairs =
    (min_pair, pair_next, pair_list, pair_listed, pair_from, pair_cells)``: ``min_pair``
    ``(1,)`` the fleet's smallest pair distance, then the member's rows of those
    :class:`RunStats` fields; ``pc_dir`` / ``fp_dir`` ``(N, K, 5)`` / ``(N, K, 9)``: the line
    ``(ux, uy, h)`` and nearest point of the last exact answer (NaN: none) of the point
    and of the footprint (:class:`RunStats`); ``near_k`` the step of the last exact point
    clearance (Newton restarts from its answer when it was the previous step); ``spare``
    ``(4, 2)`` scratch;
    ``block = (next_min, blk_pose, blk_trav, blk_n, blk_work, sweep, pair_due)`` the
    member's rows of those :class:`RunStats` fields.
    """
    min_fp, near_t, near_k, pc_dir, fp_dir, spare, pairs, block = bounds
    min_pair, pair_next, pair_list, listed, pair_from, cells = pairs
    n = x.shape[0]
    contact = False
    below = False
    reach = 2.0 * mp.fp_radius
    # a large fleet keeps only the fleet's smallest distance: a pair is looked at again
    # only once the two have travelled far enough, together, to close on what matters
    # (the fleet's minimum, R_int, its smallest margin, a contact)
    skipping = n > PAIR_VEHICLES_MAX
    sweep, pair_due = block[5], block[6]
    # the poses wait for the look at the smallest clearances (monitor_block); what each
    # vehicle's corners can have swept since the start: the path plus R times the turn
    blk_pose, blk_trav, blk_n = block[1], block[2], block[3]
    slot = blk_n[0]
    since = 0.0  # the longest path since the pairs were listed
    for i in range(n):
        blk_pose[i, slot, 0], blk_pose[i, slot, 1], blk_pose[i, slot, 2] = x[i], y[i], th[i]
        blk_trav[i, slot] = travelled[i]
        if sweep[i, 1] == sweep[i, 1]:
            sweep[i, 0] += abs(wrap_to_pi(th[i] - sweep[i, 1]))
        sweep[i, 1] = th[i]
        sweep[i, 3] = travelled[i] + mp.fp_radius * sweep[i, 0]
        since = max(since, travelled[i] - pair_from[i])
    blk_n[0] = slot + 1
    # which pairs: every pair (a small fleet, or a large one's first step), or those of
    # the list, made again (before any is looked at) once some vehicle may have closed in
    if skipping and listed[0] >= 0 and 2.0 * since >= PAIR_HORIZON_M:
        _list_pairs(x, y, r_int, travelled, reach, min_pair[0], min_pair_margin, pair_touching,
                    pair_list, listed, pair_from, cells)  # fmt: skip
    every = not skipping or listed[0] < 0
    count = n * (n - 1) // 2 if every else listed[0]
    i, j = 0, 0
    for q in range(count):
        if not every:
            i, j = pair_list[q] // n, pair_list[q] % n
        else:  # the next pair of the upper triangle, row by row
            j += 1
            if j >= n:
                i += 1
                j = i + 1
        moved = travelled[i] + travelled[j]
        if skipping and moved < pair_next[i, j]:
            continue
        dx, dy = x[j] - x[i], y[j] - y[i]
        d2 = dx * dx + dy * dy  # square roots only where a minimum can change
        r = min(r_int[i], r_int[j])
        if d2 < pair_min[i, j] * pair_min[i, j]:
            pair_min[i, j] = np.sqrt(d2)
            min_pair[0] = min(min_pair[0], pair_min[i, j])
        lim = r + min_pair_margin
        if lim == np.inf or (lim > 0.0 and d2 < lim * lim):
            min_pair_margin = min(min_pair_margin, np.sqrt(d2) - r)
        if d2 < r * r:
            below = True
        if skipping:
            lim = max(min_pair[0], r + min_pair_margin, r, reach)
            if d2 > lim * lim:
                pair_next[i, j] = moved + (np.sqrt(d2) - lim)
        touch = False  # a contact: once what both corners swept can close the gap
        swept = sweep[i, 3] + sweep[j, 3]
        if d2 <= reach * reach and swept >= pair_due[i, j]:
            gap = quads_gap(
                _quad(fp, fp_step, k, i, x[i], y[i], th[i], mp),
                _quad(fp, fp_step, k, j, x[j], y[j], th[j], mp),
            )
            touch = gap <= 0.0
            pair_due[i, j] = swept + gap
        if touch and not pair_touching[i, j]:
            pair_contacts[i, j] += 1
        pair_touching[i, j] = touch
        contact = contact or touch
    if skipping and listed[0] < 0:  # the first step: listed from every pair's distance
        _list_pairs(x, y, r_int, travelled, reach, min_pair[0], min_pair_margin, pair_touching,
                    pair_list, listed, pair_from, cells)  # fmt: skip
    if below:
        below_r_int_s += dt
    near_margin = False
    for i in range(n):
        xi, yi = x[i], y[i]
        swept = sweep[i, 3]
        touch = False
        if swept < sweep[i, 2]:  # no obstacle due: no contact, not within M_v
            touching[i] = False
            continue
        for o in range(n_obs):
            chk = next_check[i, o]
            near_p, near_q = swept >= chk[0], swept >= chk[1]
            if not (near_p or near_q):
                continue  # cannot have come within M_v, or within reach of a contact, yet
            c, s = rot[o, 0], rot[o, 1]
            lb = ellipse_lower_bound(xi, yi, enclosing[o], c, s)
            pcd, fpd = pc_dir[i, o], fp_dir[i, o]
            # -- the reference point's clearance to the enclosing ellipse (convex) against
            # M_v: the supporting line of the last exact answer bounds it from below, the
            # distance to that answer's nearest point from above
            if near_p and lb >= mp.margin:
                chk[0] = swept + (lb - mp.margin)
            elif near_p:
                lbp, ubp = -np.inf, np.inf
                if pcd[0] == pcd[0]:
                    lbp = pcd[0] * xi + pcd[1] * yi - pcd[2]
                    ubp = float(norm(xi - pcd[3], yi - pcd[4]))
                if pcd[0] != pcd[0] or (lbp < mp.margin <= ubp):  # undecided: exact, now
                    lbp = point_clearance(xi, yi, enclosing[o], c, s, near_t[i], near_k[i], o, k,
                                          pcd)  # fmt: skip
                    min_clearance[i] = min(min_clearance[i], lbp)
                    near_margin = near_margin or lbp < mp.margin
                else:
                    near_margin = near_margin or ubp < mp.margin
                chk[0] = swept + max(lbp - mp.margin, 0.0)
            if not near_q:
                continue
            # -- contact of the footprint with the true obstacle: the same, on the corners
            # (those of the last exact answer moved with the vehicle, then its own)
            lbq = lb - mp.fp_radius  # the footprint lies within R of the reference point
            if lbq <= 0.0 and fpd[0] == fpd[0]:
                lbq = corner_shift(fpd, xi, yi, th[i], mp.fp_radius)
            if lbq > 0.0:
                chk[1] = swept + lbq
                continue
            quad = _quad(fp, fp_step, k, i, xi, yi, th[i], mp)
            if fpd[0] != fpd[0]:
                lbq = footprint_clearance(quad, o, prim, ellipses, edges, fpd)
                anchor_pose(fpd, quad, xi, yi, th[i])
                min_fp[i] = min(min_fp[i], lbq)
                touch = touch or lbq == 0.0
            else:
                lbq = corner_bound(quad, fpd)
                if lbq <= 0.0 and not touch:  # possible: the exact test
                    if prim[o, 0] == PRIM_ELLIPSE:
                        touch = quad_hits_ellipse(quad, ellipses[prim[o, 1]])
                    else:
                        touch = quad_hits_polygon(quad, edges, prim[o, 1], prim[o, 2])
            chk[1] = swept + max(lbq, 0.0)
        due = np.inf  # the first of this vehicle's next looks
        for o in range(n_obs):
            due = min(due, next_check[i, o, 0], next_check[i, o, 1])
        sweep[i, 2] = due
        if touch and not touching[i]:
            obstacle_contacts[i] += 1
        touching[i] = touch
        contact = contact or touch
    if near_margin:
        below_margin_s += dt
    if contact and t_collision == np.inf:
        t_collision = t
    if blk_n[0] == BLOCK_STEPS:
        monitor_block(n, enclosing, rot, n_obs, prim, ellipses, edges, min_clearance, min_fp,
                      near_t, near_k, pc_dir, fp_dir, spare, block, mp)  # fmt: skip
    return t_collision, below_r_int_s, below_margin_s, min_pair_margin


@jit(nrt=False)
def _list_pairs(
    x: FloatArray,
    y: FloatArray,
    r_int: FloatArray,
    travelled: FloatArray,
    reach: float,
    min_pair: float,
    min_pair_margin: float,
    pair_touching: BoolArray,
    pair_list: IntArray,
    listed: IntArray,
    pair_from: FloatArray,
    cells: IntArray,
) -> None:
    """The pairs of a large fleet that :func:`monitor_poses` looks at until the next list.

    Every threshold a pair is compared with (the fleet's smallest distance, the pair's
    ``R_int`` plus the smallest margin, ``R_int``, the contact reach) is at most ``lim``
    below and only falls; a pair farther apart than ``lim + PAIR_HORIZON_M`` cannot come
    within any of them before one of the two has travelled half the horizon, when the
    list is made again.  The pairs within it are found on a grid of cells of that size
    (:func:`formnav.model.geometry.grid_sort_into`, ``O(N log N)``); all pairs while
    ``lim`` or a position is not finite.
    """
    n = x.shape[0]
    r_max = 0.0
    finite = True
    for i in range(n):
        r_max = max(r_max, r_int[i])
        finite = finite and np.isfinite(x[i]) and np.isfinite(y[i])
    span = max(min_pair, r_max + min_pair_margin, r_max, reach) + PAIR_HORIZON_M
    for q in range(max(listed[0], 0)):  # pairs that leave the list are not in contact
        i, j = pair_list[q] // n, pair_list[q] % n
        dx, dy = x[j] - x[i], y[j] - y[i]
        if pair_touching[i, j] and not dx * dx + dy * dy <= span * span:
            pair_touching[i, j] = False
    m = 0
    if not (finite and span < np.inf):
        for i in range(n):
            for j in range(i + 1, n):
                pair_list[m] = i * n + j
                m += 1
    else:
        keys, order = cells[0], cells[1]
        rows = grid_sort_into(x, y, span, keys, order)
        for i in range(n):
            for ddx in range(-1, 2):
                lo, hi = grid_column(keys, order, rows, i, ddx)
                for p in range(lo, hi):
                    j = order[p]
                    if j > i and m < pair_list.shape[0]:
                        dx, dy = x[j] - x[i], y[j] - y[i]
                        if dx * dx + dy * dy <= span * span:
                            pair_list[m] = i * n + j
                            m += 1
    listed[0] = m
    for i in range(n):
        pair_from[i] = travelled[i]


@jit(inline=True)
def monitor_progress(
    t: float,
    dt: float,
    x: FloatArray,
    y: FloatArray,
    th: FloatArray,
    v: FloatArray,
    gam: FloatArray,
    goal_d: FloatArray,
    travelled: FloatArray,
    progress_x: FloatArray,
    progress_y: FloatArray,
    progress_t: FloatArray,
    stalled_s: FloatArray,
    settled: BoolArray,
    settled_t: FloatArray,
    t_non_finite: float,
    t_deadlock: float,
    deadlock_s: float,
    mp: MonitorParams,
) -> tuple[float, float, float]:
    """Progress, settling and the fleet's deadlock state of one member after step ``t``.

    ``x, y, th, v, gam`` ``(N,)`` are the poses at ``t + dt`` and the commands applied
    over the step, ``goal_d`` this step's distances to goal and nodes; the other
    arrays are the member's rows of the :class:`RunStats` fields of the same names.
    Returns the member's ``(t_non_finite, t_deadlock, deadlock_s)``.
    """
    n = x.shape[0]
    quiet = True
    stalled_any = False
    finite = True
    for i in range(n):
        finite = finite and finite6(x[i], y[i], th[i], v[i], gam[i], goal_d[i])
        travelled[i] += abs(v[i]) * dt
        ex, ey = x[i] - progress_x[i], y[i] - progress_y[i]
        if ex * ex + ey * ey >= mp.progress * mp.progress:
            progress_x[i], progress_y[i], progress_t[i] = x[i], y[i], t
        tol = mp.goal_tolerance if i == 0 else mp.node_tolerance
        now_settled = goal_d[i] < tol
        settled[i] = now_settled
        if not now_settled:
            settled_t[i] = t + dt
        stalled = not now_settled and t + dt - progress_t[i] >= mp.deadlock_window
        if stalled:
            stalled_s[i] += dt
        quiet = quiet and (now_settled or stalled)
        stalled_any = stalled_any or stalled
    if not finite and t_non_finite == np.inf:
        t_non_finite = t
    if quiet and stalled_any:
        deadlock_s += dt
        if t_deadlock == np.inf:
            t_deadlock = t + dt
    else:
        t_deadlock = np.inf
    return t_non_finite, t_deadlock, deadlock_s


@jit(inline=True)
def tally_member(
    k: int,
    t: float,
    dt: float,
    shape: int,
    mode: int,
    goal_d: FloatArray,
    settle: FloatArray,
    vt: np.ndarray,
    event_t: FloatArray,
    event_on: BoolArray,
    shape_prev: int,
    mode_prev: int,
    window_t: float,
    n_windows: int,
    n_events: int,
    avoid_s: float,
    mp: MonitorParams,
) -> tuple[int, int, float, int, int, float]:
    """A member's reconfiguration windows and avoidance events at step ``k`` (time ``t``).

    ``shape`` / ``mode``: the shape in force and the leader's mode after this step's
    behaviour stage (what the log records); ``goal_d`` still holds the last step's
    distances.  A change of shape closes the open window — each follower's settling
    time is its last entry into ``d < mp.conv_d`` for good, NaN if it is
    outside at the window's end — and opens one at ``t``; ``vt`` holds the member's
    :data:`VEHICLE_TALLY` records (their ``settle_from``).  Returns the member's
    ``(shape_prev, mode_prev, window_t, n_windows, n_events, avoid_s)``.
    """
    if k > 0 and shape != shape_prev:
        if window_t == window_t:
            close_window(goal_d, settle, vt, window_t, n_windows, mp.conv_d)
            n_windows += 1
        window_t = t
        for i in range(vt.shape[0]):
            vt[i]["settle_from"] = t
    if mode != mode_prev:
        if n_events < event_t.shape[0]:
            event_t[n_events], event_on[n_events] = t, mode == 1
        n_events += 1
    if mode == 1:
        avoid_s += dt
    return shape, mode, window_t, n_windows, n_events, avoid_s


@jit(inline=True)
def close_window(
    goal_d: FloatArray,
    settle: FloatArray,
    vt: np.ndarray,
    window_t: float,
    w: int,
    tol: float,
) -> None:
    """Settling times of the window opened at ``window_t`` into ``settle[w]`` (if it has room)."""
    if w >= settle.shape[0]:
        return
    for i in range(1, goal_d.shape[0]):
        settle[w, i] = vt[i]["settle_from"] - window_t if goal_d[i] < tol else np.nan


@jit(inline=True)
def tally_vehicle(
    i: int,
    k: int,
    t: float,
    dt: float,
    x: float,
    y: float,
    d: float,
    etheta: float,
    ey: float,
    gamma: float,
    gamma_raw: float,
    v: float,
    v_raw: float,
    psi: float,
    stopped: bool,
    feasible: bool,
    g_max: float,
    v_min: float,
    v_max: float,
    vt: np.ndarray,
    d_at: FloatArray,
    mp: MonitorParams,
    t_non_finite: float,
    sample: int,
) -> float:
    """Vehicle ``i``'s metrics at step ``k`` from the values the run log records for it.

    ``vt`` ``(N,)``: the member's :data:`VEHICLE_TALLY` records (a row of
    :attr:`RunStats.vehicle`), ``d_at`` ``(N, 4)`` its row of :attr:`RunStats.d_at`;
    ``sample``: the ``d_at`` sample this step is (:func:`sample_index`; −1: none).
    Returns the member's ``t_non_finite`` (set at the first non-finite value).
    """
    if not finite6(d, etheta, ey, gamma_raw, v_raw, psi):
        t_non_finite = min(t_non_finite, t)
    r = vt[i]  # the vehicle's record: every field at a fixed offset from one address
    r["last_d"], r["last_etheta"], r["last_ey"] = d, etheta, ey
    r["max_d"] = max(r["max_d"], d)
    r["max_gamma"] = max(r["max_gamma"], abs(gamma))
    pg = r["prev_gamma"]
    if pg == pg:
        r["max_gamma_step"] = max(r["max_gamma_step"], abs(gamma - pg))
    r["prev_gamma"] = gamma
    r["max_v"] = max(r["max_v"], v)
    r["min_psi"] = min(r["min_psi"], psi)
    if abs(gamma_raw) >= g_max:
        r["gamma_sat"] += 1
    if v_raw <= v_min or v_raw >= v_max:
        r["v_sat"] += 1
    if psi == 0.0:
        r["psi_zero"] += 1
    if not feasible:
        r["infeasible"] += 1
    lx = r["last_x"]
    if lx == lx:  # (a square root, not hypot: the chord of one step cannot overflow)
        dx, dy = x - lx, y - r["last_y"]
        r["path"] += np.sqrt(dx * dx + dy * dy)
    r["last_x"], r["last_y"] = x, y
    inside = d < mp.conv_d and abs(etheta) < mp.conv_etheta
    r["inside"] = inside
    if not inside:
        r["conv_from"] = (k + 1) * dt
    if stopped and v == 0.0 and r["stop_t"] == np.inf:
        r["stop_t"] = t
    if inside and not r["after"]:
        r["after"] = True
    if r["after"]:
        r["after_n"] += 1
        r["after_d2"] += d * d
        r["after_e2"] += etheta * etheta
        r["after_dmax"] = max(r["after_dmax"], d)
        r["after_emax"] = max(r["after_emax"], abs(etheta))
    if d >= mp.conv_d:
        r["settle_from"] = (k + 1) * dt
    if sample >= 0:
        d_at[i, sample] = d
    return t_non_finite


@jit(inline=True)
def finite6(a: float, b: float, c: float, d: float, e: float, f: float) -> bool:
    """Whether all six values are finite (``x − x`` is 0 when ``x`` is, NaN otherwise)."""
    zero: bool = (a - a) + (b - b) + (c - c) + (d - d) + (e - e) + (f - f) == 0.0
    return zero


@jit(inline=True)
def sample_index(k: int, d_at_k: IntArray) -> int:
    """Which of the ``d_at`` samples step ``k`` is (−1: none)."""
    for w in range(d_at_k.shape[0]):
        if k == d_at_k[w]:
            return w
    return -1


@jit(nrt=False)
def point_clearance(
    x: float, y: float, e: FloatArray, c: float, s: float, near_t: FloatArray,
    near_k: IntArray, o: int, k: int | np.int64, pcd: FloatArray,
) -> float:  # fmt: skip
    """Signed distance of ``(x, y)`` to the enclosing ellipse ``e`` (``a ≥ b``) at step ``k``.

    Compiled on its own, not inlined (called only where the bounds cannot decide, it
    would only lengthen the loop's compilation).  Newton from the last answer when it
    was the previous step's (``near_t[o]``,
    ``near_k[o]``), else from the usual start; inside, every start, as the selection
    does.  Stores the supporting line and nearest point in ``pcd`` (NaN inside).
    """
    cx, cy, a, b = e[0], e[1], e[2], e[3]
    du, dw = (x - cx) * c + (y - cy) * s, -(x - cx) * s + (y - cy) * c
    if (du / a) ** 2 + (dw / b) ** 2 <= 1.0:
        near_t[o], near_k[o], pcd[0] = np.nan, -2, np.nan
        return ellipse_signed_distance(x, y, (cx, cy, a, b, e[4]), True)
    warm = near_k[o] == k - 1 and near_t[o] == near_t[o]
    start = near_t[o] if warm else np.arctan2(a * abs(dw), b * abs(du))
    t, dist = newton_point(
        abs(du), abs(dw), a, b, start, WARM_ITERATIONS if warm else NEWTON_ITERATIONS
    )
    near_t[o], near_k[o] = t, k
    lu, lw = np.copysign(a * np.cos(t), du), np.copysign(b * np.sin(t), dw)
    sx, sy = cx + c * lu - s * lw, cy + s * lu + c * lw
    if dist > 0.0:
        ux, uy = (x - sx) / dist, (y - sy) / dist
        pcd[0], pcd[1], pcd[2], pcd[3], pcd[4] = ux, uy, ux * sx + uy * sy, sx, sy
    else:
        pcd[0] = np.nan
    return dist


@jit(nrt=False)
def footprint_clearance(
    quad: FloatArray, o: int, prim: IntArray, ellipses: FloatArray, edges: FloatArray,
    fpd: FloatArray,
) -> float:  # fmt: skip
    """Exact distance of the footprint ``quad`` to obstacle ``o`` (0: contact).

    Stores in ``fpd`` the direction of the closest points, the obstacle's support along
    it (its vertices' for a polygon, convex or not) and its closest point (NaN: contact).
    """
    if prim[o, 0] == PRIM_ELLIPSE:
        gap, fx, fy, ox, oy = quad_ellipse_nearest(quad, ellipses[prim[o, 1]])
    else:
        gap, fx, fy, ox, oy = quad_polygon_nearest(quad, edges, prim[o, 1], prim[o, 2])
    if gap <= 0.0:
        fpd[0] = np.nan
        return gap
    ux, uy = (fx - ox) / gap, (fy - oy) / gap
    h = ux * ox + uy * oy
    if prim[o, 0] != PRIM_ELLIPSE:
        for m in range(prim[o, 1], prim[o, 1] + prim[o, 2]):
            h = max(h, ux * edges[m, 0] + uy * edges[m, 1])
    fpd[0], fpd[1], fpd[2], fpd[3], fpd[4] = ux, uy, h, ox, oy
    return gap


@jit(inline=True)
def corner_bound(quad: FloatArray, fpd: FloatArray) -> float:
    """A lower bound of the footprint's clearance: its corners on the line of the answer ``fpd``."""
    lb = np.inf
    for m in range(4):
        lb = min(lb, fpd[0] * quad[m, 0] + fpd[1] * quad[m, 1])
    bound: float = lb - fpd[2]
    return bound


@jit(inline=True)
def ellipse_lower_bound(x: float, y: float, e: FloatArray, c: float, s: float) -> float:
    """A lower bound of the distance of ``(x, y)`` to the ellipse ``e`` (``a ≥ b``).

    ``c, s``: cosine and sine of its orientation.  The larger of two: the centre's
    distance less ``a``, and ``b (ρ − 1)`` with ``ρ`` the normalised radius (the map to
    the unit circle stretches by at most ``1/b``).  A bound of the distance from outside
    only (it is positive there); inside, where the signed distance is negative, it is
    not one.
    """
    a, b = e[2], e[3]
    du, dw = (x - e[0]) * c + (y - e[1]) * s, -(x - e[0]) * s + (y - e[1]) * c
    rho = np.sqrt((du / a) ** 2 + (dw / b) ** 2)
    lb: float = max(np.sqrt(du * du + dw * dw) - a, b * (rho - 1.0))
    return lb


@jit(inline=True)
def anchor_pose(fpd: FloatArray, quad: FloatArray, x: float, y: float, th: float) -> None:
    """Store in ``fpd[5:9]`` the pose of the exact answer just stored and its corners' bound."""
    if fpd[0] == fpd[0]:
        fpd[5], fpd[6], fpd[7] = x, y, th
        fpd[8] = corner_bound(quad, fpd)


@jit(inline=True)
def corner_shift(fpd: FloatArray, x: float, y: float, th: float, fp_radius: float) -> float:
    """A lower bound of the footprint's clearance at ``(x, y, θ)`` from the exact answer ``fpd``.

    The answer's supporting line, moved with the reference point: every corner moves by
    the translation plus at most ``fp_radius · |Δθ|`` for the turn.
    """
    turn = abs(wrap_to_pi(th - fpd[7]))
    lb: float = fpd[8] + fpd[0] * (x - fpd[5]) + fpd[1] * (y - fpd[6]) - fp_radius * turn
    return lb


@jit(nrt=False)
def monitor_block(
    n: int, enclosing: FloatArray, rot: FloatArray, n_obs: int, prim: IntArray,
    ellipses: FloatArray, edges: FloatArray, min_clearance: FloatArray, min_fp: FloatArray,
    near_t: FloatArray, near_k: IntArray, pc_dir: FloatArray, fp_dir: FloatArray,
    spare: FloatArray,
    block: tuple[FloatArray, FloatArray, FloatArray, IntArray, FloatArray, FloatArray, FloatArray],
    mp: MonitorParams,
) -> None:  # fmt: skip
    """The smallest clearances over the ``blk_n`` steps stored by :func:`monitor_poses`.

    Every step of the block is ruled out by a bound or evaluated (exact to
    :data:`TIE_M`).  For each vehicle and each obstacle within reach of its smallest
    clearances so far (a skip on the path length), pass 1 bounds the block's steps by the
    last exact answer (its supporting line; for the footprint, less the most its corners
    can have turned about the reference point since, ``fp_radius · |Δθ|``,
    :func:`corner_shift`).  A clearance these bounds cannot rule out is evaluated exactly
    at the block's last pose.  Pass 2 holds the block's other steps, walking back from
    the last one, against the bounds of the nearest exact answer after them: a step not
    ruled out gets a second bound (its own corners on the line; for the reference point,
    :func:`ellipse_lower_bound`), then an exact answer, which bounds the steps before it.
    A walk back towards a minimum inside the block meets a new minimum at every step,
    and evaluates each (a block in which the vehicle moves away from where it came
    closest, such as a run's first): after :data:`BEST_FIRST_AFTER` exact answers of
    one clearance its steps left go best first (``_best_first_point``,
    ``_best_first_footprint``).  Two passes, so that every step is held against the
    smallest value of the block's last poses over all obstacles.

    Called when the block is full, and at the end of a call of the loop
    (``flush_each_call``) or by :func:`formnav.sim.engine.flush`.  Compiled on its own,
    not inlined: called once per block, and it would only lengthen the loop's
    compilation.  ``block = (next_min, blk_pose, blk_trav, blk_n, blk_work, sweep, pair_due)``.
    """
    next_min, blk_pose, blk_trav, blk_n, work = block[0], block[1], block[2], block[3], block[4]
    m = blk_n[0]
    blk_n[0] = 0
    if m == 0:
        return
    for i in range(n):
        xe, ye, te = blk_pose[i, m - 1, 0], blk_pose[i, m - 1, 1], blk_pose[i, m - 1, 2]
        trav_e = blk_trav[i, m - 1]
        span = trav_e - blk_trav[i, 0]
        # pass 1: exact clearances at the block's last pose, where they can matter
        for o in range(n_obs):
            work[i, o, 0] = 0.0
            if trav_e < next_min[i, o]:
                continue
            c, s = rot[o, 0], rot[o, 1]
            lb = ellipse_lower_bound(xe, ye, enclosing[o], c, s)
            reach = max(min_clearance[i], min_fp[i] + mp.fp_radius)
            if lb - span >= reach:  # no step of the block within reach either
                next_min[i, o] = trav_e + (lb - reach)
                continue
            pcd, fpd = pc_dir[i, o], fp_dir[i, o]
            # the last exact answers' bounds over the block's steps: the same supporting
            # lines, less what the footprint turned since its answer
            lbp, lbq = -np.inf, -np.inf
            if pcd[0] == pcd[0]:
                lbp = np.inf
                for j in range(m):
                    lbp = min(lbp, pcd[0] * blk_pose[i, j, 0] + pcd[1] * blk_pose[i, j, 1])
                lbp -= pcd[2]
            if fpd[0] == fpd[0]:
                lbq = np.inf
                for j in range(m):
                    xj, yj, tj = blk_pose[i, j, 0], blk_pose[i, j, 1], blk_pose[i, j, 2]
                    lbq = min(lbq, corner_shift(fpd, xj, yj, tj, mp.fp_radius))
            flags = 0.0
            if not lbp >= min_clearance[i] - TIE_M:  # a step may be a new minimum: look
                dist = point_clearance(xe, ye, enclosing[o], c, s, near_t[i], near_k[i], o,
                                       np.int64(-2), pcd)  # fmt: skip
                min_clearance[i] = min(min_clearance[i], dist)
                flags += 1.0
            if not lbq >= min_fp[i] - TIE_M:
                footprint_into(spare, xe, ye, te, mp.length, mp.width, mp.rear_overhang)
                gap = footprint_clearance(spare, o, prim, ellipses, edges, fpd)
                anchor_pose(fpd, spare, xe, ye, te)
                min_fp[i] = min(min_fp[i], gap)
                flags += 2.0
            # what pass 2 looks at: 1 the point's clearance, 2 the footprint's, 3 both
            work[i, o, 0] = flags
        # pass 2: the block's other steps, from the last one back: each ruled out by the
        # bounds of the nearest exact answer after it, or evaluated exactly (its answer
        # then bounds the steps before it).  Walking back towards a minimum inside the
        # block, every step is lower than the last and evaluated: after
        # BEST_FIRST_AFTER evaluations of a clearance, its steps left go best first
        # (``_best_first_point``, ``_best_first_footprint``)
        poses = blk_pose[i]
        for o in range(n_obs):
            flags = work[i, o, 0]
            if flags == 0.0:
                continue
            c, s = rot[o, 0], rot[o, 1]
            pc_own, fp_own = work[i, o, 1:6], work[i, o, 6:15]  # this pass's exact answers
            pca, fpa = pc_dir[i, o], fp_dir[i, o]
            point, foot = flags != 2.0, flags != 1.0  # what is still looked at
            streak_p, streak_f = 0, 0
            for j in range(m - 2, -1, -1):
                if not (point or foot):
                    break
                xj, yj, tj = poses[j, 0], poses[j, 1], poses[j, 2]
                if xj == xe and yj == ye and tj == te:
                    continue  # the last pose's own answer
                low = min_clearance[i] - TIE_M
                # -- the reference point's clearance to the enclosing ellipse
                looked = point and not (
                    pca[0] == pca[0] and pca[0] * xj + pca[1] * yj - pca[2] >= low
                )
                if looked and _point_look(xj, yj, enclosing[o], c, s, o, pc_own, min_clearance,
                                          i, near_t[i], near_k[i]):  # fmt: skip
                    if pc_own[0] == pc_own[0]:
                        pca = pc_own
                    streak_p += 1
                    if streak_p == BEST_FIRST_AFTER:
                        _best_first_point(poses, j, xe, ye, te, enclosing[o], c, s, o, pca,
                                          pc_own, min_clearance, i, near_t[i], near_k[i],
                                          blk_trav[i])  # fmt: skip
                        point = False
                if not foot:
                    continue
                # -- the footprint's clearance to the obstacle: the answer's line moved with
                # the vehicle less the turn's allowance, the step's own corners on the
                # line, then the exact distance
                if fpa[0] == fpa[0] and corner_shift(fpa, xj, yj, tj, mp.fp_radius) >= (
                    min_fp[i] - TIE_M
                ):
                    continue
                if not _footprint_look(xj, yj, tj, o, prim, ellipses, edges, fpa, fp_own, min_fp,
                                       i, spare, mp):  # fmt: skip
                    continue
                if fp_own[0] == fp_own[0]:
                    fpa = fp_own
                streak_f += 1
                if streak_f == BEST_FIRST_AFTER:
                    _best_first_footprint(poses, j, xe, ye, te, o, prim, ellipses, edges, fpa,
                                          fp_own, min_fp, i, spare, blk_trav[i], mp)  # fmt: skip
                    foot = False


@jit(inline=True)
def _point_look(
    x: float, y: float, e: FloatArray, c: float, s: float, o: int, pc_own: FloatArray,
    min_clearance: FloatArray, i: int, near_t: FloatArray, near_k: IntArray,
) -> bool:  # fmt: skip
    """One block step's point clearance, its line bound having failed: ruled out or evaluated.

    False: the crude bound (:func:`ellipse_lower_bound`; a bound only outside, exact for
    a circle) rules it out.  True: evaluated exactly into ``min_clearance[i]``, the
    answer in ``pc_own``.
    """
    crude = ellipse_lower_bound(x, y, e, c, s)
    if crude >= min_clearance[i] - TIE_M and crude > 0.0:
        return False
    dist = point_clearance(x, y, e, c, s, near_t, near_k, o, np.int64(-2), pc_own)
    min_clearance[i] = min(min_clearance[i], dist)
    return True


@jit(inline=True)
def _footprint_look(
    x: float, y: float, th: float, o: int, prim: IntArray, ellipses: FloatArray,
    edges: FloatArray, fpa: FloatArray, fp_own: FloatArray, min_fp: FloatArray, i: int,
    spare: FloatArray, mp: MonitorParams,
) -> bool:  # fmt: skip
    """One block step's footprint clearance, its moved-line bound having failed.

    False: its own corners on the line of the answer ``fpa`` rule it out
    (:func:`corner_bound`).  True: evaluated exactly into ``min_fp[i]``, the answer
    and its pose in ``fp_own``.
    """
    footprint_into(spare, x, y, th, mp.length, mp.width, mp.rear_overhang)
    if fpa[0] == fpa[0] and corner_bound(spare, fpa) >= min_fp[i] - TIE_M:
        return False
    gap = footprint_clearance(spare, o, prim, ellipses, edges, fp_own)
    anchor_pose(fp_own, spare, x, y, th)
    min_fp[i] = min(min_fp[i], gap)
    return True


@jit(inline=True)
def _best_first_point(
    poses: FloatArray, m: int, xe: float, ye: float, te: float, e: FloatArray, c: float,
    s: float, o: int, pca: FloatArray, pc_own: FloatArray, min_clearance: FloatArray,
    i: int, near_t: FloatArray, near_k: IntArray, sc: FloatArray,
) -> None:  # fmt: skip
    """The reference point's smallest clearance over the block's steps ``[0, m)``, best first.

    Each open step's lower bound in ``sc`` (``blk_trav[i]``: the path lengths are read in
    pass 1 only, and the next block writes them again; ``inf``: done) is the largest of
    the supporting lines of the exact answers so far (``pca`` the latest, ``pc_own``
    this pass's scratch).  The step with the smallest bound is ruled out by the crude
    bound or evaluated exactly, its line raising every open bound; until no open bound
    is below the smallest clearance.  Along a path the clearance is convex between
    passes, so a few tangents at the lowest bounds reach its minimum (cutting planes).
    """
    n_open, jb = _open_line(sc, poses, m, xe, ye, te, pca)
    while n_open > 0 and not sc[jb] >= min_clearance[i] - TIE_M:
        sc[jb] = np.inf
        n_open -= 1
        if _point_look(poses[jb, 0], poses[jb, 1], e, c, s, o, pc_own, min_clearance, i,
                       near_t, near_k):  # fmt: skip
            jb = _raise_line(sc, poses, m, pc_own)
        else:
            jb = _smallest(sc, m)


@jit(inline=True)
def _best_first_footprint(
    poses: FloatArray, m: int, xe: float, ye: float, te: float, o: int, prim: IntArray,
    ellipses: FloatArray, edges: FloatArray, fpa: FloatArray, fp_own: FloatArray,
    min_fp: FloatArray, i: int, spare: FloatArray, sc: FloatArray, mp: MonitorParams,
) -> None:  # fmt: skip
    """``_best_first_point`` for the footprint's smallest clearance to obstacle ``o``.

    Bounds: the answers' lines moved to each step's pose (:func:`corner_shift`), then the
    step's own corners on the latest line (:func:`corner_bound`), then the exact distance.
    """
    n_open, jb = _open_shift(sc, poses, m, xe, ye, te, fpa, mp.fp_radius)
    while n_open > 0 and not sc[jb] >= min_fp[i] - TIE_M:
        sc[jb] = np.inf
        n_open -= 1
        if not _footprint_look(poses[jb, 0], poses[jb, 1], poses[jb, 2], o, prim, ellipses,
                               edges, fpa, fp_own, min_fp, i, spare, mp):  # fmt: skip
            jb = _smallest(sc, m)
            continue
        if fp_own[0] == fp_own[0]:
            fpa = fp_own
        jb = _raise_shift(sc, poses, m, fp_own, mp.fp_radius)


@jit(inline=True)
def _open_line(
    sc: FloatArray, poses: FloatArray, m: int, xe: float, ye: float, te: float,
    pcd: FloatArray,
) -> tuple[int, int]:  # fmt: skip
    """Open the block's steps in ``sc``, each bounded by the line of the answer ``pcd``.

    Every step but the last pose (and repeats of it) opens, at the supporting line of
    the point's answer ``pcd`` (NaN: ``-inf``).  Returns how many are open, and the step
    of the smallest bound.
    """
    n_open, jb = 0, 0
    for j in range(m):
        if poses[j, 0] == xe and poses[j, 1] == ye and poses[j, 2] == te:
            sc[j] = np.inf  # the last pose's own answer
        else:
            n_open += 1
            sc[j] = -np.inf
            if pcd[0] == pcd[0]:
                sc[j] = pcd[0] * poses[j, 0] + pcd[1] * poses[j, 1] - pcd[2]
        if sc[j] < sc[jb]:
            jb = j
    return n_open, jb


@jit(inline=True)
def _open_shift(
    sc: FloatArray, poses: FloatArray, m: int, xe: float, ye: float, te: float,
    fpd: FloatArray, fp_radius: float,
) -> tuple[int, int]:  # fmt: skip
    """``_open_line`` for the footprint: the answer ``fpd`` moved to each step's pose.

    (:func:`corner_shift`.)
    """
    n_open, jb = 0, 0
    for j in range(m):
        if poses[j, 0] == xe and poses[j, 1] == ye and poses[j, 2] == te:
            sc[j] = np.inf
        else:
            n_open += 1
            sc[j] = -np.inf
            if fpd[0] == fpd[0]:
                sc[j] = corner_shift(fpd, poses[j, 0], poses[j, 1], poses[j, 2], fp_radius)
        if sc[j] < sc[jb]:
            jb = j
    return n_open, jb


@jit(inline=True)
def _raise_line(sc: FloatArray, poses: FloatArray, m: int, pcd: FloatArray) -> int:
    """Raise each open step's bound to the line of a fresh answer ``pcd`` (NaN: none).

    Returns the step of the smallest bound.
    """
    if pcd[0] != pcd[0]:
        return _smallest(sc, m)
    jb = 0
    for j in range(m):
        if sc[j] < np.inf:
            sc[j] = max(sc[j], pcd[0] * poses[j, 0] + pcd[1] * poses[j, 1] - pcd[2])
        if sc[j] < sc[jb]:
            jb = j
    return jb


@jit(inline=True)
def _raise_shift(
    sc: FloatArray, poses: FloatArray, m: int, fpd: FloatArray, fp_radius: float
) -> int:
    """``_raise_line`` for the footprint's answer ``fpd`` (:func:`corner_shift`)."""
    if fpd[0] != fpd[0]:
        return _smallest(sc, m)
    jb = 0
    for j in range(m):
        if sc[j] < np.inf:
            sc[j] = max(sc[j], corner_shift(fpd, poses[j, 0], poses[j, 1], poses[j, 2], fp_radius))
        if sc[j] < sc[jb]:
            jb = j
    return jb


@jit(inline=True)
def _smallest(sc: FloatArray, m: int) -> int:
    """The step of the smallest bound in ``sc[:m]``."""
    jb = 0
    for j in range(1, m):
        if sc[j] < sc[jb]:
            jb = j
    return jb
