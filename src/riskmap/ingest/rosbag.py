"""ROS 1 and ROS 2 (sqlite3, mcap) bags in, through the pure-Python ``rosbags`` library.

The adapter between bags and ``riskmap.ingest.samples``: it lists and checks topics, reads
nav_msgs/Odometry (and an optional steer topic) into a ``Trajectory`` and /tf_static and /tf into a
``TransformTree`` in a first pass, then streams the PointCloud2 messages in a second, each brought
to the odometry through the tree at its stamp. A bag that cannot be read to its end
(truncated, corrupt chunk) gives what was readable and the report says where it stopped.
``rosbags`` is imported here only (install riskmap's ``ros`` extra).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.data.writer import DatasetWriter
from riskmap.ingest.config import IngestConfig
from riskmap.ingest.frames import Transform, TransformSeries, TransformTree
from riskmap.ingest.pointcloud import decode_pointcloud2
from riskmap.ingest.samples import (
    IngestReport,
    TimedCloud,
    apply_fixes,
    ingest_clouds,
    source_fingerprint,
    source_prefix,
)
from riskmap.ingest.trajectory import NS_PER_S, Trajectory
from riskmap.mapping.features import Features

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
STEER_TYPES = ("std_msgs/msg/Float32", "std_msgs/msg/Float64")
TF_STATIC = "/tf_static"
TF = "/tf"
TF_TYPE = "tf2_msgs/msg/TFMessage"


def require_rosbags() -> None:
    try:
        import rosbags  # noqa: F401
    except ImportError as error:
        raise ValueError(
            "reading bags needs the rosbags package: pip install 'riskmap[ros]'"
        ) from error


def bag_path(path: str | Path) -> Path:
    """The path rosbags opens: a ROS 1 ``.bag`` file, or a ROS 2 bag folder (a ``.db3`` or
    ``.mcap`` file inside one stands for its folder)."""
    p = Path(path)
    if p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
        return p.parent
    if not p.exists():
        raise ValueError(f"bag {str(p)!r} does not exist")
    if p.is_dir() and not (p / "metadata.yaml").exists():
        raise ValueError(
            f"{str(p)!r} is a folder without metadata.yaml: not a ROS 2 bag (rosbags needs the "
            "metadata.yaml that ros2 bag record writes)"
        )
    return p


@contextmanager
def open_bag(path: str | Path) -> Iterator[Any]:
    """An open ``rosbags.highlevel.AnyReader`` on one bag; ValueError if it cannot be opened."""
    require_rosbags()
    from rosbags.highlevel import AnyReader

    p = bag_path(path)
    reader = AnyReader([p])
    try:
        reader.open()
    except Exception as error:  # rosbags raises its own error types for every kind of damage
        raise ValueError(f"cannot open bag {str(p)!r}: {type(error).__name__}: {error}") from error
    try:
        yield reader
    finally:
        reader.close()


def describe_topics(reader: Any) -> str:
    """One line per topic: name, type, message count."""
    lines = [
        f"  {topic} ({info.msgtype}, {info.msgcount} messages)"
        for topic, info in sorted(reader.topics.items())
    ]
    return "\n".join(lines) if lines else "  (none)"


def connections_of(
    reader: Any, topic: str, types: tuple[str, ...], role: str, path: Any
) -> list[Any]:
    """The connections of ``topic``; ValueError listing the bag's topics if it is missing or of
    another type."""
    info = reader.topics.get(topic)
    if info is None:
        raise ValueError(
            f"bag {str(path)!r} has no topic {topic!r} ({role}, {' or '.join(types)}); "
            f"its topics are:\n{describe_topics(reader)}"
        )
    if info.msgtype not in types:
        raise ValueError(
            f"topic {topic!r} ({role}) in bag {str(path)!r} is {info.msgtype}; expected "
            f"{' or '.join(types)}. The bag's topics are:\n{describe_topics(reader)}"
        )
    return list(info.connections)


def safe_messages(
    reader: Any, connections: list[Any], report: IngestReport, what: str
) -> Iterator[tuple[Any, int, Any]]:
    """(connection, log time [ns], message) until the end or the first unreadable record.

    A message that does not deserialize is skipped (counted in ``report.notes``); a reading error
    ends the stream and is recorded in ``report.stopped_early`` with the last good log time.
    """
    it = reader.messages(connections=connections)
    count, last_t, bad = 0, None, 0
    while True:
        try:
            conn, t, raw = next(it)
        except StopIteration:
            break
        except Exception as error:
            where = (
                f"after {count} {what} messages (last log time {last_t / NS_PER_S:.3f} s)"
                if last_t is not None
                else f"before the first {what} message"
            )
            text = f"reading stopped {where}: {type(error).__name__}: {error}"
            if not report.stopped_early:
                report.stopped_early = text
            break
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception:
            bad += 1
            continue
        count, last_t = count + 1, t
        yield conn, t, msg
    if bad:
        report.notes.append(f"{bad} {what} messages could not be deserialized (skipped)")


def stamp_ns(header: Any) -> int:
    """A std_msgs/Header's stamp [ns]."""
    return int(header.stamp.sec) * NS_PER_S + int(header.stamp.nanosec)


