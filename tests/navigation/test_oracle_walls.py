"""The oracle's walls sliced from one world-wide lattice equal the per-map computation."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.eval.oracle_walls import OracleWalls, oracle_walls
from riskmap.grid import GridSpec
from riskmap.mapping.features import map_grid


def test_every_map_of_a_drive_is_its_own_computation_bit_for_bit(tiny_course) -> None:
    # Maps centred all over the tiny world, past its edges too, as map_grid lays them: the
    # slice must be the map's own truth and lethal cells, bit for bit.
    world, config, hazards = tiny_course.world, tiny_course.config, tiny_course.hazards
    walls = OracleWalls(world, hazards, 1000.0, reach_m=0.5 * max(config.map.size_m) + 0.5)
    x0, x1, y0, y1 = world.extent
    rng = np.random.default_rng(2)
    poses = [(x0, y0), (x1, y1), (x0 + 0.26, y1 - 0.24), *rng.uniform(x0, x1, (12, 2))]
    for x, y in poses:
        grid = map_grid(config.map, (float(x), float(y), 0.0, 0.0))
        expected = oracle_walls(world, hazards, grid, 1000.0)
        got = walls.on(grid)
        assert got.dtype == np.float32 and np.array_equal(got, expected)
        assert walls._offset(grid) is not None  # sliced, not recomputed
    assert (got == 1000.0).any() and (got < 1000.0).any()


def test_a_map_off_the_lattice_or_past_it_is_computed_directly(tiny_course) -> None:
    world, hazards = tiny_course.world, tiny_course.hazards
    walls = OracleWalls(world, hazards, 1000.0, reach_m=5.0)
    walls.on(GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(20, 20)))
    for grid in (
        GridSpec(origin=(0.1, 0.0), resolution=0.5, shape=(20, 20)),  # off the lattice
        GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(20, 20)),  # another resolution
        GridSpec(origin=(world.extent[1], 0.0), resolution=0.5, shape=(20, 20)),  # past it
    ):
        assert walls._offset(grid) is None
        assert np.array_equal(walls.on(grid), oracle_walls(world, hazards, grid, 1000.0))
    with pytest.raises(ValueError, match="reach_m must be a finite number >= 0"):
        OracleWalls(world, hazards, 1000.0, reach_m=-1.0)
