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
from functools import lru_cache

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from riskmap.grid import GridSpec
from riskmap.mppi.routes import MIN_EDGE_COST, grid_edges, path_to_source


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
    graph = sink_graph(per_m, grid.resolution, exits, exit_cost + MIN_EDGE_COST)
    _, predecessors = csgraph.dijkstra(
        graph, directed=False, indices=sink, return_predecessors=True
    )
    path = path_to_source(predecessors, int(ids[start[0], start[1]]), stop=sink)
    cells = np.column_stack(np.unravel_index(path, (nx, ny)))  # [M, 2]
    return grid.cell_to_world(cells)


def sink_graph(
    per_metre: np.ndarray, resolution: float, exits: np.ndarray, exit_cost: np.ndarray
) -> sparse.csr_matrix:
    """The graph ``cost_to_go_path`` searches, as a CSR matrix [nx ny + 1, nx ny + 1]: the
    8-connected grid over per_metre [nx, ny] (``grid_edges``) plus an edge from each cell in
    exits (int [n], ascending, distinct) to the sink node nx ny at exit_cost [n] (> 0).

    The same matrix, bit for bit, as ``scipy.sparse.coo_matrix`` of those edges turned
    ``tocsr()`` (tested): canonical, each row's columns ascending. The grid's part of it
    (columns, row pointers and where each edge's cost goes) depends only on the shape and is
    built once (``_grid_csr``); an exit's edge ends its row (the sink is the last column).
    """
    nx, ny = per_metre.shape
    sink = nx * ny
    indptr, indices, order = _grid_csr(nx, ny)
    data = grid_edges(per_metre, resolution)[2][order]  # [E] in CSR order
    exits = np.asarray(exits, dtype=np.int64)
    at = indptr[exits + 1]  # each exit goes after the last entry of its row
    shift = np.searchsorted(exits, np.arange(sink + 1), side="left")  # exits in earlier rows
    full_indptr = np.concatenate([indptr + shift, [len(indices) + len(exits)]])
    return sparse.csr_matrix(
        (
            np.insert(data, at, np.asarray(exit_cost, dtype=np.float64)),
            np.insert(indices, at, sink).astype(indices.dtype),
            full_indptr.astype(indptr.dtype),
        ),
        shape=(sink + 1, sink + 1),
    )


@lru_cache(maxsize=4)
def _grid_csr(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indptr [nx ny + 1], indices [E], order [E]) of the canonical CSR of ``grid_edges`` on an
    [nx, ny] grid: the matrix's data is ``grid_edges(...)[2][order]``."""
    rows, cols, _ = grid_edges(np.zeros((nx, ny)), 1.0)
    ranks = np.arange(1, len(rows) + 1, dtype=np.float64)  # edge id + 1 (no explicit zero)
    graph = sparse.coo_matrix((ranks, (rows, cols)), shape=(nx * ny, nx * ny)).tocsr()
    return graph.indptr, graph.indices, graph.data.astype(np.int64) - 1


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