@dataclass(frozen=True, eq=False)
class OdometryLog:
    """The odometry of a bag and its frames."""

    trajectory: Trajectory
    frame: str
    """header.frame_id: the fixed frame the poses are in (e.g. odom)."""
    child_frame: str
    """child_frame_id: the base frame."""


def read_odometry(
    reader: Any, config: IngestConfig, report: IngestReport, path: Any
) -> OdometryLog:
    """First pass: odometry (and steer) into a Trajectory; ValueError when there is too little."""
    conns = connections_of(reader, config.odom_topic, (ODOMETRY,), "--odom", path)
    stamps, pos, quat, speed, rate = [], [], [], [], []
    frame, child = "", ""
    for _, _, msg in safe_messages(reader, conns, report, "odometry"):
        stamps.append(stamp_ns(msg.header))
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        pos.append((p.x, p.y, p.z))
        quat.append((o.x, o.y, o.z, o.w))
        speed.append(msg.twist.twist.linear.x)
        rate.append(msg.twist.twist.angular.z)
        frame, child = frame or msg.header.frame_id, child or msg.child_frame_id
    report.odom_messages = len(stamps)
    if len(stamps) < 2:
        raise ValueError(
            f"topic {config.odom_topic!r} in bag {str(path)!r} has {len(stamps)} readable "
            "odometry messages; at least 2 are needed"
        )
    steer = None
    if config.steer_topic:
        sconns = connections_of(reader, config.steer_topic, STEER_TYPES, "--steer", path)
        s_t, s_v = [], []
        for _, t, msg in safe_messages(reader, sconns, report, "steer"):
            s_t.append(t)  # std_msgs have no header: the log time
            s_v.append(float(msg.data))
        if not s_t:
            raise ValueError(f"steer topic {config.steer_topic!r} holds no readable messages")
        steer = (np.array(s_t, dtype=np.int64), np.array(s_v))
    trajectory = Trajectory(
        np.array(stamps, dtype=np.int64),
        np.array(pos),
        np.array(quat),
        np.array(speed),
        np.array(rate),
        steer=steer,
        max_gap_s=config.max_gap_s,
        wheelbase_m=config.wheelbase_m,
        min_speed=config.min_speed,
    )
    apply_fixes(report, trajectory)
    return OdometryLog(trajectory, frame.lstrip("/"), child.lstrip("/"))


def _tf_messages(reader: Any, topic: str, report: IngestReport) -> Iterator[Any]:
    """Each geometry_msgs/TransformStamped on ``topic`` (none if the bag has no such topic)."""
    info = reader.topics.get(topic)
    if info is None or info.msgtype != TF_TYPE:
        return
    for _, _, msg in safe_messages(reader, list(info.connections), report, topic.lstrip("/")):
        yield from msg.transforms


