"""Bags written with rosbags' own writers from simulator scans ingest to the simulator's samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskmap.data.writer import DatasetWriter
from riskmap.experiments.simlog import SimLog, write_sim_bag
from riskmap.ingest.pointcloud import CloudLayout
from riskmap.ingest.rosbag import ingest_bag

from .conftest import assert_same_as_sim, ingest_config, new_writer, read_split

pytest.importorskip("rosbags")  # riskmap's ros extra

KINDS = ("ros1", "sqlite3", "mcap")


def bag_file(tmp_path: Path, kind: str, name: str = "drive") -> Path:
    return tmp_path / (f"{name}.bag" if kind == "ros1" else name)


@pytest.mark.parametrize("kind", KINDS)
def test_bag_ingests_to_the_simulators_samples(
    kind: str, sim_log: SimLog, reference: dict, tmp_path: Path
) -> None:
    bag = write_sim_bag(bag_file(tmp_path, kind), kind, sim_log)  # sensor frame via /tf_static
    config = ingest_config(sim_log)
    report = ingest_bag(bag, new_writer(tmp_path / "out", config), config)
    assert report.warnings() == []
    assert report.clouds_read == report.clouds_used == len(sim_log.scans)
    assert report.samples_written == len(reference)
    assert_same_as_sim(read_split(tmp_path / "out"), reference, sim_log.config.expert.dt)


def test_config_transform_float32_padded_cloud(sim_log: SimLog, reference: dict, tmp_path: Path):
    """No /tf_static: the transform comes from the config; float32 xyz with padding and a ring
    field moves points by < 1e-5 m, so features agree to that tolerance almost everywhere."""
    layout = CloudLayout(xyz_type="f4", ring=True, pad_bytes=6)
    bag = write_sim_bag(tmp_path / "f32.bag", "ros1", sim_log, layout=layout, tf_static=False)
    config = ingest_config(sim_log, sensor_to_base=sim_log.sensor_to_base)
    ingest_bag(bag, new_writer(tmp_path / "out", config), config)
    samples = read_split(tmp_path / "out")
    assert len(samples) == len(reference)
    for s in samples:
        r = reference[round(s.time_s / sim_log.config.expert.dt)]
        np.testing.assert_allclose(s.expert, r.expert, atol=1e-9)
        close = np.isclose(s.features, r.features, atol=1e-3)
        assert close.mean() > 0.999


def test_steer_from_yaw_rate_without_steer_topic(sim_log: SimLog, tmp_path: Path) -> None:
    bag = write_sim_bag(tmp_path / "nosteer.bag", "ros1", sim_log, steer=False)
    config = ingest_config(sim_log, steer_topic="")
    ingest_bag(bag, new_writer(tmp_path / "out", config), config)
    s = read_split(tmp_path / "out")[0]
    v, rate = s.expert[:, 3], np.gradient(s.expert[:, 2], 0.1)
    expected = np.arctan(config.wheelbase_m * rate / np.maximum(v, config.min_speed))
    np.testing.assert_allclose(s.expert[1:-1, 4], expected[1:-1], atol=1e-9)


def test_resume_skips_written_samples(sim_log: SimLog, reference: dict, tmp_path: Path) -> None:
    bag = write_sim_bag(tmp_path / "drive.bag", "ros1", sim_log)
    config = ingest_config(sim_log)
    first = ingest_bag(bag, new_writer(tmp_path / "out", config), config)
    again = ingest_bag(bag, new_writer(tmp_path / "out", config), config)
    assert first.samples_written == len(reference)
    assert again.samples_written == 0 and again.samples_skipped_existing == len(reference)


def test_missing_topic_lists_the_bags_topics(sim_log: SimLog, tmp_path: Path) -> None:
    bag = write_sim_bag(tmp_path / "drive.bag", "ros1", sim_log)
    config = ingest_config(sim_log, points_topic="/velodyne_points")
    with pytest.raises(ValueError, match="no topic '/velodyne_points'") as info:
        ingest_bag(bag, None, config)
    assert "/points (sensor_msgs/msg/PointCloud2, 60 messages)" in str(info.value)
    assert "/odom (nav_msgs/msg/Odometry" in str(info.value)


def test_wrong_type_topic(sim_log: SimLog, tmp_path: Path) -> None:
    bag = write_sim_bag(tmp_path / "drive.bag", "ros1", sim_log)
    with pytest.raises(ValueError, match="is nav_msgs/msg/Odometry; expected sensor_msgs"):
        ingest_bag(bag, None, ingest_config(sim_log, points_topic="/odom"))


def test_cloud_before_first_pose_and_out_of_order(sim_log: SimLog, tmp_path: Path) -> None:
    """Odometry written from step 5 and stamps shuffled: early clouds dropped and counted."""
    from riskmap.ingest.bagwriter import LogWriter
    from riskmap.ingest.frames import quat_from_yaw

    states = sim_log.run.states
    path = tmp_path / "odd.bag"
    with LogWriter(path, "ros1") as bag:
        for k in range(len(states)):
            bag.pointcloud("/points", sim_log.stamp(k), "odom", sim_log.scans[k].points)
        order = list(range(5, len(states)))
        order[3], order[4] = order[4], order[3]  # two odometry stamps out of order
        for n, k in enumerate(order):
            s = states[k]
            bag.odometry(
                "/odom", sim_log.stamp(k), "odom", "base_link",
                (s[0], s[1], sim_log.scans[k].pose[2]), quat_from_yaw(s[2]), s[3],
                log_ns=sim_log.stamp(order[0]) + n,  # bag order = written order
            )  # fmt: skip
    config = ingest_config(sim_log, steer_topic="")
    report = ingest_bag(path, None, config)
    assert report.clouds_before_first_pose == 5
    assert report.odom_out_of_order == 1
    text = "\n".join(report.warnings())
    assert "5 clouds dropped: before the first odometry message" in text
    assert "out of stamp order" in text


def test_time_gap_splits_and_is_reported(sim_log: SimLog, tmp_path: Path) -> None:
    from riskmap.ingest.bagwriter import LogWriter
    from riskmap.ingest.frames import quat_from_yaw

    states = sim_log.run.states
    path = tmp_path / "gap.bag"
    with LogWriter(path, "ros1") as bag:
        for k in range(len(states)):
            bag.pointcloud("/points", sim_log.stamp(k), "odom", sim_log.scans[k].points)
            if not 20 <= k < 30:  # 1.1 s without odometry
                s = states[k]
                bag.odometry(
                    "/odom", sim_log.stamp(k), "odom", "base_link",
                    (s[0], s[1], 0.0), quat_from_yaw(s[2]), s[3],
                )  # fmt: skip
    report = ingest_bag(path, None, ingest_config(sim_log, steer_topic=""))
    assert report.clouds_in_gaps == 10  # clouds 20..29: knots 19 and 30 bracket the gap
    assert [round(g[1], 3) for g in report.odom_gaps] == [1.1]
    assert any("odometry gap of 1.100 s" in w for w in report.warnings())


def test_pointcloud_without_xyz_says_so(sim_log: SimLog, tmp_path: Path) -> None:
    from riskmap.ingest.bagwriter import LogWriter

    path = tmp_path / "noxyz.bag"
    with LogWriter(path, "ros1") as bag:
        T = bag.types
        field = T["sensor_msgs/msg/PointField"](name="range", offset=0, datatype=7, count=1)
        msg = T["sensor_msgs/msg/PointCloud2"](
            header=bag.header(sim_log.stamp(1), "odom"), height=1, width=2, fields=[field],
            is_bigendian=False, point_step=4, row_step=8, data=np.zeros(8, np.uint8),
            is_dense=True,
        )  # fmt: skip
        bag.write("/points", "sensor_msgs/msg/PointCloud2", msg, sim_log.stamp(1))
        for k in range(3):
            bag.odometry("/odom", sim_log.stamp(k), "odom", "base_link", (0, 0, 0), (0, 0, 0, 1))
    with pytest.raises(ValueError, match=r"no x, y, z field; its fields are \['range'\]"):
        ingest_bag(path, None, ingest_config(sim_log, steer_topic=""))


def test_settings_mismatch_refused(sim_log: SimLog, tmp_path: Path) -> None:
    config = ingest_config(sim_log)
    new_writer(tmp_path / "out", config)
    with pytest.raises(ValueError, match="other settings"):
        DatasetWriter(
            tmp_path / "out", "train", config.with_(n_scans=6).settings(), dt_s=0.1,
            horizon_steps=config.horizon_steps, features_dtype="float32",
        )  # fmt: skip
