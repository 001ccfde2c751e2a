"""ROS 2 bags of a run (``formnav.results.rosbag``, ``formnav export-ros``).

The bags are written with rosbags and read back with the independent MCAP reader
(``mcap`` + ``mcap_ros2``); every message is compared with the run log.
"""

from __future__ import annotations

import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags", reason="the ROS bag export needs rosbags (formnav[ros])")
pytest.importorskip("mcap", reason="the bags are read back with mcap (test-extras)")
pytest.importorskip("mcap_ros2", reason="the bags are decoded with mcap-ros2-support")

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

import formnav
from formnav.cli import main
from formnav.results import rosbag
from formnav.results.log import RunLog
from formnav.results.rosbag import (
    ELLIPSE_POINTS,
    MARKER_RATE_HZ,
    STATIC_MARKER_PERIOD_S,
    RosExport,
    export_ros,
    sample_indices,
)
from formnav.sensing.lidar import beam_angles
from formnav.sensing.world import build_world

#: ``paper`` with LIDAR perception, long enough for the leader's limit cycle (from 27.9 s).
DURATION = 36.0
LINE_STRIP, SPHERE_LIST, ADD, DELETE = 4, 7, 0, 2
Messages = dict[str, list[tuple[int, Any]]]


def read_bag(bag_dir: Path) -> Messages:
    """``topic -> [(log time ns, decoded message)]`` in log-time order, via mcap."""
    files = sorted(bag_dir.glob("*.mcap"))
    assert len(files) == 1, files
    out: Messages = defaultdict(list)
    with files[0].open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            out[channel.topic].append((message.log_time, decoded))
    return dict(out)


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def ns(t: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def assert_yaw(q: Any, theta: float) -> None:
    assert q.x == 0.0
    assert q.y == 0.0
    assert math.isclose(q.z**2 + q.w**2, 1.0, abs_tol=1e-14)
    yaw = 2.0 * math.atan2(q.z, q.w)
    assert abs(math.remainder(yaw - theta, 2.0 * math.pi)) < 1e-12


@pytest.fixture(scope="module")
def lidar_log() -> RunLog:
    cfg = formnav.load_scenario("paper", ["perception.mode=lidar", f"time.duration={DURATION}"])
    return formnav.simulate(cfg)


@pytest.fixture(scope="module")
def full_bag(
    lidar_log: RunLog, tmp_path_factory: pytest.TempPathFactory
) -> tuple[RosExport, Messages]:
    """Every logged sample of the run, written and read back."""
    result = export_ros(lidar_log, tmp_path_factory.mktemp("ros") / "paper")
    return result, read_bag(result.path)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "run"
    args = ["--set", "time.duration=2", "--set", "perception.mode=lidar", "--no-figures", "-q"]
    assert main(["run", "paper", "-o", str(out), *args]) == 0
    return out


# --- the full export, message by message ------------------------------------------------


def test_counts_per_topic(lidar_log: RunLog, full_bag: tuple[RosExport, Messages]) -> None:
    result, msgs = full_bag
    t_len = lidar_log.shape[0]
    assert lidar_log.scans is not None
    s_len = lidar_log.scans.t.size
    ids = lidar_log.vehicle_ids(0)
    assert ids == ["L", "F1", "F2"]
    n_markers = sample_indices(lidar_log.t, MARKER_RATE_HZ).size
    expected = {"/clock": t_len, "/tf": t_len, "/tf_static": 1, "/markers": n_markers}
    for vid in ids:
        expected |= {f"/{vid}/odom": t_len, f"/{vid}/target": t_len, f"/{vid}/scan": s_len}
    assert {topic: len(v) for topic, v in msgs.items()} == expected
    assert {topic: count for topic, _, count in result.topics} == expected
    assert result.messages == sum(expected.values())
    assert result.samples == t_len
    assert result.start_s == 0.0
    assert result.duration_s == pytest.approx(lidar_log.t[-1], abs=1e-9)
    assert n_markers == pytest.approx(DURATION * MARKER_RATE_HZ, abs=1)


def test_stamps_are_simulated_time(lidar_log: RunLog, full_bag: tuple[RosExport, Messages]) -> None:
    _, msgs = full_bag
    want = ns(lidar_log.t)
    assert want[0] == 0
    clock = msgs["/clock"]
    got = [int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec) for _, m in clock]
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal([log_t for log_t, _ in clock], want)
    for topic, items in msgs.items():  # log time = header stamp on every stamped topic
        if topic == "/clock":
            continue
        for log_t, m in items:
            stamps = (
                [stamp_ns(tf.header) for tf in m.transforms]
                if topic.startswith("/tf")
                else [stamp_ns(mk.header) for mk in m.markers]
                if topic == "/markers"
                else [stamp_ns(m.header)]
            )
            assert set(stamps) == {log_t}, topic