def read_tf_static(reader: Any, report: IngestReport) -> dict[str, tuple[str, Transform]]:
    """child frame -> (parent frame, child-to-parent transform) from /tf_static (if present)."""
    edges: dict[str, tuple[str, Transform]] = {}
    for tf in _tf_messages(reader, TF_STATIC, report):
        t, r = tf.transform.translation, tf.transform.rotation
        parent, child = tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/")
        try:
            edges[child] = (parent, Transform((t.x, t.y, t.z), (r.x, r.y, r.z, r.w)))
        except ValueError as error:
            raise ValueError(f"/tf_static transform {parent!r} -> {child!r}: {error}") from None
    return edges


def read_tf(reader: Any, report: IngestReport, max_gap_s: float) -> TransformTree:
    """The bag's tf tree: /tf_static's fixed edges and /tf's moving ones (by header stamp),
    interpolated in time (``TransformSeries``; no interpolation across gaps over ``max_gap_s``)."""
    samples: dict[str, tuple[str, list[int], list[tuple], list[tuple]]] = {}
    reparented: dict[str, set[str]] = {}
    for tf in _tf_messages(reader, TF, report):
        child, parent = tf.child_frame_id.lstrip("/"), tf.header.frame_id.lstrip("/")
        t, r = tf.transform.translation, tf.transform.rotation
        entry = samples.setdefault(child, (parent, [], [], []))
        if entry[0] != parent:  # a tf tree has one parent per frame: keep the first
            reparented.setdefault(child, set()).add(parent)
            continue
        entry[1].append(stamp_ns(tf.header))
        entry[2].append((t.x, t.y, t.z))
        entry[3].append((r.x, r.y, r.z, r.w))
    for child, others in sorted(reparented.items()):
        report.notes.append(
            f"/tf gives frame {child!r} other parents {sorted(others)} besides "
            f"{samples[child][0]!r}; only the first parent's transforms are used"
        )
    gap_ns = round(max_gap_s * NS_PER_S)
    dynamic = {}
    for child, (parent, st, tr, rot) in samples.items():
        try:
            dynamic[child] = TransformSeries.from_samples(parent, st, tr, rot, gap_ns)
        except ValueError as error:
            raise ValueError(f"/tf transform {parent!r} -> {child!r}: {error}") from None
    return TransformTree(read_tf_static(reader, report), dynamic)


class FrameResolver:
    """A cloud's frame and stamp -> how its points reach the odometry frame (a ``TimedCloud``).

    In order: ``IngestConfig.sensor_to_base`` if given; no transform for a cloud in the odometry
    frame; identity in the odometry's child (base) frame or with no frame; else the tf tree's path
    to the base frame, or failing that to the odometry frame, fixed (looked up once per frame) or
    through moving /tf edges (looked up at every cloud's stamp).
    """

    def __init__(self, odom: OdometryLog, config: IngestConfig, tree: TransformTree) -> None:
        self.odom, self.config, self.tree = odom, config, tree
        self._plans: dict[str, tuple[str, Transform | None]] = {}

    def cloud(self, stamp: int, points: np.ndarray, frame: str) -> TimedCloud:
        """The ``TimedCloud`` of points [N, 3] (float64, in ``frame``) stamped ``stamp`` [ns]."""
        frame = frame.lstrip("/")
        if frame not in self._plans:
            self._plans[frame] = self._plan(frame)
        target, fixed = self._plans[frame]
        if target == "base":
            return TimedCloud(stamp, points, fixed)
        if target == "odom":  # a fixed path into the odometry frame (None: already there)
            return TimedCloud(stamp, points if fixed is None else fixed.apply(points), None)
        parent = self.odom.child_frame if target == "moving base" else self.odom.frame
        found = self.tree.lookup(parent, frame, stamp)
        if found is None:
            why = f"no /tf from {frame!r} to {parent!r} at {stamp / NS_PER_S:.3f} s"
            return TimedCloud(stamp, points, None, missing_transform=why)
        if target == "moving base":
            return TimedCloud(stamp, points, found)
        return TimedCloud(stamp, found.apply(points), None)

    def _plan(self, frame: str) -> tuple[str, Transform | None]:
        """("base" | "odom", fixed transform) or ("moving base" | "moving odom", None)."""
        base, odom = self.odom.child_frame, self.odom.frame
        if self.config.sensor_to_base is not None:
            return "base", self.config.sensor_to_base
        if frame and frame == odom:
            return "odom", None
        if not frame or frame == base:
            return "base", Transform()
        for target, parent in (("base", base), ("odom", odom)):
            fixed = self.tree.static_chain(parent, frame) if parent else None
            if fixed is not None:
                return target, fixed
        for target, parent in (("moving base", base), ("moving odom", odom)):
            if parent and self.tree.connects(parent, frame):
                return target, None
        raise ValueError(
            f"no transform from the cloud's frame {frame!r} to the odometry's child frame "
            f"{base!r} or its frame {odom!r}: /tf and /tf_static do not link them (frames on "
            f"/tf: {self.tree.frames('dynamic')}; on /tf_static: {self.tree.frames('static')}); "
            "pass --sensor-to-base x,y,z,roll,pitch,yaw"
        )


