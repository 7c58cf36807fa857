"""The supervised ceiling: a per-cell regressor fit on a training split's *true* cost.

IRL never sees the truth; this does, so it is no competitor of the learned costmaps. It says how
much of the true cost the features of one cell can express: Table I's "supervised (ceiling, sees
the truth)" row (``riskmap.costmaps.registry.SUPERVISED_LABEL``).

Training cells are the interior cells (``border_cells`` left out, every ``cell_stride``-th cell)
of every training sample; the input is the cell's standardized features (the training split's
statistics), the target its true cost (lethal cells included, at their cost). Two kinds:

- ``"mlp"`` (the default): a per-cell multilayer perceptron (C -> hidden -> hidden -> 1, ReLU)
  trained with an MSE loss by Adam on minibatches of cells drawn from a seeded generator: the
  same input as the networks, no neighbours, as flexible as one cell's features allow. On the
  demo split it ranks cells better than ridge (Spearman 0.38 vs 0.32 over 49 test samples), so
  ridge would understate the ceiling. Deterministic for a seed (fit on one thread); seconds.
- ``"ridge"``: ridge regression on a degree-2 polynomial of the features (1, x_i, x_i x_j for
  i <= j: 91 terms for 12 layers) in closed form, w = (X^T X + ridge * M * I')^{-1} X^T y, with M
  the number of cells and I' the identity without the intercept. No seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from riskmap.costmaps.costmapper import Costmapper
from riskmap.data.normalization import NormalizationStats

SUPERVISED_KINDS = ("mlp", "ridge")
"""What ``SupervisedConfig.kind`` accepts."""


@dataclass(frozen=True)
class SupervisedConfig:
    """The per-cell regressor of the supervised ceiling."""

    kind: str = "mlp"
    """``"mlp"`` (per-cell perceptron, MSE) or ``"ridge"`` (closed-form polynomial ridge)."""
    hidden: int = 32
    """Units of each of the MLP's two hidden layers."""
    steps: int = 600
    """Adam steps of the MLP."""
    batch_cells: int = 8192
    """Cells per MLP step, drawn with replacement from the training cells."""
    learning_rate: float = 1e-2
    """Adam's step size for the MLP."""
    seed: int = 0
    """Seeds the MLP's initialization and minibatches."""
    degree: int = 2
    """Polynomial degree of the standardized features: 1 (linear) or 2 (with products)."""
    ridge: float = 1e-3
    """Ridge penalty per training cell (dimensionless; the intercept is not penalized)."""
    border_cells: int = 10
    """Cells left out on each side of each training map (as the normalization does) [cells]."""
    cell_stride: int = 2
    """Every cell_stride-th cell along each axis is a training cell [cells]."""

    def __post_init__(self) -> None:
        if self.kind not in SUPERVISED_KINDS:
            raise ValueError(f"kind must be one of {SUPERVISED_KINDS}, got {self.kind!r}")
        if min(self.hidden, self.steps, self.batch_cells) < 1 or not self.learning_rate > 0:
            raise ValueError(
                f"hidden, steps, batch_cells must be >= 1 and learning_rate > 0, got "
                f"{self.hidden}, {self.steps}, {self.batch_cells}, {self.learning_rate}"
            )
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
    method = "supervised"

    def __init__(
        self,
        stats: NormalizationStats,
        config: SupervisedConfig,
        weights: np.ndarray | None = None,
        mlp: torch.nn.Module | None = None,
    ) -> None:
        if (weights is None) == (mlp is None):
            raise ValueError("SupervisedCostmapper needs exactly one of weights (ridge) or mlp")
        self.weights = (
            torch.as_tensor(np.asarray(weights, dtype=np.float64)) if weights is not None else None
        )  # [M]
        self.mlp = mlp.eval() if mlp is not None else None
        self.stats = stats
        self.config = config

    @torch.no_grad()
    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        x = self.stats.apply(features).permute(0, 2, 3, 1)  # [B, nx, ny, C]
        if self.mlp is not None:
            cost = self.mlp(x)[..., 0]  # [B, nx, ny]
        else:
            assert self.weights is not None
            cost = polynomial_terms(x.double(), self.config.degree) @ self.weights  # [B, nx, ny]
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
    x, y = _training_cells(samples, stats, config)  # [N, C], [N]
    if config.kind == "mlp":
        return SupervisedCostmapper(stats, config, mlp=_fit_mlp(x, y, config))
    terms = polynomial_terms(x.double(), config.degree)  # [N, M]
    gram = terms.T @ terms  # [M, M]
    penalty = torch.eye(gram.shape[0], dtype=torch.float64) * config.ridge * terms.shape[0]
    penalty[0, 0] = 0.0  # the intercept
    weights = torch.linalg.solve(gram + penalty, terms.T @ y.double())  # [M]
    return SupervisedCostmapper(stats, config, weights=weights.numpy())


def _training_cells(
    samples: list[tuple[torch.Tensor, torch.Tensor]],
    stats: NormalizationStats,
    config: SupervisedConfig,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(standardized features [N, C], true cost [N]) of the training cells, float32."""
    if not samples:
        raise ValueError("fit_supervised needs at least one (features, truth cost) pair")
    b, s = config.border_cells, config.cell_stride
    inputs, targets = [], []
    for features, truth in samples:
        _, nx, ny = features.shape
        if 2 * b >= min(nx, ny):
            raise ValueError(f"a {nx} x {ny} map has no interior inside a {b}-cell border")
        x = stats.apply(features[None])[0]  # [C, nx, ny]
        inputs.append(x[:, b : nx - b : s, b : ny - b : s].reshape(x.shape[0], -1).T)  # [N_i, C]
        cost = torch.as_tensor(truth, dtype=torch.float32)
        targets.append(cost[b : nx - b : s, b : ny - b : s].reshape(-1))  # [N_i]
    return torch.cat(inputs), torch.cat(targets)


def _fit_mlp(x: torch.Tensor, y: torch.Tensor, config: SupervisedConfig) -> torch.nn.Module:
    """The per-cell MLP trained with MSE: x [N, C], y [N].

    On one torch thread (restored after): its matrices are small, so a second thread only
    contends (9x slower measured on a loaded 2-core machine), and the fit does not depend on the
    caller's thread count.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _train_mlp(x, y, config)
    finally:
        torch.set_num_threads(threads)


def _train_mlp(x: torch.Tensor, y: torch.Tensor, config: SupervisedConfig) -> torch.nn.Module:
    generator = torch.Generator().manual_seed(config.seed)
    torch.manual_seed(config.seed)
    hidden = config.hidden
    mlp = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], hidden),
        torch.nn.ReLU(),
        torch.nn.Linear(hidden, hidden),
        torch.nn.ReLU(),
        torch.nn.Linear(hidden, 1),
    )
    optimizer = torch.optim.Adam(mlp.parameters(), lr=config.learning_rate)
    for _ in range(config.steps):
        rows = torch.randint(0, x.shape[0], (config.batch_cells,), generator=generator)
        loss = ((mlp(x[rows])[:, 0] - y[rows]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return mlp


__all__ = [
    "SUPERVISED_KINDS",
    "SupervisedConfig",
    "SupervisedCostmapper",
    "fit_supervised",
    "polynomial_terms",
]
