"""The fixed problems whose solutions ``data/reference_solve.npz`` holds (see its test)."""

from __future__ import annotations

import numpy as np

from riskmap.grid import GridSpec
from riskmap.mppi import MPPIConfig

from .conftest import random_costmap


def reference_cases() -> list[tuple[str, MPPIConfig, tuple[np.ndarray, ...]]]:
    """(name, config, (x0 [B, 5], goal [B, 2], costmap [B, nx, ny], grid)) per case.

    Three problems on an 80 x 80 map at 0.5 m/cell; the third one's goal lies off the map, so
    its samples leave it (the off-map cost is read).
    """
    grid = GridSpec.centered(center=(0.0, 0.0), size_m=(40.0, 40.0), resolution=0.5)
    x0 = np.array(
        [[-10.0, 0.0, 0.0, 4.0, 0.0], [0.0, -8.0, 1.2, 3.0, 0.1], [5.0, 5.0, 0.5, 6.0, 0.0]]
    )
    goal = np.array([[10.0, 0.0], [2.0, 12.0], [30.0, 25.0]])
    costmap = random_costmap(grid, 3, seed=4)
    problem = (x0, goal, costmap, grid)
    cases = []
    for dtype in ("float32", "float64"):
        cases.append((f"ess_{dtype}", MPPIConfig.tiny().with_(dtype=dtype), problem))
        fixed = MPPIConfig.tiny().with_(dtype=dtype, target_ess=None, temperature=5.0)
        cases.append((f"fixed_{dtype}", fixed, problem))
    return cases


REFERENCE_SEED = 11
"""The seed of every reference solve."""
FIELDS = ("controls", "trajectory", "costs", "weights", "best_cost", "ess", "temperature")
"""The solution fields the reference file holds."""


def solve_cases() -> dict[str, np.ndarray]:
    """Every case solved by the numba backend: {"<case>/<field>": array}.

    ``data/reference_solve.npz`` is this, written by the implementation before the issue 18
    speed work (commit 3cbd6cf, one numba thread):
    ``np.savez_compressed(path, **solve_cases())``.
    """
    from riskmap.mppi import MPPI

    out = {}
    for name, config, problem in reference_cases():
        solution = MPPI(config).solve(*problem, seed=REFERENCE_SEED)
        for field in FIELDS:
            out[f"{name}/{field}"] = np.asarray(getattr(solution, field))
    return out
