"""One build of the documentation site into a folder, with the flags of ``make docs``.

The docs tests (``test_docs_site.py``) check the pages of one build. ``make test`` starts it
beside the engine's compilation (``python tests/sitebuild.py OUT --jobs 1``) and hands the
folder to pytest as ``$FORMNAV_TEST_SITE``; the tests wait for that build to finish
(:func:`wait_for`). Without that variable the tests build the site themselves, once per
session. Both ways run :func:`build`, and :func:`check` judges the result.

A build folder holds ``html/``, ``warnings.txt``, ``output.txt`` (Sphinx's own output) and
``status`` (its exit code), written last: a folder without ``status`` holds no finished build.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: The variable through which ``make test`` names a folder it built.
PREBUILT_ENV = "FORMNAV_TEST_SITE"


def build(out: Path, jobs: str = "auto") -> None:
    """``sphinx-build -W --keep-going -n -b html docs out/html``; its exit code to ``status``."""
    out.mkdir(parents=True, exist_ok=True)
    warnings = out / "warnings.txt"
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-j", jobs, "-q"]
    cmd += ["-b", "html", "-w", str(warnings), str(DOCS), str(out / "html")]
    start = time.perf_counter()
    code, text = -1, "sphinx-build could not be run\n"
    try:
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
        code, text = done.returncode, done.stdout + done.stderr
    except Exception as exc:  # still written below: no test waits for a build that never ends
        text += f"{type(exc).__name__}: {exc}\n"
        raise
    finally:
        took = time.perf_counter() - start
        (out / "output.txt").write_text(f"sphinx-build: {took:.1f} s\n{text}", encoding="utf-8")
        (out / "status").write_text(str(code), encoding="utf-8")


def wait_for(out: Path, timeout_s: float = 1200.0) -> Path:
    """``out`` once the build running into it has finished (its ``status`` written)."""
    deadline = time.monotonic() + timeout_s
    while not (out / "status").exists() and time.monotonic() < deadline:
        time.sleep(0.5)
    return out


def check(out: Path) -> Path:
    """The site's ``html`` folder, after asserting the build succeeded with no warning."""
    status = out / "status"
    assert status.exists(), f"{out} holds no finished documentation build"
    output = (out / "output.txt").read_text(encoding="utf-8")
    print(output.splitlines()[0])
    assert status.read_text(encoding="utf-8").strip() == "0", output
    warnings = out / "warnings.txt"
    text = warnings.read_text(encoding="utf-8").strip() if warnings.exists() else ""
    assert text == "", text
    return out / "html"


def main(argv: list[str] | None = None) -> int:
    """Build into ``OUT``; exits 0 whatever Sphinx said (the tests report it)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--jobs", default="auto", help="Sphinx's -j (default: auto)")
    args = parser.parse_args(argv)
    build(args.out, args.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
