"""A fresh install's first run: it says it compiles, its rate is honest, `warmup` compiles ahead."""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher

import formnav
from formnav import _jit, load_scenario, simulate
from formnav.cli import main
from formnav.sim import run as run_mod


def test_the_cache_digest_covers_every_module_with_compiled_code() -> None:
    package = Path(formnav.__file__).resolve().parent
    covered = []
    for name in _jit.COMPILED_SOURCES:
        where = package / name
        covered += list(where.rglob("*.py")) if where.is_dir() else [where]
    covered_set = {p.resolve() for p in covered}
    found = []
    for info in pkgutil.walk_packages(formnav.__path__, "formnav."):
        if info.name.startswith("formnav.reference"):
            continue  # test oracles: not run by the engines
        module = importlib.import_module(info.name)
        if any(
            isinstance(v, CPUDispatcher) and v.py_func.__module__ == info.name
            for v in vars(module).values()
        ):
            found.append(info.name)
            assert Path(module.__file__ or "").resolve() in covered_set, info.name
    assert "formnav.sim.loop" in found
    assert len(found) >= 8
    # ... and ``ready`` switches the disk cache on for each of them: a module left out
    # compiles its functions again in every process that calls them from Python (the
    # numpy engine's stages: about 20 s per process when the monitor's were left out)
    assert set(found) == set(_jit.COMPILED_MODULES)


def test_ready_switches_the_disk_cache_on_for_every_compiled_function() -> None:
    from numba.core.caching import NullCache

    _jit.ready()
    uncached = [
        f"{name}.{key}"
        for name in _jit.COMPILED_MODULES
        for key, value in vars(importlib.import_module(name)).items()
        if isinstance(value, CPUDispatcher)
        and value.py_func.__module__ == name
        and isinstance(value._cache, NullCache)
    ]
    assert not uncached


def test_first_run_says_it_compiles_before_the_progress_bar(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    calls: list[str] = []
    monkeypatch.setattr(run_mod, "_loop_loaded", lambda: False)
    monkeypatch.setattr(_jit, "engine_cached", lambda: False)

    def fake_compile(setup: object, state: object) -> float:
        calls.append("compile")
        return 42.0

    monkeypatch.setattr("formnav.sim.engine.compile_seconds", fake_compile)
    simulate(load_scenario("target-line", ["time.duration=0.5"]), progress=True)
    err = capsys.readouterr().err
    assert calls == ["compile"]
    assert "compiling the engine once" in err
    assert "engine compiled in 42 s" in err
    # the compilation comes before the bar: the message precedes any progress output
    assert err.index("compiling the engine once") < err.index("engine compiled in 42 s")
    assert "target-line" not in err.split("engine compiled in 42 s")[0]


def test_loaded_engine_is_silent_and_not_compiled_again(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    simulate(load_scenario("target-line", ["time.duration=0.2"]))  # loads the loop
    monkeypatch.setattr(
        "formnav.sim.engine.compile_seconds", lambda *a: pytest.fail("compiled again")
    )
    simulate(load_scenario("target-line", ["time.duration=0.2"]), progress=True)
    assert "compiling" not in capsys.readouterr().err


def test_warmup_command_and_api(capsys: pytest.CaptureFixture[str]) -> None:
    done = formnav.warmup()
    assert done.engines == ("numba",)
    assert done.cache == _jit.cache_dir()
    assert not done.compiled  # the session's runs compiled it already
    assert _jit.engine_cached()
    assert main(["warmup"]) == 0
    out = capsys.readouterr()
    assert "engine already compiled; loaded in" in out.out
    assert str(done.cache) in out.out
    with pytest.raises(formnav.EngineError, match="unknown engine"):
        formnav.warmup(["cuda"])


def test_warmup_each_worker_of_a_cluster(capsys: pytest.CaptureFixture[str]) -> None:
    distributed = pytest.importorskip("distributed", reason="the cluster warm-up needs Dask")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        assert main(["warmup", "--scheduler", cluster.scheduler_address]) == 0
        workers = sorted(cluster.scheduler.workers)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "engine" in ln]
    assert len(lines) == 2
    assert sorted(ln.split(": engine ")[0] for ln in lines) == workers


def test_prune_keeps_only_this_versions_cache(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    current = _jit.cache_dir()
    assert current.parent == tmp_path
    (current / "sim").mkdir(parents=True)
    (current / "sim" / "loop.nbi").write_bytes(b"x" * 10)
    for old in ("src-0000000000000000", "src-1111111111111111"):
        (tmp_path / old / "sim").mkdir(parents=True)
        (tmp_path / old / "sim" / "loop.nbc").write_bytes(b"x" * 1000)
    (tmp_path / "notes.txt").write_text("a user's file")
    assert _jit.prune_cache() == (2, 2000)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([current.name, "notes.txt"])
    assert (current / "sim" / "loop.nbi").is_file()
    assert _jit.prune_cache() == (0, 0)
    # the command: warm up (this session's engine is loaded) and prune
    (tmp_path / "src-2222222222222222").mkdir()
    assert main(["warmup", "--prune"]) == 0
    assert "pruned 1 cache folder(s)" in capsys.readouterr().out
