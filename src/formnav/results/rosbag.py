"""ROS 2 bags of a run (``formnav export-ros``): a rosbag2 folder in MCAP storage.

:func:`export_ros` writes one batch member of a :class:`~formnav.results.log.RunLog` as a
rosbag2 bag with the `rosbags <https://gitlab.com/ternaris/rosbags>`_ library (no ROS
installation; ``pip install 'formnav[ros]'``).  It only reads the log: nothing is simulated
again.  The bag opens in Foxglove Studio and plays with ``ros2 bag play``; the topics,
frames and rates are listed in ``docs/interop.md``.

Conventions
-----------
* Frames follow REP 103 and REP 105: one fixed world frame ``map`` (x, y of the scenario,
  z up), per vehicle ``<id>/base_link`` at the rear-axle reference point (x forward, y left)
  and ``<id>/laser`` at the same point (formnav's LIDAR has no mount offset; the identity
  transform is on ``/tf_static``).  SI units, radians, yaw-only quaternions.
* Time is **simulated time**: every stamp (header and bag log time) is the sample time of
  the log, so the bag starts at ``t = 0 s`` (the epoch) and ``/clock`` carries it at every
  exported sample; ROS tools must run with ``use_sim_time``.
* ``rate_hz=None`` exports every logged sample; a rate exports, for each time of the grid
  ``t0 + j / rate_hz``, the nearest logged sample (each sample once).  The LIDAR scans keep
  their own period (``lidar.log_period``) unless the rate is lower; ``/markers`` is
  published at :data:`MARKER_RATE_HZ` at most, its static part (obstacles, enclosing
  ellipses, footprints) in the first message and again every :data:`STATIC_MARKER_PERIOD_S`.
* A scan's beam without a return (``lidar.max_range`` in the log) is ``+inf`` (REP 117).

Writing is safe as for run directories, by the same mechanism
(:func:`formnav.results.io.staged_output` with :data:`ROS_BAG`): the bag is written
into a hidden sibling ``.<name>.formnav-partial/`` (marked ``UNFINISHED``) and takes the
place of ``bag_dir`` only once it is complete; an existing non-empty ``bag_dir`` is replaced
only if it is a formnav bag (its ``metadata.yaml`` has the ``custom_data`` key
:data:`BAG_MARKER_KEY`); files a user added to it are carried over.  An interrupt or an
error removes the partial folder and leaves ``bag_dir`` as it was.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from formnav._typing import FloatArray, IntArray
from formnav._version import __version__
from formnav.results.io import OutputError, OutputKind, prepare_output_dir, staged_output
from formnav.results.log import RunLog

__all__ = [
    "BAG_MARKER_KEY",
    "BAG_VERSION",
    "DEFAULT_RATE_HZ",
    "ELLIPSE_POINTS",
    "MAP_FRAME",
    "MARKER_RATE_HZ",
    "ROS_BAG",
    "STATIC_MARKER_PERIOD_S",
    "RosExport",
    "ellipse_points",
    "export_ros",
    "is_formnav_bag",
    "require_rosbags",
    "sample_indices",
]

#: The fixed world frame of every pose (REP 105).
MAP_FRAME = "map"
#: ``formnav export-ros``'s default export rate [Hz] (``--rate all``: every logged sample).
DEFAULT_RATE_HZ = 20.0
#: Highest rate of ``/markers`` [Hz] (the limit cycle and the formation nodes).
MARKER_RATE_HZ = 10.0
#: The static markers are repeated this often [s], so a player that seeks shows them.
STATIC_MARKER_PERIOD_S = 1.0
#: Points of an ellipse's closed ``LINE_STRIP`` (the first one repeated at the end).
ELLIPSE_POINTS = 73
#: rosbag2 metadata version written (8: ROS 2 Jazzy's).
BAG_VERSION: Literal[8] = 8
#: ``custom_data`` key of ``metadata.yaml`` that marks a bag written by formnav.
BAG_MARKER_KEY = "formnav_version"
#: Line width of the ``LINE_STRIP`` markers [m] and diameter of the formation nodes [m].
_LINE_WIDTH = 0.05
_NODE_DIAMETER = 0.4
#: Message types of the topics.
CLOCK = "rosgraph_msgs/msg/Clock"
TF = "tf2_msgs/msg/TFMessage"
ODOM = "nav_msgs/msg/Odometry"
POSE = "geometry_msgs/msg/PoseStamped"
SCAN = "sensor_msgs/msg/LaserScan"
MARKERS = "visualization_msgs/msg/MarkerArray"
_MISSING = "exporting a ROS 2 bag needs the rosbags library: pip install 'formnav[ros]'"


@dataclass(frozen=True)
class RosExport:
    """What :func:`export_ros` wrote.

    Attributes
    ----------
    path : Path
        The bag folder (``metadata.yaml`` and one ``.mcap`` file).
    topics : tuple of (str, str, int)
        ``(topic, message type, message count)`` per topic, in the order they were added.
    start_s : float
        Stamp of the first message [s] (simulated time).
    duration_s : float
        Time between the first and the last message [s].
    samples : int
        Log samples exported (``/clock`` messages).
    """

    path: Path
    topics: tuple[tuple[str, str, int], ...]
    start_s: float
    duration_s: float
    samples: int

    @property
    def messages(self) -> int:
        """Messages in the bag, all topics together."""
        return sum(count for _, _, count in self.topics)

    def count(self, topic: str) -> int:
        """Messages on ``topic`` (0 if the bag has no such topic)."""
        return sum(count for name, _, count in self.topics if name == topic)


def require_rosbags() -> None:
    """Check that the ``rosbags`` library can be imported.

    Raises
    ------
    OutputError
        It cannot; the message says ``pip install 'formnav[ros]'``.
    """
    try:
        import rosbags.rosbag2
        import rosbags.typesys  # noqa: F401
    except ImportError:
        raise OutputError(_MISSING) from None


def sample_indices(t: FloatArray, rate_hz: float | None) -> IntArray:
    """Indices of the samples ``t`` nearest to the times ``t[0] + j / rate_hz``.

    Parameters
    ----------
    t : (T,) float array
        Ascending sample times [s].
    rate_hz : float or None
        Rate of the time grid [Hz], ``> 0``; ``None``: every sample.

    Returns
    -------
    (K,) int array
        Ascending indices without repeats (ties go to the earlier sample); every
        sample when ``rate_hz`` is at least the sample rate.

    Examples
    --------
    >>> sample_indices(np.arange(11) * 0.1, 4.0)
    array([ 0,  2,  5,  7, 10])
    >>> sample_indices(np.arange(4) * 0.1, None)
    array([0, 1, 2, 3])
    """
    t = np.asarray(t, dtype=np.float64)
    if rate_hz is None or t.size == 0:
        return np.arange(t.size, dtype=np.int64)
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
        raise ValueError(f"rate_hz: expected a positive rate in Hz, got {rate_hz!r}")
    span = float(t[-1] - t[0])
    grid = t[0] + np.arange(math.floor(span * rate_hz + 1e-9) + 1) / rate_hz
    hi = np.clip(np.searchsorted(t, grid), 1, max(t.size - 1, 1))
    lo = hi - 1
    nearer_hi = np.abs(t[np.minimum(hi, t.size - 1)] - grid) < np.abs(grid - t[lo])
    idx = np.where(nearer_hi, hi, lo)
    return np.unique(np.minimum(idx, t.size - 1)).astype(np.int64)


def ellipse_points(e: Sequence[float] | FloatArray, n: int = ELLIPSE_POINTS) -> FloatArray:
    """``(n, 2)`` points of the ellipse ``(cx, cy, a, b, Ω)``, closed (last = first).

    Examples
    --------
    >>> p = ellipse_points((1.0, 2.0, 3.0, 1.0, 0.0), n=5)
    >>> np.round(p, 12).tolist()
    [[4.0, 2.0], [1.0, 3.0], [-2.0, 2.0], [1.0, 1.0], [4.0, 2.0]]
    """
    cx, cy, a, b, om = (float(v) for v in e)
    s = np.linspace(0.0, 2.0 * math.pi, n)
    s[-1] = 0.0  # exactly closed
    c, si = math.cos(om), math.sin(om)
    ex, ey = a * np.cos(s), b * np.sin(s)
    return np.column_stack((cx + c * ex - si * ey, cy + si * ex + c * ey))


def is_formnav_bag(path: Path) -> bool:
    """Whether ``path`` is a bag folder written by :func:`export_ros` (:data:`BAG_MARKER_KEY`)."""
    meta = Path(path) / "metadata.yaml"
    if not meta.is_file():
        return False
    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))
        custom = info["rosbag2_bagfile_information"].get("custom_data") or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError, AttributeError):
        return False
    return isinstance(custom, dict) and BAG_MARKER_KEY in custom


def _own_files(bag_dir: Path) -> set[str]:
    """``metadata.yaml`` and the storage files it lists (what a new bag replaces)."""
    own = {"metadata.yaml"}
    try:
        info = yaml.safe_load((bag_dir / "metadata.yaml").read_text(encoding="utf-8"))
        own.update(str(p) for p in info["rosbag2_bagfile_information"]["relative_file_paths"])
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError):
        pass
    return own


def _carry_over(old: Path, new: Path) -> None:
    """Move the files a user added to the formnav bag ``old`` into ``new``."""
    own = _own_files(old)
    for entry in old.iterdir():
        if entry.name not in own and not (new / entry.name).exists():
            os.replace(entry, new / entry.name)


#: A bag folder: recognised by :data:`BAG_MARKER_KEY`, made by rosbags' writer in the stage.
ROS_BAG = OutputKind(
    noun="bag",
    description="ROS bag written by formnav",
    command="formnav export-ros",
    contents="the bag",
    is_ours=is_formnav_bag,
    carry_over=_carry_over,
    nested=True,
)


class _Msgs:
    """Builders of the ROS 2 messages from one typestore (rosbags' message classes)."""

    def __init__(self, store: Any) -> None:
        self.store = store
        self.types: dict[str, Any] = store.types
        self.zero36 = np.zeros(36, dtype=np.float64)
        self.no_floats = np.zeros(0, dtype=np.float32)
        self.no_bytes = np.zeros(0, dtype=np.uint8)

    def __getitem__(self, name: str) -> Any:
        return self.types[name]

    def serialize(self, msg: Any, msgtype: str) -> memoryview:
        return self.store.serialize_cdr(msg, msgtype)  # type: ignore[no-any-return]

    def time(self, ns: int) -> Any:
        sec, nsec = divmod(int(ns), 1_000_000_000)
        return self["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def header(self, ns: int, frame: str) -> Any:
        return self["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame)

    def point(self, x: float, y: float, z: float = 0.0) -> Any:
        return self["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def vector(self, x: float, y: float, z: float) -> Any:
        return self["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def yaw(self, theta: float) -> Any:
        half = 0.5 * float(theta)
        return self["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)
        )

    def pose(self, x: float, y: float, theta: float) -> Any:
        return self["geometry_msgs/msg/Pose"](
            position=self.point(x, y), orientation=self.yaw(theta)
        )

    def transform(self, ns: int, parent: str, child: str, x: float, y: float, theta: float) -> Any:
        tf = self["geometry_msgs/msg/Transform"](
            translation=self.vector(x, y, 0.0), rotation=self.yaw(theta)
        )
        return self["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child, transform=tf
        )

    def odometry(
        self, ns: int, child: str, x: float, y: float, theta: float, v: float, omega: float
    ) -> Any:
        t = self.types
        pose = t["geometry_msgs/msg/PoseWithCovariance"](
            pose=self.pose(x, y, theta), covariance=self.zero36
        )
        twist = t["geometry_msgs/msg/Twist"](
            linear=self.vector(v, 0.0, 0.0), angular=self.vector(0.0, 0.0, omega)
        )
        return t[ODOM](
            header=self.header(ns, MAP_FRAME),
            child_frame_id=child,
            pose=pose,
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=self.zero36),
        )

    def color(self, rgba: tuple[float, float, float, float]) -> Any:
        r, g, b, a = rgba
        return self["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a)

    def marker(
        self,
        ns: int,
        frame: str,
        name: str,
        ident: int,
        kind: str,
        *,
        points: Sequence[Any] = (),
        scale: float = _LINE_WIDTH,
        rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
        delete: bool = False,
        frame_locked: bool = False,
    ) -> Any:
        t = self.types
        mk = t["visualization_msgs/msg/Marker"]
        return mk(
            header=self.header(ns, frame),
            ns=name,
            id=ident,
            type=getattr(mk, kind),
            action=mk.DELETE if delete else mk.ADD,
            pose=self.pose(0.0, 0.0, 0.0),
            scale=self.vector(scale, scale, scale),
            color=self.color(rgba),
            lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=frame_locked,
            points=list(points),
            colors=[],
            texture_resource="",
            texture=t["sensor_msgs/msg/CompressedImage"](
                header=self.header(0, ""), format="", data=self.no_bytes
            ),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=self.no_bytes),
            mesh_use_embedded_materials=False,
        )


_OBSTACLE_RGBA = (0.35, 0.35, 0.35, 1.0)
_ENCLOSING_RGBA = (1.0, 0.5, 0.05, 0.8)
_CYCLE_RGBA = (0.89, 0.47, 0.76, 1.0)
_NODES_RGBA = (0.12, 0.47, 0.71, 0.9)
_FOOTPRINT_RGBA = (0.17, 0.63, 0.17, 1.0)


def _static_points(log: RunLog, b: int) -> list[tuple[str, str, FloatArray]]:
    """``(namespace, frame, (P, 2) points)`` of every static marker of member ``b``."""
    import shapely

    from formnav.sensing.world import build_world

    cfg = log.configs[b]
    world = build_world(cfg.obstacles)
    out: list[tuple[str, str, FloatArray]] = []
    for geom in world.geometries:
        for part in shapely.get_parts(geom):
            rings = [part.exterior, *part.interiors] if hasattr(part, "exterior") else [part]
            for ring in rings:
                out.append(("obstacles", MAP_FRAME, np.asarray(shapely.get_coordinates(ring))))
    for row in np.asarray(world.enclosing).reshape(-1, 5):
        out.append(("enclosing", MAP_FRAME, ellipse_points(row)))
    veh = cfg.vehicle
    front, rear, half = veh.length - veh.rear_overhang, -veh.rear_overhang, 0.5 * veh.width
    corners = np.array([[front, half], [rear, half], [rear, -half], [front, -half], [front, half]])
    for vid in log.vehicle_ids(b):
        out.append(("footprints", f"{vid}/base_link", corners))
    return out


def _static_markers(msgs: _Msgs, ns: int, static: list[tuple[str, str, FloatArray]]) -> list[Any]:
    rgba = {"obstacles": _OBSTACLE_RGBA, "enclosing": _ENCLOSING_RGBA}
    counters: dict[str, int] = {}
    out = []
    for name, frame, pts in static:
        ident = counters.get(name, 0)
        counters[name] = ident + 1
        out.append(
            msgs.marker(
                ns, frame, name, ident, "LINE_STRIP",
                points=[msgs.point(x, y) for x, y in pts],
                rgba=rgba.get(name, _FOOTPRINT_RGBA),
                frame_locked=name == "footprints",
            )
        )  # fmt: skip
    return out


def _qos_latched() -> list[Any]:
    """The QoS ``/tf_static`` is offered with: reliable, transient local, depth 1."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    never = QosTime(sec=9223372036, nsec=854775807)  # rmw's "infinite" duration
    return [
        Qos(
            history=QosHistory.KEEP_LAST,
            depth=1,
            reliability=QosReliability.RELIABLE,
            durability=QosDurability.TRANSIENT_LOCAL,
            deadline=never,
            lifespan=never,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=never,
            avoid_ros_namespace_conventions=False,
        )
    ]


def export_ros(
    log: RunLog,
    bag_dir: Path,
    b: int = 0,
    *,
    rate_hz: float | None = None,
    progress: bool = False,
) -> RosExport:
    """Write batch member ``b`` of ``log`` as a rosbag2 bag in MCAP storage.

    Parameters
    ----------
    log : RunLog
        The run log (``log.npz`` of a run directory, or :func:`formnav.simulate`'s result).
    bag_dir : Path
        The bag folder to write (it holds ``metadata.yaml`` and ``<name>.mcap``).  An
        existing one is replaced only if it is empty or a formnav bag.
    b : int
        Batch member exported.
    rate_hz : float or None
        Export rate [Hz]: the logged samples nearest to the times ``t0 + j / rate_hz``;
        ``None`` (default): every logged sample.
    progress : bool
        Show a progress bar over the exported samples.

    Returns
    -------
    RosExport
        The bag's path, topics with their message counts and time span.

    Raises
    ------
    OutputError
        ``rosbags`` is not installed, or ``bag_dir`` may not or cannot be written
        (``bag_dir`` is then as it was).
    ValueError
        ``b`` is out of range, ``rate_hz`` is not a positive rate, or the log holds no
        samples.

    Notes
    -----
    Topics, per vehicle ``<id>`` of ``log.vehicle_ids(b)`` (leader first), stamped with
    the sample time ``log.t`` (simulated time, starting at 0 s):

    ``/clock`` (``rosgraph_msgs/msg/Clock``)
        Every exported sample.
    ``/tf`` (``tf2_msgs/msg/TFMessage``)
        ``map`` → ``<id>/base_link`` for every vehicle, one message per exported sample.
    ``/tf_static`` (``tf2_msgs/msg/TFMessage``, transient local)
        ``<id>/base_link`` → ``<id>/laser`` (identity), once at the start.
    ``/<id>/odom`` (``nav_msgs/msg/Odometry``)
        Pose ``(x, y, θ)`` in ``map``; twist in ``<id>/base_link``: ``linear.x = v``,
        ``angular.z = v tan γ / L`` (the commands applied over ``[t, t + dt]``,
        ``L = vehicle.wheelbase``); covariances zero (the simulated state is exact).
    ``/<id>/target`` (``geometry_msgs/msg/PoseStamped``)
        The virtual target ``(target_x, target_y, target_theta)`` in ``map``.
    ``/<id>/scan`` (``sensor_msgs/msg/LaserScan``, frame ``<id>/laser``)
        Every stored scan (``log.scans``), no-return beams ``+inf``; only when the log
        has scans.
    ``/markers`` (``visualization_msgs/msg/MarkerArray``, frame ``map``)
        ``limit_cycle`` (the leader's cycle while it avoids, ``DELETE`` otherwise) and
        ``formation_nodes`` (the followers' virtual targets) at :data:`MARKER_RATE_HZ`
        at most; ``obstacles``, ``enclosing`` and ``footprints`` (frame-locked to
        ``<id>/base_link``) in the first message and every
        :data:`STATIC_MARKER_PERIOD_S`.
    """
    require_rosbags()
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore
    from tqdm.auto import tqdm

    t_len, b_size, _ = log.shape
    if not 0 <= b < b_size:
        raise ValueError(f"batch index {b} is out of range: the log has {b_size} member(s)")
    if t_len == 0:
        raise ValueError("the run log holds no samples (simulated with keep='none'?)")
    plan = _Plan.make(log, b, rate_hz)
    bag_dir = prepare_output_dir(Path(bag_dir), ROS_BAG)
    cfg = log.configs[b]
    custom = {
        BAG_MARKER_KEY: __version__,
        "formnav_scenario": cfg.name,
        "formnav_batch_index": str(b),
        "formnav_rate_hz": "all" if rate_hz is None else f"{rate_hz:g}",
        "formnav_time": "simulated time from 0 s at the start of the run: use_sim_time",
    }
    msgs = _Msgs(get_typestore(Stores.ROS2_HUMBLE))
    with staged_output(bag_dir, ROS_BAG) as target:
        bag = Writer(target, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        bag.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)  # zstd chunks
        for key, value in custom.items():
            bag.set_custom_data(key, value)
        with (
            bag,
            tqdm(
                total=int(plan.samples.size), disable=not progress, desc="rosbag", unit="sample"
            ) as bar,
        ):
            out = _Topics(bag, msgs, log, b, plan)
            out.write_static()
            for k in plan.samples.tolist():
                out.write_sample(k)
                bar.update()
            out.write_scans_until(None)
            counts = {c.id: 0 for c in bag.connections}
            counts.update(bag.counts)
            topics = tuple((c.topic, c.msgtype, int(counts[c.id])) for c in bag.connections)
            first, last = bag.min_timestamp, bag.max_timestamp
    return RosExport(
        path=bag_dir,
        topics=topics,
        start_s=first / 1e9,
        duration_s=max(0, last - first) / 1e9,
        samples=int(plan.samples.size),
    )


def _ns(t: FloatArray) -> IntArray:
    """Times [s] as integer nanoseconds (rounded)."""
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


@dataclass(frozen=True)
class _Plan:
    """Which samples, marker messages and scans go into the bag."""

    samples: IntArray  # exported log samples
    markers: frozenset[int]  # samples with a /markers message
    statics: frozenset[int]  # samples whose /markers message carries the static markers
    scans: IntArray  # exported stored scans

    @classmethod
    def make(cls, log: RunLog, b: int, rate_hz: float | None) -> _Plan:
        samples = sample_indices(log.t, rate_hz)
        marker_rate = MARKER_RATE_HZ if rate_hz is None else min(MARKER_RATE_HZ, rate_hz)
        markers = samples[sample_indices(log.t[samples], marker_rate)]
        statics = markers[sample_indices(log.t[markers], 1.0 / STATIC_MARKER_PERIOD_S)]
        scans = np.zeros(0, dtype=np.int64)
        if log.scans is not None and log.scans.t.size:
            st = np.asarray(log.scans.t, dtype=np.float64)
            period = float(st[1] - st[0]) if st.size > 1 else 0.0
            slower = rate_hz is not None and period > 0.0 and rate_hz < 1.0 / period
            scans = sample_indices(st, rate_hz if slower else None)
        return cls(samples, frozenset(markers.tolist()), frozenset(statics.tolist()), scans)


class _Topics:
    """The bag's connections and the writing of every message of one batch member."""

    def __init__(self, bag: Any, msgs: _Msgs, log: RunLog, b: int, plan: _Plan) -> None:
        self.bag, self.msgs, self.plan = bag, msgs, plan
        cfg = log.configs[b]
        self.ids = log.vehicle_ids(b)
        self.base = [f"{vid}/base_link" for vid in self.ids]
        self.t_ns = _ns(log.t)

        def column(name: str) -> FloatArray:
            return np.asarray(log[name][:, b, :], dtype=np.float64)

        self.x, self.y, self.th = column("x"), column("y"), column("theta")
        self.v = column("v")
        self.omega = self.v * np.tan(column("gamma")) / cfg.vehicle.wheelbase
        self.tx, self.ty, self.tth = column("target_x"), column("target_y"), column("target_theta")
        self.avoiding = np.asarray(log["mode"][:, b, 0]) == 1
        self.cycle = np.asarray(log["cycle"][:, b, :], dtype=np.float64)
        self.static = _static_points(log, b)
        self.scan: _Scans | None = None
        if plan.scans.size and log.scans is not None:
            self.scan = _Scans(msgs, log, b)
        self.next_scan = 0
        self.conns: dict[str, Any] = {}
        self._add("/clock", CLOCK)
        self._add("/tf", TF)
        self._add("/tf_static", TF, _qos_latched())
        for vid in self.ids:
            self._add(f"/{vid}/odom", ODOM)
            self._add(f"/{vid}/target", POSE)
            if self.scan is not None:
                self._add(f"/{vid}/scan", SCAN)
        self._add("/markers", MARKERS)

    def _add(self, topic: str, msgtype: str, qos: Sequence[Any] = ()) -> None:
        self.conns[topic] = self.bag.add_connection(
            topic, msgtype, typestore=self.msgs.store, offered_qos_profiles=qos
        )

    def write(self, topic: str, ns: int, msg: Any) -> None:
        """Serialise ``msg`` and write it on ``topic`` at ``ns`` (log time = stamp)."""
        conn = self.conns[topic]
        self.bag.write(conn, ns, self.msgs.serialize(msg, conn.msgtype))

    def write_static(self) -> None:
        """``/tf_static`` at the first exported sample: ``<id>/base_link`` → ``<id>/laser``."""
        msgs = self.msgs
        ns = int(self.t_ns[self.plan.samples[0]])
        laser = [
            msgs.transform(ns, self.base[i], f"{vid}/laser", 0.0, 0.0, 0.0)
            for i, vid in enumerate(self.ids)
        ]
        self.write("/tf_static", ns, msgs[TF](transforms=laser))

    def write_sample(self, k: int) -> None:
        """Every message of log sample ``k``, then the scans stored up to its time."""
        msgs, ns = self.msgs, int(self.t_ns[k])
        x, y, th, tx, ty, tth = (
            self.x[k],
            self.y[k],
            self.th[k],
            self.tx[k],
            self.ty[k],
            self.tth[k],
        )
        self.write("/clock", ns, msgs[CLOCK](clock=msgs.time(ns)))
        tfs = [
            msgs.transform(ns, MAP_FRAME, self.base[i], x[i], y[i], th[i])
            for i in range(len(self.ids))
        ]
        self.write("/tf", ns, msgs[TF](transforms=tfs))
        for i, vid in enumerate(self.ids):
            self.write(f"/{vid}/odom", ns, msgs.odometry(
                ns, self.base[i], x[i], y[i], th[i], self.v[k, i], self.omega[k, i]
            ))  # fmt: skip
            goal = msgs[POSE](
                header=msgs.header(ns, MAP_FRAME), pose=msgs.pose(tx[i], ty[i], tth[i])
            )
            self.write(f"/{vid}/target", ns, goal)
        if k in self.plan.markers:
            self.write("/markers", ns, msgs[MARKERS](markers=self._markers(k, ns)))
        self.write_scans_until(ns)

    def _markers(self, k: int, ns: int) -> list[Any]:
        msgs = self.msgs
        items = _static_markers(msgs, ns, self.static) if k in self.plan.statics else []
        cyc = self.cycle[k]
        on = bool(self.avoiding[k]) and bool(np.isfinite(cyc).all())
        ring = [msgs.point(px, py) for px, py in ellipse_points(cyc)] if on else []
        items.append(
            msgs.marker(
                ns, MAP_FRAME, "limit_cycle", 0, "LINE_STRIP",
                points=ring, rgba=_CYCLE_RGBA, delete=not on,
            )
        )  # fmt: skip
        if len(self.ids) > 1:
            nodes = [msgs.point(self.tx[k, i], self.ty[k, i]) for i in range(1, len(self.ids))]
            items.append(
                msgs.marker(
                    ns, MAP_FRAME, "formation_nodes", 0, "SPHERE_LIST",
                    points=nodes, scale=_NODE_DIAMETER, rgba=_NODES_RGBA,
                )
            )  # fmt: skip
        return items

    def write_scans_until(self, ns: int | None) -> None:
        """The exported scans stamped at or before ``ns`` not written yet (``None``: all)."""
        if self.scan is None:
            return
        order = self.plan.scans
        while self.next_scan < order.size:
            q = int(order[self.next_scan])
            q_ns = int(self.scan.t_ns[q])
            if ns is not None and q_ns > ns:
                return
            for vid, msg in zip(self.ids, self.scan.messages(q, q_ns), strict=True):
                self.write(f"/{vid}/scan", q_ns, msg)
            self.next_scan += 1


class _Scans:
    """The ``LaserScan`` messages of the stored scans of one batch member."""

    def __init__(self, msgs: _Msgs, log: RunLog, b: int) -> None:
        from formnav.sensing.lidar import beam_angles

        assert log.scans is not None
        self.msgs, self.b, self.scans = msgs, b, log.scans
        self.t_ns = _ns(log.scans.t)
        lidar = log.configs[b].lidar
        beams = beam_angles(lidar.fov, lidar.resolution)
        self.angle_min, self.angle_max = float(beams[0]), float(beams[-1])
        self.increment = (self.angle_max - self.angle_min) / max(beams.size - 1, 1)
        st = np.asarray(log.scans.t, dtype=np.float64)
        self.period = float(st[1] - st[0]) if st.size > 1 else 0.0
        self.max_range = float(lidar.max_range)
        self.frames = [f"{vid}/laser" for vid in log.vehicle_ids(b)]

    def messages(self, q: int, ns: int) -> list[Any]:
        """One ``LaserScan`` per vehicle for stored scan ``q`` (no return: ``+inf``)."""
        msgs = self.msgs
        ranges = np.asarray(self.scans.ranges[q, self.b], dtype=np.float32)
        ranges = np.where(ranges >= np.float32(self.max_range), np.float32(np.inf), ranges)
        return [
            msgs[SCAN](
                header=msgs.header(ns, frame),
                angle_min=self.angle_min,
                angle_max=self.angle_max,
                angle_increment=self.increment,
                time_increment=0.0,
                scan_time=self.period,
                range_min=0.0,
                range_max=self.max_range,
                ranges=np.ascontiguousarray(ranges[i], dtype=np.float32),
                intensities=msgs.no_floats,
            )
            for i, frame in enumerate(self.frames)
        ]
