"""The costmap export for Nav2 and RViz: OccupancyGrid conventions on a hand-placed cell, NaN
where the map is unknown, /tf and odometry in the exported bag, and --occupancy-grid refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskmap.experiments.simlog import (
    BASE_FRAME,
    ODOM_FRAME,
    ODOM_TOPIC,
    POINTS_TOPIC,
    SENSOR_FRAME,
    SimLog,
    write_sim_bag,
)
from riskmap.export.occupancy import occupancy_message, occupancy_values, read_occupancy
from riskmap.grid import GridSpec
from riskmap.mapping.features import FEATURE_INDEX

from .conftest import ingest_config
from .test_gridmap import tiny_checkpoint

# A 4 x 6 map at 0.5 m/cell: x in [9, 11), y in [18.5, 21.5).
GRID = GridSpec(origin=(9.0, 18.5), resolution=0.5, shape=(4, 6))


def test_occupancy_values_scale_and_unknown() -> None:
    """Known costs 0, 1, 2, 4 span 0 ... 100 (min 0, max 4); unknown and NaN cells are -1."""
    cost = np.array([[0.0, 1.0, 2.0], [4.0, 9.0, np.nan]])
    unknown = np.array([[False, False, False], [False, True, False]])
    np.testing.assert_array_equal(occupancy_values(cost, unknown), [[0, 25, 50], [100, -1, -1]])
    fixed = occupancy_values(cost, unknown, cost_range=(1.0, 3.0))  # clipped to 0 ... 100
    np.testing.assert_array_equal(fixed, [[0, 0, 50], [100, -1, -1]])
    assert occupancy_values(np.full((2, 2), 3.0), np.zeros((2, 2), bool)).tolist() == [[0, 0]] * 2
    with pytest.raises(ValueError, match="cost_range"):
        occupancy_values(cost, unknown, cost_range=(2.0, 2.0))


def test_known_cell_lands_where_nav2_reads_it() -> None:
    """riskmap cell (ix, iy) = (1, 2), centre (9.75, 19.75). Nav2's Costmap2D::worldToMap gives
    mx = floor((9.75 - origin_x 9) / 0.5) = 1, my = floor((19.75 - 18.5) / 0.5) = 2, and
    getIndex(mx, my) = my * width + mx = 2 * 4 + 1 = 9."""
    pytest.importorskip("rosbags")
    from riskmap.ingest.bagwriter import typestore_for

    values = np.zeros(GRID.shape, np.int8)
    values[1, 2] = 100
    values[3, 5] = -1  # the high corner: last in the data
    for kind in ("ros1", "sqlite3"):
        store = typestore_for(kind)
        msg = occupancy_message(store, kind == "ros1", GRID, values, 7, "odom")
        assert (msg.info.width, msg.info.height) == (4, 6)
        assert (msg.info.origin.position.x, msg.info.origin.position.y) == (9.0, 18.5)
        assert msg.info.resolution == 0.5 and msg.header.frame_id == "odom"
        data = np.asarray(msg.data)
        assert np.flatnonzero(data == 100).tolist() == [9]
        assert np.flatnonzero(data == -1).tolist() == [4 * 6 - 1]
        mx, my = np.floor((GRID.cell_to_world((1, 2)) - (9.0, 18.5)) / 0.5).astype(int)
        assert (mx, my) == (1, 2) and my * msg.info.width + mx == 9
        name = msg.__msgtype__
        if kind == "ros1":
            back = store.deserialize_ros1(store.serialize_ros1(msg, name), name)
        else:
            back = store.deserialize_cdr(store.serialize_cdr(msg, name), name)
        grid, got = read_occupancy(back)
        assert grid == GRID
        np.testing.assert_array_equal(got, values)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_export_has_tf_odometry_nan_and_occupancy(
    kind: str, sim_log: SimLog, tmp_path: Path
) -> None:
    pytest.importorskip("rosbags")
    from riskmap.costmaps.costmapper import load_learned
    from riskmap.export.costmap import costmap_layers, export_costmaps
    from riskmap.export.gridmap import read_gridmap
    from riskmap.ingest.rosbag import ingest_bag, open_bag

    bag = write_sim_bag(tmp_path / ("in.bag" if kind == "ros1" else "in"), kind, sim_log)
    ckpt = tiny_checkpoint(tmp_path / "checkpoint.pt")
    config = ingest_config(sim_log)
    out = tmp_path / ("out.bag" if kind == "ros1" else "out")
    report = export_costmaps(ckpt, bag, out, config, [0.0, 0.9], occupancy_layer="cost_nu_0.9")
    n_odom = len(sim_log.run.states)
    assert report.occupancy_grids == report.maps == 6 and report.occupancy_layer == "cost_nu_0.9"
    assert report.tf_copied == 1 and report.tf_from_odometry == n_odom
    maps: list = []
    ingest_bag(bag, None, config, on_map=lambda t, f: maps.append((t, f)), require_window=False)
    costmapper = load_learned(ckpt)
    with open_bag(out) as reader:

        def read(topic: str) -> list:
            conns = list(reader.topics[topic].connections)
            return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]

        gridmaps = [read_gridmap(m) for m in read("/riskmap/costmap")]
        grids = read("/riskmap/costmap/occupancy_grid")
        tf, tf_static = read("/tf"), read("/tf_static")
        odometry = read(ODOM_TOPIC)
    assert len(odometry) == len(tf) == n_odom
    static = tf_static[0].transforms[0]
    assert (static.header.frame_id, static.child_frame_id) == (BASE_FRAME, SENSOR_FRAME)
    assert static.transform.translation.z == sim_log.config.lidar.mount_height_m
    for msg, odo in zip(tf, odometry, strict=True):
        (t,) = msg.transforms
        assert (t.header.frame_id, t.child_frame_id) == (ODOM_FRAME, BASE_FRAME)
        assert t.header.stamp == odo.header.stamp
        p = odo.pose.pose.position
        assert (t.transform.translation.x, t.transform.translation.y) == (p.x, p.y)
    for g, occ, (stamp, features) in zip(gridmaps, grids, maps, strict=True):
        unknown = features.data[FEATURE_INDEX["unknown"]] > 0.5
        assert unknown.any() and not unknown.all()
        for name in ("cost_nu_0", "cost_nu_0.9", "cost_mean", "cost_std"):
            np.testing.assert_array_equal(np.isnan(g.layers[name]), unknown)  # no data = NaN
        expected = costmap_layers(costmapper, features, [0.0, 0.9], False, features.pose[2])
        grid, values = read_occupancy(occ)
        assert grid == features.grid and occ.header.frame_id == ODOM_FRAME
        assert occ.header.stamp.sec * 1_000_000_000 + occ.header.stamp.nanosec == stamp
        np.testing.assert_array_equal(values, occupancy_values(expected["cost_nu_0.9"], unknown))
        np.testing.assert_array_equal(values == -1, unknown)
        assert values.max() == 100 and values[~unknown].min() == 0


def test_occupancy_grid_without_a_cost_layer_is_refused(
    sim_log: SimLog, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    pytest.importorskip("rosbags")
    from riskmap.cli import main

    run = tmp_path / "run"
    run.mkdir()
    tiny_checkpoint(run / "checkpoint.pt")
    bag = write_sim_bag(tmp_path / "in.bag", "ros1", sim_log)
    argv = ["costmap", "--run", str(run), "--bag", str(bag), "--points", POINTS_TOPIC]
    argv += ["--odom", ODOM_TOPIC, "--nu", "0", "0.9", "--features"]
    for layer in ("terrain", "cost_std", "cost_nu_0.5"):
        out = tmp_path / f"out_{layer}.bag"
        assert main([*argv, "--out", str(out), "--occupancy-grid", layer]) == 2
        err = capsys.readouterr().err
        assert "--occupancy-grid needs a cost layer" in err and f"{layer!r} is not one" in err
        assert "['cost_nu_0', 'cost_nu_0.9', 'cost_mean']" in err
        assert not out.exists()
    out = tmp_path / "default.bag"
    assert main([*argv, "--out", str(out), "--occupancy-grid"]) == 0  # the first nu's layer
    from riskmap.ingest.rosbag import open_bag

    with open_bag(out) as reader:
        assert reader.topics["/riskmap/costmap/occupancy_grid"].msgcount == 6
