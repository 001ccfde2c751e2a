"""Figures carry exactly the logged data, in the units of their axis labels."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from formnav.results.log import RunLog
from formnav.scenario import load_scenario
from formnav.sim.run import simulate, simulate_batch
from formnav.viz.plots import (
    FIGURE_NAMES,
    PlotHandle,
    plot_commands,
    plot_distances,
    plot_errors,
    plot_formation_coordinates,
    plot_trajectory,
    save_figures,
)
from runcache import SharedRun

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def log(engine: str, shared_run: SharedRun) -> RunLog:
    """A short circle run: steering, heading error and distance all vary."""
    return shared_run(load_scenario("target-circle", ["time.duration=3"]), engine)


@pytest.fixture(scope="module")
def fleet_log(engine: str, shared_run: SharedRun) -> RunLog:
    """formation-switch past its first switch (20 s): F → Fn, SFR under way."""
    return shared_run(load_scenario("formation-switch", ["time.duration=25"]), engine)


FLEET_IDS = ("L", "F1", "F2")
FLEET_R_INT = {"L": 1.8, "F1": 2.2, "F2": 2.0}


def _xy(line) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(line.get_xdata()), np.asarray(line.get_ydata())


def _other_lines(handle: PlotHandle, ax) -> list:
    """Lines of ``ax`` that are not handle lines (limits, marks)."""
    drawn = set(handle.lines.values())
    return [line for line in ax.lines if line not in drawn]


def _levels(lines: list, axis: str) -> list[float]:
    """Levels of the constant lines among ``lines``: horizontal (``"y"``) or vertical (``"x"``)."""
    out = []
    for line in lines:
        data = np.asarray(line.get_ydata() if axis == "y" else line.get_xdata(), dtype=float)
        if data.size == 2 and data[0] == data[1]:
            out.append(float(data[0]))
    return sorted(out)


def test_fleet_log_fixture_has_non_trivial_formation_signals(fleet_log):
    """Guards the fleet checks: three vehicles, a switch, moving h and stepping l."""
    assert fleet_log.shape == (2500, 1, 3)
    assert fleet_log.vehicle_ids() == list(FLEET_IDS)
    assert set(np.unique(fleet_log["shape"])) == {0, 1}
    for i in (1, 2):
        assert np.ptp(fleet_log["h"][:, 0, i]) > 0.5
        assert np.ptp(fleet_log["l"][:, 0, i]) > 1.0
    assert np.ptp(np.hypot(*(fleet_log[k][:, 0, 1] - fleet_log[k][:, 0, 2] for k in "xy"))) > 0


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


def test_plot_functions_batch_member_b_plots_that_member(engine: str):
    cfgs = [
        load_scenario("target-line", ["time.duration=1"]),
        load_scenario("target-line", ["time.duration=1", "fleet.leader.start.y=-2"]),
    ]
    batch = simulate_batch(cfgs, engine=engine)
    assert not np.array_equal(batch["y"][:, 0, 0], batch["y"][:, 1, 0])
    _, y = _xy(plot_trajectory(batch, b=1).lines["L"])
    np.testing.assert_array_equal(y, batch["y"][:, 1, 0])
    _, d = _xy(plot_errors(batch, b=1).lines["L:d"])
    np.testing.assert_array_equal(d, batch["d"][:, 1, 0])
    _, g = _xy(plot_commands(batch, b=1).lines["L:gamma"])
    np.testing.assert_allclose(g, np.degrees(batch["gamma"][:, 1, 0]), rtol=1e-15, atol=0)


# --------------------------------------------------------------------------- files


# --------------------------------------------------------------------------- distances


def test_plot_distances_pair_lines_are_logged_distances(fleet_log):
    handle = plot_distances(fleet_log)
    assert isinstance(handle.figure, Figure)
    x, y = fleet_log["x"][:, 0, :], fleet_log["y"][:, 0, :]
    pairs = {"L-F1": (0, 1), "L-F2": (0, 2), "F1-F2": (1, 2)}
    for name, (i, j) in pairs.items():
        t, dist = _xy(handle.lines[name])
        np.testing.assert_array_equal(t, fleet_log.t)
        np.testing.assert_array_equal(dist, np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]))
        assert handle.lines[name] in handle.axes["d"].lines
    pair_names = {k for k in handle.lines if not k.startswith("R_int:")}
    assert pair_names == set(pairs)


def test_plot_distances_r_int_lines_at_configured_radii(fleet_log):
    cfg = fleet_log.configs[0]
    configured = [cfg.fleet.leader.r_int] + [r for _, r, _ in cfg.fleet.followers.resolved()]
    assert dict(zip(FLEET_IDS, configured, strict=True)) == FLEET_R_INT
    handle = plot_distances(fleet_log)
    for vid, radius in FLEET_R_INT.items():
        line = handle.lines[f"R_int:{vid}"]
        assert np.all(np.asarray(line.get_ydata()) == radius), vid
        assert f"{radius:g} m" in line.get_label()
        assert line in handle.axes["d"].lines
    assert {k for k in handle.lines if k.startswith("R_int:")} == {f"R_int:{v}" for v in FLEET_IDS}


def test_plot_distances_draws_r_ext_and_switch_mark(fleet_log):
    handle = plot_distances(fleet_log)
    ax = handle.axes["d"]
    assert ax.get_xlabel() == "t [s]"
    assert ax.get_ylabel() == "distance [m]"
    others = _other_lines(handle, ax)
    assert _levels(others, "y") == [2.7]  # R_ext (the R_int lines are handle lines)
    assert _levels(others, "x") == [20.0]  # the switch at 20 s (the one at 60 s is past the end)


# --------------------------------------------------------------------------- formation


def test_plot_formation_coordinates_lines_are_logged_h_and_l(fleet_log):
    handle = plot_formation_coordinates(fleet_log)
    for i, vid in enumerate(FLEET_IDS[1:], start=1):
        th, h = _xy(handle.lines[f"{vid}:h"])
        tl, l_ = _xy(handle.lines[f"{vid}:l"])
        np.testing.assert_array_equal(th, fleet_log.t)
        np.testing.assert_array_equal(tl, fleet_log.t)
        np.testing.assert_array_equal(h, fleet_log["h"][:, 0, i])
        np.testing.assert_array_equal(l_, fleet_log["l"][:, 0, i])
        assert handle.lines[f"{vid}:h"] in handle.axes["h"].lines
        assert handle.lines[f"{vid}:l"] in handle.axes["l"].lines
    assert set(handle.lines) == {f"{v}:{c}" for v in FLEET_IDS[1:] for c in "hl"}  # no leader


def test_plot_formation_coordinates_axes_labelled_in_metres(fleet_log):
    axes = plot_formation_coordinates(fleet_log).axes
    assert axes["h"].get_ylabel().startswith("h [m]")
    assert axes["l"].get_ylabel().startswith("l [m]")
    assert axes["l"].get_xlabel() == "t [s]"


def test_plot_trajectory_fleet_has_a_path_per_vehicle(fleet_log):
    handle = plot_trajectory(fleet_log)
    for i, vid in enumerate(FLEET_IDS):
        x, y = _xy(handle.lines[vid])
        np.testing.assert_array_equal(x, fleet_log["x"][:, 0, i])
        np.testing.assert_array_equal(y, fleet_log["y"][:, 0, i])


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


def test_save_figures_with_obstacles_adds_lidar(tmp_path, engine: str):
    log = simulate(load_scenario("avoid-single", ["time.duration=0.5"]), engine=engine)
    out = tmp_path / "avoid"
    written = save_figures(log, out, dpi=40)
    assert [p.name for p in written] == [
        "trajectory.png",
        "errors.png",
        "commands.png",
        "lidar.png",
    ]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in written)
    for path in written:
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC, path.name
        assert len(data) > 1000, path.name


def test_save_figures_fleet_adds_distances_and_formation(fleet_log, tmp_path):
    out = tmp_path / "fleet"
    written = save_figures(fleet_log, out, dpi=40)
    names = ["trajectory", "errors", "commands", "distances", "formation"]
    assert [p.name for p in written] == [f"{n}.png" for n in names]
    assert set(names) | {"lidar"} == set(FIGURE_NAMES)  # lidar only with obstacles
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in written)
    for path in written:
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC, path.name
        assert len(data) > 1000, path.name
