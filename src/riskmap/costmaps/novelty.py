"""How far a cell's features lie outside the training split's, for a prior that disagrees there.

Why (measured, README "Ensembles and uncertainty"): a trained ensemble's member std follows how
well a cell was observed, not its terrain. 73% of the cells of a map are unknown (one feature
vector, the most common one), so the per-map median anchor sets every member's zero at its cost
there and a cell's spread is how far its features are from "unknown": highest near the scan
origin (known-cell std 0.23 within 5 m, 0.15 at 30-40 m) and no higher on novel rubble than on
familiar known cells (0.90 times). Nothing in training makes the members differ where the data
ends.

The novelty score ``n(x)`` of a cell [standardized units, >= 0] is its distance to the nearest of
K centroids of the training cells' features, minus that centroid's radius (a quantile of its
training cells' distances), floored at 0: 0 inside the training cloud, growing off it. The
features it reads are the standardized ones the network reads, with the four absolute height
layers made relative to the terrain and the terrain itself dropped (``novelty_basis``): heights
above the vehicle's z move with the hills, so per cell an absolute height 2 standard deviations
up is a hillside as often as a heap of stones (measured: with absolute heights rubble read *less*
novel than familiar known cells, 0.02 against 0.07; terrain-relative, 3.7 times more). Each
derived feature is standardized again by its training mean and std (folded into ``basis``).

``NoveltyPrior`` holds the fitted score as buffers (saved in the checkpoint with the network)
and each member's fixed slope ``s_e`` (zero mean, unit population std over the members, so the
mean over members of ``s_e n(x)`` is 0 at every cell and nu = 0 fuses what the trainable nets
alone give, up to the anchor). The ensemble adds ``novelty_scale * s_e * n(x)`` to member e's
costmap after the activation; CVaR_nu then adds ``novelty_scale * n(x)`` times the nu-tail mean
of the slopes: a novelty premium at nu > 0, a discount at nu < 0.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from scipy import stats as scipy_stats
from torch import nn

from riskmap.data.normalization import DEFAULT_BORDER_CELLS

RELATIVE_HEIGHTS: tuple[str, ...] = ("height_low", "height_mean", "height_high", "height_max")
"""Height layers the score reads relative to ``TERRAIN_LAYER`` [m above the terrain]."""
TERRAIN_LAYER = "terrain"
"""The layer the heights are made relative to (itself left out of the score)."""
KMEANS_ITERATIONS = 25
"""Lloyd iterations of the centroid fit."""
FIT_CELLS = 40_000
"""Training cells (at most) the centroids are fitted to, drawn evenly from the training maps."""


def novelty_basis(
    feature_names: Sequence[str], std: Sequence[float] | None
) -> tuple[np.ndarray, np.ndarray]:
    """The linear map from standardized features to the score's raw features: (A [C, C], b [C]).

    derived = A z + b. With ``std`` (the training split's per-channel std [feature units]) and
    the riskmap height layers present, row i of a height layer in ``RELATIVE_HEIGHTS`` reads
    (z_i std_i - z_t std_t), the height above the terrain up to a constant [m]; the terrain's
    row is 0 (left out); every other row is the identity. Without ``std``: the identity.
    """
    names = list(feature_names)
    C = len(names)
    A = np.eye(C)
    if std is not None and TERRAIN_LAYER in names:
        if len(std) != C:
            raise ValueError(f"std must have one entry per feature ({C}), got {len(std)}")
        t = names.index(TERRAIN_LAYER)
        for name in RELATIVE_HEIGHTS:
            if name in names:
                i = names.index(name)
                A[i, i] = std[i]
                A[i, t] = -std[t]
        A[t] = 0.0
    return A, np.zeros(C)


def kmeans(cells: np.ndarray, k: int, seed: int) -> np.ndarray:
    """Centroids [k, D] of cells [n, D] (float64) by Lloyd's algorithm from k distinct cells
    drawn at random (seeded); an empty cluster keeps its centroid. k is capped at the number of
    distinct cells. (A farthest-point start, which spends centroids on the cloud's outliers,
    scored rubble lower: README.)"""
    if cells.ndim != 2 or len(cells) == 0:
        raise ValueError(f"cells must be [n >= 1, D], got shape {cells.shape}")
    x = torch.from_numpy(np.asarray(cells, dtype=np.float64))
    distinct = np.unique(np.asarray(cells, dtype=np.float64), axis=0)
    rng = np.random.default_rng(seed)
    start = distinct[rng.choice(len(distinct), min(int(k), len(distinct)), replace=False)]
    centroids = torch.from_numpy(start)  # [k, D]
    for _ in range(KMEANS_ITERATIONS):
        nearest = torch.cdist(x, centroids).argmin(1)  # [n]
        for j in range(len(centroids)):
            own = x[nearest == j]
            if len(own):
                centroids[j] = own.mean(0)
    return centroids.numpy()


def member_slopes(members: int, seed: int) -> np.ndarray:
    """Each member's fixed slope s [E]: the E normal quantiles Phi^-1((e + 1/2) / E), scaled to
    population std 1 (mean 0 by symmetry), in a seeded order. E = 1: [0] (no disagreement)."""
    if members < 1:
        raise ValueError(f"members must be >= 1, got {members}")
    if members == 1:
        return np.zeros(1)
    q = scipy_stats.norm.ppf((np.arange(members) + 0.5) / members)
    q = q / q.std()
    return q[np.random.default_rng(seed).permutation(members)]


class NoveltyPrior(nn.Module):
    """The novelty score n(x) and the members' slopes, as buffers (see the module docstring).

    Built empty (``fitted`` False: n = 0 everywhere) with the sizes a checkpoint's buffers have;
    ``fit`` sets them from training cells, ``load_state_dict`` from a checkpoint.
    """

    def __init__(self, in_channels: int, members: int, centroids: int, quantile: float) -> None:
        super().__init__()
        self.quantile = float(quantile)
        self.register_buffer("basis", torch.eye(in_channels))  # [C, C]
        self.register_buffer("shift", torch.zeros(in_channels))  # [C]
        self.register_buffer("centroids", torch.zeros(centroids, in_channels))  # [K, C]
        self.register_buffer("radius", torch.zeros(centroids))  # [K]
        self.register_buffer("slopes", torch.zeros(members))  # [E]
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    basis: torch.Tensor
    shift: torch.Tensor
    centroids: torch.Tensor
    radius: torch.Tensor
    slopes: torch.Tensor
    fitted: torch.Tensor

    def fit(
        self,
        cells: np.ndarray,
        feature_names: Sequence[str],
        std: Sequence[float] | None,
        seed: int,
    ) -> None:
        """Fit to training cells' standardized features [n, C] (float), seeded.

        The raw score features ``novelty_basis`` gives are standardized by their mean and std
        over the cells (a constant row keeps std 1) and folded into ``basis``/``shift``; then
        K-means centroids and, per centroid, the ``quantile`` of its cells' distances.
        """
        C = self.basis.shape[0]
        x = np.asarray(cells, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != C or len(x) == 0:
            raise ValueError(f"cells must be [n >= 1, C={C}], got shape {x.shape}")
        A, b = novelty_basis(feature_names, std)
        derived = x @ A.T + b  # [n, C]
        mean, spread = derived.mean(0), derived.std(0)
        spread = np.where(spread < 1e-9, 1.0, spread)
        A, b = A / spread[:, None], (b - mean) / spread
        derived = (derived - mean) / spread
        centroids = kmeans(derived, self.centroids.shape[0], seed)
        distance = torch.cdist(torch.from_numpy(derived), torch.from_numpy(centroids))  # [n, K]
        nearest, dmin = distance.argmin(1).numpy(), distance.min(1).values.numpy()
        radius = np.zeros(self.centroids.shape[0])
        for j in range(len(centroids)):
            own = dmin[nearest == j]
            radius[j] = np.quantile(own, self.quantile) if len(own) else 0.0
        full = np.zeros(tuple(self.centroids.shape))
        full[: len(centroids)] = centroids
        if len(centroids) < len(full):  # fewer cells than centroids: repeat the first
            full[len(centroids) :] = centroids[0]
            radius[len(centroids) :] = radius[0]
        dtype = self.basis.dtype
        self.basis.copy_(torch.as_tensor(A, dtype=dtype))
        self.shift.copy_(torch.as_tensor(b, dtype=dtype))
        self.centroids.copy_(torch.as_tensor(full, dtype=dtype))
        self.radius.copy_(torch.as_tensor(radius, dtype=dtype))
        self.slopes.copy_(torch.as_tensor(member_slopes(len(self.slopes), seed), dtype=dtype))
        self.fitted.fill_(True)

    @torch.no_grad()
    def score(self, features: torch.Tensor) -> torch.Tensor:
        """Standardized features [B, C, nx, ny] -> n(x) [B, nx, ny] [standardized units, >= 0]."""
        B, C, nx, ny = features.shape
        cells = features.permute(0, 2, 3, 1).reshape(B * nx * ny, C)  # [B*nx*ny, C]
        derived = torch.addmm(self.shift, cells, self.basis.T)
        excess = torch.cdist(derived, self.centroids) - self.radius  # [B*nx*ny, K]
        score = excess.min(1).values.clamp_(min=0.0)
        return score.reshape(B, nx, ny) * self.fitted.to(score.dtype)

    def offsets(self, features: torch.Tensor, scale: float) -> torch.Tensor:
        """scale * s_e * n(x): features [B, C, nx, ny] -> [B, E, nx, ny] (no gradient)."""
        return scale * self.slopes[None, :, None, None] * self.score(features)[:, None]


def training_cells(maps: Iterable[np.ndarray], num_maps: int, border: int, seed: int) -> np.ndarray:
    """Up to ``FIT_CELLS`` interior cells of standardized maps [C, nx, ny] -> [n, C] float64:
    ceil(FIT_CELLS / num_maps) cells per map, drawn without replacement (seeded), the
    ``border``-cell frame of each map left out."""
    per_map = -(-FIT_CELLS // max(num_maps, 1))
    rng = np.random.default_rng(seed)
    chosen = []
    for features in maps:
        f = np.asarray(features, dtype=np.float64)
        C, nx, ny = f.shape
        inner = f[:, border : nx - border, border : ny - border].reshape(C, -1).T  # [n, C]
        if len(inner) == 0:
            continue
        take = rng.choice(len(inner), min(per_map, len(inner)), replace=False)
        chosen.append(inner[take])
    if not chosen:
        raise ValueError("no training map has interior cells to fit the novelty score to")
    return np.concatenate(chosen)


def fit_once(net: Any, samples: Any, feature_names: Sequence[str], seed: int) -> None:
    """Fit ``net``'s novelty prior to training ``samples`` unless it has none or is fitted.

    samples: indexable, each a ``DrivingItem`` or a dict with standardized ``features``
    [C, nx, ny]; heights are read relative to the terrain where ``samples`` carries its
    normalization ``stats`` (a ``DrivingDataset`` does). Cells: ``training_cells`` (the
    normalization's border left out), seeded by ``seed``.
    """
    novelty = getattr(net, "novelty", None)
    if novelty is None or bool(novelty.fitted):
        return
    stats = getattr(samples, "stats", None)
    maps = (_features_of(samples[i]) for i in range(len(samples)))
    cells = training_cells(maps, len(samples), DEFAULT_BORDER_CELLS, seed)
    net.fit_novelty(cells, feature_names, None if stats is None else stats.std, seed)


def _features_of(sample: Any) -> np.ndarray:
    """A sample's standardized features [C, nx, ny] (a ``DrivingItem`` or a dict with them)."""
    return np.asarray(sample["features"] if isinstance(sample, Mapping) else sample.features)
