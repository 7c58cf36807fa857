"""The numba and torch backends solve the same problems identically given the same seed."""

import numpy as np
import pytest

from riskmap.mppi import MPPI, MPPIConfig, NoiseConfig

from .conftest import random_costmap


@pytest.mark.parametrize("noise_kind", ["ou", "gaussian"])
@pytest.mark.parametrize("target_ess", [None, 0.05])
def test_backends_agree_given_the_same_seed(grid, noise_kind, target_ess) -> None:
    config = MPPIConfig.tiny().with_(
        dtype="float64", target_ess=target_ess, noise=NoiseConfig(kind=noise_kind)
    )
    B = 3
    x0 = np.array(
        [[0.0, 0.0, 0.0, 5.0, 0.0], [-5.0, 3.0, 1.0, 3.0, 0.2], [2.0, -8.0, -2.5, 8.0, -0.4]]
    )
    goal = np.array([[15.0, 5.0], [-15.0, 10.0], [0.0, -18.0]])
    costmap = random_costmap(grid, B, seed=1)
    a = MPPI(config, backend="numba").solve(x0, goal, costmap, grid, seed=7)
    b = MPPI(config, backend="torch").solve(x0, goal, costmap, grid, seed=7)
    np.testing.assert_allclose(a.samples, b.samples, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.sample_controls, b.sample_controls, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.costs, b.costs, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.weights, b.weights, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(a.controls, b.controls, rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.trajectory, b.trajectory, rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.best_trajectory, b.best_trajectory, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.ess, b.ess, rtol=1e-6)
    np.testing.assert_allclose(a.temperature, b.temperature, rtol=1e-6)


def test_float32_backends_agree_closely(grid) -> None:
    config = MPPIConfig.tiny()
    x0 = np.array([[0.0, 0.0, 0.5, 5.0, 0.0]])
    goal = np.array([[15.0, 12.0]])
    costmap = random_costmap(grid, 1, seed=2)
    a = MPPI(config, backend="numba").solve(x0, goal, costmap, grid, seed=3)
    b = MPPI(config, backend="torch").solve(x0, goal, costmap, grid, seed=3)
    np.testing.assert_allclose(a.controls, b.controls, atol=5e-3)
    np.testing.assert_allclose(a.trajectory[:, -1, :2], b.trajectory[:, -1, :2], atol=0.1)


def _plan_statistics(solution, goal) -> dict[str, np.ndarray]:
    plan = np.asarray(solution.trajectory)
    steps = np.linalg.norm(np.diff(plan[:, :, :2], axis=1), axis=-1)
    return {
        "final_distance_m": np.linalg.norm(plan[:, -1, :2] - goal, axis=1),
        "path_length_m": steps.sum(axis=1),
        "mean_speed_mps": plan[:, :, 3].mean(axis=1),
        "mean_cost": np.asarray(solution.costs, dtype=np.float64).mean(axis=1),
        "best_cost": np.asarray(solution.best_cost, dtype=np.float64),
        "ess": np.asarray(solution.ess, dtype=np.float64),
        "temperature": np.asarray(solution.temperature, dtype=np.float64),
    }


def test_torch_on_cpu_gives_the_plan_statistics_of_numba() -> None:
    """The benchmark's problem (seeded field with blobs, goals 30-40 m away), float32 as in use."""
    from riskmap.bench.mppi import benchmark_problem

    problem = benchmark_problem(2)
    config = MPPIConfig.irl().with_(num_samples=512, horizon=50, iterations=5)
    a = MPPI(config, backend="numba").solve(**problem, seed=5)
    b = MPPI(config, backend="torch", device="cpu").solve(**problem, seed=5)
    stats_a, stats_b = _plan_statistics(a, problem["goal"]), _plan_statistics(b, problem["goal"])
    for name in stats_a:
        np.testing.assert_allclose(stats_b[name], stats_a[name], rtol=1e-3, atol=1e-3, err_msg=name)
    assert np.all(stats_a["final_distance_m"] < 10.0)  # a plan that gets somewhere
