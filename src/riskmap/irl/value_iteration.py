"""The value-iteration MaxEnt IRL baseline (Ziebart et al. 2008; Wulfmeier et al. 2015).

The MDP the paper replaces: states are the map's cells, actions the 8 moves to a neighbouring
cell, a move into cell s' costs length(a) [cells] x C[s'], the goal cell is absorbing, moves off
the map are not allowed. Soft value iteration (``soft_value_iteration``) gives the MaxEnt policy
pi(a | s) = exp(Q(s, a) - V(s)), V(s) = logsumexp_a Q(s, a), Q(s, a) = -cost(s, a) + V(s');
a forward pass (``expected_visitation``) propagates the start's probability mass through it for a
fixed number of steps, absorbing it at the goal. Unlike MPPI on the bicycle model it knows
nothing of the vehicle's heading, speed or turning radius (paper Table II: "kinematics: no").
All maps are [nx, ny] torch tensors; cells are (ix, iy) as everywhere in riskmap.
"""

from __future__ import annotations

import math

import torch

from riskmap.grid import GridSpec

MOVES: tuple[tuple[int, int], ...] = (
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, -1),
    (0, 1),
    (1, -1),
    (1, 0),
    (1, 1),
)
"""The 8 actions as (d_ix, d_iy)."""
MOVE_LENGTHS = torch.tensor([math.hypot(di, dj) for di, dj in MOVES])
"""Length of each move [cells]."""


def _shift(values: torch.Tensor, di: int, dj: int, fill: float) -> torch.Tensor:
    """out[i, j] = values[i + di, j + dj] (fill where that lies off the map)."""
    out = torch.full_like(values, fill)
    nx, ny = values.shape
    out[max(0, -di) : nx - max(0, di), max(0, -dj) : ny - max(0, dj)] = values[
        max(0, di) : nx - max(0, -di), max(0, dj) : ny - max(0, -dj)
    ]
    return out


def soft_value_iteration(
    costmap: torch.Tensor, goal: tuple[int, int], iterations: int
) -> torch.Tensor:
    """Log-policy [8, nx, ny] (log pi(a | s), -inf for moves off the map) toward the goal cell."""
    if costmap.ndim != 2:
        raise ValueError(f"costmap must have shape [nx, ny], got {tuple(costmap.shape)}")
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    lengths = MOVE_LENGTHS.to(costmap)
    step_cost = torch.stack(
        [lengths[a] * _shift(costmap, di, dj, math.inf) for a, (di, dj) in enumerate(MOVES)]
    )  # [8, nx, ny]: cost of taking move a from each cell
    value = torch.full_like(costmap, -1e9)
    value[goal] = 0.0
    for _ in range(iterations):
        q = -step_cost + torch.stack([_shift(value, di, dj, -math.inf) for di, dj in MOVES])
        value = torch.logsumexp(q, dim=0)
        value[goal] = 0.0
    q = -step_cost + torch.stack([_shift(value, di, dj, -math.inf) for di, dj in MOVES])
    return q - torch.logsumexp(q, dim=0, keepdim=True)


def expected_visitation(
    log_policy: torch.Tensor, start: tuple[int, int], goal: tuple[int, int], steps: int
) -> torch.Tensor:
    """Visitation [nx, ny] of the policy from start over ``steps`` moves, normalized to sum 1.

    Mass reaching the goal is counted there once and then absorbed.
    """
    policy = log_policy.exp()  # [8, nx, ny]
    occupancy = torch.zeros_like(policy[0])
    occupancy[start] = 1.0
    total = occupancy.clone()
    for _ in range(steps):
        moved = torch.zeros_like(occupancy)
        for a, (di, dj) in enumerate(MOVES):
            # mass in (i, j) moving by (di, dj) lands in (i + di, j + dj)
            moved += _shift(policy[a] * occupancy, -di, -dj, 0.0)
        total += moved
        moved[goal] = 0.0  # absorbed
        occupancy = moved
    return total / total.sum()


def grid_visitation(
    costmaps: torch.Tensor, grid: GridSpec, x0: torch.Tensor, goal: torch.Tensor, iterations: int
) -> torch.Tensor:
    """The baseline's learner visitation [B, nx, ny] on costmaps [B, nx, ny]: the MaxEnt policy
    from x0 [B, >=2]'s cell to goal [B, >=2]'s (both clamped onto the map), ``iterations``
    sweeps and steps."""
    cells = grid.world_to_cell(torch.cat([x0[:, :2], goal[:, :2]]))
    nx, ny = grid.shape
    cells[..., 0].clamp_(0, nx - 1)
    cells[..., 1].clamp_(0, ny - 1)
    B = x0.shape[0]
    visits = []
    for b in range(B):
        start = (int(cells[b, 0]), int(cells[b, 1]))
        target = (int(cells[B + b, 0]), int(cells[B + b, 1]))
        log_policy = soft_value_iteration(costmaps[b].double(), target, iterations)
        visits.append(expected_visitation(log_policy, start, target, steps=iterations))
    return torch.stack(visits)
