"""Risk exposure and the planner's footprint on hand-made grids, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.eval.navigation import (
    Exposure,
    ExposureMap,
    footprint_costmap,
    passed_waypoint,
    planner_goal,
    waypoint_gate,
)
from riskmap.grid import GridSpec

GRID = GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(200, 40))  # 50 m x 10 m


def _strip_map() -> ExposureMap:
    """Cost 0.1 everywhere but 1.5 on x in [10, 30) m, tall grass there, hidden risk on
    x in [20, 30) m; lethal cells' distance 2 m everywhere, 0.5 m at x in [40, 41)."""
    cost = np.full(GRID.shape, 0.1, dtype=np.float32)
    cost[40:120] = 1.5  # cells 40..119 cover x in [10, 30)
    tall = np.zeros(GRID.shape, dtype=bool)
    tall[40:120] = True
    hidden = np.zeros(GRID.shape, dtype=bool)
    hidden[80:120] = True
    distance = np.full(GRID.shape, 2.0, dtype=np.float32)
    distance[160:164] = 0.5
    return ExposureMap(GRID, cost, tall, hidden, distance)


def test_exposure_of_a_straight_drive_over_a_cost_strip_is_cost_times_length() -> None:
    # Straight along y = 5 m from x = 0.05 to 45.05 m in 0.1 m steps (cell edges never hit).
    xy = np.column_stack([0.05 + 0.1 * np.arange(451), np.full(451, 5.0)])
    exposure = Exposure()
    _strip_map().segment(exposure, xy)
    assert exposure.distance_m == pytest.approx(45.0)
    # 20 m at 1.5 and 25 m at 0.1: 30 + 2.5 = 32.5 cost m; per km 1000 * 32.5 / 45.
    assert exposure.true_cost_integral == pytest.approx(20 * 1.5 + 25 * 0.1)
    assert exposure.true_cost_per_km == pytest.approx(1000 * 32.5 / 45)
    assert exposure.tall_grass_m == pytest.approx(20.0)
    assert exposure.hidden_risk_m == pytest.approx(10.0)
    assert exposure.min_lethal_m == pytest.approx(0.5)


def test_exposure_adds_up_over_pieces() -> None:
    xy = np.column_stack([0.05 + 0.1 * np.arange(451), np.full(451, 5.0)])
    whole, pieces = Exposure(), Exposure()
    layers = _strip_map()
    layers.segment(whole, xy)
    for k in range(450):
        layers.segment(pieces, xy[k : k + 2])
    assert pieces.true_cost_integral == pytest.approx(whole.true_cost_integral)
    assert pieces.tall_grass_m == pytest.approx(whole.tall_grass_m)
    with pytest.raises(ValueError, match="xy"):
        layers.segment(whole, xy[:1])


def test_the_planner_feels_the_worst_cell_under_its_footprint() -> None:
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(7, 7))
    costmap = np.zeros((1, 7, 7), dtype=np.float32)
    costmap[0, 3, 3] = 10.0
    got = footprint_costmap(costmap, grid, 0.6)  # within 0.6 m: the 4 neighbours, not diagonals
    expected = np.zeros((7, 7), dtype=np.float32)
    expected[3, 3] = expected[2, 3] = expected[4, 3] = expected[3, 2] = expected[3, 4] = 10.0
    assert np.array_equal(got[0], expected)
    assert np.array_equal(footprint_costmap(costmap, grid, 0.2), costmap)  # under one cell
    wide = footprint_costmap(costmap, grid, 0.75)  # the diagonals (0.71 m) too
    assert wide[0, 2, 2] == 10.0 and wide[0, 1, 3] == 0.0


def test_a_near_waypoint_is_passed_through_not_circled_to() -> None:
    far = planner_goal(np.array([20.0, 0.0]), np.zeros(2), 13.5)
    assert far.tolist() == [20.0, 0.0]
    near = planner_goal(np.array([6.0, 8.0]), np.zeros(2), 13.5)  # 10 m away, along (0.6, 0.8)
    assert near == pytest.approx([0.6 * 13.5, 0.8 * 13.5])


def test_the_waypoint_gate_is_the_band_past_the_drivers_line_outside_the_hole() -> None:
    # 1 m cells, centres at 0.5 .. 9.5; waypoint (5, 5) approached from (0, 5) (along +x).
    # Band: 0 < x - 5 <= 1.5 (centres x 5.5, 6.5), 1 < distance <= 3 from the waypoint.
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(10, 10))
    got = waypoint_gate(grid, np.array([5.0, 5.0]), np.array([0.0, 5.0]), 1.0, 1.5, 3.0)
    expected = np.zeros((10, 10), dtype=bool)
    expected[5, [2, 3, 6, 7]] = True  # x 5.5: y 2.5, 3.5 (2.55, 1.58 m), 6.5, 7.5; not y 5.5 (0.71)
    expected[6, 2:8] = True  # x 6.5: y 2.5 .. 7.5 (2.92, 2.12, 1.58, 1.58, 2.12, 2.92 m)
    assert np.array_equal(got, expected)
    # Every gated cell is one where the safety driver counts the waypoint as driven past.
    for i, j in zip(*np.nonzero(got), strict=True):
        xy = grid.cell_to_world(np.array([i, j]))
        assert passed_waypoint(np.array([5.0, 5.0]), np.array([0.0, 5.0]), xy, 3.0)
    # No approach (the leg starts at the waypoint): no gate.
    assert not waypoint_gate(grid, np.array([5.0, 5.0]), np.array([5.0, 5.0]), 1.0, 1.5, 3.0).any()
