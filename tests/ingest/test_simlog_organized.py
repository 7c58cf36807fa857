"""A simulated scan written as a real lidar's organized cloud reads back to the same returns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskmap.experiments.simlog import POINTS_TOPIC, SimLog, write_sim_bag
from riskmap.ingest.pointcloud import decode_pointcloud2


def test_organized_cloud_holds_every_ray(sim_log: SimLog, tmp_path: Path) -> None:
    """32 x 360 points (the tiny lidar), each return at ring * 360 + column, NaN elsewhere;
    decoding drops exactly the rays that hit nothing and gives the returns in that order."""
    pytest.importorskip("rosbags")
    from riskmap.ingest.rosbag import open_bag

    lidar = sim_log.config.lidar
    points, intensity = sim_log.organized_points(0)
    scan = sim_log.scans[0]
    assert points.shape == (lidar.n_beams * lidar.azimuth_steps, 3)
    slot = scan.ring.astype(int) * lidar.azimuth_steps + scan.ray // lidar.n_beams
    np.testing.assert_array_equal(points[slot], sim_log.sensor_points(0))
    assert np.isnan(points).all(axis=1).sum() == len(points) - len(scan)
    np.testing.assert_array_equal(intensity[slot], scan.intensity)
    assert not np.delete(intensity, slot).any()  # 0 at every missing return
    bag = write_sim_bag(tmp_path / "o.bag", "ros1", sim_log, steps=range(1), organized=True)
    with open_bag(bag) as reader:
        conns = list(reader.topics[POINTS_TOPIC].connections)
        (msg,) = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert (msg.height, msg.width, msg.is_dense) == (lidar.n_beams, lidar.azimuth_steps, False)
    cloud = decode_pointcloud2(msg)
    order = np.argsort(slot)
    assert cloud.dropped == len(points) - len(scan)
    np.testing.assert_array_equal(cloud.points, sim_log.sensor_points(0)[order])
    np.testing.assert_array_equal(cloud.intensity, scan.intensity[order])
