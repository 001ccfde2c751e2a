"""The run log: the only thing metrics, writers, plots and animations read.

A :class:`RunLog` holds ``(T, B, N)`` arrays of every recorded quantity, the
sample times ``(T,)``, the final state, and the resolved scenarios as
provenance.  Nothing downstream reaches back into the simulation.

:meth:`RunLog.save` writes one compressed ``.npz`` file (no pickled objects) and
:meth:`RunLog.load` rebuilds an equal log from it.  The archive holds:

``format``
    Layout version of the file (:data:`LOG_FORMAT`).
``version``
    formnav version that produced the log.
``t``, ``data/<field>``
    Sample times and every recorded ``(T, B, ...)`` array, dtypes kept.
``configs``
    ``(B,)`` strings: the resolved scenario of each member as YAML
    (:func:`~formnav.scenario.dump_scenario`).
``final/t``, ``final/k``, ``final/<field>``, ``final/formation/<field>``, ``final/avoid/<field>``
    The final :class:`~formnav.sim.records.FleetState` and its sub-states.
``final/stats/<field>``
    What the run monitor accumulated (:class:`~formnav.sim.monitor.RunStats`).
``final/store/<field>``
    The fleets' track stores (:class:`~formnav.sensing.perception.TrackStore`, ``(B, K, …)``;
    ``K = 0`` without LIDAR perception), from which ``final.tracks`` are read.
``scans/t``, ``scans/pose``, ``scans/ranges``
    The fleet scans stored every ``lidar.log_period`` (:class:`ScanLog`), when the
    run kept them.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from formnav._typing import FloatArray
from formnav._version import __version__
from formnav.behaviour.selection import AvoidState
from formnav.behaviour.switching import FormationState
from formnav.config import ScenarioConfig
from formnav.sensing.perception import TrackStore
from formnav.sim.monitor import RunStats
from formnav.sim.records import FleetState, StepRecord

__all__ = ["LOG_FORMAT", "RECORD_FIELDS", "LogError", "RunLog", "ScanLog"]

#: Recorded quantities, in the order of :class:`~formnav.sim.records.StepRecord`.
RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(StepRecord))
#: Layout version of the ``.npz`` files written by :meth:`RunLog.save`.
LOG_FORMAT = 13
#: ``(B, N)`` array fields of :class:`~formnav.sim.records.FleetState` stored in a log file.
_FLEET_ARRAYS = ("x", "y", "theta", "v", "gamma", "stopped")
_RERUN = "re-run the scenario with `formnav run SCENARIO -o DIR` to write DIR/log.npz again"


class LogError(ValueError):
    """A run-log file is missing, corrupt or not a formnav log."""


def _final_arrays(final: FleetState) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {
        "final/t": np.asarray(final.t, dtype=np.float64),
        "final/k": np.asarray(final.k, dtype=np.int64),
    }
    for name in _FLEET_ARRAYS:
        out[f"final/{name}"] = np.asarray(getattr(final, name))
    for name, value in final.formation._asdict().items():
        out[f"final/formation/{name}"] = np.asarray(value)
    for name, value in final.avoid._asdict().items():
        out[f"final/avoid/{name}"] = np.asarray(value)
    for name, value in final.store._asdict().items():  # the fleets' tracks, exactly
        out[f"final/store/{name}"] = np.asarray(value)
    for name, value in final.stats._asdict().items():
        out[f"final/stats/{name}"] = np.asarray(value)
    return out


def _load_final(z: Any, b_size: int) -> FleetState:
    formation = FormationState(*(z[f"final/formation/{name}"] for name in FormationState._fields))
    avoid = AvoidState(*(z[f"final/avoid/{name}"] for name in AvoidState._fields))
    return FleetState(
        t=float(z["final/t"]),
        k=int(z["final/k"]),
        **{name: z[f"final/{name}"] for name in _FLEET_ARRAYS},
        formation=formation,
        avoid=avoid,
        store=TrackStore(*(z[f"final/store/{name}"] for name in TrackStore._fields)),
        stats=RunStats(*(z[f"final/stats/{name}"] for name in RunStats._fields)),
    )


@dataclass(frozen=True)
class ScanLog:
    """The fleet's LIDAR scans stored in a run log, every ``lidar.log_period``.

    Attributes
    ----------
    t : (S,) float array
        Times of the scans [s].
    pose : (S, B, N, 3) float array
        Pose ``(x, y, θ)`` of each vehicle when it scanned.
    ranges : (S, B, N, R) float32 array
        Ranges along the beams ``formnav.sensing.lidar.beam_angles(lidar.fov,
        lidar.resolution)`` [m]; ``lidar.max_range``: no return.  With ``lidar``
        perception, the scans the fleet perceived (noise and dropouts included);
        with ``oracle`` perception, noise-free scans taken for the log only.
    """

    t: FloatArray
    pose: FloatArray
    ranges: np.ndarray

    def nearest(self, t: float) -> int:
        """Index of the last scan at or before ``t`` (the first one before it)."""
        return max(0, int(np.searchsorted(self.t, t + 1e-9, side="right")) - 1)


@dataclass(frozen=True)
class RunLog:
    """Everything recorded from a batch of runs.

    Attributes
    ----------
    t : (T,) float array
        Sample times [s]: the start of each recorded step.
    data : dict of str to (T, B, ...) arrays
        One entry per :class:`~formnav.sim.records.StepRecord` field: ``(T, B, N)`` per
        vehicle, ``(T, B, 5)`` for ``cycle`` and ``(T, B)`` for ``m``.
    final : FleetState
        State after the last step.
    configs : tuple of ScenarioConfig
        The resolved scenario of each batch member.
    version : str
        formnav version that produced the log.
    engine : str
        The time loop that produced it: ``numpy`` (the loop's Python source) or
        ``numba`` (:mod:`formnav.sim.loop`).
    scans : ScanLog or None
        The fleet's stored LIDAR scans (``None``: the run kept none).
    """

    t: FloatArray
    data: dict[str, np.ndarray]
    final: FleetState
    configs: tuple[ScenarioConfig, ...]
    version: str = field(default=__version__)
    engine: str = "numpy"
    scans: ScanLog | None = None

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

    def every(self, stride: int) -> RunLog:
        """Every ``stride``-th sample (views of the arrays, no copy; scans and final kept)."""
        if stride <= 1:
            return self
        return replace(
            self, t=self.t[::stride], data={k: v[::stride] for k, v in self.data.items()}
        )

    def member(self, b: int) -> RunLog:
        """Batch member ``b`` alone, as a log of one member (copies of its arrays)."""
        one = slice(b, b + 1)

        def take(record: Any) -> Any:
            return type(record)(*(np.array(np.asarray(a)[one]) for a in record))

        fin = self.final
        arrays: dict[str, Any] = {name: np.array(getattr(fin, name)[one]) for name in _FLEET_ARRAYS}
        final = replace(
            fin,
            **arrays,
            formation=take(fin.formation),
            avoid=take(fin.avoid),
            store=take(fin.store),
            stats=take(fin.stats),
        )
        scans = self.scans
        if scans is not None:
            scans = ScanLog(scans.t, np.array(scans.pose[:, one]), np.array(scans.ranges[:, one]))
        return replace(
            self,
            data={k: np.array(v[:, one]) for k, v in self.data.items()},
            final=final,
            configs=(self.configs[b],),
            scans=scans,
        )

    def vehicle_ids(self, b: int = 0) -> list[str]:
        """Vehicle labels of batch member ``b``, leader first."""
        return self.configs[b].vehicle_ids

    def roles(self, b: int = 0) -> list[str]:
        """``'leader'`` or ``'follower'`` per vehicle of batch member ``b``."""
        return ["leader"] + ["follower"] * (self.configs[b].n_vehicles - 1)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the log to one compressed ``.npz`` file; return its path.

        The file is written under a temporary name and renamed, so ``path``
        either holds a complete log or is left as it was.  The path is used as
        given (no ``.npz`` suffix is added).  See the module docstring for the
        layout; nothing is pickled.
        """
        from formnav.scenario import dump_scenario

        path = Path(path)
        arrays: dict[str, np.ndarray] = {
            "format": np.asarray(LOG_FORMAT, dtype=np.int64),
            "version": np.asarray(self.version),
            "engine": np.asarray(self.engine),
            "t": np.asarray(self.t),
            "configs": np.asarray([dump_scenario(cfg) for cfg in self.configs]),
        }
        for name, arr in self.data.items():
            arrays[f"data/{name}"] = np.asarray(arr)
        arrays.update(_final_arrays(self.final))
        if self.scans is not None:
            arrays["scans/t"] = np.asarray(self.scans.t)
            arrays["scans/pose"] = np.asarray(self.scans.pose)
            arrays["scans/ranges"] = np.asarray(self.scans.ranges)
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            with tmp.open("wb") as fh:
                np.savez_compressed(fh, allow_pickle=False, **arrays)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> RunLog:
        """Read a log written by :meth:`save`.

        Raises
        ------
        LogError
            If the file is missing, is not a formnav log, is truncated or
            corrupt, or was written in an unknown layout.  The message names the
            file and how to get a good one.
        """
        from formnav.scenario import ScenarioError, load_scenario

        path = Path(path)
        if not path.is_file():
            what = "is a directory" if path.is_dir() else "does not exist"
            raise LogError(f"run log '{path}' {what}; {_RERUN}")
        try:
            with np.load(path, allow_pickle=False) as z:
                keys = set(z.files)
                if "format" not in keys or "configs" not in keys:
                    raise LogError(
                        f"'{path}' is an .npz archive but not a formnav run log "
                        f"(no 'format'/'configs' entries); {_RERUN}"
                    )
                fmt = int(z["format"])
                if fmt != LOG_FORMAT:
                    raise LogError(
                        f"run log '{path}' has layout {fmt}, this formnav (version "
                        f"{__version__}) reads layout {LOG_FORMAT}; {_RERUN}"
                    )
                texts = [str(text) for text in z["configs"]]
                configs = tuple(load_scenario(yaml.safe_load(text)) for text in texts)
                data = {key[5:]: z[key] for key in z.files if key.startswith("data/")}
                missing = [name for name in RECORD_FIELDS if name not in data]
                if missing:
                    raise LogError(
                        f"run log '{path}' lacks the recorded fields {', '.join(missing)} "
                        f"(written by formnav {z['version']}?); {_RERUN}"
                    )
                t_len, b_size = z["t"].shape[0], len(configs)
                n_veh = configs[0].n_vehicles
                for name, arr in data.items():
                    tail = {"cycle": (b_size, 5), "m": (b_size,)}.get(name, (b_size, n_veh))
                    if arr.shape != (t_len, *tail):
                        raise LogError(
                            f"run log '{path}' is inconsistent: data/{name} has shape "
                            f"{arr.shape}, expected {(t_len, *tail)} for {t_len} samples of "
                            f"{b_size} member(s) × {n_veh} vehicle(s); {_RERUN}"
                        )
                scans = None
                if "scans/t" in keys:
                    scans = ScanLog(t=z["scans/t"], pose=z["scans/pose"], ranges=z["scans/ranges"])
                return cls(
                    t=z["t"],
                    data=data,
                    final=_load_final(z, len(configs)),
                    configs=configs,
                    version=str(z["version"]),
                    engine=str(z["engine"]),
                    scans=scans,
                )
        except LogError:
            raise
        except ScenarioError as exc:
            raise LogError(
                f"the scenario stored in run log '{path}' does not validate with this formnav "
                f"(version {__version__}): {exc}; {_RERUN}"
            ) from None
        except (
            OSError,
            EOFError,
            KeyError,
            ValueError,
            TypeError,
            zipfile.BadZipFile,
            pickle.UnpicklingError,
            yaml.YAMLError,
        ) as exc:
            raise LogError(
                f"run log '{path}' is corrupt or truncated ({type(exc).__name__}: {exc}); {_RERUN}"
            ) from None
