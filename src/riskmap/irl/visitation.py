"""State visitation frequencies (the paper's Algorithm 1) and the MaxEnt IRL costmap gradient.

D[b, ix, iy] = sum over samples k and steps t of w[b, k] [cell(x_{b,k,t}) = (ix, iy)], normalized
to sum to 1 over the map. Cells by ``GridSpec.world_to_cell`` (floor); steps off the map are
dropped before normalizing (the authors' code truncates toward zero instead, which counts points
up to a cell below the low edge as inside). A problem with no step on the map gets D = 0.

The expert's visitation is the same with one trajectory of weight 1. The gradient of the MaxEnt
IRL loss with respect to the costmap is D_E - D_L (Wulfmeier et al. 2015, with cost = -reward):
descending it lowers the cost where the expert drove more than the learner and raises it where
the learner drove more than the expert.
"""

from __future__ import annotations

import torch

from riskmap.grid import GridSpec


def state_visitation(
    trajectories: torch.Tensor,
    grid: GridSpec,
    weights: torch.Tensor | None = None,
    per_metre: bool = False,
) -> torch.Tensor:
    """Visitation [B, nx, ny] of trajectories [B, K, T, S] (S >= 2, xy first) with weights [B, K].

    weights None means 1 for every sample (the expert). per_metre: each step also weighs its
    speed (column 3, S >= 4), the derivative of a cost paid per metre
    (``MPPIConfig.cost_per_metre``) with respect to its cell, so D counts distance, not time.
    Each row sums to 1, or is 0 when no step of that problem lies on the map.
    """
    if trajectories.ndim != 4 or trajectories.shape[-1] < 2:
        raise ValueError(
            f"trajectories must have shape [B, K, T, S>=2], got {tuple(trajectories.shape)}"
        )
    B, K, T = trajectories.shape[:3]
    if weights is None:
        weights = torch.ones(B, K, dtype=trajectories.dtype, device=trajectories.device)
    if tuple(weights.shape) != (B, K):
        raise ValueError(f"weights must have shape [B, K] = {(B, K)}, got {tuple(weights.shape)}")
    flat = grid.flat_index(trajectories[..., :2])  # [B, K, T], -1 off the map
    on_map = flat >= 0
    step_weight = torch.where(on_map, weights[:, :, None].expand(B, K, T), 0.0)
    if per_metre:
        if trajectories.shape[-1] < 4:
            raise ValueError("per_metre needs states with the speed in column 3 (S >= 4)")
        step_weight = step_weight * trajectories[..., 3].to(step_weight.dtype)  # [B, K, T]
    problem = torch.arange(B, device=flat.device)[:, None, None]
    index = (problem * grid.num_cells + flat.clamp(min=0)).reshape(-1)  # [B*K*T]
    counts = torch.zeros(B * grid.num_cells, dtype=weights.dtype, device=weights.device)
    counts.index_add_(0, index, step_weight.reshape(-1).to(weights.dtype))
    counts = counts.reshape(B, *grid.shape)
    total = counts.sum(dim=(1, 2), keepdim=True)
    return torch.where(total > 0, counts / total.clamp(min=torch.finfo(counts.dtype).tiny), 0.0)


def maxent_costmap_gradient(expert: torch.Tensor, learner: torch.Tensor) -> torch.Tensor:
    """dLoss/dcostmap = D_E - D_L, both [B, nx, ny] visitations; returns [B, nx, ny]."""
    if expert.shape != learner.shape:
        raise ValueError(
            f"expert and learner visitations differ in shape: {tuple(expert.shape)} vs "
            f"{tuple(learner.shape)}"
        )
    return expert - learner
