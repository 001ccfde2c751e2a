"""RunLog.save / RunLog.load: exact round trips, clear errors, and log.npz in a run directory."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from formnav import load_scenario, simulate, simulate_batch
from formnav.behaviour.selection import AvoidState
from formnav.behaviour.switching import FormationState
from formnav.reference.perception import Ellipse
from formnav.results.io import LOG_NAME, write_run_dir
from formnav.results.log import LOG_FORMAT, RECORD_FIELDS, LogError, RunLog
from formnav.sim.monitor import RunStats
from runcache import SharedRun


@pytest.fixture(scope="module")
def single_log(engine: str, shared_run: SharedRun) -> RunLog:
    return shared_run(load_scenario("target-line", ["time.duration=4"]), engine)


@pytest.fixture(scope="module")
def formation_log(engine: str, shared_run: SharedRun) -> RunLog:
    return shared_run(load_scenario("formation-switch", ["time.duration=25"]), engine)


@pytest.fixture(scope="module")
def lidar_log(engine: str) -> RunLog:
    return simulate(
        load_scenario("avoid-formation", ["time.duration=30", "perception.mode=lidar"]),
        engine=engine,
    )


@pytest.fixture(scope="module")
def batch_log(engine: str) -> RunLog:
    cfgs = [load_scenario("formation-straight", ["time.duration=2", f"seed={s}"]) for s in (1, 2)]
    return simulate_batch(cfgs, engine=engine)


def _same_array(a: np.ndarray, b: np.ndarray) -> None:
    assert isinstance(b, np.ndarray)
    assert a.dtype == b.dtype
    assert a.shape == b.shape
    np.testing.assert_array_equal(a, b, strict=True)  # NaN == NaN; bit-exact otherwise


def assert_logs_equal(a: RunLog, b: RunLog) -> None:
    _same_array(a.t, b.t)
    assert list(a.data) == list(b.data)
    for name in a.data:
        _same_array(a.data[name], b.data[name])
    assert a.configs == b.configs
    assert a.version == b.version
    fa, fb = a.final, b.final
    assert fa.t == fb.t
    assert type(fb.t) is float
    assert fa.k == fb.k
    assert type(fb.k) is int
    for name in ("x", "y", "theta", "v", "gamma", "stopped"):
        _same_array(getattr(fa, name), getattr(fb, name))
    assert isinstance(fb.formation, FormationState)
    for name in FormationState._fields:
        _same_array(getattr(fa.formation, name), getattr(fb.formation, name))
    assert isinstance(fb.avoid, AvoidState)
    for name in AvoidState._fields:
        _same_array(getattr(fa.avoid, name), getattr(fb.avoid, name))
    assert isinstance(fb.stats, RunStats)
    for name in RunStats._fields:  # what the run monitor accumulated, metrics included
        sa, sb = getattr(fa.stats, name), getattr(fb.stats, name)
        if sa.dtype.names:  # the per-vehicle records: field by field (NaN == NaN)
            assert sb.dtype == sa.dtype
            for field in sa.dtype.names:
                _same_array(sa[field], sb[field])
        else:
            _same_array(sa, sb)
    assert len(fa.tracks) == len(fb.tracks)
    for ta, tb in zip(fa.tracks, fb.tracks, strict=True):
        assert isinstance(tb, tuple)
        assert len(ta) == len(tb)
        for ka, kb in zip(ta, tb, strict=True):
            assert type(kb.id) is int
            assert ka.id == kb.id
            assert type(kb.last_seen_step) is int
            assert ka.last_seen_step == kb.last_seen_step
            assert isinstance(kb.ellipse, Ellipse)
            assert all(type(v) is float for v in kb.ellipse)
            assert tuple(ka.ellipse) == tuple(kb.ellipse)
            _same_array(ka.points, kb.points)
            assert not kb.points.flags.writeable  # as the tracker leaves them


@pytest.mark.parametrize("which", ["single_log", "formation_log", "lidar_log", "batch_log"])
def test_round_trip_is_exact(
    which: str, request: pytest.FixtureRequest, engine: str, tmp_path: Path
) -> None:
    log: RunLog = request.getfixturevalue(which)
    path = log.save(tmp_path / "run.npz")
    assert path == tmp_path / "run.npz"
    back = RunLog.load(path)
    assert_logs_equal(log, back)
    assert set(back.data) == set(RECORD_FIELDS)
    assert back.shape == log.shape


def test_lidar_round_trip_covers_tracks_and_avoidance(lidar_log: RunLog) -> None:
    # guards the round-trip test above: the obstacle run must have something to carry
    assert lidar_log.final.tracks[0], "the lidar run should end with at least one track"
    assert any(len(t.points) > 1 for t in lidar_log.final.tracks[0])
    assert (lidar_log["mode"][:, 0, 0] == 1).any()
    assert np.isnan(lidar_log["cycle"]).any()
    assert np.isfinite(lidar_log["cycle"]).any()


def test_formation_round_trip_covers_a_switch(formation_log: RunLog) -> None:
    assert formation_log.final.formation.switches[0] >= 1
    assert np.unique(formation_log["shape"][:, 0, 1]).size == 2


def test_save_keeps_the_name_and_stores_no_pickles(single_log: RunLog, tmp_path: Path) -> None:
    path = single_log.save(tmp_path / "log.data")
    assert path.is_file()
    assert not (tmp_path / "log.data.npz").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.data"]  # no temporary left
    with np.load(path, allow_pickle=False) as z:  # would raise on object arrays
        assert int(z["format"]) == LOG_FORMAT
        assert str(z["version"]) == single_log.version
        assert z["configs"].shape == (1,)
        assert z["final/store/ellipses"].shape == (1, 0, 5)  # oracle perception: no tracks
        assert z["final/store/points"].shape[:2] == (1, 0)


def _assert_clear(exc: LogError, path: Path) -> None:
    msg = str(exc)
    assert isinstance(exc, ValueError)
    assert str(path) in msg
    assert "formnav run" in msg  # the fix
    assert exc.__cause__ is None  # no numpy traceback attached
    assert exc.__context__ is None or exc.__suppress_context__


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "nope.npz"
    with pytest.raises(LogError, match="does not exist") as info:
        RunLog.load(path)
    _assert_clear(info.value, path)
    with pytest.raises(LogError, match="is a directory") as info:
        RunLog.load(tmp_path)
    _assert_clear(info.value, tmp_path)


def test_not_a_zip_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "log.npz"
    path.write_text("this is not a log\n")
    with pytest.raises(LogError, match="corrupt or truncated") as info:
        RunLog.load(path)
    _assert_clear(info.value, path)


def test_truncated_file_is_a_clear_error(single_log: RunLog, tmp_path: Path) -> None:
    good = single_log.save(tmp_path / "good.npz").read_bytes()
    for cut in (len(good) // 2, len(good) - 30, 100):
        path = tmp_path / f"cut{cut}.npz"
        path.write_bytes(good[:cut])
        with pytest.raises(LogError, match="corrupt or truncated") as info:
            RunLog.load(path)
        _assert_clear(info.value, path)


def test_damaged_member_is_a_clear_error(single_log: RunLog, tmp_path: Path) -> None:
    src = single_log.save(tmp_path / "good.npz")
    path = tmp_path / "damaged.npz"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(path, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "data/x.npy":
                data = data[:64]  # header only: the array data is gone
            zout.writestr(item, data)
    with pytest.raises(LogError, match="corrupt or truncated") as info:
        RunLog.load(path)
    _assert_clear(info.value, path)


def test_other_npz_or_layout_is_a_clear_error(single_log: RunLog, tmp_path: Path) -> None:
    other = tmp_path / "other.npz"
    np.savez_compressed(other, a=np.zeros(3))
    with pytest.raises(LogError, match="not a formnav run log") as info:
        RunLog.load(other)
    _assert_clear(info.value, other)

    src = single_log.save(tmp_path / "good.npz")
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["format"] = np.asarray(LOG_FORMAT + 1)
    future = tmp_path / "future.npz"
    np.savez_compressed(future, **arrays)
    with pytest.raises(LogError, match=f"layout {LOG_FORMAT + 1}") as info:
        RunLog.load(future)
    _assert_clear(info.value, future)

    del arrays["data/psi"]
    arrays["format"] = np.asarray(LOG_FORMAT)
    partial = tmp_path / "partial.npz"
    np.savez_compressed(partial, **arrays)
    with pytest.raises(LogError, match="psi") as info:
        RunLog.load(partial)
    _assert_clear(info.value, partial)


def test_pickled_content_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pickled.npz"
    np.savez(path, format=np.asarray(LOG_FORMAT), configs=np.asarray([{"a": 1}], dtype=object))
    with pytest.raises(LogError, match="corrupt or truncated") as info:
        RunLog.load(path)
    _assert_clear(info.value, path)


def test_invalid_stored_scenario_is_a_clear_error(single_log: RunLog, tmp_path: Path) -> None:
    src = single_log.save(tmp_path / "good.npz")
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["configs"] = np.asarray(["name: x\nfleet: {leadr: {}}\n"])
    path = tmp_path / "badcfg.npz"
    np.savez_compressed(path, **arrays)
    with pytest.raises(LogError, match="does not validate") as info:
        RunLog.load(path)
    _assert_clear(info.value, path)


def test_run_dir_holds_log_written_before_run_json(
    formation_log: RunLog, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run"
    save = RunLog.save
    seen: list[bool] = []

    def spy(self: RunLog, path: Path) -> Path:
        seen.append((out / "run.json").exists())
        return save(self, path)

    monkeypatch.setattr(RunLog, "save", spy)
    write_run_dir(formation_log, out, figures=False)
    assert seen == [False]  # run.json (completion mark) comes after log.npz
    assert json.loads((out / "run.json").read_text())["scenario"] == "formation-switch"
    assert_logs_equal(formation_log, RunLog.load(out / LOG_NAME))
    assert not list(out.glob(".*.tmp"))


def test_rewriting_a_run_dir_drops_a_stale_animation(single_log: RunLog, tmp_path: Path) -> None:
    write_run_dir(single_log, tmp_path, figures=False)
    (tmp_path / "animation.gif").write_bytes(b"GIF89a old")
    write_run_dir(single_log, tmp_path, figures=False)
    assert not (tmp_path / "animation.gif").exists()
    assert (tmp_path / LOG_NAME).is_file()
