"""A run as one self-contained HTML page: a canvas player with the run's data inside.

:func:`write_replay` writes one batch member of a :class:`~formnav.results.log.RunLog`
into a single ``.html`` file that opens from ``file://`` with no server and no
network: the page's script (``replay.html`` beside this module) and the run's data
travel together.  The player shows every vehicle's footprint and trail, the virtual
targets, the obstacles and their enclosing ellipses, the limit cycle the leader
follows, the formation in force and each vehicle's behaviour, the stored LIDAR
returns, and a panel with ``d``, ``eθ``, ``v``, ``γ`` and ``ψ`` of the vehicle under
the cursor or selected.  Controls: play/pause (space), a time slider, the playback
speed, zoom (mouse wheel, around the cursor), pan (drag), fit, single steps (← →).

Data
----
The run is sampled every ``stride`` logged samples, chosen so that the page holds at
most ``rate_hz`` samples per simulated second (every sample when ``rate_hz`` is
``None``), and the final state is appended as the last frame (its recorded
quantities repeat the last record, as in the animation).  Arrays are stored
little-endian (float32 for the per-sample quantities, float64 for the times, uint8
for codes), concatenated, compressed with gzip and base64-encoded into the page;
the browser inflates them with its built-in ``DecompressionStream``.  The LIDAR scans
stored in the log (:class:`~formnav.results.log.ScanLog`, every ``lidar.log_period``)
are embedded as they are (float32 ranges).  :func:`replay_payload` returns the same
header and arrays, so tests and other tools can read exactly what the page shows.

A 10-minute ``paper`` run at the default 25 samples/s is about 1 MB.

The page exposes ``window.formnav`` (``ready``, ``seek(t)``, ``play()``, ``pause()``,
``select(i)``, ``worldToPage(x, y)``, ``errors``) for scripted use and for the
browser tests; the URL fragment ``#t=12.5&vehicle=1`` opens it paused at ``t`` with
that vehicle selected.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from formnav._version import __version__
from formnav.results.log import RunLog
from formnav.viz.plots import vehicle_colour

__all__ = [
    "DEFAULT_RATE_HZ",
    "REPLAY_FORMAT",
    "ReplayPayload",
    "replay_html",
    "replay_payload",
    "write_replay",
]

#: Layout version of the data embedded in a replay page.
REPLAY_FORMAT = 1
#: Default number of samples per simulated second kept in a replay (``formnav replay``).
DEFAULT_RATE_HZ = 25.0
#: Per-vehicle quantities embedded for every frame, ``(P, N)`` float32.
VEHICLE_FIELDS = ("x", "y", "theta", "target_x", "target_y", "v", "gamma", "d", "etheta", "psi")
#: Per-vehicle codes embedded for every frame, ``(P, N)`` uint8.
CODE_FIELDS = ("mode", "stopped")
#: Marker the template carries where the data goes.
_DATA_MARK = "/*FORMNAV_DATA*/null"
#: A sampling rate that keeps every sample is one whose period is below this many samples.
_RATE_TOL = 1e-9


@dataclass(frozen=True)
class ReplayPayload:
    """What a replay page embeds: a JSON header and named arrays.

    Attributes
    ----------
    header : dict
        Run description (name, vehicle ids and colours, footprint, obstacles,
        enclosing ellipses, formation names, LIDAR beams, extent) and, under
        ``"arrays"``, each array's dtype, shape and byte offset in the blob.
    arrays : dict of str to numpy array
        The embedded arrays, in the dtypes the page reads.
    """

    header: dict[str, Any]
    arrays: dict[str, np.ndarray]

    def blob(self) -> bytes:
        """The arrays concatenated little-endian, each at an offset aligned to 8 bytes."""
        parts: list[bytes] = []
        offset = 0
        for name in self.header["arrays"]:
            raw = np.ascontiguousarray(self.arrays[name]).tobytes()
            pad = (-offset) % 8
            parts.append(b"\0" * pad)
            offset += pad
            parts.append(raw)
            offset += len(raw)
        return b"".join(parts)


def _stride(log: RunLog, rate_hz: float | None) -> int:
    if rate_hz is None:
        return 1
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number or None, got {rate_hz!r}")
    period = float(log.t[1] - log.t[0]) if log.t.size > 1 else log.dt
    return max(1, math.floor(1.0 / (rate_hz * period) + _RATE_TOL))


def _footprint(log: RunLog, b: int) -> list[list[float]]:
    from formnav.sensing.world import footprint_corners

    corners = footprint_corners(np.zeros(1), np.zeros(1), np.zeros(1), log.configs[b].vehicle)
    return [[float(cx), float(cy)] for cx, cy in corners[0]]


def _obstacles(log: RunLog, b: int) -> tuple[list[list[list[float]]], list[list[float]]]:
    import shapely

    from formnav.sensing.world import build_world

    world = build_world(log.configs[b].obstacles)
    outlines = [
        np.round(shapely.get_coordinates(geom.exterior), 4).tolist() for geom in world.geometries
    ]
    return outlines, [[float(v) for v in row] for row in world.enclosing]


def replay_payload(
    log: RunLog, b: int = 0, rate_hz: float | None = DEFAULT_RATE_HZ
) -> ReplayPayload:
    """The header and arrays a replay page of batch member ``b`` embeds.

    Parameters
    ----------
    log : RunLog
    b : int
        Batch member.
    rate_hz : float or None
        At most this many samples per simulated second (``None``: every sample).

    Raises
    ------
    ValueError
        For a batch index out of range or a non-positive ``rate_hz``.
    """
    from formnav.viz.animate import _extent

    t_len, b_size, n_veh = log.shape
    if not 0 <= b < b_size:
        raise ValueError(f"batch index {b} is out of range for a log of {b_size} member(s)")
    cfg = log.configs[b]
    stride = _stride(log, rate_hz)
    idx = np.arange(0, t_len, stride)
    rec = np.append(idx, t_len - 1)  # the final frame repeats the last record
    final = log.final
    arrays: dict[str, np.ndarray] = {
        "t": np.append(log.t[idx], float(final.t)).astype("<f8"),
    }
    for name in VEHICLE_FIELDS:
        values = log[name][rec, b, :]
        if name in ("x", "y", "theta"):
            values = np.vstack((log[name][idx, b, :], getattr(final, name)[b][None]))
        arrays[name] = values.astype("<f4")
    for name in CODE_FIELDS:
        arrays[name] = log[name][rec, b, :].astype(np.uint8)
    arrays["shape"] = log["shape"][rec, b, 0].astype(np.uint8)
    arrays["cycle"] = log["cycle"][rec, b, :].astype("<f4")
    lidar: dict[str, Any] | None = None
    scans = log.scans
    if scans is not None and scans.t.size:
        from formnav.sensing.lidar import beam_angles

        beams = beam_angles(cfg.lidar.fov, cfg.lidar.resolution)
        lidar = {
            "angle_min": float(beams[0]),
            "angle_increment": float(beams[1] - beams[0]) if beams.size > 1 else 0.0,
            "beams": int(beams.size),
            "max_range": float(cfg.lidar.max_range),
        }
        arrays["scan_t"] = np.asarray(scans.t, dtype="<f8")
        arrays["scan_pose"] = np.asarray(scans.pose[:, b], dtype="<f4")
        arrays["scan_ranges"] = np.asarray(scans.ranges[:, b], dtype="<f4")
    outlines, enclosing = _obstacles(log, b)
    extent = _extent(log, b)
    layout: dict[str, dict[str, Any]] = {}
    offset = 0
    for name, arr in arrays.items():
        offset += (-offset) % 8
        layout[name] = {"dtype": arr.dtype.str, "shape": list(arr.shape), "offset": offset}
        offset += arr.nbytes
    header: dict[str, Any] = {
        "format": REPLAY_FORMAT,
        "formnav": __version__,
        "name": cfg.name,
        "member": b,
        "members": b_size,
        "ids": list(log.vehicle_ids(b)),
        "roles": log.roles(b),
        "colours": [vehicle_colour(i) for i in range(n_veh)],
        "shapes": list(cfg.formation.shapes),
        "dt": float(cfg.time.dt),
        "stride": stride,
        "footprint": _footprint(log, b),
        "obstacles": outlines,
        "enclosing": enclosing,
        "lidar": lidar,
        "extent": [float(v) for v in extent],
        "arrays": layout,
    }
    return ReplayPayload(header, arrays)


def replay_html(payload: ReplayPayload, title: str | None = None) -> str:
    """The page of ``payload``: the player template with the data filled in."""
    template = resources.files("formnav.viz").joinpath("replay.html").read_text("utf-8")
    if _DATA_MARK not in template:
        raise RuntimeError("the replay template has lost its data marker")
    data = {
        "header": payload.header,
        "blob": base64.b64encode(gzip.compress(payload.blob(), 6, mtime=0)).decode("ascii"),
    }
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    text = text.replace("</", "<\\/")  # never close the script element early
    name = title or f"{payload.header['name']} — formnav replay"
    html_title = html.escape(name)
    return template.replace(
        "<title>formnav replay</title>", f"<title>{html_title}</title>"
    ).replace(_DATA_MARK, text)


def write_replay(
    log: RunLog,
    out_path: str | os.PathLike[str],
    b: int = 0,
    rate_hz: float | None = DEFAULT_RATE_HZ,
    title: str | None = None,
) -> Path:
    """Write the replay page of batch member ``b`` to ``out_path``; return its path.

    Parameters
    ----------
    log : RunLog
    out_path : path
        The ``.html`` file.  Written under a temporary name in the same directory
        and renamed when complete, so it is either whole or as it was.
    b : int
        Batch member.
    rate_hz : float or None
        At most this many samples per simulated second (default
        :data:`DEFAULT_RATE_HZ`; ``None``: every logged sample).
    title : str, optional
        Page title (default: the scenario's name).

    Raises
    ------
    ValueError
        For a batch index out of range or a non-positive ``rate_hz``.
    """
    out_path = Path(out_path)
    page = replay_html(replay_payload(log, b, rate_hz), title)
    tmp = out_path.with_name(f".{out_path.name}.tmp")
    try:
        tmp.write_text(page, encoding="utf-8")
        os.replace(tmp, out_path)
    finally:
        tmp.unlink(missing_ok=True)
    return out_path
