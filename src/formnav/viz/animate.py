"""Animation of a :class:`~formnav.results.log.RunLog` as a GIF or an MP4 file.

:func:`animate` draws one batch member frame by frame: obstacles and their
enclosing ellipses (the helpers of :mod:`formnav.viz.plots`), each vehicle's
footprint at its pose, its past path, its virtual target and a line to it, the
leader's limit cycle while it avoids, optionally the leader's LIDAR rays, the
formation in force and the time.  The figure is made once and its artists are
updated in place; each frame is handed to the writer as soon as it is drawn, so
memory does not grow with the number of frames.

Frame times
-----------
With ``Δ = speed / fps`` seconds of simulated time per frame, frame ``k`` shows
the run at ``t_k = t_0 + k·Δ`` for every ``t_k ≤ t_end``, where ``t_0 = log.t[0]``
and ``t_end = log.final.t`` (the final state, one step after the last logged
sample): :func:`frame_count` frames, ``floor((t_end − t_0) / Δ) + 1``.  A 130 s
run at ``fps=20, speed=4`` gives ``Δ = 0.2 s`` and 651 frames, played in 32.55 s.
Each frame shows the last logged sample at or before ``t_k`` (the final state
at ``t_end``).
"""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.animation import AbstractMovieWriter, FFMpegWriter, PillowWriter
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon

from formnav._typing import FloatArray, IntArray
from formnav.results.log import RunLog
from formnav.viz.plots import PlotHandle, _draw_obstacles, _ellipse_xy, vehicle_colour

__all__ = ["SUPPORTED_SUFFIXES", "animate", "frame_count", "frame_times"]

#: Output suffixes :func:`animate` can write.
SUPPORTED_SUFFIXES = (".gif", ".mp4")
#: Tolerance on frame times, in frames (float round-off of ``k·Δ``).
_FRAME_TOL = 1e-6
#: Figure width [in]; the height follows the extent of the run, within limits.
_WIDTH_IN = 10.0
_HEIGHT_IN = (4.0, 8.0)
#: Palette index of "unchanged since the previous frame" in GIF frames after the first.
_TRANSPARENT = 255
#: At most this many LIDAR rays are drawn (every k-th beam); every return is drawn.
_MAX_RAYS = 120


def _frame_step(fps: float, speed: float) -> float:
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive number, got {speed!r}")
    return speed / fps


def frame_count(log: RunLog, fps: float = 20, speed: float = 1.0) -> int:
    """Number of frames :func:`animate` writes: ``floor((t_end − t_0)·fps/speed) + 1``.

    ``t_0`` is the first logged time and ``t_end`` the time of the final state.

    Examples
    --------
    >>> from formnav import load_scenario, simulate
    >>> log = simulate(load_scenario("target-line", ["time.duration=4"]))
    >>> frame_count(log, fps=5, speed=2.0)
    11
    """
    step = _frame_step(fps, speed)
    span = float(log.final.t) - float(log.t[0])
    return math.floor(span / step + _FRAME_TOL) + 1


def frame_times(log: RunLog, fps: float = 20, speed: float = 1.0) -> FloatArray:
    """Simulated times ``t_k = t_0 + k·speed/fps`` of the frames, ``(frame_count,)`` [s]."""
    step = _frame_step(fps, speed)
    k = np.arange(frame_count(log, fps, speed), dtype=np.float64)
    times: FloatArray = float(log.t[0]) + step * k
    return times


def _sample_indices(log: RunLog, times: FloatArray, step: float) -> IntArray:
    """Index into ``(log.t, log.final.t)`` of the last sample at or before each time."""
    t_ext = np.append(log.t, log.final.t)
    idx = np.searchsorted(t_ext, times + _FRAME_TOL * step, side="right") - 1
    return np.clip(idx, 0, t_ext.size - 1).astype(np.int64)


def _writer(suffix: str, fps: int) -> AbstractMovieWriter:
    if suffix == ".gif":
        return _StreamingPillowWriter(fps=fps)
    if suffix == ".mp4":
        return _CanvasFFMpegWriter(fps=fps, codec="h264")
    raise ValueError(
        f"cannot write an animation with suffix '{suffix}'; "
        f"use one of {', '.join(SUPPORTED_SUFFIXES)}"
    )


