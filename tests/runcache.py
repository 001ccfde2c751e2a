"""What tests share across a session: whole runs, and folders built once (the docs site).

Several tests look at the same long run (the packaged scenarios' smoke test, the engines'
whole-run agreement, the golden metrics, the outcome checks): on the interpreted engine
a run of ``formation-large`` costs close to a minute.  :func:`shared_run` simulates a
resolved scenario once per test session and hands every later caller the same log; the
interpreted engine's runs also across the pytest-xdist workers: the first worker to ask
pickles the log into the session's shared temporary folder under a file lock, the others
wait for it and load it.

:func:`shared_build` does the same for a folder a test fixture builds (the Sphinx site):
the first worker builds it, the others use it.

The logs handed out are read-only (their arrays cannot be written), so one test cannot
change what another sees.  Only ``simulate(cfg, engine=engine)`` with its defaults is
shared; a test that needs other arguments calls :func:`formnav.simulate` itself.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pickle
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from filelock import FileLock

from formnav import simulate
from formnav.config import ScenarioConfig
from formnav.results.log import RunLog

SharedRun = Callable[[ScenarioConfig, str], RunLog]
SharedBuild = Callable[[str, Callable[[Path], None]], Path]


def _frozen(value: object) -> object:
    """``value`` with every array inside it (dataclasses, tuples, dicts) made read-only."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            _frozen(getattr(value, f.name))
    elif isinstance(value, tuple | list):
        for item in value:
            _frozen(item)
    elif isinstance(value, dict):
        for item in value.values():
            _frozen(item)
    return value


def run_key(cfg: ScenarioConfig, engine: str) -> str:
    """The cache key of a run: the whole resolved scenario and the engine."""
    text = engine + "\n" + cfg.model_dump_json()
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:32]


#: Engines whose runs are shared through the disk: the interpreted one (seconds to a
#: minute a run).  A compiled run costs less to simulate again than to pickle and load
#: (``formation-large``: a 130 MB log), so each worker keeps its own in memory.
ON_DISK = frozenset({"numpy"})

#: Runs each worker keeps in memory (least recently used first out).
IN_MEMORY = 8


class RunCache:
    """Runs kept in memory and, for :data:`ON_DISK` engines, in ``folder`` (shared)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.memory: OrderedDict[str, RunLog] = OrderedDict()
        self.simulated = 0  # runs this process simulated itself (the rest were loaded)

    def _simulate(self, cfg: ScenarioConfig, engine: str) -> RunLog:
        self.simulated += 1
        return simulate(cfg, engine=engine)

    def __call__(self, cfg: ScenarioConfig, engine: str) -> RunLog:
        key = run_key(cfg, engine)
        if key in self.memory:
            self.memory.move_to_end(key)
            return self.memory[key]
        if engine not in ON_DISK:
            log = self._simulate(cfg, engine)
        else:
            path = self.folder / f"{key}.pkl"
            with FileLock(str(path) + ".lock"):
                if path.exists():
                    with path.open("rb") as fh:
                        log = pickle.load(fh)
                else:
                    log = self._simulate(cfg, engine)
                    tmp = path.with_suffix(".tmp")
                    with tmp.open("wb") as fh:
                        pickle.dump(log, fh, protocol=pickle.HIGHEST_PROTOCOL)
                    tmp.replace(path)
        self.memory[key] = _frozen(log)  # type: ignore[assignment]
        if len(self.memory) > IN_MEMORY:
            self.memory.popitem(last=False)
        return self.memory[key]


def _session_folder(factory: pytest.TempPathFactory, worker_id: str, name: str) -> Path:
    """``name`` in the temporary folder that every worker of this session shares."""
    base = factory.getbasetemp()
    folder = (base if worker_id == "master" else base.parent) / name
    folder.mkdir(exist_ok=True)
    return folder


class BuildCache:
    """Folders built once in ``root`` (shared by the session's workers)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.built = 0  # folders this process built itself

    def __call__(self, name: str, build: Callable[[Path], None]) -> Path:
        """The folder ``name`` filled by ``build(folder)``, built only if no one has yet.

        A build that raises leaves no mark: the next caller builds again (and fails alike).
        """
        folder = self.root / name
        with FileLock(str(folder) + ".lock"):
            done = folder / ".built"
            if not done.exists():
                folder.mkdir(exist_ok=True)
                build(folder)
                self.built += 1
                done.touch()
        return folder


@pytest.fixture(scope="session")
def shared_build(tmp_path_factory: pytest.TempPathFactory, worker_id: str) -> SharedBuild:
    """``shared_build(name, build)``: the folder ``build(folder)`` filled, once per session."""
    return BuildCache(_session_folder(tmp_path_factory, worker_id, "shared-builds"))


@pytest.fixture(scope="session")
def shared_run(tmp_path_factory: pytest.TempPathFactory, worker_id: str) -> SharedRun:
    """``shared_run(cfg, engine)``: ``simulate(cfg, engine=engine)``, once per session."""
    return RunCache(_session_folder(tmp_path_factory, worker_id, "shared-runs"))
