"""The one-file browser replay: its data against the log, the CLI, and the page in Chromium."""

from __future__ import annotations

import base64
import gzip
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from formnav import load_scenario, simulate
from formnav.cli import main
from formnav.results.log import RunLog
from formnav.viz.replay import DEFAULT_RATE_HZ, replay_payload, write_replay

#: The flags Chromium needs as root on a machine with a closed network.
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
#: The leader's colour (``formnav.viz.plots.vehicle_colour(0)``) as RGB.
LEADER_RGB = (0x1F, 0x77, 0xB4)


@pytest.fixture(scope="module")
def paper_log() -> RunLog:
    return simulate(load_scenario("paper"))


def read_page(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and arrays embedded in a replay page, decoded as a browser would."""
    text = path.read_text("utf-8")
    match = re.search(r"const DATA = (\{.*?\});\n", text, flags=re.S)
    assert match is not None, "no data in the page"
    data = json.loads(match.group(1).replace("<\\/", "</"))
    blob = gzip.decompress(base64.b64decode(data["blob"]))
    arrays = {}
    for name, spec in data["header"]["arrays"].items():
        dtype = np.dtype(spec["dtype"])
        count = int(np.prod(spec["shape"]))
        arrays[name] = np.frombuffer(blob, dtype, count, spec["offset"]).reshape(spec["shape"])
    return data["header"], arrays


def test_page_holds_the_log_at_the_sampled_times(paper_log: RunLog, tmp_path: Path) -> None:
    page = write_replay(paper_log, tmp_path / "r.html", rate_hz=10.0)
    header, arrays = read_page(page)
    stride = header["stride"]
    assert stride == 10  # dt = 0.01 s, every sample logged: 10 per second
    t_len = paper_log.shape[0]
    idx = np.arange(0, t_len, stride)
    rec = np.append(idx, t_len - 1)
    np.testing.assert_array_equal(arrays["t"][:-1], paper_log.t[idx])
    assert arrays["t"][-1] == paper_log.final.t
    for name in ("x", "y", "theta"):
        np.testing.assert_array_equal(arrays[name][:-1], paper_log[name][idx, 0].astype(np.float32))
        final = getattr(paper_log.final, name)[0].astype(np.float32)
        np.testing.assert_array_equal(arrays[name][-1], final)
    for name in ("target_x", "target_y", "v", "gamma", "d", "etheta", "psi"):
        np.testing.assert_array_equal(arrays[name], paper_log[name][rec, 0].astype(np.float32))
    np.testing.assert_array_equal(arrays["mode"], paper_log["mode"][rec, 0])
    np.testing.assert_array_equal(arrays["shape"], paper_log["shape"][rec, 0, 0])
    np.testing.assert_array_equal(
        arrays["cycle"], paper_log["cycle"][rec, 0].astype(np.float32)
    )  # NaN where no cycle: equal NaNs compare equal here
    assert (arrays["mode"][:, 0] == 1).any()  # the leader avoids in `paper`
    scans = paper_log.scans
    assert scans is not None
    np.testing.assert_array_equal(arrays["scan_t"], scans.t)
    np.testing.assert_array_equal(arrays["scan_ranges"], scans.ranges[:, 0])
    assert header["lidar"]["beams"] == scans.ranges.shape[-1]
    assert header["ids"] == paper_log.vehicle_ids(0)
    assert header["shapes"] == list(paper_log.configs[0].formation.shapes)
    assert len(header["obstacles"]) == len(paper_log.configs[0].obstacles)


def test_page_is_self_contained(paper_log: RunLog, tmp_path: Path) -> None:
    text = write_replay(paper_log, tmp_path / "r.html").read_text("utf-8")
    # nothing is fetched: no external script, style, image or font
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert "@import" not in text
    assert "fetch(" not in text
    assert text.count("</script>") == 1  # the data cannot close the script element
    assert "<title>paper — formnav replay</title>" in text


def test_every_sample_and_rate_checks(paper_log: RunLog) -> None:
    full = replay_payload(paper_log, rate_hz=None)
    assert full.header["stride"] == 1
    assert full.arrays["t"].size == paper_log.shape[0] + 1
    coarse = replay_payload(paper_log, rate_hz=DEFAULT_RATE_HZ)
    assert coarse.header["stride"] == 4
    with pytest.raises(ValueError, match="rate_hz"):
        replay_payload(paper_log, rate_hz=0.0)
    with pytest.raises(ValueError, match="batch index 1 is out of range"):
        replay_payload(paper_log, b=1)


def test_ten_minute_paper_run_stays_a_few_megabytes(tmp_path: Path) -> None:
    log = simulate(load_scenario("paper", ["time.duration=600"]))
    size = write_replay(log, tmp_path / "long.html").stat().st_size
    assert size < 3_000_000, f"{size / 1e6:.2f} MB"


def test_cli_run_replay_and_replay_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = tmp_path / "run"
    args = ["run", "target-line", "-o", str(run_dir), "--set", "time.duration=6"]
    assert main([*args, "--replay", "--no-figures", "-q"]) == 0
    first = run_dir / "replay.html"
    header, _ = read_page(first)
    assert header["name"] == "target-line"
    out = tmp_path / "again.html"
    assert main(["replay", str(run_dir), "-o", str(out), "--every-sample"]) == 0
    assert "open it in a browser" in capsys.readouterr().out
    assert read_page(out)[0]["stride"] == 1
    # errors: a wrong suffix, a missing run dir, a bad member, exclusive options
    assert main(["replay", str(run_dir), "-o", str(tmp_path / "x.png")]) == 2
    assert "ending in .html" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "nothing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["replay", str(run_dir), "--batch-index", "3"]) == 2
    assert "out of range" in capsys.readouterr().err
    assert main(["replay", str(run_dir), "--rate", "5", "--every-sample"]) == 2
    assert main(["replay", str(run_dir), "-o", str(tmp_path / "no" / "r.html")]) == 1


# --- the page in a real browser ----------------------------------------------------------


def _chromium() -> str:
    exe = os.environ.get("FORMNAV_CHROMIUM") or shutil.which("chromium")
    if exe is None:
        pytest.skip(
            "no Chromium: the browser test needs Debian's `chromium` package (.ci/run installs "
            "it) or FORMNAV_CHROMIUM=/path/to/chrome"
        )
    return exe


def _leader_pixels(png: bytes, x: float, y: float, half: int = 14) -> int:
    """Pixels of the leader's exact colour in a box around page point ``(x, y)``."""
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r0, c0 = max(0, round(y) - half), max(0, round(x) - half)
    box = img[r0 : round(y) + half, c0 : round(x) + half]
    close = (np.abs(box - np.array(LEADER_RGB)) <= 6).all(axis=-1)
    return int(close.sum())


def test_replay_in_headless_chromium(paper_log: RunLog, tmp_path: Path, artifact_dir: Any) -> None:
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="the browser test drives Chromium through playwright"
    )
    exe = _chromium()
    page_path = write_replay(paper_log, tmp_path / "paper.html")
    shots = artifact_dir("replay")
    print(f"replay screenshots in {shots}")
    t1, t2 = 40.0, 80.0
    k1, k2 = (int(np.searchsorted(paper_log.t, t, side="right")) - 1 for t in (t1, t2))
    x1, y1 = paper_log["x"][k1, 0, 0], paper_log["y"][k1, 0, 0]
    x2, y2 = paper_log["x"][k2, 0, 0], paper_log["y"][k2, 0, 0]
    # nothing else in the leader's colour near the two places: its virtual target (a cross
    # in its colour) stays well away from where the leader is at the other time
    for k, (x, y) in ((k1, (x2, y2)), (k2, (x1, y1))):
        tx, ty = paper_log["target_x"][k, 0, 0], paper_log["target_y"][k, 0, 0]
        assert np.hypot(tx - x, ty - y) > 5.0
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=list(CHROMIUM_ARGS))
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 720}, device_scale_factor=1)
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.goto(page_path.as_uri() + f"#t={t1}")
            page.wait_for_function("window.formnav.ready || window.formnav.errors.length > 0")
            assert page.evaluate("window.formnav.errors") == []
            assert page.evaluate("window.formnav.time()") == pytest.approx(t1)

            def at(x: float, y: float) -> tuple[float, float]:
                p = page.evaluate(f"window.formnav.worldToPage({x}, {y})")
                return float(p["x"]), float(p["y"])

            png1 = page.screenshot(path=str(shots / f"paper-t{t1:g}.png"))
            # the leader's footprint is where the log puts it at t1, and not yet at t2
            assert _leader_pixels(png1, *at(x1, y1)) > 20
            assert _leader_pixels(png1, *at(x2, y2)) == 0
            # the panel shows the log's values of the selected vehicle (the leader)
            cells = page.eval_on_selector_all(
                "#row-0 td[data-k]", "tds => tds.map(td => [td.dataset.k, td.textContent])"
            )
            shown = dict(cells)
            assert float(shown["d"].replace("−", "-")) == pytest.approx(
                paper_log["d"][k1, 0, 0], abs=0.006
            )
            assert float(shown["v"].replace("−", "-")) == pytest.approx(
                paper_log["v"][k1, 0, 0], abs=0.006
            )
            page.evaluate(f"window.formnav.seek({t2})")
            png2 = page.screenshot(path=str(shots / f"paper-t{t2:g}.png"))
            assert _leader_pixels(png2, *at(x2, y2)) > 20
            assert _leader_pixels(png2, *at(x1, y1)) == 0
            # hovering a follower shows its values
            fx, fy = at(paper_log["x"][k2, 0, 1], paper_log["y"][k2, 0, 1])
            page.mouse.move(fx, fy)
            assert "under the cursor" in page.inner_text("#vehicle")
            assert page.inner_text("#vehicle").startswith(paper_log.vehicle_ids(0)[1])
            # zoom around the cursor: the scale grows, the point under the cursor stays
            before = at(x2 + 10.0, y2)
            page.mouse.wheel(0, -400)
            after = at(x2 + 10.0, y2)
            assert after[0] - fx > 1.5 * (before[0] - fx)
            page.screenshot(path=str(shots / f"paper-t{t2:g}-zoomed.png"))
            # playing moves time on
            page.evaluate("window.formnav.seek(0); window.formnav.play()")
            page.wait_for_function("window.formnav.time() > 2", timeout=20_000)
            page.evaluate("window.formnav.pause()")
            assert errors == []
            assert page.evaluate("window.formnav.errors") == []
        finally:
            browser.close()
