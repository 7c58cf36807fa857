"""hazard_patches: the size and kind of the lethal patch nearest a point (hand-made maps)."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.eval.course import ROCK, SLOPE, HazardMap
from riskmap.eval.obstacles import hazard_patches
from riskmap.grid import GridSpec

GRID = GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(40, 40))


def _map() -> HazardMap:
    kind = np.zeros(GRID.shape, dtype=np.int8)
    kind[4, 4] = SLOPE  # one 0.25 m sliver: centre (1.125, 1.125), 0.0625 m^2
    kind[20:24, 20:24] = ROCK  # a 4 x 4 block: 1 m^2, centres 5.125 ... 5.875
    kind[24, 24] = SLOPE  # touches the block diagonally: the same 8-connected patch
    return HazardMap.from_kinds(GRID, kind, 0.5)


def test_a_sliver_and_a_block_are_told_apart() -> None:
    sliver, block = hazard_patches(_map(), np.array([[1.125, 2.125], [5.125, 4.125]]))
    assert sliver is not None and block is not None
    assert (sliver.kind, sliver.cells, sliver.area_m2) == ("slope", 1, 0.0625)
    assert sliver.distance_m == pytest.approx(1.0)
    assert (block.kind, block.cells, block.area_m2) == ("rock", 17, 17 * 0.0625)
    assert block.distance_m == pytest.approx(1.0)


def test_the_nearer_cell_names_a_mixed_patch() -> None:
    (patch,) = hazard_patches(_map(), np.array([[6.5, 6.5]]))  # nearest: the slope at 6.125
    assert patch is not None and (patch.kind, patch.cells) == ("slope", 17)


def test_no_lethal_cell_gives_none_and_bad_points_are_refused() -> None:
    empty = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    assert hazard_patches(empty, np.zeros((2, 2))) == [None, None]
    with pytest.raises(ValueError, match=r"points must have shape \[P, 2\]"):
        hazard_patches(empty, np.zeros(3))
