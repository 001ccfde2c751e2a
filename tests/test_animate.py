"""Animations of a RunLog (viz/animate.py) and the `formnav animate` / `run --animate` CLI."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from formnav import load_scenario
from formnav.cli import main
from formnav.results.log import RunLog
from formnav.viz.animate import (
    _canvas_rgba,
    _extent,
    _figure,
    _Scene,
    animate,
    frame_count,
    frame_times,
)
from formnav.viz.plots import _ellipse_xy, vehicle_colour
from runcache import SharedRun

HAS_FFMPEG = importlib.util.find_spec("imageio_ffmpeg") is not None


@pytest.fixture(scope="module")
def short_log(engine: str, shared_run: SharedRun) -> RunLog:
    return shared_run(load_scenario("formation-straight", ["time.duration=4"]), engine)


@pytest.fixture(scope="module")
def avoid_log(engine: str, shared_run: SharedRun) -> RunLog:
    # the leader starts its limit cycle at about 17.8 s
    return shared_run(load_scenario("avoid-single", ["time.duration=20"]), engine)


def _gif_frames(path: Path) -> int:
    with Image.open(path) as im:
        assert im.format == "GIF"
        return int(im.n_frames)


def test_frame_count_formula() -> None:
    # the documented example: a 130 s run (dt 0.01) at fps 20, speed 4 -> t_k = 0.2 k <= 130
    fake = SimpleNamespace(t=np.arange(13000) * 0.01, final=SimpleNamespace(t=130.0))
    assert frame_count(fake, fps=20, speed=4) == 651  # type: ignore[arg-type]
    times = frame_times(fake, fps=20, speed=4)  # type: ignore[arg-type]
    assert times.shape == (651,)
    assert times[0] == 0.0
    np.testing.assert_allclose(np.diff(times), 0.2, rtol=1e-12)
    assert times[-1] == pytest.approx(130.0)
    fake_odd = SimpleNamespace(t=np.arange(1000) * 0.01, final=SimpleNamespace(t=10.0))
    assert frame_count(fake_odd, fps=3, speed=1) == 31  # type: ignore[arg-type]
    assert frame_count(fake_odd, fps=1, speed=3) == 4  # type: ignore[arg-type]  # 0, 3, 6, 9


def test_gif_has_the_expected_frames(short_log: RunLog, tmp_path: Path) -> None:
    out = tmp_path / "a.gif"
    n = animate(short_log, out, fps=5, speed=2.0)
    expected = int(np.floor(4.0 * 5 / 2.0)) + 1  # t_k = 0.4 k for t_k <= 4 s
    assert n == expected == frame_count(short_log, fps=5, speed=2.0) == 11
    assert _gif_frames(out) == n
    with Image.open(out) as im:
        assert im.info.get("loop") == 0
        assert im.info.get("duration") == 200  # 1000 / fps ms
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]  # no temporary left


def test_gif_first_frame_has_the_figure_pixel_size(short_log: RunLog, tmp_path: Path) -> None:
    for dpi in (50, 80):
        out = tmp_path / f"d{dpi}.gif"
        animate(short_log, out, fps=2, speed=4.0, dpi=dpi)
        fig = _figure(_extent(short_log, 0), dpi)
        width, height = fig.canvas.get_width_height()
        assert width == 10 * dpi
        assert width % 2 == 0
        assert height % 2 == 0
        with Image.open(out) as im:
            im.seek(0)
            assert im.size == (width, height)


def test_gif_frames_composite_to_the_rendered_canvas(short_log: RunLog, tmp_path: Path) -> None:
    # frames after the first hold only the changed box, unchanged pixels transparent
    out = tmp_path / "delta.gif"
    n = animate(short_log, out, fps=5, speed=1.0, dpi=60)
    fig = _figure(_extent(short_log, 0), 60)
    scene = _Scene(short_log, 0, fig, lidar_rays=False)
    scene.freeze()
    scene.update(short_log.shape[0], float(short_log.final.t))  # the last frame: final state
    scene.render()
    want = _canvas_rgba(fig, fig.canvas.get_width_height())[..., :3].astype(np.int64)
    with Image.open(out) as im:
        im.seek(n - 1)
        got = np.asarray(im.convert("RGB"), dtype=np.int64)
    diff = np.abs(got - want).sum(axis=-1)
    assert diff.mean() < 2.0  # palette quantisation only
    assert (diff > 90).mean() < 1e-3


def test_first_frame_shows_the_vehicles_in_their_colours(short_log: RunLog, tmp_path: Path) -> None:
    out = tmp_path / "c.gif"
    animate(short_log, out, fps=1, speed=4.0)
    with Image.open(out) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=np.int64)
    for i in range(short_log.shape[2]):
        col = vehicle_colour(i).lstrip("#")
        want = np.array([int(col[k : k + 2], 16) for k in (0, 2, 4)])
        close = np.abs(rgb - want).sum(axis=-1) < 40
        assert close.sum() > 20, f"vehicle {i}'s colour is missing from the first frame"


@pytest.mark.skipif(
    not HAS_FFMPEG, reason="imageio-ffmpeg is not installed (pip install imageio-ffmpeg)"
)
def test_mp4_is_written_with_the_expected_frames(short_log: RunLog, tmp_path: Path) -> None:
    import imageio_ffmpeg

    out = tmp_path / "a.mp4"
    n = animate(short_log, out, fps=5, speed=2.0)
    assert n == 11
    assert out.stat().st_size > 1000
    assert out.read_bytes()[4:8] == b"ftyp"
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == n
    meta = imageio_ffmpeg.read_frames(str(out))
    info = next(meta)
    meta.close()
    assert tuple(info["size"]) == _figure(_extent(short_log, 0), 100).canvas.get_width_height()


def test_unknown_suffix_is_refused(short_log: RunLog, tmp_path: Path) -> None:
    out = tmp_path / "a.avi"
    with pytest.raises(ValueError, match=r"\.gif.*\.mp4"):
        animate(short_log, out)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"fps": 0}, "fps"), ({"speed": -1.0}, "speed"), ({"b": 1}, "batch index")],
)
def test_bad_arguments_are_refused(
    short_log: RunLog, tmp_path: Path, kwargs: dict[str, float], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        animate(short_log, tmp_path / "a.gif", **kwargs)  # type: ignore[arg-type]
    assert not list(tmp_path.iterdir())


def test_scene_draws_the_cycle_while_avoiding(avoid_log: RunLog) -> None:
    fig = _figure(_extent(avoid_log, 0), 40)
    scene = _Scene(avoid_log, 0, fig, lidar_rays=True)
    scene.freeze()
    mode = avoid_log["mode"][:, 0, 0]
    on = int(np.flatnonzero(mode == 1)[0])
    scene.update(on, float(avoid_log.t[on]))
    assert scene.cycle.get_visible()
    ex, ey = _ellipse_xy(avoid_log["cycle"][on, 0])
    np.testing.assert_array_equal(scene.cycle.get_xdata(), ex)
    np.testing.assert_array_equal(scene.cycle.get_ydata(), ey)
    assert "avoiding" in scene.status.get_text()
    assert scene.rays is not None
    assert len(scene.rays.get_segments()) > 0
    # the leader's footprint and path follow the logged pose
    np.testing.assert_array_equal(scene.paths[0].get_xdata()[-1], avoid_log["x"][on, 0, 0])
    scene.update(0, 0.0)
    assert not scene.cycle.get_visible()
    assert "tracking" in scene.status.get_text()
    assert scene.stamp.get_text() == "t = 0.00 s"
    # the last frame shows the final state
    end = avoid_log.shape[0]
    scene.update(end, float(avoid_log.final.t))
    assert scene.paths[0].get_xdata()[-1] == avoid_log.final.x[0, 0]


def test_obstacle_run_with_lidar_rays(avoid_log: RunLog, tmp_path: Path) -> None:
    out = tmp_path / "rays.gif"
    n = animate(avoid_log, out, fps=1, speed=5.0, lidar_rays=True, dpi=40)
    assert n == 5  # 0, 5, 10, 15, 20 s
    assert _gif_frames(out) == 5


def test_formation_name_is_shown(short_log: RunLog) -> None:
    fig = _figure(_extent(short_log, 0), 40)
    scene = _Scene(short_log, 0, fig, lidar_rays=False)
    scene.freeze()
    scene.update(3, float(short_log.t[3]))
    name = list(short_log.configs[0].formation.shapes)[int(short_log["shape"][3, 0, 0])]
    assert f"formation: {name}" in scene.status.get_text()


# ------------------------------------------------------------------------------------------ CLI


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "run"
    argv = ["run", "formation-straight", "--set", "time.duration=4", "--no-figures", "-q"]
    assert main([*argv, "-o", str(out)]) == 0
    return out


def test_cli_animate_writes_the_default_gif(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["animate", str(run_dir), "--fps", "5"]) == 0
    out = run_dir / "animation.gif"
    assert _gif_frames(out) == 21  # default speed max(1, 4/40) = 1: t_k = 0.2 k <= 4 s
    assert "21 frames" in capsys.readouterr().out


def test_cli_animate_options(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.gif"
    argv = ["animate", str(run_dir), "-o", str(out), "--fps", "2", "--speed", "2", "-q"]
    assert main([*argv, "--lidar-rays", "--batch-index", "0"]) == 0
    assert _gif_frames(out) == 5


@pytest.mark.skipif(
    not HAS_FFMPEG, reason="imageio-ffmpeg is not installed (pip install imageio-ffmpeg)"
)
def test_cli_animate_mp4(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.mp4"
    assert main(["animate", str(run_dir), "-o", str(out), "--fps", "2", "--speed", "4", "-q"]) == 0
    assert out.stat().st_size > 1000


@pytest.mark.parametrize(
    ("setup", "match"),
    [
        ("missing", "does not exist"),
        ("file", "is not a directory"),
        ("empty", "not a formnav run directory"),
        ("no-log", "has no log.npz"),
        ("corrupt", "corrupt or truncated"),
    ],
)
def test_cli_animate_bad_run_dir_exits_2(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], setup: str, match: str
) -> None:
    target = tmp_path / "d"
    if setup == "file":
        target.write_text("x")
    elif setup != "missing":
        target.mkdir()
    if setup in ("no-log", "corrupt"):
        (target / "run.json").write_text((run_dir / "run.json").read_text())
    if setup == "corrupt":
        (target / "log.npz").write_bytes((run_dir / "log.npz").read_bytes()[:500])
    assert main(["animate", str(target), "-q"]) == 2
    err = capsys.readouterr().err
    assert match in err
    assert str(target) in err
    assert "Traceback" not in err
    assert not (target / "animation.gif").exists() if target.is_dir() else True


def test_cli_animate_bad_output_and_index(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["animate", str(run_dir), "-o", str(tmp_path / "a.avi"), "-q"]) == 2
    assert ".gif or .mp4" in capsys.readouterr().err
    assert main(["animate", str(run_dir), "--batch-index", "1", "-q"]) == 2
    assert "out of range" in capsys.readouterr().err
    assert main(["animate", str(run_dir), "-o", str(tmp_path / "no" / "a.gif"), "-q"]) == 1
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["animate", str(run_dir), "--fps", "0"])
    assert info.value.code == 2


def test_cli_run_animate_writes_animation_gif(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["run", "target-line", "--set", "time.duration=2", "--no-figures", "-q", "--animate"]
    assert main([*argv, "-o", str(out)]) == 0
    assert (out / "log.npz").is_file()
    assert (out / "run.json").is_file()
    assert _gif_frames(out / "animation.gif") == 41  # fps 20, speed max(1, 2/40) = 1
