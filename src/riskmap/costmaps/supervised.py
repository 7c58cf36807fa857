"""The supervised ceiling: a per-cell regressor fit on a training split's *true* cost.

IRL never sees the truth; this does, so it is no competitor of the learned costmaps. It says how
much of the true cost the features of one cell can express: Table I's "supervised (ceiling, sees
the truth)" row (``riskmap.eval.tables.SUPERVISED_LABEL``).

The model: ridge regression of the true cost on a degree-2 polynomial of the standardized
features of the cell (1, x_i, x_i x_j for i <= j: 91 terms for 12 layers), fit in closed form,
    w = (X^T X + ridge * M * I')^{-1} X^T y,
over the interior cells (``border_cells`` left out, every ``cell_stride``-th cell) of every
training sample, with M the number of cells and I' the identity without the intercept. It is
deterministic (no seed) and takes seconds. Degree 2 lets it express interactions such as tall
*and* dense (grass) against tall and sparse (an obstacle) that a linear model cannot; it sees no
neighbouring cells, unlike the resnet approximators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from riskmap.costmaps.costmapper import Costmapper
from riskmap.data.normalization import NormalizationStats


@dataclass(frozen=True)
class SupervisedConfig:
    """The per-cell ridge regression of the supervised ceiling."""

    degree: int = 2
    """Polynomial degree of the standardized features: 1 (linear) or 2 (with products)."""
    ridge: float = 1e-3
    """Ridge penalty per training cell (dimensionless; the intercept is not penalized)."""
    border_cells: int = 10
    """Cells left out on each side of each training map (as the normalization does) [cells]."""
    cell_stride: int = 2
    """Every cell_stride-th cell along each axis is a training cell [cells]."""

    def __post_init__(self) -> None:
        if self.degree not in (1, 2):
            raise ValueError(f"degree must be 1 or 2, got {self.degree!r}")
        if not self.ridge >= 0.0:
            raise ValueError(f"ridge must be >= 0, got {self.ridge!r}")
        if self.border_cells < 0 or self.cell_stride < 1:
            raise ValueError(
                f"border_cells must be >= 0 and cell_stride >= 1, got {self.border_cells}, "
                f"{self.cell_stride}"
            )


def polynomial_terms(features: torch.Tensor, degree: int) -> torch.Tensor:
    """features [..., C] -> [..., M]: 1, x_i, and for degree 2 x_i x_j (i <= j)."""
    ones = torch.ones_like(features[..., :1])
    terms = [ones, features]
    if degree == 2:
        i, j = torch.triu_indices(features.shape[-1], features.shape[-1])
        terms.append(features[..., i] * features[..., j])  # [..., C (C + 1) / 2]
    return torch.cat(terms, dim=-1)


class SupervisedCostmapper(Costmapper):
    """Raw features -> the fitted per-cell cost (clamped at 0)."""

    name = "supervised"

    def __init__(
        self, weights: np.ndarray, stats: NormalizationStats, config: SupervisedConfig
    ) -> None:
        self.weights = torch.as_tensor(np.asarray(weights, dtype=np.float64))  # [M]
        self.stats = stats
        self.config = config

    def costmap(
        self, features: torch.Tensor, nu: float = 0.0, truth: torch.Tensor | None = None
    ) -> torch.Tensor:
        x = self.stats.apply(features).to(torch.float64).permute(0, 2, 3, 1)  # [B, nx, ny, C]
        cost = polynomial_terms(x, self.config.degree) @ self.weights  # [B, nx, ny]
        return cost.clamp_min(0.0).to(torch.float32)


def fit_supervised(
    samples: list[tuple[torch.Tensor, torch.Tensor]],
    stats: NormalizationStats,
    config: SupervisedConfig | None = None,
) -> SupervisedCostmapper:
    """Fit the ceiling on (raw features [C, nx, ny], true cost [nx, ny]) pairs of a training split.

    ValueError for no samples or maps too small for the border.
    """
    config = config or SupervisedConfig()
    if not samples:
        raise ValueError("fit_supervised needs at least one (features, truth cost) pair")
    gram: torch.Tensor | None = None
    moment: torch.Tensor | None = None
    cells = 0
    b, s = config.border_cells, config.cell_stride
    for features, truth in samples:
        _, nx, ny = features.shape
        if 2 * b >= min(nx, ny):
            raise ValueError(f"a {nx} x {ny} map has no interior inside a {b}-cell border")
        x = stats.apply(features[None])[0].to(torch.float64)  # [C, nx, ny]
        x = x[:, b : nx - b : s, b : ny - b : s].reshape(x.shape[0], -1).T  # [N, C]
        y = torch.as_tensor(truth, dtype=torch.float64)[b : nx - b : s, b : ny - b : s]
        terms = polynomial_terms(x, config.degree)  # [N, M]
        gram = terms.T @ terms if gram is None else gram + terms.T @ terms  # [M, M]
        part = terms.T @ y.reshape(-1)  # [M]
        moment = part if moment is None else moment + part
        cells += terms.shape[0]
    assert gram is not None and moment is not None
    penalty = torch.eye(gram.shape[0], dtype=torch.float64) * config.ridge * cells
    penalty[0, 0] = 0.0  # the intercept
    weights = torch.linalg.solve(gram + penalty, moment)  # [M]
    return SupervisedCostmapper(weights.numpy(), stats, config)


__all__ = [
    "SupervisedConfig",
    "SupervisedCostmapper",
    "fit_supervised",
    "polynomial_terms",
]