def test_odometry(lidar_log: RunLog, full_bag: tuple[RosExport, Messages]) -> None:
    _, msgs = full_bag
    wheelbase = lidar_log.configs[0].vehicle.wheelbase
    for i, vid in enumerate(lidar_log.vehicle_ids(0)):
        odom = [m for _, m in msgs[f"/{vid}/odom"]]
        assert {m.header.frame_id for m in odom} == {"map"}
        assert {m.child_frame_id for m in odom} == {f"{vid}/base_link"}
        pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom])
        np.testing.assert_array_equal(pos[:, 0], lidar_log["x"][:, 0, i])
        np.testing.assert_array_equal(pos[:, 1], lidar_log["y"][:, 0, i])
        assert {m.pose.pose.position.z for m in odom} == {0.0}
        for m, theta in zip(odom, lidar_log["theta"][:, 0, i], strict=True):
            assert_yaw(m.pose.pose.orientation, float(theta))
        lin = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y] for m in odom])
        np.testing.assert_array_equal(lin[:, 0], lidar_log["v"][:, 0, i])
        assert not lin[:, 1].any()
        wz = np.array([m.twist.twist.angular.z for m in odom])
        v, gamma = lidar_log["v"][:, 0, i], lidar_log["gamma"][:, 0, i]
        np.testing.assert_allclose(wz, v * np.tan(gamma) / wheelbase, rtol=1e-13, atol=0.0)
        assert np.abs(wz).max() > 0.01  # the vehicles do turn (round the obstacle)
        assert all(not any(m.pose.covariance) and not any(m.twist.covariance) for m in odom)


def test_targets(lidar_log: RunLog, full_bag: tuple[RosExport, Messages]) -> None:
    _, msgs = full_bag
    for i, vid in enumerate(lidar_log.vehicle_ids(0)):
        goals = [m for _, m in msgs[f"/{vid}/target"]]
        assert {m.header.frame_id for m in goals} == {"map"}
        xy = np.array([[m.pose.position.x, m.pose.position.y] for m in goals])
        np.testing.assert_array_equal(xy[:, 0], lidar_log["target_x"][:, 0, i])
        np.testing.assert_array_equal(xy[:, 1], lidar_log["target_y"][:, 0, i])
        for m, theta in zip(goals[::50], lidar_log["target_theta"][::50, 0, i], strict=True):
            assert_yaw(m.pose.orientation, float(theta))


def test_tf(lidar_log: RunLog, full_bag: tuple[RosExport, Messages]) -> None:
    _, msgs = full_bag
    ids = lidar_log.vehicle_ids(0)
    for k, (_, m) in enumerate(msgs["/tf"]):
        assert [tf.header.frame_id for tf in m.transforms] == ["map"] * len(ids)
        assert [tf.child_frame_id for tf in m.transforms] == [f"{v}/base_link" for v in ids]
        for i, tf in enumerate(m.transforms):
            tr = tf.transform.translation
            assert (tr.x, tr.y, tr.z) == (lidar_log["x"][k, 0, i], lidar_log["y"][k, 0, i], 0.0)
            if k % 25 == 0:
                assert_yaw(tf.transform.rotation, float(lidar_log["theta"][k, 0, i]))
    ((_, static),) = msgs["/tf_static"]
    assert [(tf.header.frame_id, tf.child_frame_id) for tf in static.transforms] == [
        (f"{v}/base_link", f"{v}/laser") for v in ids
    ]
    for tf in static.transforms:
        tr, q = tf.transform.translation, tf.transform.rotation
        assert (tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w) == (0, 0, 0, 0, 0, 0, 1)


