"""KITTI-style folders ingest to the simulator's samples; `riskmap map` on LAS/LAZ and .bin."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pytest

from riskmap.experiments.simlog import SimLog, write_sim_kitti
from riskmap.ingest.kitti import ingest_kitti

from .conftest import ingest_config, new_writer, read_split


def test_kitti_folder_matches_the_simulator(sim_log: SimLog, reference: dict, tmp_path: Path):
    """float32 .bin points: features agree to float32 registration error; x, y, yaw exactly
    (poses are written with 17 digits); v and delta are estimated from pose differences."""
    root = write_sim_kitti(tmp_path / "00", sim_log)
    config = ingest_config(sim_log, steer_topic="", sensor_to_base=sim_log.sensor_to_base)
    report = ingest_kitti(root, new_writer(tmp_path / "out", config), config)
    assert report.warnings() == []
    samples = read_split(tmp_path / "out")
    dt = sim_log.config.expert.dt
    assert sorted(round(s.time_s / dt) for s in samples) == sorted(reference)
    for s in samples:
        r = reference[round(s.time_s / dt)]
        np.testing.assert_allclose(s.expert[:, :3], r.expert[:, :3], atol=1e-9)
        np.testing.assert_allclose(s.pose, r.pose, atol=1e-9)
        assert np.isclose(s.features, r.features, atol=1e-3).mean() > 0.999
        assert np.abs(s.expert[:, 3] - r.expert[:, 3]).max() < 0.5  # finite differences


def run_command(argv: list[str]) -> int:
    """What `riskmap ARGV` does once cli.py registers add_ingest_commands (errors -> 2)."""
    from riskmap.cli.ingest import add_ingest_commands

    parser = argparse.ArgumentParser(prog="riskmap")
    add_ingest_commands(parser.add_subparsers())
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except ValueError as error:
        print(f"riskmap: error: {error}", file=sys.stderr)
        return 2


def test_map_command_on_las_and_bin(sim_log: SimLog, tmp_path: Path) -> None:
    laspy = pytest.importorskip("laspy")
    pts = sim_log.scans[0].points
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = pts.min(axis=0)
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.write(tmp_path / "scan.las")
    out = tmp_path / "f.npz"
    assert (
        run_command(["map", str(tmp_path / "scan.las"), "--out", str(out), "--map-size", "40"]) == 0
    )
    with np.load(out) as npz:
        assert npz["features"].shape == (12, 80, 80)
        assert (npz["features"][-1] < 0.5).sum() > 100  # known cells
    assert (tmp_path / "f.png").stat().st_size > 1000
    root = write_sim_kitti(tmp_path / "00", sim_log)
    scan = str(root / "velodyne" / "000000.bin")
    assert run_command(["map", scan, "--out", str(tmp_path / "g.npz"), "--map-size", "40"]) == 0
    assert run_command(["map", str(tmp_path / "nope.las"), "--out", str(out)]) == 2


def test_ingest_command(sim_log: SimLog, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("rosbags")  # riskmap's ros extra
    from riskmap.experiments.simlog import write_sim_bag

    bag = write_sim_bag(tmp_path / "drive.bag", "ros1", sim_log)
    common = ["--map-size", "40", "--horizon", "40", "--steer", "/steer"]
    out = str(tmp_path / "out")
    argv = ["ingest", str(bag), "--out", out, "--points", "/points", "--odom", "/odom", *common]
    assert run_command(argv) == 0
    printed = capsys.readouterr().out
    assert "2 samples written" in printed and "scans/s" in printed
    assert (tmp_path / "out" / "normalization.json").exists()
    assert run_command(argv) == 0  # resumed: nothing new
    assert "0 samples written, 2 already there" in capsys.readouterr().out
    bad = ["ingest", str(bag), "--out", out, "--points", "/nope", "--odom", "/odom", *common]
    assert run_command(bad) == 2
    err = capsys.readouterr().err
    assert "no topic '/nope'" in err and "/points (sensor_msgs/msg/PointCloud2" in err


def test_ingest_with_no_sample_says_why(
    sim_log: SimLog, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """--horizon 5000 (500 s) on a 6 s log: exit 2 with the reason, not 0 samples and exit 0."""
    pytest.importorskip("rosbags")  # riskmap's ros extra
    from riskmap.experiments.simlog import write_sim_bag

    bag = write_sim_bag(tmp_path / "drive.bag", "ros1", sim_log)
    argv = ["ingest", str(bag), "--out", str(tmp_path / "out"), "--points", "/points"]
    argv += ["--odom", "/odom", "--steer", "/steer", "--map-size", "40", "--horizon", "5000"]
    assert run_command(argv) == 2
    err = capsys.readouterr().err
    assert "no samples from 1 log(s) (60 clouds)" in err
    assert "--horizon T = 5000 expert states (500 s at 0.1 s)" in err
    assert "odometry spans 5.9 s" in err
