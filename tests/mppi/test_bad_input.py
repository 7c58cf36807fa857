"""Bad input is refused with a ValueError naming the argument; never a silent NaN plan."""

import numpy as np
import pytest
import torch

from riskmap.grid import GridSpec
from riskmap.mppi import MPPI, BicycleConfig, MPPIConfig, NoiseConfig


@pytest.fixture
def solver() -> MPPI:
    return MPPI(MPPIConfig.tiny())


@pytest.fixture
def ok(grid):
    return (
        np.array([[0.0, 0.0, 0.0, 4.0, 0.0]]),
        np.array([[10.0, 0.0]]),
        np.zeros((1, *grid.shape)),
    )


def _with(ok, index, value):
    args = list(ok)
    args[index] = value
    return args


@pytest.mark.parametrize(
    ("index", "make", "match"),
    [
        (0, lambda a: a[:, :4], r"x0 must have shape \[B, 5\]"),
        (0, lambda a: a[0], r"x0 must have shape \[B, 5\]"),
        (0, lambda a: a.astype(np.int64), "x0 must hold floating-point"),
        (0, lambda a: np.where(np.arange(5) == 2, np.nan, a), "x0 must be finite"),
        (0, lambda a: np.where(np.arange(5) == 4, 1.3, a), "steer"),
        (
            1,
            lambda a: np.repeat(a, 2, axis=0),
            r"goal must have shape \[B, 2\] = \(1, 2\) or \[B, 3\]",
        ),
        (1, lambda a: np.full_like(a, np.inf), "goal must be finite"),
        (2, lambda a: a[:, :-1], "costmap must have shape"),
        (2, lambda a: a.astype(bool), "costmap must hold floating-point"),
        (2, lambda a: np.where(a == 0, np.nan, a), "costmap must be finite"),
        (2, lambda a: a.tolist(), "costmap must be a NumPy array or torch tensor"),
    ],
)
def test_bad_arrays_are_refused(solver, grid, ok, index, make, match) -> None:
    args = _with(ok, index, make(ok[index]))
    with pytest.raises(ValueError, match=match):
        solver.solve(*args, grid)


def test_nan_in_a_torch_costmap_is_refused(solver, grid, ok) -> None:
    costmap = torch.zeros(1, *grid.shape)
    costmap[0, 3, 4] = float("nan")
    with pytest.raises(ValueError, match=r"costmap must be finite.*\(0, 3, 4\)"):
        solver.solve(ok[0], ok[1], costmap, grid)


def test_a_grid_that_is_not_a_gridspec_is_refused(solver, ok) -> None:
    with pytest.raises(ValueError, match=r"grid must be a riskmap\.GridSpec"):
        solver.solve(*ok, (0.0, 0.0, 0.5))


def test_a_costmap_that_disagrees_with_the_grid_is_refused(solver, ok) -> None:
    other = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(10, 10))
    with pytest.raises(ValueError, match=r"\(1, 10, 10\)"):
        solver.solve(*ok, other)


def test_a_warm_start_of_another_batch_is_refused(solver, grid, ok) -> None:
    previous = solver.solve(*ok, grid)
    two = [np.repeat(a, 2, axis=0) for a in ok]
    with pytest.raises(ValueError, match="warm_start"):
        solver.solve(*two, grid, warm_start=previous)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: MPPIConfig(temperature=0.0), "temperature"),
        (lambda: MPPIConfig(temperature=-1.0), "temperature"),
        (lambda: MPPIConfig(num_samples=0), "num_samples"),
        (lambda: MPPIConfig(horizon=0), "horizon"),
        (lambda: MPPIConfig(horizon=7.5), "horizon"),
        (lambda: MPPIConfig(dt=0.0), "dt"),
        (lambda: MPPIConfig(dt=float("nan")), "dt"),
        (lambda: MPPIConfig(iterations=-1), "iterations"),
        (lambda: MPPIConfig(target_ess=1.5), "target_ess"),
        (lambda: MPPIConfig(dt=0.25), "k_delta"),
        (lambda: MPPIConfig(dtype="float16"), "dtype"),
        (lambda: BicycleConfig(v_min=5.0, v_max=2.0), "v_min < v_max"),
        (lambda: BicycleConfig(wheelbase=0.0), "wheelbase"),
        (lambda: NoiseConfig(kind="pink"), "noise kind"),
        (lambda: NoiseConfig(alpha=1.0), "alpha"),
    ],
)
def test_bad_configs_are_refused(build, match) -> None:
    with pytest.raises(ValueError, match=match):
        build()


def test_unknown_backend_is_refused() -> None:
    with pytest.raises(ValueError, match="backend"):
        MPPI(MPPIConfig.tiny(), backend="jax")  # type: ignore[arg-type]


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_overflowing_speed_and_costs_are_refused_not_nan(grid, ok, backend) -> None:
    """v0 = 1e6 m/s and a finite costmap of 3e38 gave NaN plans, weights and ESS; now refused
    (v0 = 100 m/s and costs of 1e30 still solve to finite plans)."""
    solver = MPPI(MPPIConfig.tiny(), backend=backend)
    x0, goal, costmap = ok
    with pytest.raises(ValueError, match=r"x0 speed \(column 3\) must lie within \+-100 m/s"):
        solver.solve(np.array([[0.0, 0.0, 0.0, 1e6, 0.0]]), goal, costmap, grid)
    with pytest.raises(
        ValueError, match=r"costmap values must lie within.*got max \|cost\| = 3e\+38"
    ):
        solver.solve(x0, goal, np.full_like(costmap, 3e38), grid)
    for fine in (
        solver.solve(np.array([[0.0, 0.0, 0.0, 100.0, 0.0]]), goal, costmap, grid),
        solver.solve(x0, goal, np.full_like(costmap, 1e30), grid),
    ):
        assert np.isfinite(fine.best_trajectory).all() and np.isfinite(fine.weights).all()
        assert np.isfinite(fine.ess).all()


def test_a_non_finite_solution_is_an_error(grid, ok) -> None:
    """A goal so far that its squared distance overflows float32: caught at the output."""
    x0, _, costmap = ok
    with pytest.raises(ValueError, match="MPPI produced a non-finite"):
        MPPI(MPPIConfig.tiny()).solve(x0, np.array([[1e30, 0.0]]), costmap, grid)
