"""The fleet scans stored in the run log (``lidar.log_period``), read by the figures.

The stored scans are checked against the vectorised reference scan (itself checked
against shapely in ``test_lidar.py``) at the stored poses, the stored poses against the
recorded trajectory, and the perceived scans (noise, dropouts) against the noise-free
ones; a log without scans gives the figures a clear error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from formnav import RunLog, load_scenario, simulate
from formnav.reference.sensing import fleet_scan
from formnav.sensing.lidar import LidarSetup, beam_angles
from formnav.sensing.world import build_world
from runcache import SharedRun

#: Stored ranges are float32: one unit in the last place at 10 m is about 1e-6 m.
F32_ATOL = 2e-6


def _reference(log: RunLog, q: int, b: int = 0) -> np.ndarray:
    cfg = log.configs[b]
    assert log.scans is not None
    pose = log.scans.pose[q, b]
    lidar = LidarSetup(
        beams=beam_angles(cfg.lidar.fov, cfg.lidar.resolution),
        spec=cfg.lidar,
        perception=cfg.perception,
        vehicle=cfg.vehicle,
    )
    return fleet_scan(pose[:, 0], pose[:, 1], pose[:, 2], build_world(cfg.obstacles), lidar)


@pytest.fixture(scope="module")
def oracle_log(engine: str, shared_run: SharedRun) -> RunLog:
    """``paper`` (oracle perception) up to the obstacle: scans taken for the log only."""
    return shared_run(load_scenario("paper", ["time.duration=40"]), engine)


def test_oracle_run_stores_noise_free_fleet_scans(oracle_log: RunLog) -> None:
    scans = oracle_log.scans
    assert scans is not None
    cfg = oracle_log.configs[0]
    n_beams = beam_angles(cfg.lidar.fov, cfg.lidar.resolution).shape[0]
    assert scans.ranges.shape == (160, 1, 3, n_beams)  # 40 s every 0.25 s
    assert scans.ranges.dtype == np.float32
    np.testing.assert_allclose(scans.t, np.arange(160) * 0.25, atol=1e-12)
    # the pose of a stored scan is the recorded pose at that time (log_every = 1)
    rows = np.rint(scans.t / oracle_log.dt).astype(int)
    np.testing.assert_array_equal(scans.pose[..., 0], oracle_log["x"][rows])
    np.testing.assert_array_equal(scans.pose[..., 2], oracle_log["theta"][rows])
    seen = 0
    for q in range(0, 160, 8):
        ref = _reference(oracle_log, q)
        np.testing.assert_allclose(scans.ranges[q, 0], ref, rtol=0, atol=F32_ATOL)
        seen += int((ref < cfg.lidar.max_range).sum())
    assert seen > 1000  # the obstacle and the other vehicles were in view


def test_lidar_run_stores_the_scans_it_perceived(engine: str) -> None:
    base = ["time.duration=30", "perception.mode=lidar", "lidar.log_period=0.5"]
    clean = simulate(load_scenario("avoid-formation", base), engine=engine)
    noisy = simulate(
        load_scenario("avoid-formation", [*base, "lidar.noise_sigma=0.05", "lidar.dropout=0.2"]),
        engine=engine,
    )
    assert clean.scans is not None
    assert noisy.scans is not None
    scan_every = clean.configs[0].lidar.scan_every
    k = np.rint(clean.scans.t / clean.dt).astype(int)
    assert (k % scan_every == 0).all()  # a stored scan is one that was perceived
    assert np.diff(k).tolist() == [50] * (k.size - 1)
    for q in (0, 20, 40):
        np.testing.assert_allclose(clean.scans.ranges[q, 0], _reference(clean, q), atol=F32_ATOL)
    max_range = clean.configs[0].lidar.max_range
    late = slice(20, None)  # the runs part once the noisy perception differs
    ref = np.stack([_reference(noisy, q) for q in range(20, noisy.scans.t.size)])
    got = noisy.scans.ranges[late, 0].astype(np.float64)
    hit = (ref < max_range) & (got < max_range)
    assert 0.1 < 1.0 - hit.sum() / (ref < max_range).sum() < 0.3  # about 20 % dropouts
    err = got[hit] - ref[hit]
    assert 0.03 < err.std() < 0.07  # σ = 0.05 m


def test_log_period_zero_stores_no_scans_and_figures_say_so(tmp_path: Path) -> None:
    from formnav.viz.animate import animate
    from formnav.viz.plots import plot_lidar_scan, save_figures

    log = simulate(load_scenario("paper", ["time.duration=5", "lidar.log_period=0"]))
    assert log.scans is None
    with pytest.raises(ValueError, match=r"lidar\.log_period > 0"):
        plot_lidar_scan(log)
    with pytest.raises(ValueError, match=r"lidar\.log_period > 0"):
        animate(log, tmp_path / "a.gif", lidar_rays=True)
    names = {p.stem for p in save_figures(log, tmp_path)}
    assert "lidar" not in names
    assert "trajectory" in names
    assert simulate(load_scenario("paper", ["time.duration=5"]), keep="none").scans is None


def test_scans_survive_save_and_load(oracle_log: RunLog, tmp_path: Path) -> None:
    back = RunLog.load(oracle_log.save(tmp_path / "log.npz"))
    assert back.scans is not None
    assert oracle_log.scans is not None
    np.testing.assert_array_equal(back.scans.ranges, oracle_log.scans.ranges)
    np.testing.assert_array_equal(back.scans.pose, oracle_log.scans.pose)
    np.testing.assert_array_equal(back.scans.t, oracle_log.scans.t)
    assert back.scans.nearest(10.1) == 40
    assert back.scans.nearest(-1.0) == 0
