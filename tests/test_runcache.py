"""The tests' shared runs (``runcache``) are the runs themselves, read-only, simulated once."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from formnav import load_scenario, simulate
from formnav.results.log import RECORD_FIELDS
from runcache import IN_MEMORY, BuildCache, RunCache, run_key


def test_a_shared_run_is_the_run_bit_for_bit_and_simulated_once(tmp_path: Path) -> None:
    cfg = load_scenario("avoid-single", ["time.duration=5"])
    first, second = RunCache(tmp_path), RunCache(tmp_path)  # two workers, one folder
    a = first(cfg, "numpy")
    b = second(cfg, "numpy")  # loaded from the folder, not simulated again
    assert (first.simulated, second.simulated) == (1, 0)
    assert first(cfg, "numpy") is a  # kept in memory
    compiled = first(cfg, "numba")  # compiled runs stay in the worker's memory
    assert first.simulated == 2
    assert len(list(tmp_path.glob("*.pkl"))) == 1
    assert first(cfg, "numba") is compiled
    direct = simulate(cfg, engine="numpy")
    for log in (a, b):
        np.testing.assert_array_equal(log.t, direct.t)
        for name in RECORD_FIELDS:
            np.testing.assert_array_equal(log.data[name], direct.data[name], err_msg=name)
        np.testing.assert_array_equal(log.final.x, direct.final.x)
        assert log.configs == direct.configs
    with pytest.raises(ValueError, match="read-only"):
        a.data["x"][0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        b.final.x[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        compiled.data["v"][0, 0, 0] = 1.0


def test_the_memory_keeps_the_most_recent_runs(tmp_path: Path) -> None:
    cache = RunCache(tmp_path)
    cfgs = [load_scenario("target-line", [f"time.duration={1 + k}"]) for k in range(IN_MEMORY + 1)]
    for cfg in cfgs:
        cache(cfg, "numba")
    assert len(cache.memory) == IN_MEMORY
    cache(cfgs[-1], "numba")  # still held
    assert cache.simulated == IN_MEMORY + 1
    cache(cfgs[0], "numba")  # the oldest went out
    assert cache.simulated == IN_MEMORY + 2


def test_the_key_tells_scenarios_and_engines_apart() -> None:
    base = load_scenario("avoid-single", ["time.duration=5"])
    other = load_scenario("avoid-single", ["time.duration=5", "control.gains.kd=1.1"])
    again = load_scenario("avoid-single", ["time.duration=5"])
    assert run_key(base, "numba") == run_key(again, "numba")
    assert run_key(base, "numba") != run_key(base, "numpy")
    assert run_key(base, "numba") != run_key(other, "numba")


def test_a_shared_folder_is_built_once_and_a_failed_build_again(tmp_path: Path) -> None:
    calls: list[Path] = []

    def build(folder: Path) -> None:
        calls.append(folder)
        (folder / "page.html").write_text("built", encoding="utf-8")

    def broken(folder: Path) -> None:
        raise AssertionError("the build failed")

    first, second = BuildCache(tmp_path), BuildCache(tmp_path)
    site = first("site", build)
    assert second("site", build) == site
    assert (first.built, second.built, len(calls)) == (1, 0, 1)
    assert (site / "page.html").read_text(encoding="utf-8") == "built"
    for cache in (first, second):  # nothing marks the failed folder as built
        with pytest.raises(AssertionError, match="failed"):
            cache("other", broken)
