"""The run log: the only thing metrics, writers, plots and animations read.

A :class:`RunLog` holds ``(T, B, N)`` arrays of every recorded quantity, the
sample times ``(T,)``, the final state, and the resolved scenarios as
provenance.  Nothing downstream reaches back into the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from formnav import __version__
from formnav._typing import FloatArray
from formnav.config import ScenarioConfig
from formnav.state import FleetState
from formnav.step import StepRecord

#: Recorded quantities, in the order of :class:`~formnav.step.StepRecord`.
RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(StepRecord))


@dataclass(frozen=True)
class RunLog:
    """Everything recorded from a batch of runs.

    Attributes
    ----------
    t : (T,) float array
        Sample times [s]: the start of each recorded step.
    data : dict of str to (T, B, ...) arrays
        One entry per :class:`~formnav.step.StepRecord` field: ``(T, B, N)`` per
        vehicle, ``(T, B, 5)`` for ``cycle`` and ``(T, B)`` for ``m``.
    final : FleetState
        State after the last step.
    configs : tuple of ScenarioConfig
        The resolved scenario of each batch member.
    version : str
        formnav version that produced the log.
    """

    t: FloatArray
    data: dict[str, np.ndarray]
    final: FleetState
    configs: tuple[ScenarioConfig, ...]
    version: str = field(default=__version__)

    def __getitem__(self, name: str) -> np.ndarray:
        """The ``(T, B, N)`` array of a recorded quantity."""
        return self.data[name]

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(T, B, N)``."""
        t, b, n = self.data["x"].shape
        return int(t), int(b), int(n)

    @property
    def dt(self) -> float:
        """Control step [s]."""
        return self.configs[0].time.dt

    def vehicle_ids(self, b: int = 0) -> list[str]:
        """Vehicle labels of batch member ``b``, leader first."""
        return self.configs[b].vehicle_ids

    def roles(self, b: int = 0) -> list[str]:
        """``'leader'`` or ``'follower'`` per vehicle of batch member ``b``."""
        return ["leader"] + ["follower"] * (self.configs[b].n_vehicles - 1)


class Recorder:
    """Preallocated ``(T, B, N)`` buffers filled one :class:`StepRecord` at a time."""

    def __init__(self, samples: int, shape: tuple[int, int]) -> None:
        self._t = np.empty(samples)
        self._data: dict[str, np.ndarray] = {}
        self._shape = shape
        self._n = 0
        self._samples = samples

    def add(self, t: float, rec: StepRecord) -> None:
        """Append one step."""
        if not self._data:
            for name in RECORD_FIELDS:
                value = np.asarray(getattr(rec, name))
                self._data[name] = np.empty((self._samples, *value.shape), dtype=value.dtype)
        k = self._n
        self._t[k] = t
        for name in RECORD_FIELDS:
            self._data[name][k] = getattr(rec, name)
        self._n += 1

    def finish(self, final: FleetState, configs: tuple[ScenarioConfig, ...]) -> RunLog:
        """Freeze the buffers into a :class:`RunLog`."""
        n = self._n
        data = {name: arr[:n] for name, arr in self._data.items()}
        return RunLog(t=self._t[:n].copy(), data=data, final=final, configs=configs)
