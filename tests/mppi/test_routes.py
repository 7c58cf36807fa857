"""The shared route search: grid edges and Dijkstra cost-to-go against hand-worked values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from riskmap.mppi.routes import grid_edges, grid_route, path_to_source

from .scipy_routes import dijkstra_from, grid_cost_to_go

PRICES = np.array([[1.0, 3.0], [5.0, 7.0]])
"""A 2 x 2 price field [cost/m]; nodes 0 = (0, 0), 1 = (0, 1), 2 = (1, 0), 3 = (1, 1)."""


def test_edges_cost_their_length_times_the_mean_price() -> None:
    rows, cols, costs = grid_edges(PRICES, 2.0)  # 2 m/cell
    got = {(int(r), int(c)): float(w) for r, c, w in zip(rows, cols, costs, strict=True)}
    diagonal = 2.0 * math.sqrt(2.0) * 4.0  # 2 sqrt 2 m at (1 + 7) / 2 = (3 + 5) / 2 = 4 per m
    expected = {(0, 2): 6.0, (1, 3): 10.0, (0, 1): 4.0, (2, 3): 12.0, (0, 3): diagonal}
    expected[(1, 2)] = diagonal
    assert got.keys() == expected.keys()
    for edge, cost in expected.items():
        assert got[edge] == pytest.approx(cost, rel=1e-12)


def test_cost_to_go_on_the_hand_worked_grid() -> None:
    distance, predecessors = grid_cost_to_go(PRICES, 2.0, source=0)
    # node 3: the diagonal 8 sqrt 2 = 11.31 beats 4 + 10 = 14 and 6 + 12 = 18
    np.testing.assert_allclose(distance, [0.0, 4.0, 6.0, 8.0 * math.sqrt(2.0)], rtol=1e-12)
    assert path_to_source(predecessors, 3).tolist() == [3, 0]


def test_the_cached_graph_is_the_generic_one() -> None:
    rng = np.random.default_rng(3)
    prices = rng.uniform(0.0, 5.0, size=(9, 7))
    fast = grid_cost_to_go(prices, 0.5, source=20)
    slow = dijkstra_from(63, grid_edges(prices, 0.5), 20)
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12)
    assert path_to_source(fast[1], 62).tolist() == path_to_source(slow[1], 62).tolist()


def test_the_limit_stops_the_search_beyond_it() -> None:
    distance, _ = grid_cost_to_go(PRICES, 2.0, source=0, limit=5.0)
    assert distance[:2].tolist() == [0.0, 4.0] and np.isinf(distance[2:]).all()


def test_a_path_stops_before_the_stop_node() -> None:
    predecessors = np.array([-9999, 0, 1, 2])
    assert path_to_source(predecessors, 3).tolist() == [3, 2, 1, 0]
    assert path_to_source(predecessors, 3, stop=1).tolist() == [3, 2]


def test_the_compiled_route_on_the_hand_worked_grid() -> None:
    price, nodes = grid_route(PRICES, 2.0, source=0, target=3)
    assert price == pytest.approx(8.0 * math.sqrt(2.0), rel=1e-12) and nodes.tolist() == [3, 0]
    price, nodes = grid_route(PRICES, 2.0, source=0, target=0)
    assert price == 0.0 and nodes.tolist() == [0]


def _price_fields(kind: str, rng: np.random.Generator) -> np.ndarray:
    """A [40, 30] price field [cost/m]: smooth, noisy, flat (exact ties everywhere) or a
    smooth field capped on a plateau."""
    smooth = gaussian_filter(rng.normal(size=(40, 30)), 4.0)
    smooth = 10.0 * (smooth - smooth.min())
    fields = {
        "smooth": 1.0 + smooth,
        "uniform": rng.uniform(0.0, 5.0, size=(40, 30)),
        "flat": np.full((40, 30), 2.5),
        "plateau": 1.0 + np.minimum(smooth, 3.0),
    }
    return fields[kind]


@pytest.mark.parametrize("kind", ["smooth", "uniform", "flat", "plateau"])
def test_the_compiled_route_is_scipys(kind: str) -> None:
    """``grid_route`` (stops at its target) against scipy's full search (``grid_cost_to_go``):
    the same price bitwise and the same nodes, on 12 seeded source/target pairs per field."""
    rng = np.random.default_rng(7)
    for _ in range(12):
        prices = _price_fields(kind, rng)
        source, target = (int(n) for n in rng.integers(0, prices.size, size=2))
        distance, predecessors = grid_cost_to_go(prices, 0.5, source)
        price, nodes = grid_route(prices, 0.5, source, target)
        assert price == distance[target]
        assert nodes.tolist() == path_to_source(predecessors, target).tolist()


def test_the_compiled_route_refuses_a_node_off_the_grid() -> None:
    with pytest.raises(ValueError, match="node ids in"):
        grid_route(PRICES, 2.0, source=0, target=4)
