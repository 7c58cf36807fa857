"""Write small ROS 1 / ROS 2 (sqlite3, mcap) bags of clouds and odometry with rosbags' writers.

For tests, benchmarks and the GridMap export: ``LogWriter(path, kind)`` opens a bag of ``kind``
``"ros1"``, ``"sqlite3"`` or ``"mcap"`` and writes PointCloud2, Odometry, Float64 steer, /tf and
/tf_static messages built from NumPy data, or any message of a registered type.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from riskmap.ingest.frames import Transform
from riskmap.ingest.pointcloud import CloudLayout, pack_points
from riskmap.ingest.rosbag import require_rosbags
from riskmap.ingest.trajectory import NS_PER_S

KINDS = ("ros1", "sqlite3", "mcap")
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_MESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"


def typestore_for(kind: str) -> Any:
    """The rosbags type store of a bag kind (ROS 1 Noetic or ROS 2 Humble)."""
    require_rosbags()
    from rosbags.typesys import Stores, get_typestore

    if kind not in KINDS:
        raise ValueError(f"bag kind must be one of {KINDS}, got {kind!r}")
    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    if TF_MESSAGE not in store.types:  # the Noetic store lacks tf2_msgs
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg(TF_MESSAGE_MSG, TF_MESSAGE))
    return store


class LogWriter:
    """A bag being written (an existing one at ``path`` is replaced); use as a context manager."""

    def __init__(self, path: str | Path, kind: str, typestore: Any = None) -> None:
        self.kind = kind
        self.path = Path(path)
        self.typestore = typestore if typestore is not None else typestore_for(kind)
        if self.path.is_dir():
            shutil.rmtree(self.path)
        elif self.path.exists():
            self.path.unlink()
        if kind == "ros1":
            from rosbags.rosbag1 import Writer as Writer1

            self._writer: Any = Writer1(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
            self._writer = Writer2(self.path, version=8, storage_plugin=plugin)
        self._connections: dict[str, Any] = {}
        self._seq = 0

    def __enter__(self) -> LogWriter:
        self._writer.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._writer.close()

    @property
    def types(self) -> Any:
        return self.typestore.types

    def header(self, stamp: int, frame: str) -> Any:
        t = self.types["builtin_interfaces/msg/Time"](
            sec=int(stamp // NS_PER_S), nanosec=int(stamp % NS_PER_S)
        )
        if self.kind == "ros1":
            self._seq += 1
            return self.types["std_msgs/msg/Header"](seq=self._seq, stamp=t, frame_id=frame)
        return self.types["std_msgs/msg/Header"](stamp=t, frame_id=frame)

    def write(self, topic: str, msgtype: str, msg: Any, log_ns: int) -> None:
        """Serialize and write ``msg`` on ``topic`` at log time ``log_ns``."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore
            )
        conn = self._connections[topic]
        if self.kind == "ros1":
            raw = self.typestore.serialize_ros1(msg, msgtype)
        else:
            raw = self.typestore.serialize_cdr(msg, msgtype)
        self._writer.write(conn, int(log_ns), bytes(raw))

    def pointcloud(
        self,
        topic: str,
        stamp: int,
        frame: str,
        points: np.ndarray,
        intensity: np.ndarray | None = None,
        layout: CloudLayout | None = None,
        height: int = 1,
    ) -> None:
        """points [N, 3] [m] in ``frame`` (``height`` > 1: organized, NaN = no return)."""
        packed = pack_points(points, intensity, layout, height)
        field_type = self.types["sensor_msgs/msg/PointField"]
        fields = [
            field_type(name=n, offset=o, datatype=d, count=c) for n, o, d, c in packed["fields"]
        ]
        msg = self.types["sensor_msgs/msg/PointCloud2"](
            header=self.header(stamp, frame),
            height=packed["height"],
            width=packed["width"],
            fields=fields,
            is_bigendian=packed["is_bigendian"],
            point_step=packed["point_step"],
            row_step=packed["row_step"],
            data=packed["data"],
            is_dense=bool(np.isfinite(points).all()),
        )
        self.write(topic, "sensor_msgs/msg/PointCloud2", msg, stamp)

    def odometry(
        self,
        topic: str,
        stamp: int,
        frame: str,
        child: str,
        position: Any,
        quat: Any,
        speed: float = 0.0,
        yaw_rate: float = 0.0,
        log_ns: int | None = None,
    ) -> None:
        T = self.types
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](*map(float, position)),
            orientation=T["geometry_msgs/msg/Quaternion"](*map(float, quat)),
        )
        twist = T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](float(speed), 0.0, 0.0),
            angular=T["geometry_msgs/msg/Vector3"](0.0, 0.0, float(yaw_rate)),
        )
        msg = T["nav_msgs/msg/Odometry"](
            header=self.header(stamp, frame),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )
        self.write(topic, "nav_msgs/msg/Odometry", msg, stamp if log_ns is None else log_ns)

    def float64(self, topic: str, log_ns: int, value: float) -> None:
        self.write(
            topic, "std_msgs/msg/Float64", self.types["std_msgs/msg/Float64"](data=value), log_ns
        )

    def tf_static(self, stamp: int, transforms: list[tuple[str, str, Transform]]) -> None:
        """transforms: (parent, child, child-to-parent) each, on /tf_static at ``stamp`` [ns]."""
        self.tf_stamped("/tf_static", [(stamp, *t) for t in transforms], stamp)

    def tf(
        self, stamp: int, transforms: list[tuple[str, str, Transform]], log_ns: int | None = None
    ) -> None:
        """transforms: (parent, child, child-to-parent) each, valid at ``stamp`` [ns], on /tf
        (a moving edge: one message per sample, as a tf broadcaster sends them)."""
        log = stamp if log_ns is None else log_ns
        self.tf_stamped("/tf", [(stamp, *t) for t in transforms], log)

    def tf_stamped(
        self, topic: str, transforms: list[tuple[int, str, str, Transform]], log_ns: int
    ) -> None:
        """One tf2_msgs/TFMessage on ``topic`` (/tf or /tf_static) at log time ``log_ns``:
        (stamp [ns], parent, child, child-to-parent) per transform."""
        T = self.types
        items = [
            T["geometry_msgs/msg/TransformStamped"](
                header=self.header(stamp, parent),
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](*tf.translation),
                    rotation=T["geometry_msgs/msg/Quaternion"](*tf.rotation),
                ),
            )
            for stamp, parent, child, tf in transforms
        ]
        self.write(topic, TF_MESSAGE, T[TF_MESSAGE](transforms=items), log_ns)