def _canvas_rgba(fig: Figure, size: tuple[int, int]) -> npt.NDArray[np.uint8]:
    """The ``(H, W, 4)`` RGBA pixels :meth:`_Scene.render` left on the canvas (no redraw)."""
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    buf: npt.NDArray[np.uint8] = np.asarray(canvas.buffer_rgba())  # type: ignore[no-untyped-call]
    if (buf.shape[1], buf.shape[0]) != size:
        raise RuntimeError(f"canvas is {buf.shape[1]}x{buf.shape[0]} px, the writer expects {size}")
    return buf


class _StreamingPillowWriter(PillowWriter):
    """:class:`~matplotlib.animation.PillowWriter` that writes each frame as it is grabbed.

    The stock writer keeps every frame in a list and encodes them all in
    ``finish``, so its memory grows with the number of frames.  This one writes
    the GIF header with the first frame and then one image block per frame
    (via Pillow's ``GifImagePlugin.getheader`` / ``getdata``), keeping only the
    open file and the previous frame's pixels.  Each later frame is the box of
    pixels that changed, with its own adaptive palette and the unchanged pixels
    transparent (GIF disposal 1), which keeps files small.  Every grabbed frame
    becomes one GIF frame (identical frames are not merged).  The frame is the
    canvas as the scene left it (blitted), not a new ``savefig``.
    """

    def setup(self, fig: Figure, outfile: Any, dpi: float | None = None) -> None:
        AbstractMovieWriter.setup(self, fig, outfile, dpi=dpi)
        self._fh = Path(outfile).open("wb")  # noqa: SIM115 -- closed in finish()
        self._count = 0
        self._ms = round(1000.0 / self.fps)
        self._previous: npt.NDArray[np.uint8] | None = None

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        from PIL import GifImagePlugin, Image

        rgb = np.ascontiguousarray(_canvas_rgba(self.fig, self.frame_size)[..., :3])
        previous, self._previous = self._previous, rgb
        if previous is None:  # first frame: the whole canvas, 256 colours
            frame = Image.fromarray(rgb, "RGB").quantize(256, method=Image.Quantize.MEDIANCUT)
            header, _ = GifImagePlugin.getheader(frame, info={"loop": 0, "duration": self._ms})
            for chunk in header:
                self._fh.write(chunk)
            chunks = GifImagePlugin.getdata(
                frame, (0, 0), duration=self._ms, include_color_table=True
            )
        else:  # later frames: the box of changed pixels; unchanged ones transparent
            changed = (rgb != previous).any(axis=-1)
            rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
            if rows.size == 0:
                rows, cols = np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)
            r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
            box = Image.fromarray(np.ascontiguousarray(rgb[r0:r1, c0:c1]), "RGB")
            quant = box.quantize(_TRANSPARENT, method=Image.Quantize.FASTOCTREE)
            index = np.array(quant, dtype=np.uint8)
            index[~changed[r0:r1, c0:c1]] = _TRANSPARENT
            frame = Image.fromarray(index, "P")
            palette = quant.getpalette() or []
            frame.putpalette(palette[: 3 * _TRANSPARENT] + [0] * (768 - len(palette)))
            chunks = GifImagePlugin.getdata(
                frame, (c0, r0), duration=self._ms, include_color_table=True,
                transparency=_TRANSPARENT, disposal=1,
            )  # fmt: skip
        for chunk in chunks:
            self._fh.write(chunk)
        self._count += 1

    def finish(self) -> None:
        try:
            if self._count:
                self._fh.write(b";")
        finally:
            self._fh.close()


class _CanvasFFMpegWriter(FFMpegWriter):
    """:class:`~matplotlib.animation.FFMpegWriter` piping the canvas as the scene left it."""

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        self._proc.stdin.write(_canvas_rgba(self.fig, self.frame_size))  # type: ignore[attr-defined]


