"""GridMap export: grid_map's index convention on a hand-placed cell, and bag round trips."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.experiments.simlog import ODOM_TOPIC, SimLog, write_sim_bag
from riskmap.export.gridmap import data_to_layer, layer_to_data, read_gridmap
from riskmap.grid import GridSpec
from riskmap.ingest.rosbag import open_bag
from riskmap.mapping.features import FEATURE_NAMES

from .conftest import ingest_config

# A 4 x 6 map at 0.5 m/cell centred on (10, 20): x in [9, 11), y in [18.5, 21.5).
GRID = GridSpec(origin=(9.0, 18.5), resolution=0.5, shape=(4, 6))


def test_known_cell_lands_where_grid_map_draws_it() -> None:
    """riskmap cell (ix, iy) = (0, 1), centre (9.25, 19.25): grid_map's getIndexFromPosition
    gives floor((corner - p) / res) with corner = centre + length / 2 = (11, 21.5), i.e.
    i = floor(1.75 / 0.5) = 3, j = floor(2.25 / 0.5) = 4, stored column-major at j * rows + i."""
    layer = np.zeros(GRID.shape, np.float32)
    layer[0, 1] = 7.0
    data = layer_to_data(layer)
    assert np.flatnonzero(data).tolist() == [4 * 4 + 3]
    centre = GRID.cell_to_world((0, 1))
    i, j = np.floor((np.array([11.0, 21.5]) - centre) / 0.5).astype(int)
    np.testing.assert_allclose(centre, [9.25, 19.25])
    assert (i, j) == (3, 4)
    # and grid_map's getPositionFromIndex of (3, 4) is that centre
    np.testing.assert_allclose([11.0 - (i + 0.5) * 0.5, 21.5 - (j + 0.5) * 0.5], centre)


def test_circular_buffer_start_indices() -> None:
    layer = np.arange(24, dtype=np.float32).reshape(4, 6)
    m = layer[::-1, ::-1]  # unwrapped grid_map matrix
    shifted = np.roll(m, (1, 2), axis=(0, 1))  # buffer with start indices (1, 2)
    data = shifted.T.ravel()
    np.testing.assert_array_equal(data_to_layer(data, 4, 6, 1, 2), layer)
    np.testing.assert_array_equal(data_to_layer(layer_to_data(layer), 4, 6), layer)


def tiny_checkpoint(path: Path) -> Path:
    from riskmap.costmaps.checkpoint import save_checkpoint
    from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
    from riskmap.data.normalization import NormalizationStats

    torch.manual_seed(0)
    model = CostmapNetConfig(kind="linear", members=3)
    net = build_costmap_net(model, in_channels=len(FEATURE_NAMES))
    stats = NormalizationStats(FEATURE_NAMES, (0.0,) * 12, (1.0,) * 12)
    state = {
        "format": 1, "epoch": 1, "config": {"model": asdict(model)},
        "feature_names": list(FEATURE_NAMES), "net": net.state_dict(),
        "normalization": stats.to_json(),
    }  # fmt: skip
    save_checkpoint(state, path)
    return path


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_costmap_export_reads_back(kind: str, sim_log: SimLog, tmp_path: Path) -> None:
    pytest.importorskip("rosbags")  # riskmap's ros extra
    from riskmap.costmaps.costmapper import load_learned
    from riskmap.export.costmap import costmap_layers, export_costmaps
    from riskmap.ingest.rosbag import ingest_bag

    bag = write_sim_bag(tmp_path / ("in.bag" if kind == "ros1" else "in"), kind, sim_log)
    ckpt = tiny_checkpoint(tmp_path / "checkpoint.pt")
    config = ingest_config(sim_log)
    out = tmp_path / ("out.bag" if kind == "ros1" else "out")
    report = export_costmaps(ckpt, bag, out, config, [0.0, 0.9], with_features=True)
    assert report.maps == 6 and report.odometry_copied == len(sim_log.run.states)  # 0.2 ... 5.2 s
    maps: list = []
    ingest_bag(bag, None, config, on_map=lambda t, f: maps.append((t, f)), require_window=False)
    costmapper = load_learned(ckpt)
    with open_bag(out) as reader:
        assert reader.topics[ODOM_TOPIC].msgcount == len(sim_log.run.states)
        conns = list(reader.topics["/riskmap/costmap"].connections)
        got = [
            read_gridmap(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(conns)
        ]
    assert len(got) == 6
    for g, (stamp, features) in zip(got, maps, strict=True):
        assert g.frame == "odom" and g.stamp_ns == stamp
        assert g.grid == features.grid
        assert list(g.layers)[:4] == ["cost_nu_0", "cost_nu_0.9", "cost_mean", "cost_std"]
        expected = costmap_layers(costmapper, features, [0.0, 0.9], True, features.pose[2])
        for name, layer in expected.items():
            np.testing.assert_array_equal(g.layers[name], layer)
        terrain = g.layers["terrain"]
        known = np.isfinite(terrain)
        np.testing.assert_allclose(
            terrain[known], features.data[4][known] + np.float32(features.pose[2]), rtol=1e-6
        )
