"""``tests/sitebuild.py`` judges a build folder: finished, exit code 0, no warning."""

from __future__ import annotations

from pathlib import Path

import pytest

import sitebuild


def _folder(tmp_path: Path, status: str | None, warnings: str = "") -> Path:
    (tmp_path / "html").mkdir()
    (tmp_path / "output.txt").write_text("sphinx-build: 1.0 s\nsome output", encoding="utf-8")
    (tmp_path / "warnings.txt").write_text(warnings, encoding="utf-8")
    if status is not None:
        (tmp_path / "status").write_text(status, encoding="utf-8")
    return tmp_path


def test_a_clean_build_gives_its_pages(tmp_path: Path) -> None:
    assert sitebuild.check(_folder(tmp_path, "0")) == tmp_path / "html"


def test_an_unfinished_build_is_refused(tmp_path: Path) -> None:
    with pytest.raises(AssertionError, match="no finished documentation build"):
        sitebuild.check(_folder(tmp_path, None))


def test_a_failed_build_shows_sphinx_output(tmp_path: Path) -> None:
    with pytest.raises(AssertionError, match="some output"):
        sitebuild.check(_folder(tmp_path, "2"))


def test_a_warning_fails_the_build(tmp_path: Path) -> None:
    with pytest.raises(AssertionError, match="undefined label"):
        sitebuild.check(_folder(tmp_path, "0", "index.md:3: WARNING: undefined label"))


def test_waiting_ends_when_the_build_finishes_or_times_out(tmp_path: Path) -> None:
    folder = _folder(tmp_path, None)
    assert sitebuild.wait_for(folder, timeout_s=0.2) == folder  # gave up: check refuses it
    (folder / "status").write_text("0", encoding="utf-8")
    assert sitebuild.check(sitebuild.wait_for(folder, timeout_s=60.0)) == folder / "html"


def test_a_build_that_cannot_start_still_finishes_as_failed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise OSError("no such interpreter")

    monkeypatch.setattr(sitebuild.subprocess, "run", broken)
    with pytest.raises(OSError, match="no such interpreter"):
        sitebuild.build(tmp_path)
    with pytest.raises(AssertionError, match="no such interpreter"):
        sitebuild.check(sitebuild.wait_for(tmp_path, timeout_s=0.0))
