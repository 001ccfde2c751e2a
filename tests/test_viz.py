"""Figures carry exactly the logged data, in the units of their axis labels."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from formnav.log import RunLog
from formnav.run import simulate, simulate_batch
from formnav.scenario import load_scenario
from formnav.viz.plots import (
    PlotHandle,
    plot_commands,
    plot_errors,
    plot_trajectory,
    save_figures,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def log() -> RunLog:
    """A short circle run: steering, heading error and distance all vary."""
    return simulate(load_scenario("target-circle", ["time.duration=3"]))


def _xy(line) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(line.get_xdata()), np.asarray(line.get_ydata())


def test_log_fixture_has_non_trivial_signals(log):
    """Guards the checks below: degrees and radians must be distinguishable."""
    assert np.abs(log["etheta"][:, 0, 0]).max() > 0.05
    assert np.abs(log["gamma"][:, 0, 0]).max() > 0.05
    assert np.ptp(log["v"][:, 0, 0]) > 0.0


# --------------------------------------------------------------------------- trajectory


def test_plot_trajectory_lines_are_logged_paths(log):
    handle = plot_trajectory(log)
    assert isinstance(handle, PlotHandle)
    assert isinstance(handle.figure, Figure)
    x, y = _xy(handle.lines["L"])
    np.testing.assert_array_equal(x, log["x"][:, 0, 0])
    np.testing.assert_array_equal(y, log["y"][:, 0, 0])
    tx, ty = _xy(handle.lines["L:target"])
    np.testing.assert_array_equal(tx, log["target_x"][:, 0, 0])
    np.testing.assert_array_equal(ty, log["target_y"][:, 0, 0])
    assert handle.lines["L"] in handle.axes["xy"].lines


def test_plot_trajectory_axes_labelled_in_metres(log):
    ax = plot_trajectory(log).axes["xy"]
    assert ax.get_xlabel() == "x [m]"
    assert ax.get_ylabel() == "y [m]"
    assert "target-circle" in ax.get_title()


# --------------------------------------------------------------------------- errors


def test_plot_errors_lines_are_logged_d_and_etheta_in_degrees(log):
    handle = plot_errors(log)
    t, d = _xy(handle.lines["L:d"])
    np.testing.assert_array_equal(t, log.t)
    np.testing.assert_array_equal(d, log["d"][:, 0, 0])
    te, e = _xy(handle.lines["L:etheta"])
    np.testing.assert_array_equal(te, log.t)
    np.testing.assert_allclose(e, np.degrees(log["etheta"][:, 0, 0]), rtol=1e-15, atol=0)
    assert handle.lines["L:d"] in handle.axes["d"].lines
    assert handle.lines["L:etheta"] in handle.axes["etheta"].lines


def test_plot_errors_axes_labelled_with_units(log):
    axes = plot_errors(log).axes
    assert axes["d"].get_ylabel() == "d [m]"
    assert axes["etheta"].get_ylabel() == "eθ [deg]"
    assert axes["etheta"].get_xlabel() == "t [s]"


# --------------------------------------------------------------------------- commands


def test_plot_commands_lines_are_logged_v_and_gamma_in_degrees(log):
    handle = plot_commands(log)
    t, v = _xy(handle.lines["L:v"])
    np.testing.assert_array_equal(t, log.t)
    np.testing.assert_array_equal(v, log["v"][:, 0, 0])
    tg, g = _xy(handle.lines["L:gamma"])
    np.testing.assert_array_equal(tg, log.t)
    np.testing.assert_allclose(g, np.degrees(log["gamma"][:, 0, 0]), rtol=1e-15, atol=0)
    assert np.abs(g).max() <= 30.0 + 1e-9


def test_plot_commands_axes_labelled_with_units_and_limits_drawn(log):
    handle = plot_commands(log)
    ax_v, ax_g = handle.axes["v"], handle.axes["gamma"]
    assert ax_v.get_ylabel() == "v [m/s]"
    assert ax_g.get_ylabel() == "γ [deg]"
    assert ax_g.get_xlabel() == "t [s]"
    drawn = set(handle.lines.values())
    v_limits = sorted(
        float(np.asarray(line.get_ydata())[0]) for line in ax_v.lines if line not in drawn
    )
    g_limits = sorted(
        float(np.asarray(line.get_ydata())[0]) for line in ax_g.lines if line not in drawn
    )
    assert v_limits == pytest.approx([0.1, 1.5])
    assert g_limits == pytest.approx([-30.0, 30.0])


# --------------------------------------------------------------------------- batch member


def test_plot_functions_batch_member_b_plots_that_member():
    cfgs = [
        load_scenario("target-line", ["time.duration=1"]),
        load_scenario("target-line", ["time.duration=1", "fleet.leader.start.y=-2"]),
    ]
    batch = simulate_batch(cfgs)
    assert not np.array_equal(batch["y"][:, 0, 0], batch["y"][:, 1, 0])
    _, y = _xy(plot_trajectory(batch, b=1).lines["L"])
    np.testing.assert_array_equal(y, batch["y"][:, 1, 0])
    _, d = _xy(plot_errors(batch, b=1).lines["L:d"])
    np.testing.assert_array_equal(d, batch["d"][:, 1, 0])
    _, g = _xy(plot_commands(batch, b=1).lines["L:gamma"])
    np.testing.assert_allclose(g, np.degrees(batch["gamma"][:, 1, 0]), rtol=1e-15, atol=0)


# --------------------------------------------------------------------------- files


def test_save_figures_writes_three_pngs(log, tmp_path):
    out = tmp_path / "figs" / "nested"
    written = save_figures(log, out, dpi=40)
    assert [p.name for p in written] == ["trajectory.png", "errors.png", "commands.png"]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in written)
    for path in written:
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC, path.name
        assert len(data) > 1000, path.name
