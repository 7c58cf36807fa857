"""Scipy's Dijkstra over the grid graph: the reference ``grid_route`` and the cost-to-go path
are checked against (the library searched this way before its compiled search)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from riskmap.mppi.routes import grid_edges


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
