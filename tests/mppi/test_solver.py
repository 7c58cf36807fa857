"""The MPPI solver: weights, planning around a wall, seeds, warm starts, the cost lookup."""

import numpy as np
import pytest
import torch

from riskmap.grid import GridSpec
from riskmap.mppi import MPPI, MPPIConfig, NoiseConfig
from riskmap.mppi.cost import trajectory_cost
from riskmap.mppi.weights import effective_sample_size, softmin_weights, temperature_for_ess

from .conftest import random_costmap


def _problem(grid: GridSpec, B: int = 2):
    x0 = np.tile([-10.0, 0.0, 0.0, 4.0, 0.0], (B, 1))
    goal = np.tile([10.0, 0.0], (B, 1))
    return x0, goal, random_costmap(grid, B, seed=4)


@pytest.mark.parametrize("backend", ["numba", "torch"])
@pytest.mark.parametrize("target_ess", [None, 0.05])
def test_weights_are_normalized_and_favour_low_cost(grid, backend, target_ess) -> None:
    config = MPPIConfig.tiny().with_(target_ess=target_ess)
    solution = MPPI(config, backend=backend).solve(*_problem(grid), grid)
    w, c = solution.weights, solution.costs
    assert np.all(w >= 0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-5)
    for b in range(w.shape[0]):
        order = np.argsort(c[b])
        assert np.all(np.diff(w[b][order]) <= 1e-12)  # weight never increases with cost
        assert w[b, order[0]] == w[b].max()
    assert np.all((solution.ess >= 1.0 - 1e-4) & (solution.ess <= config.num_samples + 1e-3))
    np.testing.assert_allclose(solution.ess, 1.0 / (w.astype(np.float64) ** 2).sum(1), rtol=1e-3)


def test_target_ess_is_reached(grid) -> None:
    config = MPPIConfig.tiny().with_(target_ess=0.1)
    solution = MPPI(config).solve(*_problem(grid), grid)
    np.testing.assert_allclose(solution.ess, 0.1 * config.num_samples, rtol=0.02)


def test_softmin_weights_closed_form() -> None:
    costs = torch.tensor([[0.0, 1.0, 2.0]], dtype=torch.float64)
    w = softmin_weights(costs, torch.tensor([1.0], dtype=torch.float64))
    e = np.exp([0.0, -1.0, -2.0])
    np.testing.assert_allclose(w.numpy()[0], e / e.sum(), rtol=1e-12)
    np.testing.assert_allclose(effective_sample_size(w).numpy(), [e.sum() ** 2 / (e**2).sum()])
    lam = temperature_for_ess(costs, target_ess=2.0, fallback=1.0)
    np.testing.assert_allclose(effective_sample_size(softmin_weights(costs, lam)), [2.0], rtol=1e-6)
    flat = temperature_for_ess(torch.zeros(1, 4, dtype=torch.float64), 2.0, fallback=3.0)
    assert float(flat[0]) == 3.0


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_goes_around_a_wall_and_reaches_the_goal(backend) -> None:
    """A wall across the straight line from start to goal, with gaps at both ends."""
    grid = GridSpec.centered(center=(0.0, 0.0), size_m=(60.0, 60.0), resolution=0.5)
    costmap = np.zeros((1, *grid.shape))
    centres = grid.cell_centers()
    wall = (np.abs(centres[..., 0]) < 1.5) & (np.abs(centres[..., 1]) < 6.0)
    costmap[0][wall] = 1000.0
    x0 = np.array([[-18.0, 0.0, 0.0, 4.0, 0.0]])
    goal = np.array([[18.0, 0.0]])
    # The paper's steer-rate limit (0.2 rad/s) makes swerving slow: give the solver 30 iterations.
    config = MPPIConfig.irl().with_(
        num_samples=1024 if backend == "numba" else 512, horizon=100, iterations=30
    )
    solution = MPPI(config, backend=backend, seed=0).solve(x0, goal, costmap, grid)
    for path in (solution.trajectory[0], solution.best_trajectory[0]):
        cells = grid.world_to_cell(path[:, :2])
        assert not np.any(wall[cells[:, 0], cells[:, 1]]), "the plan crosses the wall"
        assert np.linalg.norm(path[-1, :2] - goal[0]) < 3.0