def test_scans(lidar_log: RunLog, full_bag: tuple[RosExport, Messages]) -> None:
    _, msgs = full_bag
    scans, lidar = lidar_log.scans, lidar_log.configs[0].lidar
    assert scans is not None
    beams = beam_angles(lidar.fov, lidar.resolution)
    f32 = np.float32
    hits = 0
    for i, vid in enumerate(lidar_log.vehicle_ids(0)):
        items = msgs[f"/{vid}/scan"]
        np.testing.assert_array_equal([t for t, _ in items], ns(scans.t))
        for q, (_, m) in enumerate(items):
            assert m.header.frame_id == f"{vid}/laser"
            assert m.angle_min == f32(beams[0])
            assert m.angle_max == f32(beams[-1])
            assert m.angle_increment == f32(lidar.resolution)  # 270° / 0.5° beams
            np.testing.assert_allclose(
                m.angle_min + np.arange(beams.size) * m.angle_increment, beams, atol=2e-6
            )
            assert (m.range_min, m.range_max) == (0.0, f32(lidar.max_range))
            assert m.scan_time == f32(scans.t[1] - scans.t[0])
            assert len(m.intensities) == 0
            got = np.array(m.ranges, dtype=np.float64)
            log_r = scans.ranges[q, 0, i]
            assert got.size == beams.size
            none = log_r >= f32(lidar.max_range)
            assert np.isposinf(got[none]).all()
            np.testing.assert_array_equal(got[~none].astype(np.float32), log_r[~none])
            np.testing.assert_array_equal(got[~none], log_r[~none].astype(np.float64))
            hits += int((~none).sum())
    assert hits > 1000  # the obstacle is seen: finite ranges were compared


def _ellipse_residual(points: np.ndarray, e: np.ndarray) -> np.ndarray:
    cx, cy, a, b, om = e
    dx, dy = points[:, 0] - cx, points[:, 1] - cy
    u = math.cos(om) * dx + math.sin(om) * dy
    w = -math.sin(om) * dx + math.cos(om) * dy
    return np.abs((u / a) ** 2 + (w / b) ** 2 - 1.0)


def _points(marker: Any) -> np.ndarray:
    return np.array([[p.x, p.y] for p in marker.points]).reshape(-1, 2)


