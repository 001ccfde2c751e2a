"""The simulation's records: the state of a batch and what one step did.

:class:`FleetState` (the state at ``t``), :class:`StepRecord` (one step, ``(B, N)``
arrays) and :class:`Mode` (behaviour codes).  Both engines produce them and the
results layer (:mod:`formnav.results`) reads them; this module imports only the
records of the lower layers.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.behaviour.selection import AvoidState
from formnav.behaviour.switching import FormationState
from formnav.sensing.perception import TrackedObstacle, TrackStore
from formnav.sensing.stage import member_tracks
from formnav.sim.monitor import RunStats


class Mode(IntEnum):
    """Behaviour of a vehicle, stored as codes in ``(B, N)`` arrays."""

    TARGET = 0
    AVOID = 1


@dataclass(frozen=True, slots=True)
class StepRecord:
    """What happened during one step; every field is a ``(B, N)`` array.

    The pose is the state at the start of the step ``t``; ``v`` and ``gamma`` are
    the commands applied over ``[t, t + dt]``, after every limit.  ``h`` and
    ``l`` are the formation coordinates in force (0 for the leader), ``psi`` the
    penalty factor, ``nearest`` the distance to the nearest vehicle within
    ``R_ext`` (``inf`` if none), ``feasible`` the node condition ``1 − l cL > 0``
    and ``shape`` the index of the formation shape in force.  ``cycle`` ``(B, 5)``
    is the leader's limit-cycle ellipse (NaN before any avoidance) and ``m``
    ``(B,)`` its direction; the leader's ``mode`` says whether it is followed.
    """

    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v: FloatArray
    gamma: FloatArray
    v_raw: FloatArray
    gamma_raw: FloatArray
    mode: IntArray
    target_x: FloatArray
    target_y: FloatArray
    target_theta: FloatArray
    target_v: FloatArray
    target_c: FloatArray
    ex: FloatArray
    ey: FloatArray
    etheta: FloatArray
    d: FloatArray
    lyapunov: FloatArray
    psi: FloatArray
    nearest: FloatArray
    stopped: BoolArray
    h: FloatArray
    l: FloatArray
    feasible: BoolArray
    shape: IntArray
    cycle: FloatArray
    m: FloatArray


@dataclass(frozen=True, slots=True)
class FleetState:
    """State of B runs × N vehicles at time ``t``.

    Attributes
    ----------
    t : float
        Time [s], shared by the batch.
    k : int
        Step index.
    x, y, theta : (B, N) float arrays
        Rear-axle pose [m, m, rad], theta in ``(-π, π]``.
    v, gamma : (B, N) float arrays
        Commands applied over the previous step [m/s, rad] (the acceleration
        limit acts on ``v``; the leader's ``gamma`` gives ``ċL``).
    stopped : (B, N) bool array
        Stop rule latched (while the target stays static).
    formation : FormationState
    avoid : AvoidState
        The leaders' action selection.
    store : TrackStore
        The fleets' tracks ``(B, K, …)`` (``lidar`` perception; ``K = 0`` otherwise),
        updated by :func:`formnav.sensing.stage.sense_member` in both engines.
    stats : RunStats
        What the run monitor has accumulated so far (outcomes and safety margins,
        :mod:`formnav.sim.monitor`).
    """

    t: float
    k: int
    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v: FloatArray
    gamma: FloatArray
    stopped: BoolArray
    formation: FormationState
    avoid: AvoidState
    store: TrackStore
    stats: RunStats

    @property
    def tracks(self) -> tuple[tuple[TrackedObstacle, ...], ...]:
        """Obstacles detected by each batch member's fleet, as records (by id)."""
        return tuple(member_tracks(self.store, b) for b in range(self.store.ids.shape[0]))

    @property
    def shape(self) -> tuple[int, int]:
        """``(B, N)``."""
        return (int(self.x.shape[0]), int(self.x.shape[1]))
