"""Shared problems for the MPPI tests: small grids and costmaps built by hand."""

import numpy as np
import pytest

from riskmap.grid import GridSpec


@pytest.fixture
def grid() -> GridSpec:
    """40 m x 40 m at 0.5 m/cell, centred on the origin: 80 x 80 cells."""
    return GridSpec.centered(center=(0.0, 0.0), size_m=(40.0, 40.0), resolution=0.5)


def random_costmap(grid: GridSpec, batch: int, seed: int = 0) -> np.ndarray:
    """Smooth-ish random costs in [0, 1]: [batch, nx, ny] float64."""
    rng = np.random.default_rng(seed)
    coarse = rng.uniform(0.0, 1.0, size=(batch, grid.shape[0] // 8, grid.shape[1] // 8))
    return np.kron(coarse, np.ones((8, 8)))
