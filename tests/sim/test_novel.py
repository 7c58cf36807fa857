"""Rubble, the novel terrain: where it goes, what the lidar's geometry gets, what it costs."""

from dataclasses import replace

import numpy as np
import pytest

from riskmap.grid import GridSpec
from riskmap.mapping.features import FEATURE_INDEX, MapConfig, build_features
from riskmap.sim import World
from riskmap.sim import config as cfg
from riskmap.sim.config import LidarConfig
from riskmap.sim.lidar import Lidar
from riskmap.sim.novel import (
    OUTSIDE_ID,
    RUBBLE_COST,
    RUBBLE_RELIEF_M,
    RUBBLE_SHARE,
    RubbleWorld,
    add_rubble,
    make_variant,
    terrain_ids,
)
from riskmap.sim.truth import SLOPE_COST, terrain_slope


def test_rubble_replaces_off_trail_ground_and_raises_only_its_own_ground(
    tiny_world: World,
) -> None:
    novel = add_rubble(tiny_world)
    rubble = novel.classes == cfg.RUBBLE
    off_trail = tiny_world.classes != cfg.TRAIL
    assert rubble.sum() / off_trail.sum() == pytest.approx(RUBBLE_SHARE, abs=0.01)
    assert not (rubble & ~off_trail).any(), "trails stay trails"
    assert (novel.classes[~rubble] == tiny_world.classes[~rubble]).all()
    assert (novel.veg_height[rubble] == 0).all() and (novel.veg_density[rubble] == 0).all()
    raised = novel.heights - tiny_world.heights  # [n + 1, n + 1] vertices
    # |N(0, 1)| has mean sqrt(2 / pi) = 0.80: stones of 0.8 x 0.8 = 0.64 m on average
    assert raised.min() >= 0
    assert raised[raised > 0].mean() == pytest.approx(RUBBLE_RELIEF_M * 0.80, rel=0.15)
    np.testing.assert_array_equal(novel.ground, tiny_world.heights)
    cell_raised = raised[:-1, :-1] > 0  # a raised vertex's cell (its lower-left corner) is rubble
    assert not (cell_raised & ~rubble).any()
    assert (tiny_world.classes != cfg.RUBBLE).all(), "the world itself is unchanged"
    again = add_rubble(tiny_world)
    np.testing.assert_array_equal(again.heights, novel.heights)


def test_rubble_costs_its_own_price_and_the_terrain_layer_names_it(tiny_world: World) -> None:
    novel = make_variant(tiny_world, "novel")
    assert make_variant(tiny_world, "standard") is tiny_world
    assert isinstance(novel, RubbleWorld)
    cost, lethal = novel.truth(novel.grid)
    rubble = novel.classes == cfg.RUBBLE
    assert cost[rubble & ~lethal].min() >= RUBBLE_COST
    # the stones are priced by RUBBLE_COST, not by their bumps' slope: the ground's slope counts
    ground_slope = terrain_slope(tiny_world, novel.grid.cell_centers())  # [rad]
    np.testing.assert_array_equal(lethal, tiny_world.truth(novel.grid)[1])
    free = rubble & ~lethal
    expected = RUBBLE_COST + SLOPE_COST * (ground_slope / cfg.SLOPE_LIMIT_RAD) ** 2
    near_rock = cost[free] - expected[free]  # ROCK_NEAR_COST within reach of a rock, else 0
    assert np.isin(np.round(near_rock, 4), [0.0, 1.0]).all() and (near_rock < 1e-4).mean() > 0.9
    grid = GridSpec(origin=(40.0, 40.0), resolution=0.5, shape=(40, 40))  # half outside the site
    ids = terrain_ids(novel, grid)
    assert ids.dtype == np.uint8 and ids.shape == (40, 40)
    assert ids[-1, -1] == OUTSIDE_ID and ids[0, 0] != OUTSIDE_ID
    assert cfg.terrain_class_names()[cfg.NOVEL_CLASS] == "rubble"
    with pytest.raises(ValueError, match="world must be one of standard, novel"):
        make_variant(tiny_world, "mud")


def test_the_lidar_sees_rubble_as_tall_as_vegetation_but_solid(tiny_world: World) -> None:
    """Three scans over a rubble patch of the tiny world (0.5 m map cells): rubble's ``diff``
    (band top above the terrain) exceeds dirt's and tall grass's, as a bush's does, but its
    returns do not scatter through a volume as a bush's do (``svd3``, scattering, under half a
    bush's), and its terrain is the steepest: no training class has that signature."""
    world = add_rubble(tiny_world)
    ij = np.argwhere(world.classes == cfg.RUBBLE)
    i, j = ij[len(ij) // 2]  # a cell inside the patch (-10.9, 45.4) m
    x0, _, y0, _ = world.extent
    x, y = x0 + (i + 0.5) * world.grid.resolution, y0 + (j + 0.5) * world.grid.resolution
    lidar = Lidar(LidarConfig.tiny())
    scans = [lidar.scan(world, (x + dx, y - 6.0, None, 0.0), k) for k, dx in enumerate((-6, 0, 6))]
    points = np.concatenate([scan.points for scan in scans])
    features = build_features(points, scans[-1].pose, replace(MapConfig.paper(), size_m=(30, 30)))
    ids = terrain_ids(world, features.grid)
    known = features.data[FEATURE_INDEX["unknown"]] < 0.5

    def mean(layer: str, class_id: int) -> float:
        cells = known & (ids == class_id)
        assert cells.sum() > 100, (layer, class_id)
        return float(features.data[FEATURE_INDEX[layer]][cells].mean())

    for other in (cfg.DIRT, cfg.LOW_GRASS, cfg.TALL_GRASS):
        assert mean("diff", cfg.RUBBLE) > 1.5 * mean("diff", other)
    assert mean("svd3", cfg.RUBBLE) < 0.5 * mean("svd3", cfg.BUSH)
    for other in (cfg.DIRT, cfg.LOW_GRASS, cfg.TALL_GRASS, cfg.BUSH):
        assert mean("slope", cfg.RUBBLE) > mean("slope", other)