def test_markers(lidar_log: RunLog, full_bag: tuple[RosExport, Messages]) -> None:
    _, msgs = full_bag
    cfg = lidar_log.configs[0]
    world = build_world(cfg.obstacles)
    items = msgs["/markers"]
    times = [t for t, _ in items]
    k_of = {int(t): k for k, t in enumerate(ns(lidar_log.t))}
    static_times = []
    cycle_on = cycle_off = 0
    for log_t, m in items:
        k = k_of[log_t]
        by_ns = defaultdict(list)
        for mk in m.markers:
            by_ns[mk.ns].append(mk)
            assert mk.lifetime.sec == 0
            assert mk.lifetime.nanosec == 0
        if "obstacles" in by_ns:
            static_times.append(log_t)
            (obst,) = by_ns["obstacles"]
            assert (obst.type, obst.action, obst.header.frame_id) == (LINE_STRIP, ADD, "map")
            want = np.asarray(world.geometries[0].exterior.coords)
            np.testing.assert_array_equal(_points(obst), want)
            (encl,) = by_ns["enclosing"]
            assert len(encl.points) == ELLIPSE_POINTS
            assert _ellipse_residual(_points(encl), world.enclosing[0]).max() < 1e-12
            veh = cfg.vehicle
            for mk, vid in zip(by_ns["footprints"], lidar_log.vehicle_ids(0), strict=True):
                assert (mk.header.frame_id, mk.frame_locked) == (f"{vid}/base_link", True)
                pts = _points(mk)
                assert pts[:, 0].min() == -veh.rear_overhang
                assert pts[:, 0].max() == pytest.approx(veh.length - veh.rear_overhang)
                assert np.abs(pts[:, 1]).max() == 0.5 * veh.width
        else:
            assert set(by_ns) == {"limit_cycle", "formation_nodes"}
        (cyc,) = by_ns["limit_cycle"]
        row = lidar_log["cycle"][k, 0]
        if lidar_log["mode"][k, 0, 0] == 1:
            cycle_on += 1
            assert cyc.action == ADD
            assert len(cyc.points) == ELLIPSE_POINTS
            assert _ellipse_residual(_points(cyc), row).max() < 1e-12
        else:
            cycle_off += 1
            assert cyc.action == DELETE
            assert len(cyc.points) == 0
        (nodes,) = by_ns["formation_nodes"]
        assert nodes.type == SPHERE_LIST
        np.testing.assert_array_equal(_points(nodes)[:, 0], lidar_log["target_x"][k, 0, 1:])
        np.testing.assert_array_equal(_points(nodes)[:, 1], lidar_log["target_y"][k, 0, 1:])
    assert cycle_on > 10
    assert cycle_off > 10
    assert static_times[0] == times[0] == 0
    assert np.diff(static_times).max() <= STATIC_MARKER_PERIOD_S * 1e9 + 1
    assert len(static_times) == pytest.approx(DURATION / STATIC_MARKER_PERIOD_S, abs=1)


def test_downsampled_export(lidar_log: RunLog, tmp_path: Path) -> None:
    result = export_ros(lidar_log, tmp_path / "bag", rate_hz=20.0)
    msgs = read_bag(result.path)
    want = ns(lidar_log.t[::5])  # dt = 0.01 s: every 5th sample
    np.testing.assert_array_equal([t for t, _ in msgs["/clock"]], want)
    np.testing.assert_array_equal([t for t, _ in msgs["/F2/odom"]], want)
    odom = [m.pose.pose.position.x for _, m in msgs["/F2/odom"]]
    np.testing.assert_array_equal(odom, lidar_log["x"][::5, 0, 2])
    assert lidar_log.scans is not None
    assert len(msgs["/L/scan"]) == lidar_log.scans.t.size  # the scans keep their period
    assert len(msgs["/markers"]) == sample_indices(lidar_log.t, MARKER_RATE_HZ).size
    slow = export_ros(lidar_log, tmp_path / "slow", rate_hz=2.0)
    scan_t = np.array([t for t, _ in read_bag(slow.path)["/L/scan"]])
    assert slow.count("/L/scan") == scan_t.size == pytest.approx(DURATION * 2.0, abs=1)
    np.testing.assert_allclose(np.diff(scan_t) / 1e9, 0.5, atol=0.1)


def test_sample_indices_nearest(rng: np.random.Generator) -> None:
    t = np.cumsum(rng.uniform(0.001, 0.05, 500))
    for rate in (1.0, 7.5, 33.0):
        idx = sample_indices(t, rate)
        grid = t[0] + np.arange(int((t[-1] - t[0]) * rate) + 1) / rate
        nearest = np.unique(np.abs(t[None, :] - grid[:, None]).argmin(axis=1))
        np.testing.assert_array_equal(idx, nearest)
    np.testing.assert_array_equal(sample_indices(t, 1e4), np.arange(t.size))
    np.testing.assert_array_equal(sample_indices(t, None), np.arange(t.size))
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="rate_hz"):
            sample_indices(t, bad)


