"""Cheapest routes over a costmap: the 8-connected grid graph and Dijkstra (scipy ``csgraph``).

One owner for the route search every planner-side user shares: the MPPI route guide
(``riskmap.mppi.guide``) and the closed loop's carrot goal (``riskmap.eval.cost_to_go``). A
route's price is a per-metre price field P [nx, ny] >= 0: the edge between two neighbouring
cells of prices p and q, l metres apart (the resolution, or sqrt(2) times it diagonally), costs
l (p + q) / 2 (the trapezoid rule along the edge). Cells are nodes ix * ny + iy.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

GRID_OFFSETS: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (1, 1), (1, -1))
"""The 8-neighbourhood, each undirected edge once (the graph is searched undirected)."""
MIN_EDGE_COST = 1e-9
"""Floor of an edge's cost: scipy's sparse graphs drop explicit zeros (a free edge would vanish)."""


def grid_edges(
    per_metre: np.ndarray, resolution: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges (rows [E], cols [E], costs [E]) of the 8-connected graph over per_metre [nx, ny]
    (price of a metre in each cell, >= 0) on cells ``resolution`` [m/cell] apart, each
    undirected edge once, cost l (p + q) / 2 (floored at ``MIN_EDGE_COST``)."""
    nx, ny = per_metre.shape
    price = np.asarray(per_metre, np.float64)
    ids = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, costs = [], [], []
    for di, dj in GRID_OFFSETS:
        a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
        b = (slice(di, nx), slice(max(0, dj), ny - max(0, -dj)))
        rows.append(ids[a].ravel())
        cols.append(ids[b].ravel())
        length = resolution * math.hypot(di, dj)
        costs.append((length * 0.5 * (price[a] + price[b])).ravel())
    cost = np.maximum(np.concatenate(costs), MIN_EDGE_COST)
    return np.concatenate(rows), np.concatenate(cols), cost


def dijkstra_from(
    num_nodes: int,
    edges: tuple[np.ndarray, np.ndarray, np.ndarray],
    source: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Cost-to-go [num_nodes] from every node to ``source`` and each node's predecessor
    [num_nodes] on its cheapest path there (-9999: none), over undirected ``edges``."""
    rows, cols, costs = edges
    graph = sparse.coo_matrix((costs, (rows, cols)), shape=(num_nodes, num_nodes)).tocsr()
    distance, predecessors = csgraph.dijkstra(
        graph, directed=False, indices=int(source), return_predecessors=True
    )
    return distance, predecessors


def path_to_source(predecessors: np.ndarray, node: int, stop: int | None = None) -> np.ndarray:
    """Node ids [M] from ``node`` along ``predecessors`` (of ``dijkstra_from``) until the source
    or, when given, until the node whose predecessor is ``stop`` (that node included)."""
    path = [int(node)]
    while predecessors[path[-1]] >= 0 and predecessors[path[-1]] != stop:
        path.append(int(predecessors[path[-1]]))
    return np.asarray(path)


@lru_cache(maxsize=8)
def _grid_structure(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(order [2E], indices [2E], indptr [nx ny + 1]) of the CSR graph holding each edge of
    ``grid_edges`` on an [nx, ny] grid in both directions: the same for every price field, so
    only the costs change between solves (costs_both[order] is the CSR data, costs_both the
    edge costs twice over)."""
    rows, cols, _ = grid_edges(np.zeros((nx, ny)), 1.0)
    ranks = np.arange(1, 2 * len(rows) + 1, dtype=np.float64)  # edge id + 1 (no explicit zero)
    both = (np.concatenate([rows, cols]), np.concatenate([cols, rows]))
    graph = sparse.coo_matrix((ranks, both), shape=(nx * ny, nx * ny)).tocsr()
    return graph.data.astype(np.int64) - 1, graph.indices, graph.indptr


def grid_cost_to_go(
    per_metre: np.ndarray, resolution: float, source: int, limit: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """``dijkstra_from`` on the grid graph of per_metre [nx, ny] alone (``grid_edges``), its
    structure built once per grid shape: cost-to-go [nx ny] to ``source`` (exact up to
    ``limit``, inf beyond it, where the search stops) and predecessors [nx ny]."""
    nx, ny = per_metre.shape
    order, indices, indptr = _grid_structure(nx, ny)
    costs = grid_edges(per_metre, resolution)[2]
    data = np.concatenate([costs, costs])[order]
    graph = sparse.csr_matrix((data, indices, indptr), shape=(nx * ny, nx * ny))
    distance, predecessors = csgraph.dijkstra(
        graph, directed=True, indices=int(source), return_predecessors=True, limit=limit
    )
    return distance, predecessors
