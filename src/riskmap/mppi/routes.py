"""Cheapest routes over a costmap: the 8-connected grid graph (``grid_edges``, searched by scipy's
``csgraph`` in ``riskmap.eval.cost_to_go``) and ``grid_route``, a compiled Dijkstra that stops at
its target.

One owner for the route search every planner-side user shares: the MPPI route guide
(``riskmap.mppi.guide``) and the closed loop's carrot goal (``riskmap.eval.cost_to_go``). A
route's price is a per-metre price field P [nx, ny] >= 0: the edge between two neighbouring
cells of prices p and q, l metres apart (the resolution, or sqrt(2) times it diagonally), costs
l (p + q) / 2 (the trapezoid rule along the edge). Cells are nodes ix * ny + iy.
"""

from __future__ import annotations

import math

import numba
import numpy as np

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


def path_to_source(predecessors: np.ndarray, node: int, stop: int | None = None) -> np.ndarray:
    """Node ids [M] from ``node`` along ``predecessors`` (of a Dijkstra search) until the source
    or, when given, until the node whose predecessor is ``stop`` (that node included)."""
    path = [int(node)]
    while predecessors[path[-1]] >= 0 and predecessors[path[-1]] != stop:
        path.append(int(predecessors[path[-1]]))
    return np.asarray(path)


NO_ROUTE = -1
"""``grid_route``'s predecessor of a node not reached (and of the source)."""


def grid_route(
    per_metre: np.ndarray, resolution: float, source: int, target: int
) -> tuple[float, np.ndarray]:
    """The cheapest route over the grid graph of per_metre [nx, ny] (``grid_edges``: the same
    edges and costs, summed in the same order, so the price is scipy's over them bitwise; tested):
    its price (target's cost-to-go to ``source``) and its nodes [M] from ``target`` to
    ``source``. A binary-heap Dijkstra over the implicit 8-neighbourhood that stops once
    ``target`` is settled (the nodes on its route are settled before it, their predecessors
    final); where two routes cost exactly the same (a flat price field), it keeps the one
    whose predecessor was settled first, the lower node id among equal cost-to-go."""
    price = np.ascontiguousarray(per_metre, dtype=np.float64)
    nx, ny = price.shape
    if not (0 <= source < nx * ny and 0 <= target < nx * ny):
        raise ValueError(
            f"source and target must be node ids in [0, {nx * ny}), got {source}, {target}"
        )
    lengths = np.array([resolution, resolution * math.sqrt(2.0)])  # [m] straight, diagonal
    distance, predecessors = _search(price, lengths, MIN_EDGE_COST, int(source), int(target))
    nodes = path_to_source(predecessors, int(target))
    return float(distance), nodes


@numba.njit(inline="always")
def _before(d1, v1, d2, v2):  # pragma: no cover - compiled
    """Whether heap key (d1, v1) comes before (d2, v2): lower cost-to-go, then lower node id."""
    return d1 < d2 or (d1 == d2 and v1 < v2)


@numba.njit(cache=True)
def _search(price, lengths, floor, source, target):  # pragma: no cover - compiled
    """(cost-to-go of target, predecessors [nx ny]) by Dijkstra from source on the 8-connected
    grid of price [nx, ny], edge cost max(length (p + q) / 2, floor); a binary min-heap of
    (cost-to-go, node) keys, lazily deleted, ordered by cost-to-go then node id."""
    nx, ny = price.shape
    n = nx * ny
    dist = np.full(n, np.inf)
    pred = np.full(n, NO_ROUTE, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    cap = 8 * n + 1
    heap_d = np.empty(cap)
    heap_v = np.empty(cap, dtype=np.int64)
    size = 0
    dist[source] = 0.0
    heap_d[0], heap_v[0] = 0.0, source
    size = 1
    di = (1, -1, 0, 0, 1, 1, -1, -1)
    dj = (0, 0, 1, -1, 1, -1, 1, -1)
    while size > 0:
        d, u = heap_d[0], heap_v[0]
        size -= 1  # pop: the last key sifts down from the root
        last_d, last_v = heap_d[size], heap_v[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and _before(heap_d[c + 1], heap_v[c + 1], heap_d[c], heap_v[c]):
                c += 1
            if _before(heap_d[c], heap_v[c], last_d, last_v):
                heap_d[i], heap_v[i] = heap_d[c], heap_v[c]
                i = c
            else:
                break
        heap_d[i], heap_v[i] = last_d, last_v
        if done[u]:
            continue
        done[u] = True
        if u == target:
            return d, pred
        ui, uj = u // ny, u % ny
        for k in range(8):
            vi, vj = ui + di[k], uj + dj[k]
            if vi < 0 or vi >= nx or vj < 0 or vj >= ny:
                continue
            v = vi * ny + vj
            if done[v]:
                continue
            length = lengths[0] if k < 4 else lengths[1]
            w = max(length * 0.5 * (price[ui, uj] + price[vi, vj]), floor)
            nd = d + w
            if nd < dist[v]:
                dist[v] = nd
                pred[v] = u
                j = size  # push: sift up
                size += 1
                while j > 0:
                    parent = (j - 1) // 2
                    if _before(nd, v, heap_d[parent], heap_v[parent]):
                        heap_d[j], heap_v[j] = heap_d[parent], heap_v[parent]
                        j = parent
                    else:
                        break
                heap_d[j], heap_v[j] = nd, v
    return np.inf, pred
