"""Shared test set-up: headless matplotlib, a seeded ``rng``, hypothesis settings."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before anything imports pyplot

import numpy as np
import pytest
from hypothesis import settings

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
#: the compiled one (the engine-equivalence tests compare the two in both).
ENGINES_UNDER_TEST = ("numba", pytest.param("numpy", marks=pytest.mark.slow))


@pytest.fixture(scope="session", params=ENGINES_UNDER_TEST)
def engine(request: pytest.FixtureRequest) -> str:
    """The engine a simulation test runs on (each test runs on both)."""
    return str(request.param)
