"""A log moved to UTM-sized coordinates ingests to the same samples, moved by the same offset.

The clouds are in the sensor frame (float32 in the KITTI .bin and in the f4 bag: local, so
exact); poses and odometry carry the offset in float64 (17 digits in poses.txt). Registration,
mapping and resampling then run in float64, so features match to float32 rounding of the
layers, and positions to float64 rounding at 4e6 m (~1e-9 m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskmap.data.format import Sample
from riskmap.experiments.simlog import SimLog, write_sim_bag, write_sim_kitti
from riskmap.ingest.kitti import ingest_kitti
from riskmap.ingest.pointcloud import CloudLayout

from .conftest import ingest_config, new_writer, read_split

OFFSET = (5e5, 4e6)
"""(easting, northing) [m]; multiples of the map's 0.5 m cell, so the map lattice is the same."""


def assert_same_relative(near: list[Sample], far: list[Sample]) -> None:
    """Same stamps, features and velocities; grid, pose and expert positions moved by OFFSET.

    Sample ids end in the cloud's stamp [ns] (what comes before may fingerprint the log, whose
    bytes differ with the offset)."""
    assert [s.sample_id.rsplit("-", 1)[1] for s in near] == [
        s.sample_id.rsplit("-", 1)[1] for s in far
    ]
    assert len(near) >= 2
    shift = np.array(OFFSET)
    for a, b in zip(near, far, strict=True):
        np.testing.assert_array_equal(np.subtract(b.grid.origin, a.grid.origin), shift)
        assert (b.grid.resolution, b.grid.shape) == (a.grid.resolution, a.grid.shape)
        np.testing.assert_allclose(b.features, a.features, rtol=0, atol=1e-6)
        np.testing.assert_allclose(b.expert[:, :2] - shift, a.expert[:, :2], rtol=0, atol=1e-6)
        np.testing.assert_allclose(b.expert[:, 2:], a.expert[:, 2:], rtol=0, atol=1e-6)
        np.testing.assert_allclose(b.pose[:2] - shift, a.pose[:2], rtol=0, atol=1e-6)
        np.testing.assert_allclose(b.pose[2:], a.pose[2:], rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.expert_z, a.expert_z, rtol=0, atol=1e-9)


def test_kitti_folder_at_a_utm_offset(sim_log: SimLog, tmp_path: Path) -> None:
    config = ingest_config(sim_log, steer_topic="", sensor_to_base=sim_log.sensor_to_base)
    out = {}
    for name, offset in (("near", (0.0, 0.0)), ("far", OFFSET)):
        root = write_sim_kitti(tmp_path / name / "00", sim_log, offset=offset)
        ingest_kitti(root, new_writer(tmp_path / f"out-{name}", config), config)
        out[name] = read_split(tmp_path / f"out-{name}")
    assert_same_relative(out["near"], out["far"])


def test_bag_at_a_utm_offset(sim_log: SimLog, tmp_path: Path) -> None:
    pytest.importorskip("rosbags")  # riskmap's ros extra
    from riskmap.ingest.rosbag import ingest_bag

    config = ingest_config(sim_log)
    out = {}
    for name, offset in (("near", (0.0, 0.0)), ("far", OFFSET)):
        (tmp_path / name).mkdir()
        bag = write_sim_bag(
            tmp_path / name / "drive.bag", "ros1", sim_log,
            layout=CloudLayout(xyz_type="f4"), offset=offset,
        )  # fmt: skip
        ingest_bag(bag, new_writer(tmp_path / f"out-{name}", config), config)
        out[name] = read_split(tmp_path / f"out-{name}")
    assert_same_relative(out["near"], out["far"])
