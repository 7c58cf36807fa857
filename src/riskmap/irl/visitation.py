"""State visitation frequencies (the paper's Algorithm 1) and the MaxEnt IRL costmap gradient.

D[b, ix, iy] = sum over samples k and steps t of w[b, k] [cell(x_{b,k,t}) = (ix, iy)], normalized
to sum to 1 over the map. Cells by ``GridSpec.world_to_cell`` (floor); steps off the map are
dropped before normalizing (the authors' code truncates toward zero instead, which counts points
up to a cell below the low edge as inside). A problem with no step on the map gets D = 0.

The expert's visitation is the same with one trajectory of weight 1. The gradient of the MaxEnt
IRL loss with respect to the costmap is D_E - D_L (Wulfmeier et al. 2015, with cost = -reward):
descending it lowers the cost where the expert drove more than the learner and raises it where
the learner drove more than the expert.

On the CPU the counts come from one compiled kernel (``_count_kernel``, the problems in
parallel: each step's cell, read in MPPI's storage order, then the weighted counts), which adds
the same numbers in the same order as torch's ``index_add_`` over the flattened [B, K, T] steps,
so the visitation is bit for bit the one ``torch_state_visitation`` computes (tested), in about
1/8 of its time (a batch of 12, K 2048, T 75, 1 thread: 9.4 ms against 82 ms; it was 5.7-6.7 ms
of a 38-43 ms training sample, issue 18). Other devices run ``torch_state_visitation``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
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
    Each row sums to 1, or is 0 when no step of that problem lies on the map. The compiled CPU
    pass counts time; per_metre (opt-in) and other devices run ``torch_state_visitation``.
    """
    weights = _checked_weights(trajectories, weights)
    if per_metre or trajectories.device.type != "cpu" or weights.device.type != "cpu":
        return torch_state_visitation(trajectories, grid, weights, per_metre)
    B = trajectories.shape[0]
    xy = trajectories.detach()[..., :2].numpy()  # [B, K, T, 2], any strides (no copy)
    w = weights.detach().numpy()
    counts = np.zeros((B, grid.num_cells), dtype=w.dtype)
    origin_zero = grid.origin == (0.0, 0.0)
    # torch's world_to_cell divides in the points' dtype in a grid's own frame, else in float64
    res = np.array([grid.resolution], dtype=xy.dtype if origin_zero else np.float64)
    origin = np.array(grid.origin, dtype=np.float64)
    _count_kernel(xy, w, origin_zero, origin, res, grid.shape[0], grid.shape[1], counts)
    return _normalized(torch.from_numpy(counts).reshape(B, *grid.shape))


def torch_state_visitation(
    trajectories: torch.Tensor,
    grid: GridSpec,
    weights: torch.Tensor | None = None,
    per_metre: bool = False,
) -> torch.Tensor:
    """``state_visitation`` in torch operations (any device; the CPU's reference)."""
    weights = _checked_weights(trajectories, weights)
    B, K, T = trajectories.shape[:3]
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
    return _normalized(counts.reshape(B, *grid.shape))


def maxent_costmap_gradient(expert: torch.Tensor, learner: torch.Tensor) -> torch.Tensor:
    """dLoss/dcostmap = D_E - D_L, both [B, nx, ny] visitations; returns [B, nx, ny]."""
    if expert.shape != learner.shape:
        raise ValueError(
            f"expert and learner visitations differ in shape: {tuple(expert.shape)} vs "
            f"{tuple(learner.shape)}"
        )
    return expert - learner


def _checked_weights(trajectories: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
    """The weights [B, K] (ones for None) after checking both shapes."""
    if trajectories.ndim != 4 or trajectories.shape[-1] < 2:
        raise ValueError(
            f"trajectories must have shape [B, K, T, S>=2], got {tuple(trajectories.shape)}"
        )
    B, K = trajectories.shape[:2]
    if weights is None:
        return torch.ones(B, K, dtype=trajectories.dtype, device=trajectories.device)
    if tuple(weights.shape) != (B, K):
        raise ValueError(f"weights must have shape [B, K] = {(B, K)}, got {tuple(weights.shape)}")
    return weights


def _normalized(counts: torch.Tensor) -> torch.Tensor:
    """Counts [B, nx, ny] -> each problem's counts over their sum (0 where the sum is 0)."""
    total = counts.sum(dim=(1, 2), keepdim=True)
    return torch.where(total > 0, counts / total.clamp(min=torch.finfo(counts.dtype).tiny), 0.0)


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _count_kernel(
    xy: np.ndarray,
    weights: np.ndarray,
    origin_zero: bool,
    origin: np.ndarray,
    res: np.ndarray,
    nx: int,
    ny: int,
    counts: np.ndarray,
) -> None:
    """counts [B, nx*ny] += weights [B, K] over the cells of xy [B, K, T, 2] [m] on the map.

    A cell is floor(xy / res[0]) in xy's dtype when ``origin_zero``, else floor((xy - origin)
    / res[0]) in float64 (``GridSpec.world_to_cell``); a step is on the map when 0 <= ix < nx
    and 0 <= iy < ny (NaN never is). Each problem's steps are added in (k, t) order, as torch's
    ``index_add_`` adds them; the problems run in parallel (disjoint rows).
    """
    B, K, T = xy.shape[0], xy.shape[1], xy.shape[2]
    r = res[0]
    ox, oy = origin[0], origin[1]
    for b in numba.prange(B):
        # cells first, steps outer: MPPI stores samples [B, T, 5, K], so k is the fast axis
        cell = np.empty((K, T), dtype=np.int64)
        for t in range(T):
            for k in range(K):
                if origin_zero:
                    fx = xy[b, k, t, 0] / r
                    fy = xy[b, k, t, 1] / r
                else:
                    fx = (np.float64(xy[b, k, t, 0]) - ox) / r
                    fy = (np.float64(xy[b, k, t, 1]) - oy) / r
                on_map = fx >= 0 and fx < nx and fy >= 0 and fy < ny
                cell[k, t] = math.floor(fx) * ny + math.floor(fy) if on_map else -1
        for k in range(K):  # then the sums in index_add_'s order
            w = weights[b, k]
            for t in range(T):
                if cell[k, t] >= 0:
                    counts[b, cell[k, t]] += w
