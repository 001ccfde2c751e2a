"""One step of a batch, through the one composition of the time loop.

:func:`step` advances every vehicle of every batch member by one control period
with :func:`formnav.sim.loop._member_steps` — the composition both engines run —
and returns the new state with the :class:`~formnav.sim.records.StepRecord` of the
step.  It is the single-step view of :func:`formnav.sim.run.simulate_batch`
(a caller driving the fleet itself, a test, a learning environment); the stages
and their order are described in :mod:`formnav.sim.loop`.
"""

from __future__ import annotations

from formnav.sim.engine import advance, pack, record_buffers, record_data, unpack
from formnav.sim.records import FleetState, StepRecord
from formnav.sim.state import Setup

#: Engines of :func:`step` (as for :func:`formnav.sim.run.simulate_batch`).
STEP_ENGINES = ("numba", "numpy")


def step(
    state: FleetState, setup: Setup, *, engine: str = "numba"
) -> tuple[FleetState, StepRecord]:
    """Advance B runs × N vehicles by one control period ``setup.dt``.

    Parameters
    ----------
    state : FleetState
        State at ``t`` (not modified).
    setup : Setup
        Constant inputs of the batch.
    engine : {"numba", "numpy"}
        ``numba``: the loop's machine code; ``numpy``: its Python source.

    Returns
    -------
    tuple
        ``(state at t + dt, StepRecord of the step)``.

    Raises
    ------
    TrackStoreFull
        A fleet saw more tracks than its store holds
        (:func:`formnav.sensing.stage.capacity`).
    """
    if engine not in STEP_ENGINES:
        raise ValueError(f"engine: unknown engine {engine!r}; use one of {', '.join(STEP_ENGINES)}")
    packed = pack(setup, state)  # (switches the on-disk compile cache on)
    rec = record_buffers(1, *state.shape)
    k = state.k
    advance(packed, setup, k, k + 1, 1, rec, s0=k, interpret=engine == "numpy")
    data = record_data(rec)
    return unpack(packed, state, k + 1, setup.dt), StepRecord(**{n: a[0] for n, a in data.items()})
