"""The route guide: prices, the speed setpoint, routes, pure pursuit and the tracking map against
hand-worked values; the solver starts from it (both backends alike) only with ``route_guide``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from riskmap.grid import GridSpec
from riskmap.mppi import MPPI, MPPIConfig, NoiseConfig
from riskmap.mppi.cost import default_out_of_map_cost, trajectory_cost
from riskmap.mppi.guide import (
    BEND_SAVING,
    ROUTE_STEP_M,
    cheaper_start,
    cheapest_route,
    corridor_price,
    pursuit_controls,
    route_price,
    route_speed,
    route_starts,
    smoothed,
    speed_setpoint,
)
from riskmap.mppi.model import kernel_params, rollout, rollout_kernel
from riskmap.mppi.routes import path_to_source

from .conftest import random_costmap
from .scipy_routes import grid_cost_to_go

GRID = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(10, 10))  # centres 0.5 .. 9.5 m


@pytest.mark.parametrize(
    ("config", "expected"),
    [
        # per step: 0.5 + C / (v dt) = 0.5 + C / 0.5 m
        (MPPIConfig(route_length_cost=0.5), [0.5, 4.5]),
        # per metre: 0.5 + C
        (MPPIConfig(route_length_cost=0.5, cost_per_metre=True), [0.5, 2.5]),
        # + length_weight 0.3 per metre
        (MPPIConfig(route_length_cost=0.5, cost_per_metre=True, length_weight=0.3), [0.8, 2.8]),
    ],
)
def test_route_price_is_the_objective_per_metre(config: MPPIConfig, expected: list[float]) -> None:
    price = route_price(np.array([[0.0, 2.0]]), config, speed=5.0)  # 0.5 m per 0.1 s step
    np.testing.assert_allclose(price, [expected], rtol=1e-12)


@pytest.mark.parametrize(("distance", "v0"), [(30.0, 4.0), (45.0, 2.0), (20.0, 7.0)])
def test_the_setpoint_covers_the_distance_in_the_horizon(distance: float, v0: float) -> None:
    config = MPPIConfig.irl()  # T 75, dt 0.1: 7.5 s
    u = speed_setpoint(distance, v0, config)
    controls = np.tile([u, 0.0], (1, config.horizon, 1))  # [1, T, 2] straight ahead
    out = np.empty((1, config.horizon, 5))
    x0 = np.array([[0.0, 0.0, 0.0, v0, 0.0]])
    rollout_kernel(x0, controls, kernel_params(config.model, config.dt, np.float64), out)
    assert out[0, -1, 0] == pytest.approx(distance, rel=0.01)  # RK2 against the exact lag


def test_the_setpoint_stays_within_the_speed_limits() -> None:
    config = MPPIConfig.irl()
    assert speed_setpoint(1.0, 2.0, config) == config.model.v_min
    assert speed_setpoint(500.0, 2.0, config) == config.model.v_max


def test_on_a_flat_map_the_route_is_the_straight_row() -> None:
    route, price = cheapest_route(
        np.ones((10, 10)), GRID, np.array([2.3, 2.5]), np.array([8.5, 2.7])
    )
    # the exact start and goal, the cell centres between; 6 cells of 1 m at 1 per metre
    assert route.tolist() == [[2.3, 2.5]] + [[x + 0.5, 2.5] for x in range(3, 8)] + [[8.5, 2.7]]
    assert price == pytest.approx(6.0)


def test_a_wall_is_routed_around_through_its_gap() -> None:
    prices = np.ones((10, 10))
    prices[5, :8] = 1000.0  # a wall on the column x in [5, 6) for y < 8; the gap y in [8, 10)
    route, _ = cheapest_route(prices, GRID, np.array([2.5, 2.5]), np.array([8.5, 2.5]))
    crossing = route[np.floor(route[:, 0]) == 5.0]
    assert crossing.tolist() == [[5.5, 8.5]]


def test_a_goal_off_the_map_is_reached_through_its_nearest_cell() -> None:
    route, _ = cheapest_route(np.ones((10, 10)), GRID, np.array([2.5, 2.5]), np.array([14.0, 2.5]))
    assert route[-1].tolist() == [14.0, 2.5] and route[-2].tolist() == [8.5, 2.5]


def test_a_start_off_the_map_is_the_straight_line() -> None:
    route, price = cheapest_route(
        np.ones((10, 10)), GRID, np.array([-3.0, 2.5]), np.array([8.5, 2.5])
    )
    assert route.tolist() == [[-3.0, 2.5], [8.5, 2.5]] and price == math.inf


def test_smoothing_keeps_a_straight_route_and_its_ends() -> None:
    route = smoothed(np.array([[0.0, 1.0], [4.0, 1.0], [10.0, 1.0]]))
    assert len(route) == round(10.0 / ROUTE_STEP_M) + 1
    np.testing.assert_allclose(route[:, 0], np.arange(len(route)) * ROUTE_STEP_M, atol=1e-12)
    np.testing.assert_allclose(route[:, 1], 1.0, atol=1e-12)


def test_smoothing_cuts_a_corner() -> None:
    corner = smoothed(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    middle = corner[len(corner) // 2]  # the corner point (10, 0) moves inside the turn
    assert middle[0] < 10.0 - 1.0 and middle[1] > 1.0


def test_pursuit_along_a_straight_route_drives_straight() -> None:
    config = MPPIConfig.irl()
    route = smoothed(np.array([[0.0, 0.0], [30.0, 0.0]]))
    x0 = np.array([0.0, 0.0, 0.0, 4.0, 0.0])
    controls = pursuit_controls(x0, route, config)
    np.testing.assert_allclose(controls[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(controls[:, 0], speed_setpoint(30.0, 4.0, config), rtol=1e-12)


def test_pursuit_steers_toward_a_route_to_the_left() -> None:
    config = MPPIConfig.irl()
    route = smoothed(np.array([[0.0, 0.0], [0.0, 30.0]]))  # due north; x0 heads east
    controls = pursuit_controls(np.array([0.0, 0.0, 0.0, 4.0, 0.0]), route, config)
    assert controls[0, 1] == pytest.approx(config.model.steer_limit)  # full left at first


def test_the_tracking_map_prices_distance_from_the_route() -> None:
    """A straight route along y = 2.5 on a flat map: a cell centred 3 m off it costs 3 w; the
    route is the chord, so it does not bend."""
    config = MPPIConfig.irl().with_(route_weight=2.0)
    x0 = np.array([[1.5, 2.5, 0.0, 4.0, 0.0]])
    goal = np.array([[8.5, 2.5]])
    costmap = np.zeros((1, 10, 10))
    costmap[0, 0, 9] = 7.0
    controls, track, bends = route_starts(x0, goal, costmap, GRID, config)
    assert track[0, 4, 2] == 0.0  # on the route
    assert track[0, 4, 5] == pytest.approx(2.0 * 3.0)  # y 5.5: 3 m off
    assert track[0, 0, 9] == pytest.approx(7.0 + 2.0 * math.hypot(1.0, 7.0))  # cost + distance
    route, _ = cheapest_route(np.ones((10, 10)), GRID, x0[0, :2], goal[0])
    np.testing.assert_allclose(controls[0], pursuit_controls(x0[0], smoothed(route), config))
    assert not bends[0]


def test_a_route_around_a_costly_wall_bends() -> None:
    """A wall of 1000 per step across the chord: the route through the gap costs far less."""
    config = MPPIConfig.irl()
    costmap = np.zeros((1, 10, 10))
    costmap[0, 5, :8] = 1000.0
    x0 = np.array([[2.5, 2.5, 0.0, 4.0, 0.0], [2.5, 2.5, 0.0, 4.0, 0.0]])
    goal = np.array([[8.5, 2.5], [4.5, 2.5]])  # behind the wall; before it
    _, _, bends = route_starts(x0, goal, np.repeat(costmap, 2, axis=0), GRID, config)
    assert bends.tolist() == [True, False]


def test_per_cell_noise_is_no_bend() -> None:
    """A checkerboard of 0 and 5 per step (per-cell noise at its worst): the free route zigzags
    along the 0 cells, far cheaper than the straight segment (which crosses a 5 every other
    metre), but a route inside the corridor around the chord zigzags as well, at the same price:
    no bend. Against the segment (the rule before) it bent."""
    config = MPPIConfig.irl()
    i, j = np.indices((10, 10))
    costmap = (5.0 * ((i + j) % 2))[None].astype(np.float64)  # [1, 10, 10]
    x0 = np.array([[1.5, 2.5, 0.0, 4.0, 0.0]])
    goal = np.array([[8.5, 2.5]])
    _, _, bends = route_starts(x0, goal, costmap, GRID, config)
    assert not bends[0]
    speed = route_speed(7.0, config)
    per_metre = route_price(costmap[0], config, speed)
    _, free = cheapest_route(per_metre, GRID, x0[0, :2], goal[0])
    assert corridor_price(per_metre, GRID, x0[0, :2], goal[0]) == pytest.approx(free)
    cheap, dear = per_metre[2, 2], per_metre[1, 2]  # a 0 cell, a 5 cell [cost/m]
    assert cheap == pytest.approx(config.route_length_cost)
    segment = 3.5 * dear + 3.5 * cheap  # x 1.5 -> 8.5 along y 2.5: 3.5 m in each kind of cell
    assert free < (1.0 - BEND_SAVING) * segment  # so the segment rule called it a bend


def test_the_corridor_price_stays_near_the_chord() -> None:
    """A wall across the whole corridor, open 4 m off the chord: the corridor route must cross
    it (7 m at 1 per metre plus the wall's cell at 1000 per metre), the free route goes round."""
    per_metre = np.ones((10, 10))
    per_metre[5, :7] = 1000.0  # x 5.5, y 0.5 .. 6.5 blocked; open at y >= 7
    a, b = np.array([1.5, 2.5]), np.array([8.5, 2.5])
    assert corridor_price(per_metre, GRID, a, b) == pytest.approx(6.0 + 1000.0)
    _, free = cheapest_route(per_metre, GRID, a, b)
    assert free < 20.0
    assert corridor_price(per_metre, GRID, a, b, limit=50.0) == math.inf


def _corridor_price_over_every_cell(
    per_metre: np.ndarray, grid: GridSpec, a: np.ndarray, b: np.ndarray
) -> float:
    """``corridor_price`` as it was written first: every cell's distance from the chord."""
    from riskmap.mppi.guide import _BLOCKED, BEND_CORRIDOR_M
    from riskmap.mppi.routes import grid_route

    nx, ny = grid.shape
    centres = grid.cell_to_world(np.indices((nx, ny)).reshape(2, -1).T)
    chord = b - a
    t = np.clip((centres - a) @ chord / max(float(chord @ chord), 1e-12), 0.0, 1.0)
    off = np.linalg.norm(centres - (a + t[:, None] * chord), axis=1).reshape(nx, ny)
    ends = grid.world_to_cell(np.stack([a, b]))
    inside = off <= BEND_CORRIDOR_M
    inside[ends[:, 0], ends[:, 1]] = True
    priced = np.where(inside, per_metre, _BLOCKED)
    source, target = int(ends[1, 0]) * ny + int(ends[1, 1]), int(ends[0, 0]) * ny + int(ends[0, 1])
    return grid_route(priced, grid.resolution, source, target)[0]


def test_the_corridor_windowed_prices_what_the_whole_grid_priced() -> None:
    """The corridor's distances are computed in a window around the chord only: on 160 x 160
    cells at 0.5 m off the origin, over a smooth price field, 60 seeded chords (every fourth
    axis-aligned, some at the grid's edge, some a single cell) price bitwise as over every
    cell."""
    grid = GridSpec.centered(center=(3.7, -1.2), size_m=(80.0, 80.0), resolution=0.5)
    rng = np.random.default_rng(3)
    low, high = np.array(grid.origin), np.array(grid.origin) + 80.0 - 1e-6
    for trial in range(60):
        per_metre = 0.5 + np.abs(np.cumsum(rng.normal(size=grid.shape), axis=0)) / 10.0
        a = rng.uniform(low, high)
        b = np.clip(a + rng.uniform(-40.0, 40.0, size=2), low, high)
        if trial % 4 == 0:
            b[1] = a[1]  # along x: cell centres at 0.25 m + k 0.5 m from the chord
        if trial % 15 == 1:
            b = a.copy()
        expected = _corridor_price_over_every_cell(per_metre, grid, a, b)
        assert corridor_price(per_metre, grid, a, b) == expected, trial


def test_the_cheaper_start_is_picked_per_problem() -> None:
    """Two problems, two starts: each problem gets the start whose rollout costs less."""
    config = MPPIConfig.irl().with_(horizon=10)
    grid = GridSpec(origin=(-20.0, -20.0), resolution=1.0, shape=(40, 40))
    x0 = torch.tensor([[0.0, 0.0, 0.0, 5.0, 0.0]] * 2, dtype=torch.float64)
    goal = torch.tensor([[5.0, 0.0, 0.0], [-5.0, 0.0, 0.0]], dtype=torch.float64)
    fast = torch.tensor([5.0, 0.0], dtype=torch.float64).expand(2, 10, 2)  # about 5 m ahead
    slow = torch.tensor([2.0, 0.0], dtype=torch.float64).expand(2, 10, 2)  # 3.3 m ahead
    costmap = torch.zeros(2, 40, 40, dtype=torch.float64)
    picked = cheaper_start([fast, slow], x0, goal, costmap, grid, config, torch.zeros(2))
    assert picked[0].equal(fast[0]) and picked[1].equal(slow[1])  # nearer each goal


def _reference_cheaper_start(
    candidates: list[torch.Tensor],
    x0: torch.Tensor,
    goal: torch.Tensor,
    costmap: torch.Tensor,
    grid: GridSpec,
    config: MPPIConfig,
    out_of_map: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The earlier ``cheaper_start``: each candidate rolled out by the torch ``rollout`` in
    float64; (picked controls [B, T, 2], costs [n, B])."""
    kappa, a, b, c, h = config.objective()
    costs = []
    for controls in candidates:
        states = rollout(x0.double(), controls.double(), config.dt, config.model)
        cost = trajectory_cost(
            states[:, None], goal[:, :2], costmap, grid, kappa, out_of_map, (a, b, c), h, goal[:, 2]
        )
        costs.append(cost[:, 0])
    stacked = torch.stack(costs)  # [n, B]
    pick = stacked.argmin(dim=0)
    return torch.stack(candidates)[pick, torch.arange(x0.shape[0])], stacked


def test_the_cheaper_start_is_the_torch_rollouts_pick(grid) -> None:
    """Eight problems, three random candidates each, on a random costmap: the kernel-rollout
    pick is the torch-rollout pick, and the costs differ by float rounding only."""
    config = MPPIConfig.irl().with_(horizon=30, length_weight=0.2)
    gen = torch.Generator().manual_seed(4)
    B = 8
    x0 = torch.zeros(B, 5, dtype=torch.float64)
    x0[:, 2] = torch.rand(B, generator=gen, dtype=torch.float64) * 6.0
    x0[:, 3] = 2.0 + 3.0 * torch.rand(B, generator=gen, dtype=torch.float64)
    goal = torch.cat([10.0 * torch.randn(B, 2, generator=gen), torch.zeros(B, 1)], 1).double()
    costmap = torch.from_numpy(random_costmap(grid, B, seed=5))
    candidates = [
        torch.stack(
            [
                1.0 + 6.0 * torch.rand(B, 30, generator=gen, dtype=torch.float64),
                0.6 * torch.randn(B, 30, generator=gen, dtype=torch.float64),
            ],
            dim=-1,
        )
        for _ in range(3)
    ]
    out_of_map = default_out_of_map_cost(costmap)
    picked = cheaper_start(candidates, x0, goal, costmap, grid, config, out_of_map)
    expected, costs = _reference_cheaper_start(
        candidates, x0, goal, costmap, grid, config, out_of_map
    )
    assert torch.equal(picked, expected)
    assert len(set(costs.argmin(dim=0).tolist())) > 1  # the pick is not always one candidate


def _no_noise(config: MPPIConfig) -> MPPIConfig:
    return config.with_(noise=NoiseConfig(sigma=(0.0, 0.0)))


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_a_guided_solve_starts_from_the_pursuit_drive(grid, backend: str) -> None:
    """Without noise and tracking iterations every sample is the nominal, so the solution is
    the start: the pursuit drive where the route bends and it costs less than holding, the hold
    elsewhere."""
    config = _no_noise(MPPIConfig.tiny().with_(dtype="float64", route_guide=True))
    config = config.with_(route_iterations=0)
    x0 = np.array([[0.0, 0.0, 0.0, 5.0, 0.0], [-5.0, 3.0, 1.0, 3.0, 0.2]])
    goal = np.array([[12.0, 5.0], [-12.0, 10.0]])
    costmap = np.zeros((2, *grid.shape))
    ij = grid.world_to_cell(np.array([[4.0, 0.0], [8.0, 4.0]]))
    costmap[:, ij[0, 0] : ij[1, 0], ij[0, 1] : ij[1, 1]] = 50.0  # on problem 0's chord only
    solution = MPPI(config, backend=backend).solve(x0, goal, costmap, grid, seed=3)
    pursuit, _, bends = route_starts(x0, goal, costmap, grid, config)
    assert bends.tolist() == [True, False]
    hold = MPPI(config.with_(route_guide=False), backend=backend).solve(
        x0, goal, costmap, grid, seed=3
    )
    guided = [np.abs(solution.controls[b] - pursuit[b]).max() < 1e-9 for b in range(2)]
    held = [np.abs(solution.controls[b] - hold.controls[b]).max() < 1e-12 for b in range(2)]
    assert guided[0] and held[1]  # problem 1's route is its chord: it holds
    assert solution.costs[0, 0] < hold.costs[0, 0]  # holding misses (12, 5) by more


def test_a_warm_start_wins_over_the_guide(grid) -> None:
    config = _no_noise(MPPIConfig.tiny().with_(dtype="float64", route_guide=True))
    x0 = np.array([[0.0, 0.0, 0.0, 5.0, 0.0]])
    goal = np.array([[12.0, 5.0]])
    costmap = random_costmap(grid, 1, seed=2)
    first = MPPI(config).solve(x0, goal, costmap, grid, seed=3)
    second = MPPI(config).solve(x0, goal, costmap, grid, warm_start=first, seed=3)
    np.testing.assert_allclose(second.controls, first.shifted_controls(), atol=1e-12)


def test_backends_agree_on_a_guided_solve(grid) -> None:
    config = MPPIConfig.tiny().with_(dtype="float64", route_guide=True, cost_per_metre=True)
    x0 = np.array([[0.0, 0.0, 0.0, 5.0, 0.0], [-5.0, 3.0, 1.0, 3.0, 0.2]])
    goal = np.array([[12.0, 5.0], [-12.0, 10.0]])
    costmap = random_costmap(grid, 2, seed=4) * 5.0
    a = MPPI(config, backend="numba").solve(x0, goal, costmap, grid, seed=7)
    b = MPPI(config, backend="torch").solve(x0, goal, costmap, grid, seed=7)
    np.testing.assert_allclose(a.costs, b.costs, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.controls, b.controls, rtol=0, atol=1e-8)
    plain = MPPI(config.with_(route_guide=False)).solve(x0, goal, costmap, grid, seed=7)
    assert np.abs(plain.controls - a.controls).max() > 1e-3  # the guide changed the solve


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("route_guide", 1),
        ("route_length_cost", -0.1),
        ("route_weight", math.nan),
        ("route_iterations", -1),
    ],
)
def test_bad_guide_settings_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        MPPIConfig(**{field: value})  # type: ignore[arg-type]


def test_a_constant_added_to_the_costmap_changes_no_guided_plan(grid) -> None:
    """Per step, a constant per map shifts every sample's cost alike; the guide's route price
    takes the costmap less its minimum, so the guided solve is the same too (anchored levels)."""
    config = MPPIConfig.tiny().with_(dtype="float64", route_guide=True)
    x0 = np.array([[0.0, 0.0, 0.0, 5.0, 0.0], [-5.0, 3.0, 1.0, 3.0, 0.2]])
    goal = np.array([[12.0, 5.0], [-12.0, 10.0]])
    costmap = random_costmap(grid, 2, seed=5) * 5.0 - 2.0  # negative cells, as anchored maps
    np.testing.assert_allclose(
        route_price(costmap[0] + 3.0, config, 4.0), route_price(costmap[0], config, 4.0)
    )
    a = MPPI(config).solve(x0, goal, costmap, grid, seed=2)
    b = MPPI(config).solve(x0, goal, costmap + 3.0, grid, seed=2)
    np.testing.assert_allclose(a.controls, b.controls, rtol=0, atol=1e-9)


def _scipy_route(
    per_metre: np.ndarray, resolution: float, source: int, target: int
) -> tuple[float, np.ndarray]:
    """The earlier route search: scipy's whole cost-to-go field, then the path."""
    distance, predecessors = grid_cost_to_go(per_metre, resolution, source)
    return float(distance[target]), path_to_source(predecessors, target)


@pytest.mark.parametrize("flat", [False, True])
def test_a_guided_solve_is_the_reference_implementations(grid, monkeypatch, flat: bool) -> None:
    """The guided irl solve (K 256) with the compiled route search and kernel rollouts gives
    bitwise the plan of the earlier scipy search and torch rollouts, on a random and on a flat
    costmap (exact ties in the route search)."""
    config = MPPIConfig.irl().with_(num_samples=256)
    x0 = np.array([[0.0, 0.0, 0.3, 4.0, 0.0], [-5.0, 3.0, 2.0, 3.0, 0.1]])
    goal = np.array([[15.0, 9.0], [-16.0, -12.0]])
    costmap = np.zeros((2, *grid.shape)) if flat else random_costmap(grid, 2, seed=8)
    fast = MPPI(config).solve(x0, goal, costmap, grid, seed=2)
    monkeypatch.setattr("riskmap.mppi.guide.grid_route", _scipy_route)

    def reference(*args: object) -> torch.Tensor:
        return _reference_cheaper_start(*args)[0]  # type: ignore[arg-type]

    monkeypatch.setattr("riskmap.mppi.solver.cheaper_start", reference)
    slow = MPPI(config).solve(x0, goal, costmap, grid, seed=2)
    np.testing.assert_array_equal(fast.controls, slow.controls)
    np.testing.assert_array_equal(fast.costs, slow.costs)


def _reference_pursuit(x0: np.ndarray, route: np.ndarray, config: MPPIConfig) -> np.ndarray:
    """The earlier Python loop of ``pursuit_controls`` (one ``rollout_kernel`` call a step)."""
    from riskmap.mppi.guide import LOOKAHEAD_M, LOOKAHEAD_TIME_S

    model, T = config.model, config.horizon
    length = float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
    v_cmd = speed_setpoint(length, float(x0[3]), config)
    end = route[-1] - route[-2]
    heading = end / max(float(np.linalg.norm(end)), 1e-9)
    reach = max(LOOKAHEAD_M, LOOKAHEAD_TIME_S * model.v_max)
    steps = np.arange(1, int(reach / ROUTE_STEP_M) + 2)[:, None]
    path = np.concatenate([route, route[-1] + heading * ROUTE_STEP_M * steps])
    params = kernel_params(model, config.dt, np.float64)
    state, control, out = np.array(x0, np.float64)[None], np.empty((1, 1, 2)), np.empty((1, 1, 5))
    controls, nearest = np.empty((T, 2)), 0
    for t in range(T):
        ahead = round(max(LOOKAHEAD_M, LOOKAHEAD_TIME_S * state[0, 3]) / ROUTE_STEP_M)
        window = path[nearest : nearest + 4 * ahead]
        nearest += int(np.argmin(np.linalg.norm(window - state[0, :2], axis=1)))
        dx, dy = path[min(nearest + ahead, len(path) - 1)] - state[0, :2]
        alpha = math.atan2(dy, dx) - state[0, 2]
        steer = math.atan2(2.0 * model.wheelbase * math.sin(alpha), max(math.hypot(dx, dy), 1e-6))
        controls[t] = (v_cmd, min(max(steer, -model.steer_limit), model.steer_limit))
        control[0, 0] = controls[t]
        rollout_kernel(state, control, params, out)
        state = out[0].copy()
    return controls


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_compiled_pursuit_is_the_python_loop(seed: int) -> None:
    """Along a random smoothed zigzag from a random state: the compiled loop's controls are the
    earlier Python loop's to float rounding."""
    config = MPPIConfig.irl()
    rng = np.random.default_rng(seed)
    corners = np.cumsum(rng.uniform([2.0, -6.0], [9.0, 6.0], size=(6, 2)), axis=0)
    route = smoothed(np.concatenate([[[0.0, 0.0]], corners]))
    x0 = np.array([0.0, 0.0, rng.uniform(-1.0, 1.0), rng.uniform(1.0, 7.0), rng.uniform(-0.3, 0.3)])
    expected = _reference_pursuit(x0, route, config)
    np.testing.assert_allclose(pursuit_controls(x0, route, config), expected, rtol=0, atol=1e-12)
    assert np.abs(expected[:, 1]).max() > 0.05  # it steers
