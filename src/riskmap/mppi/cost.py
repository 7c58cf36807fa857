"""The MPPI trajectory cost (paper eq. 4): J = sum_t C[cell(x_t)] + kappa ||p(x_T) - goal||.

The lookup is the nearest cell by ``GridSpec.world_to_cell`` (floor); a step outside the map costs
``out_of_map`` (by default each problem's costmap maximum: ``default_out_of_map_cost``).
"""

from __future__ import annotations

import torch

from riskmap.grid import GridSpec


def default_out_of_map_cost(costmap: torch.Tensor) -> torch.Tensor:
    """Per-problem costmap maximum [B] of costmap [B, nx, ny]: leaving the map never pays."""
    return costmap.flatten(1).amax(dim=1)


def trajectory_cost(
    states: torch.Tensor,
    goal: torch.Tensor,
    costmap: torch.Tensor,
    grid: GridSpec,
    goal_weight: float,
    out_of_map: torch.Tensor,
) -> torch.Tensor:
    """Cost [B, K] of trajectories states [B, K, T, 5] [m, m, rad, m/s, rad].

    goal: [B, 2] [m]; costmap: [B, nx, ny] on ``grid``; out_of_map: [B] cost of an off-map step.
    """
    B, K = states.shape[:2]
    ij = grid.world_to_cell(states[..., :2])  # [B, K, T, 2]
    inside = grid.cell_in_bounds(ij)  # [B, K, T]
    nx, ny = grid.shape
    flat = ij[..., 0].clamp(0, nx - 1) * ny + ij[..., 1].clamp(0, ny - 1)  # [B, K, T]
    cell_cost = torch.gather(costmap.reshape(B, 1, nx * ny).expand(B, K, nx * ny), 2, flat)
    step_cost = torch.where(inside, cell_cost, out_of_map[:, None, None])
    distance = torch.linalg.vector_norm(states[:, :, -1, :2] - goal[:, None, :], dim=-1)
    return step_cost.sum(dim=-1) + goal_weight * distance