def _extent(log: RunLog, b: int) -> tuple[float, float, float, float]:
    """Axis limits covering every pose, target, obstacle and limit cycle of member ``b``."""
    from formnav.sensing.world import build_world, footprint_radius

    cfg = log.configs[b]
    reach = footprint_radius(cfg.vehicle)  # every footprint lies within it of its reference point
    xs = [log["x"][:, b, :], log["target_x"][:, b, :], log.final.x[b]]
    ys = [log["y"][:, b, :], log["target_y"][:, b, :], log.final.y[b]]
    x = np.concatenate([np.ravel(a) for a in xs])
    y = np.concatenate([np.ravel(a) for a in ys])
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    lo_x, hi_x = float(x.min()) - reach, float(x.max()) + reach
    lo_y, hi_y = float(y.min()) - reach, float(y.max()) + reach
    for geom in build_world(cfg.obstacles).geometries:
        gx0, gy0, gx1, gy1 = geom.bounds
        lo_x, lo_y, hi_x, hi_y = min(lo_x, gx0), min(lo_y, gy0), max(hi_x, gx1), max(hi_y, gy1)
    on = log["mode"][:, b, 0] == 1
    if on.any():
        cyc = log["cycle"][on, b, :]
        cyc = cyc[np.isfinite(cyc).all(axis=-1)]
        if cyc.size:
            r = np.maximum(cyc[:, 2], cyc[:, 3])
            lo_x, hi_x = (
                min(lo_x, float((cyc[:, 0] - r).min())),
                max(hi_x, float((cyc[:, 0] + r).max())),
            )
            lo_y, hi_y = (
                min(lo_y, float((cyc[:, 1] - r).min())),
                max(hi_y, float((cyc[:, 1] + r).max())),
            )
    pad = 0.03 * max(hi_x - lo_x, hi_y - lo_y)
    return lo_x - pad, hi_x + pad, lo_y - pad, hi_y + pad