def test_bad_batch_index_and_interrupt(
    lidar_log: RunLog, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(ValueError, match="out of range"):
        export_ros(lidar_log, tmp_path / "x", b=1)
    assert not (tmp_path / "x").exists()
    short = lidar_log.every(400)
    first = export_ros(short, tmp_path / "bag")
    before = {p.name: p.read_bytes() for p in first.path.iterdir()}
    calls = []

    def stop(self: Any, k: int) -> None:
        calls.append(k)
        if len(calls) == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(rosbag._Topics, "write_sample", stop)
    with pytest.raises(KeyboardInterrupt):
        export_ros(short, tmp_path / "bag")
    assert {p.name: p.read_bytes() for p in first.path.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # nothing half-written


# --- the command ------------------------------------------------------------------------


def test_cli_end_to_end(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "bag"
    assert main(["export-ros", str(run_dir), "-o", str(bag), "--rate", "10"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert str(bag) in line
    assert "13 topics" in line
    meta = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))
    info = meta["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag.mcap"]
    assert (bag / "bag.mcap").is_file()
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["custom_data"]["formnav_version"] == formnav.__version__
    assert info["custom_data"]["formnav_rate_hz"] == "10"
    entries = info["topics_with_message_count"]
    counts = {e["topic_metadata"]["name"]: e["message_count"] for e in entries}
    msgs = read_bag(bag)
    assert counts == {topic: len(v) for topic, v in msgs.items()}
    assert counts["/clock"] == 20  # 2 s at 10 Hz
    assert f"{info['message_count']} messages" in line
    # a formnav bag is replaced (files a user added are kept), and nothing is left beside it
    (bag / "notes.txt").write_text("mine", encoding="utf-8")
    assert main(["export-ros", str(run_dir), "-o", str(bag), "--rate", "all", "-q"]) == 0
    assert capsys.readouterr().out == ""
    assert len(read_bag(bag)["/clock"]) == 200
    assert (bag / "notes.txt").read_text(encoding="utf-8") == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


def test_cli_refuses_foreign_directory(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "data.txt").write_text("precious", encoding="utf-8")
    (foreign / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n", encoding="utf-8")
    assert main(["export-ros", str(run_dir), "-o", str(foreign), "-q"]) == 1
    err = capsys.readouterr().err
    assert str(foreign) in err
    assert "not empty" in err
    assert sorted(p.name for p in foreign.iterdir()) == ["data.txt", "metadata.yaml"]
    assert (foreign / "data.txt").read_text(encoding="utf-8") == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]
    a_file = tmp_path / "file.mcap"
    a_file.write_text("x", encoding="utf-8")
    assert main(["export-ros", str(run_dir), "-o", str(a_file), "-q"]) == 1
    assert "not a directory" in capsys.readouterr().err
    assert main(["export-ros", str(run_dir), "-o", str(a_file / "bag"), "-q"]) == 1
    assert "cannot write the bag" in capsys.readouterr().err
    assert a_file.read_text(encoding="utf-8") == "x"
    # the run directory itself is not a bag either
    assert main(["export-ros", str(run_dir), "-o", str(run_dir), "-q"]) == 1
    assert (run_dir / "run.json").is_file()


def test_cli_bad_run_dir_and_batch_index(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "bag"
    assert main(["export-ros", str(tmp_path / "missing"), "-o", str(bag)]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["export-ros", str(tmp_path / "empty"), "-o", str(bag)]) == 2
    assert "not a formnav run directory" in capsys.readouterr().err
    for b in ("1", "-1"):
        assert main(["export-ros", str(run_dir), "-o", str(bag), "--batch-index", b]) == 2
        assert "--batch-index" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["export-ros", str(run_dir), "-o", str(bag), "--rate", "0"])
    assert exc.value.code == 2
    assert not bag.exists()


def test_cli_without_rosbags(
    run_dir: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.setitem(sys.modules, name, None)
    assert main(["export-ros", str(run_dir), "-o", str(tmp_path / "bag")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "pip install 'formnav[ros]'" in err
    assert not (tmp_path / "bag").exists()


def test_cli_interrupt(
    run_dir: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    def stop(self: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(rosbag._Topics, "write_static", stop)
    assert main(["export-ros", str(run_dir), "-o", str(tmp_path / "bag")]) == 130
    assert "partial bag was removed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
