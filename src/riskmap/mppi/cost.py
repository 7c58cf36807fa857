"""The MPPI trajectory cost (paper eq. 4, with optional terms):

    J = sum_t [C[cell(x_t)] (a + b v_t) + c v_t] + kappa ||p(x_T) - goal|| + h (1 - cos(yaw_T - g))

(a, b, c) = (1, 0, 0) is the paper's sum of cell costs per step; (0, dt, 0) pays them per metre
travelled; c = length_weight dt prices each metre; h weighs the miss of the goal's heading g
(``MPPIConfig.objective`` settles them). The lookup is the nearest cell by
``GridSpec.world_to_cell`` (floor); a step outside the map costs ``out_of_map`` (by default each
problem's costmap maximum: ``default_out_of_map_cost``).
"""

from __future__ import annotations

import torch

from riskmap.grid import GridSpec

PAPER_OBJECTIVE_STEP_TERMS = (1.0, 0.0, 0.0)
"""(a, b, c) of the paper's eq. 4: the cell cost once per step, no length price."""


def floored(costmap: torch.Tensor) -> torch.Tensor:
    """Each problem's costmap [B, nx, ny] minus its minimum, so its cheapest cell costs 0.

    Per step (the paper's eq. 4) a constant added to a map changes no plan; per metre
    (``MPPIConfig.cost_per_metre``) it is a price of length, and a negative cell rewards driving
    long. A learner's level gets no MaxEnt gradient (both visitations sum to 1) and ensembles
    are anchored at their median (half the cells negative), so ``MPPI.solve`` floors every map
    of a per-metre objective: the level is then set, and ``length_weight`` prices length.
    """
    return costmap - costmap.flatten(1).amin(dim=1)[:, None, None]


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
    step_terms: tuple[float, float, float] = PAPER_OBJECTIVE_STEP_TERMS,
    heading_weight: float = 0.0,
    goal_yaw: torch.Tensor | None = None,
) -> torch.Tensor:
    """Cost [B, K] of trajectories states [B, K, T, 5] [m, m, rad, m/s, rad].

    goal: [B, 2] [m]; costmap: [B, nx, ny] on ``grid``; out_of_map: [B] cost of an off-map step;
    step_terms: (a, b [s], c [cost s/m]) of the module's formula; heading_weight: h [cost];
    goal_yaw: [B] g [rad], needed when h > 0.
    """
    B, K = states.shape[:2]
    ij = grid.world_to_cell(states[..., :2])  # [B, K, T, 2]
    inside = grid.cell_in_bounds(ij)  # [B, K, T]
    nx, ny = grid.shape
    flat = ij[..., 0].clamp(0, nx - 1) * ny + ij[..., 1].clamp(0, ny - 1)  # [B, K, T]
    cell_cost = torch.gather(costmap.reshape(B, 1, nx * ny).expand(B, K, nx * ny), 2, flat)
    step_cost = torch.where(inside, cell_cost, out_of_map[:, None, None])
    a, b, c = step_terms
    if (a, b, c) != PAPER_OBJECTIVE_STEP_TERMS:
        v = states[..., 3]  # [B, K, T] [m/s]
        step_cost = step_cost * (a + b * v) + c * v
    distance = torch.linalg.vector_norm(states[:, :, -1, :2] - goal[:, None, :], dim=-1)
    total = step_cost.sum(dim=-1) + goal_weight * distance
    if heading_weight > 0.0:
        if goal_yaw is None:
            raise ValueError("heading_weight > 0 needs goal_yaw [B] [rad]")
        yaw = states[:, :, -1, 2]  # [B, K]
        g = goal_yaw[:, None]
        total = total + heading_weight * (1.0 - (yaw.cos() * g.cos() + yaw.sin() * g.sin()))
    return total