def _figure(extent: tuple[float, float, float, float], dpi: float) -> Figure:
    """A figure of even pixel size (H.264 needs it) shaped roughly like the run."""
    x0, x1, y0, y1 = extent
    height = min(max(0.8 * _WIDTH_IN * (y1 - y0) / (x1 - x0) + 1.2, _HEIGHT_IN[0]), _HEIGHT_IN[1])
    w_px = 2 * round(_WIDTH_IN * dpi / 2)
    h_px = 2 * round(height * dpi / 2)
    fig = Figure(figsize=(w_px / dpi, h_px / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _fit_equal(ax: Axes, extent: tuple[float, float, float, float]) -> None:
    """Set limits containing ``extent`` with equal scales on the axes box as laid out."""
    x0, x1, y0, y1 = extent
    box = ax.get_window_extent()
    per_px = max((x1 - x0) / box.width, (y1 - y0) / box.height)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    hw, hh = 0.5 * per_px * box.width, 0.5 * per_px * box.height
    ax.set_xlim(cx - hw, cx + hw)
    ax.set_ylim(cy - hh, cy + hh)


class _Scene:
    """The artists of one animation: a static background drawn once, moving artists blitted."""

    def __init__(self, log: RunLog, b: int, fig: Figure, lidar_rays: bool) -> None:
        from formnav.sensing.world import footprint_corners

        self._footprint_corners = footprint_corners
        cfg = log.configs[b]
        self.cfg = cfg
        self.log = log
        self.b = b
        self.fig = fig
        n = log.shape[2]
        # poses at the logged samples followed by the final state: (T + 1, N)
        self.x = np.vstack((log["x"][:, b, :], log.final.x[b][None]))
        self.y = np.vstack((log["y"][:, b, :], log.final.y[b][None]))
        self.theta = np.vstack((log["theta"][:, b, :], log.final.theta[b][None]))
        self.shape_names = list(cfg.formation.shapes)

        ax = fig.subplots()
        self.ax = ax
        handle = PlotHandle(fig, {"xy": ax})
        _draw_obstacles(ax, log, b, handle)
        for name, artist in handle.lines.items():  # the static plot's cycles of the whole run
            if name.startswith("cycle:"):
                artist.remove()
        self.extent = _extent(log, b)
        x0, x1, y0, y1 = self.extent
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_autoscale_on(False)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{cfg.name} (batch member {b})" if log.shape[1] > 1 else cfg.name)
        ax.grid(alpha=0.3)

        self.moving: list[Artist] = []
        self.rays: LineCollection | None = None
        self.returns: Line2D | None = None
        if lidar_rays:
            from formnav.sensing.lidar import beam_angles

            if log.scans is None:
                raise ValueError(
                    "lidar_rays: the run log stores no LIDAR scans; run the scenario with "
                    "lidar.log_period > 0 (default 0.25 s), or animate without the rays"
                )
            self.scans = log.scans
            self.beams = beam_angles(cfg.lidar.fov, cfg.lidar.resolution)
            every = max(1, math.ceil(self.beams.size / _MAX_RAYS))
            self.ray_beams = np.arange(0, self.beams.size, every)
            self.rays = LineCollection([], colors="#17becf", linewidths=0.5, alpha=0.4)
            ax.add_collection(self.rays)
            (self.returns,) = ax.plot([], [], ".", ms=2.5, color="#0e7c87")
            self.returns.set_label(f"{log.vehicle_ids(b)[0]} LIDAR returns (noise-free)")
            self.moving += [self.rays, self.returns]

        (self.cycle,) = ax.plot([], [], color="#e377c2", lw=1.6, ls=":")
        self.cycle.set_label("limit cycle followed")
        self.moving.append(self.cycle)
        self.paths: list[Line2D] = []
        self.links: list[Line2D] = []
        self.targets: list[Line2D] = []
        self.bodies: list[Polygon] = []
        for i, vid in enumerate(log.vehicle_ids(b)):
            col = vehicle_colour(i)
            (path,) = ax.plot([], [], color=col, lw=1.5, label=vid)
            (link,) = ax.plot([], [], color=col, lw=0.8, ls="--", alpha=0.8)
            (target,) = ax.plot([], [], "x", color=col, ms=7, mew=1.8)
            body = Polygon(
                np.zeros((4, 2)), closed=True, facecolor=col, edgecolor="k", lw=0.6, alpha=0.8
            )
            ax.add_patch(body)
            self.paths.append(path)
            self.links.append(link)
            self.targets.append(target)
            self.bodies.append(body)
        self.moving += [*self.paths, *self.links, *self.bodies, *self.targets]
        if n <= 8:
            target_key = Line2D([], [], ls="none", marker="x", color="0.3", mew=1.8)
            handles, labels = ax.get_legend_handles_labels()
            fig.legend(
                [*handles, target_key], [*labels, "virtual target"], loc="outside right upper",
                fontsize=8,
            )  # fmt: skip
        box = {"facecolor": "white", "alpha": 0.85, "lw": 0}
        self.stamp = ax.text(
            0.01, 0.965, "", transform=ax.transAxes, va="top", ha="left", fontsize=10, bbox=box
        )
        # the formation and the leader's behaviour change a few times per run: they are part of
        # the background, which is redrawn when they change (text rendering is slow)
        self.status = ax.text(
            0.99, 0.965, "", transform=ax.transAxes, va="top", ha="right", fontsize=10, bbox=box
        )
        self.moving.append(self.stamp)
        for artist in self.moving:
            artist.set_animated(True)  # left out of the background, drawn by render()
        self._background: Any = None

    def freeze(self) -> None:
        """Fix the layout and the equal-scale limits, and draw the static background once."""
        canvas = self.fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        for _ in range(2):  # the tick labels of the fitted limits can move the axes box a little
            canvas.draw()  # type: ignore[no-untyped-call]
            _fit_equal(self.ax, self.extent)
        self.fig.set_layout_engine("none")
        self._redraw_background()

    def _redraw_background(self) -> None:
        canvas = self.fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        canvas.draw()  # type: ignore[no-untyped-call]
        self._background = canvas.copy_from_bbox(self.fig.bbox)  # type: ignore[no-untyped-call]

    def update(self, p: int, t: float) -> None:
        """Show pose sample ``p`` of ``(log.t, log.final.t)`` at frame time ``t``."""
        log, b = self.log, self.b
        j = min(p, log.shape[0] - 1)  # logged quantities: the last record at the end
        x, y, th = self.x[p], self.y[p], self.theta[p]
        corners = self._footprint_corners(x, y, th, self.cfg.vehicle)
        tx, ty = log["target_x"][j, b], log["target_y"][j, b]
        for i in range(x.shape[0]):
            self.paths[i].set_data(self.x[: p + 1, i], self.y[: p + 1, i])
            self.bodies[i].set_xy(corners[i])
            self.targets[i].set_data([tx[i]], [ty[i]])
            self.links[i].set_data([x[i], tx[i]], [y[i], ty[i]])
        avoiding = int(log["mode"][j, b, 0]) == 1
        cyc = log["cycle"][j, b]
        if avoiding and np.isfinite(cyc).all():
            self.cycle.set_data(*_ellipse_xy(cyc))
            self.cycle.set_visible(True)
        else:
            self.cycle.set_visible(False)
        if self.rays is not None and self.returns is not None:
            q = self.scans.nearest(t)  # the leader's last stored scan, from where it was taken
            sx, sy, sth = self.scans.pose[q, b, 0]
            ranges = np.asarray(self.scans.ranges[q, b, 0], dtype=np.float64)
            ang = sth + self.beams
            ends = np.column_stack((sx + ranges * np.cos(ang), sy + ranges * np.sin(ang)))
            ray_ends = ends[self.ray_beams]
            starts = np.broadcast_to(np.array([sx, sy]), ray_ends.shape)
            self.rays.set_segments(list(np.stack((starts, ray_ends), axis=1)))
            hit = ranges < self.cfg.lidar.max_range
            self.returns.set_data(ends[hit, 0], ends[hit, 1])
        self.stamp.set_text(f"t = {t:.2f} s")
        status = "leader: " + ("avoiding" if avoiding else "tracking")
        if x.shape[0] > 1:
            status = f"formation: {self.shape_names[int(log['shape'][j, b, 0])]}   {status}"
        if status != self.status.get_text():
            self.status.set_text(status)
            self._redraw_background()

    def render(self) -> None:
        """Restore the background and draw the moving artists onto the canvas."""
        canvas = self.fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        canvas.restore_region(self._background)  # type: ignore[no-untyped-call]
        for artist in self.moving:
            self.ax.draw_artist(artist)


def animate(
    log: RunLog,
    out_path: str | os.PathLike[str],
    b: int = 0,
    fps: int = 20,
    speed: float = 1.0,
    lidar_rays: bool = False,
    progress: bool = False,
    dpi: float = 100,
) -> int:
    """Write an animation of batch member ``b`` to ``out_path``; return the frame count.

    Parameters
    ----------
    log : RunLog
    out_path : path
        ``.gif`` (Pillow, written frame by frame) or ``.mp4`` (H.264 through the
        ffmpeg binary of ``imageio-ffmpeg``).  Written under a temporary name in
        the same directory and renamed when complete.
    b : int
        Batch member.
    fps : int
        Frames per second of the output.  GIF stores frame delays in 1/100 s, so
        its playback rate is ``100 / round(100 / fps)``.
    speed : float
        Simulated seconds per second of playback: a frame every ``speed / fps``
        simulated seconds (see the module docstring and :func:`frame_count`).
    lidar_rays : bool
        Draw the leader's LIDAR beams (at most 120 of them) and returns: its last
        scan stored in the log at or before each frame
        (:class:`~formnav.results.log.ScanLog`, every ``lidar.log_period``).
    progress : bool
        A progress bar on stderr.
    dpi : float
        Pixels per inch; the figure is 10 in wide.

    Returns
    -------
    int
        Number of frames written, ``frame_count(log, fps, speed)``.

    Raises
    ------
    ValueError
        For an unsupported suffix, a batch index out of range, a
        non-positive ``fps`` or ``speed``, or ``lidar_rays`` on a log without scans.
    """
    import matplotlib as mpl
    from tqdm.auto import tqdm

    out_path = Path(out_path)
    suffix = out_path.suffix.lower()
    writer = _writer(suffix, fps)
    b_size = log.shape[1]
    if not 0 <= b < b_size:
        raise ValueError(f"batch index {b} is out of range for a log of {b_size} member(s)")
    step = _frame_step(fps, speed)
    times = frame_times(log, fps, speed)
    samples = _sample_indices(log, times, step)
    scene = _Scene(log, b, _figure(_extent(log, b), dpi), lidar_rays)
    scene.freeze()
    rc: contextlib.AbstractContextManager[Any] = contextlib.nullcontext()
    if suffix == ".mp4":
        import imageio_ffmpeg  # type: ignore[import-untyped]

        # the ffmpeg binary shipped with imageio-ffmpeg, for this call only
        rc = mpl.rc_context({"animation.ffmpeg_path": imageio_ffmpeg.get_ffmpeg_exe()})
    tmp = out_path.with_name(f".{out_path.stem}.tmp{out_path.suffix}")
    try:
        with (
            rc,
            writer.saving(scene.fig, str(tmp), dpi),
            tqdm(
                total=len(times), disable=not progress, desc=out_path.name, unit="frame",
                leave=False,
            ) as bar,
        ):  # fmt: skip
            for p, t in zip(samples, times, strict=True):
                scene.update(int(p), float(t))
                scene.render()
                writer.grab_frame()
                bar.update()
        os.replace(tmp, out_path)
    finally:
        tmp.unlink(missing_ok=True)
    return len(times)
