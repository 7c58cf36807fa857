"""The optional MPPI cost terms (heading at the goal, cost per metre, price of a metre):
hand-computed on a 2-step rollout, the same in both backends, refused without what they need."""

import math

import numpy as np
import pytest
import torch

from riskmap.grid import GridSpec
from riskmap.mppi import MPPI, MPPIConfig
from riskmap.mppi.cost import floored, trajectory_cost

from .conftest import random_costmap

DT = 0.1


def _two_steps() -> tuple[torch.Tensor, torch.Tensor, GridSpec]:
    """One trajectory of 2 states on a 4 x 4 map at 1 m/cell: (0.5, 0.5) at 2 m/s heading 0, then
    (1.5, 0.5) at 4 m/s heading pi/2; cell (0, 0) costs 1, cell (1, 0) costs 3."""
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4))
    states = torch.tensor(
        [[[[0.5, 0.5, 0.0, 2.0, 0.0], [1.5, 0.5, math.pi / 2, 4.0, 0.0]]]], dtype=torch.float64
    )  # [B=1, K=1, T=2, 5]
    costmap = torch.zeros(1, 4, 4, dtype=torch.float64)
    costmap[0, 0, 0], costmap[0, 1, 0] = 1.0, 3.0
    return states, costmap, grid


@pytest.mark.parametrize(
    ("config", "expected"),
    [
        (MPPIConfig(), 1.0 + 3.0 + 20.0 * 2.0),  # the paper: cells per step + kappa * 2 m
        # per metre: 1 * 2 m/s * 0.1 s + 3 * 4 * 0.1 = 1.4
        (MPPIConfig(cost_per_metre=True), 1.4 + 40.0),
        # + 0.5 cost/m over 0.2 m + 0.4 m = 0.3
        (MPPIConfig(cost_per_metre=True, length_weight=0.5), 1.4 + 0.3 + 40.0),
        # heading pi/2 against the goal's 0: 2 * (1 - cos(pi/2)) = 2
        (MPPIConfig(goal_heading_weight=2.0), 4.0 + 40.0 + 2.0),
    ],
)
def test_terms_on_a_two_step_rollout(config: MPPIConfig, expected: float) -> None:
    states, costmap, grid = _two_steps()
    goal = torch.tensor([[1.5, 2.5]], dtype=torch.float64)  # 2 m from the last state
    kappa, a, b, c, h = config.objective()
    cost = trajectory_cost(
        states,
        goal,
        costmap,
        grid,
        kappa,
        torch.tensor([3.0], dtype=torch.float64),
        (a, b, c),
        h,
        torch.zeros(1, dtype=torch.float64),
    )
    assert float(cost[0, 0]) == pytest.approx(expected, rel=1e-12)


def test_heading_met_costs_nothing() -> None:
    states, costmap, grid = _two_steps()
    goal = torch.tensor([[1.5, 0.5]], dtype=torch.float64)  # at the last state, same heading
    cost = trajectory_cost(
        states,
        goal,
        costmap,
        grid,
        20.0,
        torch.tensor([3.0], dtype=torch.float64),
        heading_weight=5.0,
        goal_yaw=torch.tensor([math.pi / 2], dtype=torch.float64),
    )
    assert float(cost[0, 0]) == pytest.approx(4.0, abs=1e-12)


TERMS = MPPIConfig.tiny().with_(
    dtype="float64", goal_heading_weight=30.0, cost_per_metre=True, length_weight=0.3
)


