"""Rubble, the novel terrain: where it goes, what the lidar's geometry gets, what it costs."""

import numpy as np
import pytest

from riskmap.grid import GridSpec
from riskmap.sim import World
from riskmap.sim import config as cfg
from riskmap.sim.novel import (
    OUTSIDE_ID,
    RUBBLE_COST,
    RUBBLE_SHARE,
    add_rubble,
    make_variant,
    terrain_ids,
)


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
    assert raised.min() >= 0 and 0.1 < raised[raised > 0].mean() < 0.3
    cell_raised = raised[:-1, :-1] > 0  # a raised vertex's cell (its lower-left corner) is rubble
    assert not (cell_raised & ~rubble).any()
    assert (tiny_world.classes != cfg.RUBBLE).all(), "the world itself is unchanged"
    again = add_rubble(tiny_world)
    np.testing.assert_array_equal(again.heights, novel.heights)


def test_rubble_costs_its_own_price_and_the_terrain_layer_names_it(tiny_world: World) -> None:
    novel = make_variant(tiny_world, "novel")
    assert make_variant(tiny_world, "standard") is tiny_world
    cost, lethal = novel.truth(novel.grid)
    rubble = novel.classes == cfg.RUBBLE
    assert cost[rubble & ~lethal].min() >= RUBBLE_COST
    grid = GridSpec(origin=(40.0, 40.0), resolution=0.5, shape=(40, 40))  # half outside the site
    ids = terrain_ids(novel, grid)
    assert ids.dtype == np.uint8 and ids.shape == (40, 40)
    assert ids[-1, -1] == OUTSIDE_ID and ids[0, 0] != OUTSIDE_ID
    assert cfg.terrain_class_names()[cfg.NOVEL_CLASS] == "rubble"
    with pytest.raises(ValueError, match="world must be one of standard, novel"):
        make_variant(tiny_world, "mud")