def bag_clouds(
    reader: Any, config: IngestConfig, report: IngestReport, frames: FrameResolver, path: Any = ""
) -> Iterator[TimedCloud]:
    """The bag's PointCloud2 messages on ``config.points_topic``, decoded (non-finite points
    dropped and counted) and resolved to the odometry (``FrameResolver``), in bag order."""
    clouds = connections_of(reader, config.points_topic, (POINTCLOUD2,), "--points", path)
    noted = False
    for _, _, msg in safe_messages(reader, clouds, report, "point cloud"):
        decoded = decode_pointcloud2(msg, config.points_topic)
        report.points_dropped_nonfinite += decoded.dropped
        cloud = frames.cloud(stamp_ns(msg.header), decoded.points, msg.header.frame_id)
        if cloud.missing_transform and not noted:
            report.notes.append(f"first cloud without a transform: {cloud.missing_transform}")
            noted = True
        yield cloud


def _bag_fingerprint(path: str | Path) -> str:
    """``source_fingerprint`` of a bag: its file, or every file of a ROS 2 bag folder."""
    root = bag_path(path)
    files = [root] if root.is_file() else [f for f in root.rglob("*") if f.is_file()]
    return source_fingerprint(root, files)


def ingest_bag(
    path: str | Path,
    writer: DatasetWriter | None,
    config: IngestConfig,
    *,
    progress: Callable[[int], None] | None = None,
    on_total: Callable[[int], None] | None = None,
    on_map: Callable[[int, Features], None] | None = None,
    require_window: bool = True,
) -> IngestReport:
    """Ingest one bag into ``writer`` (resuming: samples already there are skipped).

    With ``writer=None`` and ``on_map``, only the maps are made (``require_window=False``: also
    where no expert window fits, as the costmap export wants)."""
    report = IngestReport(source=Path(path).name)
    with open_bag(path) as reader:
        clouds = connections_of(reader, config.points_topic, (POINTCLOUD2,), "--points", path)
        odom = read_odometry(reader, config, report, path)
        frames = FrameResolver(odom, config, read_tf(reader, report, config.max_gap_s))
        if on_total is not None:
            on_total(sum(c.msgcount for c in clouds))
        ingest_clouds(
            bag_clouds(reader, config, report, frames, path),
            odom.trajectory,
            writer,
            config,
            report,
            prefix=source_prefix(Path(path).stem, _bag_fingerprint(path), writer),
            progress=progress,
            on_map=on_map,
            require_window=require_window,
        )
    return report