def test_backends_agree_with_every_term(grid) -> None:
    x0 = np.array([[0.0, 0.0, 0.0, 5.0, 0.0], [-5.0, 3.0, 1.0, 3.0, 0.2]])
    goal = np.array([[15.0, 5.0, 1.0], [-15.0, 10.0, -2.5]])
    costmap = random_costmap(grid, 2, seed=1)
    a = MPPI(TERMS, backend="numba").solve(x0, goal, costmap, grid, seed=7)
    b = MPPI(TERMS, backend="torch").solve(x0, goal, costmap, grid, seed=7)
    np.testing.assert_allclose(a.costs, b.costs, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.controls, b.controls, rtol=0, atol=1e-8)
    # The kernel's costs are the torch formula's on its own samples (per metre on the floored map).
    states = torch.from_numpy(np.ascontiguousarray(a.samples))
    kappa, ca, cb, cc, h = TERMS.objective()
    solved = floored(torch.from_numpy(costmap))  # [2, nx, ny]
    expected = trajectory_cost(
        states,
        torch.from_numpy(goal[:, :2]),
        solved,
        grid,
        kappa,
        solved.flatten(1).amax(dim=1),
        (ca, cb, cc),
        h,
        torch.from_numpy(goal[:, 2]),
    )
    np.testing.assert_allclose(a.costs, expected.numpy(), rtol=1e-12)


def test_the_heading_term_turns_the_plan(grid) -> None:
    """With a heavy heading term the plan ends nearer the goal's heading than without."""
    x0 = np.array([[-10.0, 0.0, 0.0, 5.0, 0.0]])
    goal = np.array([[10.0, 0.0, 1.0]])
    costmap = np.zeros((1, *grid.shape))
    base = MPPIConfig.tiny().with_(dtype="float64")
    plain = MPPI(base).solve(x0, goal, costmap, grid, seed=1)
    turned = MPPI(base.with_(goal_heading_weight=200.0)).solve(x0, goal, costmap, grid, seed=1)
    miss = [abs(float(s.trajectory[0, -1, 2]) - 1.0) for s in (plain, turned)]
    assert miss[1] < miss[0] - 0.3


def test_the_heading_term_needs_a_goal_heading(grid) -> None:
    config = MPPIConfig.tiny().with_(goal_heading_weight=1.0)
    x0, goal = np.array([[0.0, 0.0, 0.0, 5.0, 0.0]]), np.array([[5.0, 0.0]])
    with pytest.raises(ValueError, match=r"goal must have shape \[B, 3\]"):
        MPPI(config).solve(x0, goal, np.zeros((1, *grid.shape)), grid)


@pytest.mark.parametrize(
    ("field", "value"),
    [("goal_heading_weight", -1.0), ("length_weight", math.inf), ("cost_per_metre", 1)],
)
def test_bad_terms_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        MPPIConfig(**{field: value})  # type: ignore[arg-type]


def test_floored_subtracts_each_problems_minimum() -> None:
    """Problem 0 [[1, 2], [3, -1]] -> [[2, 3], [4, 0]]; problem 1 (all 5) -> all 0."""
    maps = torch.tensor([[[1.0, 2.0], [3.0, -1.0]], [[5.0, 5.0], [5.0, 5.0]]])
    expected = torch.tensor([[[2.0, 3.0], [4.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]])
    torch.testing.assert_close(floored(maps), expected)


@pytest.mark.parametrize("level", [-3.0, 2.0])
def test_a_per_metre_solve_ignores_the_maps_level(level: float) -> None:
    """Per metre a constant added to a map would be a price of length (a negative one rewards
    driving long); the solver floors each map, so C + level plans as C does (float64, costs in
    eighths and whole levels: the floored maps are equal bit for bit)."""
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(32, 32))
    costmap = np.round(random_costmap(grid, 1, seed=4) * 8.0) / 8.0  # [1, 32, 32]
    x0 = np.array([[4.0, 16.0, 0.0, 3.0, 0.0]])
    goal = np.array([[26.0, 12.0]])
    config = MPPIConfig.tiny().with_(cost_per_metre=True, dtype="float64")
    plans = [
        MPPI(config, seed=0).solve(x0, goal, costmap + shift, grid, seed=1)
        for shift in (0.0, level)
    ]
    np.testing.assert_array_equal(plans[0].best_trajectory, plans[1].best_trajectory)
    np.testing.assert_array_equal(plans[0].costs, plans[1].costs)
