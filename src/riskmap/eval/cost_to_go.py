"""The planner's goal on the local map: a point along the cheapest path to the waypoint.

MPPI (paper eq. 4) scores a plan by its cost and the straight-line distance from its end to the
goal. With the waypoint itself as the goal, a wall of lethal cells (a slope's edge, a fence of
trunks) between the vehicle and the waypoint is a local minimum: every plan around it ends
farther from the waypoint than one that waits in front of it, and the vehicle circles there until
the safety driver calls it stuck (the three stuck take-overs measured on the demo's courses 3 and
7, each with the straight line to the waypoint through 1000-cost walls).

``cost_to_go_path`` runs Dijkstra on the planner's own costmap (the method's, with its footprint:
every method plans on its own map) in the objective's own units: a metre costs ``goal_weight``
(what MPPI pays per metre of distance to the goal) plus the cells' cost per plan step times the
steps per metre at ``step_m`` [m/step]. A waypoint beyond the map is reached through the map's
edge cells, each priced at ``goal_weight`` times its straight distance to the waypoint. The path
runs from the vehicle's cell to the waypoint (or to the edge cell it leaves the map by).
``carrot`` is the point ``lookahead_m`` along it, or the waypoint when the path is shorter.
"""

from __future__ import annotations

import math

import numpy as np

from riskmap.grid import GridSpec
from riskmap.mppi.routes import MIN_EDGE_COST, dijkstra_from, grid_edges, path_to_source


def cost_to_go_path(
    costmap: np.ndarray,
    grid: GridSpec,
    xy: np.ndarray,
    waypoint: np.ndarray,
    goal_weight: float,
    step_m: float,
) -> np.ndarray:
    """The cheapest path [M, 2] [m] (cell centres, M >= 1) from the cell of xy [2] [m] to the
    waypoint [2] [m] on costmap [nx, ny] (cost per plan step, >= 0) on ``grid``: an edge of
    length l [m] between cells of cost a and b costs l (goal_weight + (a + b) / (2 step_m)).
    A waypoint outside the grid is reached through an edge cell (at goal_weight [cost/m] times
    its distance to the waypoint); the path ends at that cell. xy outside the grid: [xy]."""
    nx, ny = grid.shape
    if costmap.shape != (nx, ny):
        raise ValueError(f"costmap must be [nx, ny] = [{nx}, {ny}], got {list(costmap.shape)}")
    if not (math.isfinite(step_m) and step_m > 0):
        raise ValueError(f"step_m must be a finite number > 0 [m/step], got {step_m}")
    start = grid.world_to_cell(np.asarray(xy, np.float64))
    if not bool(grid.cell_in_bounds(start)):
        return np.asarray(xy, np.float64)[None]
    per_m = goal_weight + np.asarray(costmap, np.float64) / step_m  # [nx, ny] cost per metre
    rows, cols, weights = grid_edges(per_m, grid.resolution)
    ids = np.arange(nx * ny).reshape(nx, ny)
    sink = nx * ny  # a virtual node: the waypoint, or the world beyond the map's edge
    target = grid.world_to_cell(np.asarray(waypoint, np.float64))
    if bool(grid.cell_in_bounds(target)):
        exits, exit_cost = np.array([ids[target[0], target[1]]]), np.zeros(1)
    else:
        edge = np.zeros((nx, ny), dtype=bool)
        edge[[0, -1], :] = edge[:, [0, -1]] = True
        exits = ids[edge]
        centres = grid.cell_centers()[edge]  # [n_edge, 2]
        exit_cost = goal_weight * np.linalg.norm(centres - np.asarray(waypoint), axis=1)
    edges = (
        np.concatenate([rows, exits]),
        np.concatenate([cols, np.full(len(exits), sink)]),
        np.concatenate([weights, exit_cost + MIN_EDGE_COST]),  # csgraph drops explicit zeros
    )
    _, predecessors = dijkstra_from(sink + 1, edges, sink)
    path = path_to_source(predecessors, int(ids[start[0], start[1]]), stop=sink)
    cells = np.column_stack(np.unravel_index(path, (nx, ny)))  # [M, 2]
    return grid.cell_to_world(cells)


def carrot(
    path: np.ndarray, xy: np.ndarray, waypoint: np.ndarray, lookahead_m: float
) -> np.ndarray:
    """The point [2] [m] ``lookahead_m`` along path [M, 2] [m] on from its point nearest xy [2],
    or the waypoint [2] when the path ends sooner (it reaches the waypoint or leaves the map)."""
    path = np.asarray(path, np.float64)
    k = int(np.argmin(np.linalg.norm(path - np.asarray(xy, np.float64), axis=1)))
    rest = path[k:]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(rest, axis=0), axis=1))])
    if arc[-1] < lookahead_m:
        return np.asarray(waypoint, np.float64)
    j = int(np.searchsorted(arc, lookahead_m))
    return rest[j]