def test_a_seed_reproduces_a_solve_exactly(grid) -> None:
    problem = _problem(grid)
    a = MPPI(MPPIConfig.tiny(), seed=5).solve(*problem, grid)
    b = MPPI(MPPIConfig.tiny(), seed=5).solve(*problem, grid)
    c = MPPI(MPPIConfig.tiny(), seed=6).solve(*problem, grid)
    for name in ("controls", "samples", "costs", "weights"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.costs, c.costs)
    solver = MPPI(MPPIConfig.tiny(), seed=5)
    first, second = solver.solve(*problem, grid), solver.solve(*problem, grid)
    assert not np.array_equal(first.costs, second.costs), "consecutive solves reuse their noise"
    np.testing.assert_array_equal(
        solver.solve(*problem, grid, seed=9).costs,
        MPPI(MPPIConfig.tiny()).solve(*problem, grid, seed=9).costs,
    )


def test_warm_start_shifts_the_previous_controls(grid) -> None:
    config = MPPIConfig.mpc()
    solver = MPPI(config)
    x0, goal, costmap = _problem(grid)
    first = solver.solve(x0, goal, costmap, grid)
    shifted = first.shifted_controls()
    np.testing.assert_array_equal(shifted[:, :-1], first.controls[:, 1:])
    np.testing.assert_array_equal(shifted[:, -1], first.controls[:, -1])
    # One iteration with all noise off returns the warm start unchanged.
    quiet = MPPI(config.with_(noise=NoiseConfig(sigma=(0.0, 0.0))))
    again = quiet.solve(x0, goal, costmap, grid, warm_start=first)
    np.testing.assert_allclose(again.controls, shifted, atol=1e-6)


def test_first_action_is_perturbed(grid) -> None:
    """Unlike the authors' code, the samples' first controls are not all equal (nor zero)."""
    solution = MPPI(MPPIConfig.tiny()).solve(*_problem(grid), grid)
    first = solution.sample_controls[:, :, 0, :]
    assert np.all(first.std(axis=1) > 0)
    assert np.all(first[..., 0] >= 2.0)


def test_kernel_lookup_follows_grid_floor_convention() -> None:
    """Costs from the kernel equal the torch cost, which looks cells up through GridSpec."""
    grid = GridSpec(origin=(-3.0, -2.0), resolution=0.5, shape=(12, 8))
    config = MPPIConfig.tiny().with_(dtype="float64", horizon=40, iterations=1)
    x0 = np.array([[-2.9, -1.9, 0.3, 6.0, 0.2]])  # drives off the high edges of the map
    costmap = np.arange(grid.num_cells, dtype=np.float64).reshape(1, *grid.shape)
    solution = MPPI(config).solve(x0, np.array([[5.0, 5.0]]), costmap, grid)
    states = torch.from_numpy(np.ascontiguousarray(solution.samples))
    expected = trajectory_cost(
        states,
        torch.tensor([[5.0, 5.0]], dtype=torch.float64),
        torch.from_numpy(costmap),
        grid,
        config.goal_weight,
        torch.tensor([float(costmap.max())], dtype=torch.float64),
    )
    np.testing.assert_allclose(solution.costs, expected.numpy(), rtol=1e-12)
    assert np.any(~grid.contains(solution.samples[..., :2])), "the test should leave the map"


def test_leaving_the_map_is_never_cheaper_than_the_map(grid) -> None:
    costmap = np.full((1, *grid.shape), 3.0)
    config = MPPIConfig.tiny().with_(goal_weight=0.0, dtype="float64")
    x0 = np.array([[19.0, 0.0, 0.0, 10.0, 0.0]])  # at the edge, heading out
    solution = MPPI(config).solve(x0, np.array([[0.0, 0.0]]), costmap, grid)
    np.testing.assert_allclose(solution.costs, 3.0 * config.horizon)


def test_torch_inputs_give_torch_outputs(grid) -> None:
    x0, goal, costmap = (torch.from_numpy(a) for a in _problem(grid))
    for backend in ("numba", "torch"):
        solution = MPPI(MPPIConfig.tiny(), backend=backend).solve(x0, goal, costmap, grid)
        assert isinstance(solution.controls, torch.Tensor)
        assert tuple(solution.samples.shape) == (2, 256, 30, 5)
        assert tuple(solution.best_trajectory.shape) == (2, 30, 5)
