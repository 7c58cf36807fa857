"""The planner's goal on the cost-to-go path, on hand-made maps against hand-worked paths."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.eval.cost_to_go import carrot, cost_to_go_path
from riskmap.grid import GridSpec

GRID = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(10, 10))  # centres 0.5 .. 9.5 m


def test_on_a_flat_map_the_path_is_the_straight_row() -> None:
    path = cost_to_go_path(
        np.zeros((10, 10)), GRID, np.array([2.5, 2.5]), np.array([8.5, 2.5]), 10.0, 0.375
    )
    assert path.tolist() == [[x + 0.5, 2.5] for x in range(2, 9)]


def test_a_wall_is_driven_around_through_its_gap() -> None:
    # A wall (1000 per step) on the column x in [5, 6) for y < 8; the gap is y in [8, 10).
    costmap = np.zeros((10, 10))
    costmap[5, :8] = 1000.0
    path = cost_to_go_path(costmap, GRID, np.array([2.5, 2.5]), np.array([8.5, 2.5]), 10.0, 0.375)
    assert path[0].tolist() == [2.5, 2.5] and path[-1].tolist() == [8.5, 2.5]
    crossing = path[np.floor(path[:, 0]) == 5.0]
    assert crossing.tolist() == [[5.5, 8.5]]  # through the gap's first cell, nowhere else
    # The straight line's carrot would sit behind the wall; this one is on the way round.
    goal = carrot(path, np.array([2.5, 2.5]), np.array([8.5, 2.5]), 5.0)
    # 3 diagonal and 3 straight steps to (4.5, 7.5) in some order (equal costs): the first
    # point at arc >= 5 m lies before the wall and above y 5, not behind it at (7.5, 2.5).
    assert goal[0] == 4.5 and goal[1] >= 5.5


def test_a_waypoint_beyond_the_map_is_left_for_by_the_nearest_edge_cell() -> None:
    path = cost_to_go_path(
        np.zeros((10, 10)), GRID, np.array([2.5, 2.5]), np.array([30.0, 2.5]), 10.0, 0.375
    )
    assert path[-1].tolist() == [9.5, 2.5] and len(path) == 8


def test_cheap_ground_is_worth_a_detour_only_when_it_pays() -> None:
    # Cells of cost c on the straight row y = 2.5 between x 3 and 8 (x centres 3.5 .. 7.5): the
    # straight path pays 5 m x c / 0.375 more; going round by the next row costs 2 diagonal
    # steps (2 x 1.41 m) instead of 2 straight ones: 0.83 m x 10 = 8.3 more.
    for c, detour in ((0.3, False), (1.0, True)):  # 4.0 < 8.3 < 13.3
        costmap = np.zeros((10, 10))
        costmap[3:8, 2] = c
        path = cost_to_go_path(
            costmap, GRID, np.array([2.5, 2.5]), np.array([8.5, 2.5]), 10.0, 0.375
        )
        assert bool(np.any(path[:, 1] != 2.5)) == detour


def test_the_carrot_is_lookahead_along_the_path_or_the_waypoint() -> None:
    path = np.column_stack([np.arange(10.0), np.zeros(10)])  # (0, 0) .. (9, 0), 1 m apart
    waypoint = np.array([9.0, 0.0])
    assert carrot(path, np.array([2.2, 0.1]), waypoint, 3.0).tolist() == [5.0, 0.0]
    assert carrot(path, np.array([2.2, 0.1]), waypoint, 20.0).tolist() == [9.0, 0.0]
    assert carrot(path, np.array([-3.0, 0.0]), waypoint, 2.5).tolist() == [3.0, 0.0]  # arc 3 >= 2.5
    with pytest.raises(ValueError, match="step_m"):
        cost_to_go_path(np.zeros((10, 10)), GRID, np.zeros(2), waypoint, 10.0, 0.0)


def _reference_path(costmap, grid, xy, waypoint, goal_weight, step_m):
    """The path as the COO edge list + ``dijkstra_from`` found it before ``sink_graph``."""
    from riskmap.mppi.routes import MIN_EDGE_COST, grid_edges, path_to_source
    from tests.mppi.scipy_routes import dijkstra_from

    nx, ny = grid.shape
    per_m = goal_weight + np.asarray(costmap, np.float64) / step_m
    rows, cols, weights = grid_edges(per_m, grid.resolution)
    ids = np.arange(nx * ny).reshape(nx, ny)
    sink = nx * ny
    target = grid.world_to_cell(np.asarray(waypoint, np.float64))
    if bool(grid.cell_in_bounds(target)):
        exits, exit_cost = np.array([ids[target[0], target[1]]]), np.zeros(1)
    else:
        edge = np.zeros((nx, ny), dtype=bool)
        edge[[0, -1], :] = edge[:, [0, -1]] = True
        exits = ids[edge]
        exit_cost = goal_weight * np.linalg.norm(grid.cell_centers()[edge] - waypoint, axis=1)
    edges = (
        np.concatenate([rows, exits]),
        np.concatenate([cols, np.full(len(exits), sink)]),
        np.concatenate([weights, exit_cost + MIN_EDGE_COST]),
    )
    _, predecessors = dijkstra_from(sink + 1, edges, sink)
    start = grid.world_to_cell(np.asarray(xy, np.float64))
    path = path_to_source(predecessors, int(ids[start[0], start[1]]), stop=sink)
    cells = np.column_stack(np.unravel_index(path, (nx, ny)))
    return grid.cell_to_world(cells), edges, len(rows)


@pytest.mark.parametrize("shape", [(10, 10), (7, 12), (2, 5)])
@pytest.mark.parametrize("inside", [True, False])
def test_the_sink_graph_is_the_coo_matrix_and_the_path_the_same(shape, inside) -> None:
    # The CSR sink_graph builds must be coo_matrix(...).tocsr() array for array (so Dijkstra,
    # ties included, finds the same path), on random costs with ties (a quarter of the cells
    # share one value) and on a flat map (every straight-or-diagonal order ties).
    from scipy import sparse

    from riskmap.eval.cost_to_go import sink_graph

    grid = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=shape)
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    nx, ny = shape
    waypoint = np.array([0.5 * nx - 0.3, 0.5 * ny - 0.2]) if inside else np.array([40.0, -3.0])
    for costmap in (rng.uniform(0, 5, shape) * (rng.uniform(size=shape) > 0.25), np.zeros(shape)):
        xy = np.array([0.3, 0.3])
        expected, edges, n_grid = _reference_path(costmap, grid, xy, waypoint, 10.0, 0.4)
        got = cost_to_go_path(costmap, grid, xy, waypoint, 10.0, 0.4)
        assert np.array_equal(got, expected)
        rows, cols, costs = edges
        n = nx * ny + 1
        reference = sparse.coo_matrix((costs, (rows, cols)), shape=(n, n)).tocsr()
        built = sink_graph(10.0 + costmap / 0.4, grid.resolution, rows[n_grid:], costs[n_grid:])
        for name in ("indptr", "indices", "data"):
            a, b = getattr(built, name), getattr(reference, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
