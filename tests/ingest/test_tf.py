"""/tf: moving edges interpolated in time (hand-computed), a hand-made bag with a moving sensor
mount, and the error when the tree does not reach the odometry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from riskmap.ingest.config import IngestConfig
from riskmap.ingest.frames import Transform, TransformSeries, TransformTree, quat_from_yaw
from riskmap.ingest.trajectory import NS_PER_S
from riskmap.mapping.features import FEATURE_INDEX, MapConfig

T0 = 1_700_000_000 * NS_PER_S
MS = 1_000_000
"""One millisecond [ns]."""


def series() -> TransformSeries:
    """base_link -> mount: (0, 0, 1) yaw 0 at T0, (2, 0, 1) yaw pi/2 at T0 + 0.4 s, then a 1 s
    gap to (2, 0, 1) yaw pi/2 at T0 + 1.4 s; given out of order."""
    stamps = [T0 + 400 * MS, T0, T0 + 1400 * MS]
    translation = [(2.0, 0.0, 1.0), (0.0, 0.0, 1.0), (2.0, 0.0, 1.0)]
    rotation = [quat_from_yaw(math.pi / 2), quat_from_yaw(0.0), quat_from_yaw(math.pi / 2)]
    return TransformSeries.from_samples("base_link", stamps, translation, rotation, 500 * MS)


def test_series_interpolates_linearly_and_by_slerp() -> None:
    s = series()
    at_sample = s.at(T0 + 400 * MS)
    assert at_sample is not None
    np.testing.assert_allclose(at_sample.translation, (2.0, 0.0, 1.0))
    quarter = s.at(T0 + 100 * MS)  # f = 0.25: t = (0.5, 0, 1), yaw = pi / 8
    assert quarter is not None
    np.testing.assert_allclose(quarter.translation, (0.5, 0.0, 1.0), atol=1e-12)
    np.testing.assert_allclose(quarter.rotation, quat_from_yaw(math.pi / 8), atol=1e-12)
    np.testing.assert_allclose(
        quarter.apply(np.array([[1.0, 0.0, 0.0]])),
        [[0.5 + math.cos(math.pi / 8), math.sin(math.pi / 8), 1.0]],
        atol=1e-12,
    )
    assert s.at(T0 - 1) is None  # before the first sample: never extrapolated
    assert s.at(T0 + 900 * MS) is None  # inside the 1 s gap (limit 0.5 s)
    assert s.at(T0 + 1400 * MS + 1) is None  # after the last
    assert s.at(T0 + 1400 * MS) is not None  # a sample itself, gap or not


def test_tree_lookup_through_fixed_and_moving_edges() -> None:
    static = {"velodyne": ("mount", Transform((0.0, 0.0, 0.5)))}
    tree = TransformTree(static, {"mount": series()})
    assert tree.static_chain("base_link", "velodyne") is None
    assert tree.connects("base_link", "velodyne")
    found = tree.lookup("base_link", "velodyne", T0 + 200 * MS)  # f = 0.5: t (1, 0, 1), pi / 4
    assert found is not None
    c = math.cos(math.pi / 4)
    np.testing.assert_allclose(
        found.apply(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])),
        [[1.0 + c, c, 1.5], [1.0 - c, c, 1.5]],
        atol=1e-12,
    )
    assert tree.lookup("base_link", "velodyne", T0 - 1) is None
    assert tree.frames("dynamic") == ["base_link", "mount"]
    assert tree.frames("static") == ["mount", "velodyne"]


ODOM_STAMPS = [T0 + k * 100 * MS for k in range(11)]
"""Odometry every 0.1 s for 1 s; the base moves along +x at 1 m/s, yaw 0, z 0."""
CLOUD_STAMPS = [T0 + 100 * MS, T0 + 200 * MS, T0 + 500 * MS]
"""Clouds at 0.1 s, 0.2 s (mount interpolated) and 0.5 s (after the mount's last sample)."""
SENSOR_POINTS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""The points of every cloud, in the sensor frame [m]."""


def expected_odom_points(t_s: float) -> np.ndarray:
    """Hand-computed: mount at f = t / 0.4 of (0, 0, 1) -> (2, 0, 1), yaw f pi / 2; the sensor
    0.5 m above the mount; the base at (t * 1 m/s, 0, 0)."""
    f = t_s / 0.4
    yaw = f * math.pi / 2
    c, s = math.cos(yaw), math.sin(yaw)
    mount = np.array([2.0 * f, 0.0, 1.0])
    in_mount = SENSOR_POINTS + np.array([0.0, 0.0, 0.5])
    rotated = np.column_stack(
        [c * in_mount[:, 0] - s * in_mount[:, 1], s * in_mount[:, 0] + c * in_mount[:, 1]]
    )
    base = np.column_stack([rotated, in_mount[:, 2]]) + mount
    return base + np.array([t_s, 0.0, 0.0])


def moving_mount_bag(path: Path, kind: str = "ros1") -> Path:
    from riskmap.ingest.bagwriter import LogWriter

    with LogWriter(path, kind) as bag:
        bag.tf_static(T0, [("mount", "velodyne", Transform((0.0, 0.0, 0.5)))])
        for stamp, x, yaw in ((T0, 0.0, 0.0), (T0 + 400 * MS, 2.0, math.pi / 2)):
            bag.tf(stamp, [("base_link", "mount", Transform((x, 0.0, 1.0), quat_from_yaw(yaw)))])
        for stamp in ODOM_STAMPS:
            x = (stamp - T0) / NS_PER_S
            bag.odometry("/odom", stamp, "odom", "base_link", (x, 0.0, 0.0), quat_from_yaw(0), 1.0)
        for stamp in CLOUD_STAMPS:
            bag.pointcloud("/points", stamp, "velodyne", SENSOR_POINTS)
    return path


def config() -> IngestConfig:
    small = MapConfig(size_m=(20.0, 20.0), resolution=0.5)
    return IngestConfig(
        points_topic="/points", odom_topic="/odom", map=small, n_scans=1, scan_skip=1,
        sample_every_s=0.1,
    )  # fmt: skip


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_moving_sensor_mount_uses_the_interpolated_transform(kind: str, tmp_path: Path) -> None:
    pytest.importorskip("rosbags")  # riskmap's ros extra
    from riskmap.ingest.frames import quat_to_matrix
    from riskmap.ingest.rosbag import (
        FrameResolver,
        bag_clouds,
        open_bag,
        read_odometry,
        read_tf,
    )  # fmt: skip
    from riskmap.ingest.samples import IngestReport

    bag = moving_mount_bag(tmp_path / ("mount.bag" if kind == "ros1" else "mount"), kind)
    cfg = config()
    report = IngestReport()
    with open_bag(bag) as reader:
        odom = read_odometry(reader, cfg, report, bag)
        frames = FrameResolver(odom, cfg, read_tf(reader, report, cfg.max_gap_s))
        clouds = list(bag_clouds(reader, cfg, report, frames, bag))
    assert [c.stamp_ns for c in clouds] == CLOUD_STAMPS
    for cloud in clouds[:2]:
        t_s = (cloud.stamp_ns - T0) / NS_PER_S
        assert cloud.to_base is not None and not cloud.missing_transform
        position, quat, _, _ = odom.trajectory.poses(np.array([cloud.stamp_ns]))
        odom_points = cloud.to_base.apply(cloud.points) @ quat_to_matrix(quat[0]).T + position[0]
        np.testing.assert_allclose(odom_points, expected_odom_points(t_s), atol=1e-6)
    assert clouds[2].missing_transform.startswith("no /tf from 'velodyne' to 'base_link' at")


def test_moving_mount_maps_where_hand_computed(tmp_path: Path) -> None:
    """End to end: each map's known cells are the cells of the hand-computed points; the cloud
    after the mount's last /tf sample is dropped and counted."""
    pytest.importorskip("rosbags")
    from riskmap.ingest.rosbag import ingest_bag

    bag = moving_mount_bag(tmp_path / "mount.bag")
    maps: list = []
    report = ingest_bag(
        bag, None, config(), on_map=lambda t, f: maps.append((t, f)), require_window=False
    )
    assert report.clouds_without_transform == 1 and report.clouds_used == 2
    assert "1 clouds dropped: no /tf transform at their stamp" in report.warnings()
    assert [t for t, _ in maps] == CLOUD_STAMPS[:2]
    for stamp, features in maps:
        expected = expected_odom_points((stamp - T0) / NS_PER_S)
        cells = features.grid.world_to_cell(expected[:, :2])
        known = np.argwhere(features.data[FEATURE_INDEX["unknown"]] < 0.5)
        assert sorted(map(tuple, known.tolist())) == sorted(map(tuple, cells.tolist()))
        height = features.data[FEATURE_INDEX["height_max"]]
        np.testing.assert_allclose(height[cells[:, 0], cells[:, 1]], 1.5, atol=1e-6)


def test_tf_tree_without_a_path_names_the_frames(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    from riskmap.ingest.bagwriter import LogWriter
    from riskmap.ingest.rosbag import ingest_bag

    path = tmp_path / "nopath.bag"
    with LogWriter(path, "ros1") as bag:
        bag.tf_static(T0, [("mount", "camera", Transform())])
        bag.tf(T0, [("base_link", "wheel", Transform())])
        for stamp in ODOM_STAMPS:
            bag.odometry("/odom", stamp, "odom", "base_link", (0.0, 0.0, 0.0), quat_from_yaw(0))
        bag.pointcloud("/points", CLOUD_STAMPS[0], "lidar", SENSOR_POINTS)
    with pytest.raises(ValueError, match="cloud's frame 'lidar'") as info:
        ingest_bag(path, None, config(), on_map=lambda t, f: None, require_window=False)
    text = str(info.value)
    assert "'base_link'" in text and "'odom'" in text
    assert "on /tf: ['base_link', 'wheel']" in text
    assert "on /tf_static: ['camera', 'mount']" in text


def test_zero_quaternion_and_second_parent_on_tf(tmp_path: Path) -> None:
    """A /tf edge with a zero quaternion is refused naming the edge; a frame given a second
    parent keeps its first and says so."""
    pytest.importorskip("rosbags")
    from riskmap.ingest.bagwriter import LogWriter
    from riskmap.ingest.rosbag import open_bag, read_tf
    from riskmap.ingest.samples import IngestReport

    class Zero:  # duck-types a Transform whose rotation is (0, 0, 0, 0)
        translation, rotation = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)

    path = tmp_path / "tf.bag"
    with LogWriter(path, "ros1") as bag:
        bag.tf(T0, [("base_link", "mount", Transform())])
        bag.tf(T0 + 1, [("odom", "mount", Transform())])
        bag.tf(T0, [("base_link", "wheel", Zero())])  # type: ignore[list-item]
    with open_bag(path) as reader, pytest.raises(ValueError, match="'base_link' -> 'wheel'"):
        read_tf(reader, IngestReport(), 0.5)
    with LogWriter(path, "ros1") as bag:
        bag.tf(T0, [("base_link", "mount", Transform())])
        bag.tf(T0 + 1, [("odom", "mount", Transform())])
    report = IngestReport()
    with open_bag(path) as reader:
        tree = read_tf(reader, report, 0.5)
    assert tree.dynamic["mount"].parent == "base_link" and len(tree.dynamic["mount"].stamps_ns) == 1
    assert any("other parents ['odom']" in note for note in report.notes)
