"""Shared test set-up: headless matplotlib, a seeded ``rng``, hypothesis settings, artifacts."""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # before anything imports pyplot

import numpy as np
import pytest
from hypothesis import settings

#: ``shared_run``: a whole run simulated once per session, shared by tests and workers.
pytest_plugins = ["runcache"]

settings.register_profile("formnav", deadline=None, max_examples=100)
settings.load_profile("formnav")


@pytest.fixture
def rng() -> np.random.Generator:
    """The one seeded generator of the test suite (no global ``np.random``)."""
    return np.random.default_rng(20240607)


@pytest.fixture(autouse=True, scope="session")
def _compile_cache() -> None:
    """Compiled functions called directly by tests use the engine's on-disk cache too."""
    from formnav._jit import ready

    ready()


#: Both engines of :func:`formnav.simulate_batch`: every test that runs a simulation
#: through the ``engine`` fixture runs once on each (one source, two ways of running it).
#: The numpy engine's runs are marked ``slow``: ``make test`` runs both, ``make test-fast``
#: the compiled one (the engine-equivalence tests compare the two in both, over whole
#: packaged runs in ``make test``, over shorter runs in both).
ENGINES_UNDER_TEST = ("numba", pytest.param("numpy", marks=pytest.mark.slow))


@pytest.fixture(scope="session", params=ENGINES_UNDER_TEST)
def engine(request: pytest.FixtureRequest) -> str:
    """The engine a simulation test runs on (each test runs on both)."""
    return str(request.param)


#: Where tests keep what a person may want to look at afterwards (screenshots):
#: ``$FORMNAV_TEST_ARTIFACTS`` or ``test-artifacts/`` at the top of the checkout.
ARTIFACTS_ENV = "FORMNAV_TEST_ARTIFACTS"


def artifact_root() -> Path:
    """The folder of the test artifacts (created on demand by :func:`artifact_dir`)."""
    default = Path(__file__).resolve().parent.parent / "test-artifacts"
    return Path(os.environ.get(ARTIFACTS_ENV) or default)


@pytest.fixture(scope="session")
def artifact_dir() -> Callable[[str], Path]:
    """``artifact_dir(name)``: an emptied folder ``<artifact root>/<name>`` for a test's files."""

    def make(name: str) -> Path:
        folder = artifact_root() / name
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        return folder

    return make


def pytest_sessionstart(session: pytest.Session) -> None:
    session.config.stash[_START] = time.time()


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    """Name the test artifacts written during this session (xdist workers included)."""
    start = config.stash.get(_START, None)
    root = artifact_root()
    if start is None or not root.is_dir():
        return
    fresh = sorted(p for p in root.rglob("*") if p.is_file() and p.stat().st_mtime >= start)
    if fresh:
        folders = sorted({str(p.parent) for p in fresh})
        terminalreporter.write_sep("-", f"test artifacts: {len(fresh)} file(s)")
        for folder in folders:
            terminalreporter.write_line(f"  {folder}/")


_START = pytest.StashKey[float]()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The long tests (marked ``slow``) first, each group in pytest's own order.

    Two workers share the suite (``-n 2``): started first, the long runs leave the short
    tests to fill both workers to the end, instead of one worker finishing a long run alone.
    """
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
