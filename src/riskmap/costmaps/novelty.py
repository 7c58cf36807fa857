"""How far a cell's features lie outside the training split's, for a prior that disagrees there.

Why (measured, README "Ensembles and uncertainty"): a trained ensemble's member std follows how
well a cell was observed, not its terrain. 71% of a map's cells are unknown (one feature vector,
the most common one), so the per-map median anchor sets every member's zero at its cost there;
a known cell among unknown ones (far from the scan origin) reads them in its 7 x 7 receptive
field and stays near that anchor. Known-cell std falls from 0.25 within 5 m to 0.17 at 30-40 m,
and is no higher on novel rubble than on familiar known cells (0.96 times). Nothing in training
makes the members differ where the data ends.

The novelty score ``n(x)`` of a cell [standardized units, >= 0] is its distance to the nearest of
K centroids of the training cells' features, minus that centroid's radius (a quantile of its
training cells' distances), floored at 0: 0 inside the training cloud, growing off it. The
features it reads are the standardized ones the network reads, with the four absolute height
layers made relative to the terrain and the terrain itself dropped (``novelty_basis``): heights
above the vehicle's z move with the hills, so per cell an absolute height 2 standard deviations
up is a hillside as often as a heap of stones (measured: with absolute heights rubble read *less*
novel than familiar known cells, 0.024 against 0.071). Each derived feature is standardized
again by its training mean and std. An unknown cell's height
layers are fill values (0 = the vehicle's z), so there the relative heights are set to 0 (else
they would read minus the terrain's elevation, and unknown hillsides would score novel), and
so they are where a height or the terrain is clipped (standardized beyond +-clip).

``NoveltyPrior`` holds the fitted score as buffers (saved in the checkpoint with the network)
and each member's fixed slope ``s_e`` (zero mean, unit population std over the members, so the
mean over members of ``s_e n(x)`` is 0 at every cell and nu = 0 fuses what the trainable nets
alone give, up to the anchor). The ensemble adds ``s_e * b(novelty_scale * n(x))`` to member
e's costmap after the activation, b the saturation at ``max_std`` (``bounded``); CVaR_nu then adds
``b(novelty_scale * n(x))`` times the nu-tail mean of the slopes: a novelty premium at nu > 0, a
discount at nu < 0.

With ``window`` w > 1 (``CostmapNetConfig.novelty_window``, default 3) the score a cell gets is
the mean of the per-cell scores over the *known* cells of its w x w neighbourhood
(``smooth_over_known``): per cell the score is speckle (a quarter of familiar known cells and a
third of rubble cells score > 0; per-class means within 10%), so a lone novel cell near the
scan origin no longer stands alone, a heap's occluded (unknown) cells take their visible
neighbours' score, and a cell with no known neighbour scores 0 (measured, README: held out the
spread ratio rises 1.41-1.51 -> 1.75-1.77, familiar unknown cells stay 3 to 4 times below
rubble's).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from scipy import stats as scipy_stats
from torch import nn

from riskmap.costmaps.distinct import distinct_columns
from riskmap.costmaps.distinct import distinct_rows as distinct_rows  # re-exported (was here)
from riskmap.data.normalization import DEFAULT_BORDER_CELLS, NormalizationStats

RELATIVE_HEIGHTS: tuple[str, ...] = ("height_low", "height_mean", "height_high", "height_max")
"""Height layers the score reads relative to ``TERRAIN_LAYER`` [m above the terrain]."""
TERRAIN_LAYER = "terrain"
"""The layer the heights are made relative to (itself left out of the score)."""
UNKNOWN_LAYER = "unknown"
"""The layer (1 = no point in the cell) that gates the relative heights."""
KMEANS_ITERATIONS = 25
"""Lloyd iterations of the centroid fit."""
SCORE_CHUNK = 1024
"""Most cells scored per matrix product: a [1024, K] float32 block (1 MB at K 256) stays in a
core's 2 MB L2 through the five passes over it (4096 did not: about 2x slower, the same bits)."""
SCORE_BLOCK_FLOATS = 262_144
"""A chunk's [rows, K] block holds at most this many floats (1 MB of float32): at K 1024, the
default, 256 rows (9.3 ms a map against 12.6-13.8 with 1024 rows, the same bits; 1 thread)."""


def score_chunk_rows(centroids: int) -> int:
    """Rows per chunk of ``NoveltyPrior.score``: ``SCORE_CHUNK``, fewer where K centroids would
    make the block exceed ``SCORE_BLOCK_FLOATS`` (at least 2: see ``_score_rows``)."""
    return max(2, min(SCORE_CHUNK, SCORE_BLOCK_FLOATS // max(int(centroids), 1)))


FIT_CELLS = 40_000
"""Training cells (at most) the centroids are fitted to, drawn evenly from the training maps."""


NOVELTY_OPTIONS: tuple[str, ...] = ("scale", "centroids", "quantile", "max_std", "window")
"""The prior's options in ``check_novelty_options``' order (``CostmapNetConfig.novelty_<name>``;
after the scale, ``NoveltyPrior``'s own arguments)."""


def check_novelty_options(
    scale: Any, centroids: Any, quantile: Any, max_std: Any, window: Any = 1
) -> None:
    """ValueError naming the first bad option of the prior (``CostmapNetConfig.novelty_*``):
    scale finite >= 0, centroids an integer >= 1, quantile in (0, 1], max_std finite > 0 or
    None, window an odd integer >= 1 [cells]."""

    def number(x: Any) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

    if not (number(scale) and 0.0 <= scale < 1e6):
        raise ValueError(f"novelty_scale must be a finite number >= 0, got {scale!r}")
    if isinstance(centroids, bool) or not (isinstance(centroids, int) and centroids >= 1):
        raise ValueError(f"novelty_centroids must be an integer >= 1, got {centroids!r}")
    if not (number(quantile) and 0 < quantile <= 1):
        raise ValueError(f"novelty_quantile must be in (0, 1], got {quantile!r}")
    if max_std is not None and not (number(max_std) and max_std > 0):
        raise ValueError(f"novelty_max_std must be a finite number > 0 or None, got {max_std!r}")
    if isinstance(window, bool) or not (isinstance(window, int) and window >= 1 and window % 2):
        raise ValueError(f"novelty_window must be an odd integer >= 1 [cells], got {window!r}")


def novelty_basis(
    feature_names: Sequence[str], stats: NormalizationStats | None
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """The score's raw features from standardized ones: (A [C, C], gated [C], unknown, below).

    raw = A z, then rows with ``gated`` = 1 set to 0 in unknown cells (z[unknown] >= below).
    With ``stats`` (the training split's) and the riskmap layers present, row i of a height layer
    in ``RELATIVE_HEIGHTS`` reads z_i std_i - z_t std_t, the height above the terrain up to a
    constant [m], gated (an unknown cell's heights are fill values, so there it would read the
    terrain's elevation); the terrain's row is 0 (left out); every other row is the identity.
    unknown: the index of the ``unknown`` layer (-1: none, then nothing is gated); below: 1/2 in
    its standardized units. Without ``stats``: the identity, nothing gated.
    """
    names = list(feature_names)
    C = len(names)
    A, gated = np.eye(C), np.zeros(C)
    if stats is None or TERRAIN_LAYER not in names:
        return A, gated, -1, math.inf
    if len(stats.std) != C:
        raise ValueError(f"stats must have one entry per feature ({C}), got {len(stats.std)}")
    std = stats.std
    t = names.index(TERRAIN_LAYER)
    for name in RELATIVE_HEIGHTS:
        if name in names:
            i = names.index(name)
            A[i, i], A[i, t] = std[i], -std[t]
            gated[i] = 1.0
    A[t] = 0.0
    if UNKNOWN_LAYER not in names:
        return A, np.zeros(C), -1, math.inf
    u = names.index(UNKNOWN_LAYER)
    return A, gated, u, (0.5 - stats.mean[u]) / std[u]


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
        order = torch.argsort(nearest, stable=True)  # each cluster's cells in their own order
        ends = torch.bincount(nearest, minlength=len(centroids)).cumsum(0).tolist()  # [k]
        first = 0
        for j, end in enumerate(ends):
            if end > first:  # the rows x[nearest == j], in that order: the same mean, bitwise
                centroids[j] = x[order[first:end]].mean(0)
            first = end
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

    def __init__(
        self,
        in_channels: int,
        members: int,
        centroids: int,
        quantile: float,
        max_std: float | None = None,
        window: int = 1,
    ) -> None:
        super().__init__()
        check_novelty_options(0.0, centroids, quantile, max_std, window)
        self.quantile = float(quantile)
        self.max_std = max_std
        """Bound on the members' std of the offsets [cost] (None: unbounded; ``bounded``)."""
        self.window = int(window)
        """w [cells]: the score is the mean over a w x w window's known cells (1: per cell)."""
        self.register_buffer("basis", torch.eye(in_channels))  # [C, C]
        self.register_buffer("gated", torch.zeros(in_channels))  # [C]
        self.register_buffer("unknown_pick", torch.zeros(in_channels))  # [C], one-hot or 0
        self.register_buffer("unknown_below", torch.tensor(math.inf))
        self.register_buffer("terrain_pick", torch.zeros(in_channels))  # [C], one-hot or 0
        self.register_buffer("clip", torch.tensor(math.inf))
        self.register_buffer("center", torch.zeros(in_channels))  # [C]
        self.register_buffer("spread", torch.ones(in_channels))  # [C]
        self.register_buffer("centroids", torch.zeros(centroids, in_channels))  # [K, C]
        self.register_buffer("radius", torch.zeros(centroids))  # [K]
        self.register_buffer("slopes", torch.zeros(members))  # [E]
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    basis: torch.Tensor
    gated: torch.Tensor
    unknown_pick: torch.Tensor
    unknown_below: torch.Tensor
    terrain_pick: torch.Tensor
    clip: torch.Tensor
    center: torch.Tensor
    spread: torch.Tensor
    centroids: torch.Tensor
    radius: torch.Tensor
    slopes: torch.Tensor
    fitted: torch.Tensor

    def fit(
        self,
        cells: np.ndarray,
        feature_names: Sequence[str],
        stats: NormalizationStats | None,
        seed: int,
    ) -> None:
        """Fit to training cells' standardized features [n, C] (float), seeded.

        The raw score features (``novelty_basis``) are standardized by their mean and std over
        the cells (a constant row keeps std 1); then K-means centroids and, per centroid, the
        ``quantile`` of its cells' distances.
        """
        C = self.basis.shape[0]
        x = np.asarray(cells, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != C or len(x) == 0:
            raise ValueError(f"cells must be [n >= 1, C={C}], got shape {x.shape}")
        A, gated, unknown, below = novelty_basis(feature_names, stats)
        pick, terrain = np.zeros(C), np.zeros(C)
        if unknown >= 0:
            pick[unknown] = 1.0
            terrain[list(feature_names).index(TERRAIN_LAYER)] = 1.0
            assert stats is not None  # novelty_basis finds the unknown layer only with stats
            self.clip.fill_(stats.clip)
        self.terrain_pick.copy_(torch.as_tensor(terrain))
        self.basis.copy_(torch.as_tensor(A, dtype=self.basis.dtype))
        self.gated.copy_(torch.as_tensor(gated))
        self.unknown_pick.copy_(torch.as_tensor(pick))
        self.unknown_below.fill_(below)
        raw = self._raw(torch.from_numpy(x)).numpy()  # [n, C]
        mean, spread = raw.mean(0), raw.std(0)
        spread = np.where(spread < 1e-9, 1.0, spread)
        derived = (raw - mean) / spread
        centroids = kmeans(derived, self.centroids.shape[0], seed)
        distance = torch.cdist(torch.from_numpy(derived), torch.from_numpy(centroids))  # [n, K]
        nearest, dmin = distance.argmin(1).numpy(), distance.min(1).values.numpy()
        radius = np.zeros(self.centroids.shape[0])
        for j in range(len(centroids)):
            own = dmin[nearest == j]
            radius[j] = np.quantile(own, self.quantile) if len(own) else 0.0
        full = np.zeros(tuple(self.centroids.shape))
        full[: len(centroids)] = centroids
        if len(centroids) < len(full):  # fewer distinct cells than centroids: repeat the first
            full[len(centroids) :] = centroids[0]
            radius[len(centroids) :] = radius[0]
        dtype = self.basis.dtype
        self.center.copy_(torch.as_tensor(mean, dtype=dtype))
        self.spread.copy_(torch.as_tensor(spread, dtype=dtype))
        self.centroids.copy_(torch.as_tensor(full, dtype=dtype))
        self.radius.copy_(torch.as_tensor(radius, dtype=dtype))
        self.slopes.copy_(torch.as_tensor(member_slopes(len(self.slopes), seed), dtype=dtype))
        self.fitted.fill_(True)

    def _raw(self, cells: torch.Tensor) -> torch.Tensor:
        """Standardized cells [n, C] -> the score's raw features [n, C] (gated, unstandardized).

        A gated row (a relative height) is 0 in an unknown cell and where its height or the
        terrain sits at the standardization's clip (a clipped height minus an unclipped terrain
        is no height above the terrain: on a hill 5 m above the vehicle it would score novel)."""
        dtype = cells.dtype
        raw = cells @ self.basis.to(dtype).T
        unknown = (cells @ self.unknown_pick.to(dtype)) >= self.unknown_below  # [n]
        clipped = cells.abs() >= self.clip  # [n, C]
        at_clip = clipped | ((cells @ self.terrain_pick.to(dtype)).abs() >= self.clip)[:, None]
        off = (unknown[:, None] | at_clip).to(dtype) * self.gated.to(dtype)[None]  # [n, C]
        return raw * (1.0 - off)

    @torch.no_grad()
    def score(self, features: torch.Tensor) -> torch.Tensor:
        """Standardized features [B, C, nx, ny] -> n(x) [B, nx, ny] [standardized units, >= 0],
        each cell's own score, or with ``window`` > 1 their mean over the window's known cells
        (``smooth_over_known``; every cell is known where the features have no unknown layer).

        Only the cells whose score is read are scored: with ``window`` > 1 the known ones (an
        unknown cell's own score is multiplied by 0 there; it is set to 0 without scoring).
        Cells whose features are bit-for-bit the same share one score, computed once
        (``distinct_columns``, on the features, before the derived ones: a drive's map is mostly
        unknown cells, and a third to a half of its cells are distinct); each cell's score is
        the bits it gets alone (tested against the earlier path, which derived every cell).
        Distances as |x|^2 - 2 x.c + |c|^2 by one matrix product per chunk of ``score_chunk_rows``
        rows (cache-sized; torch.cdist was 10x slower here), in place."""
        B, C, nx, ny = features.shape
        flat = features.permute(1, 0, 2, 3).reshape(C, B * nx * ny)  # [C, n]; B = 1: a view
        fitted = self.fitted.to(features.dtype)
        if self.window == 1:
            cells, inverse = distinct_columns(flat)  # [U, C], [n]
            return (self._score_rows(self._derived(cells))[inverse] * fitted).reshape(B, nx, ny)
        pick = self.unknown_pick.to(features.dtype)[None, :, None, None]  # [1, C, 1, 1]
        known = (features * pick).sum(1) < self.unknown_below  # [B, nx, ny]
        where = known.reshape(-1).nonzero()[:, 0]  # [N] the known cells
        cells, inverse = distinct_columns(flat[:, where])  # [U, C], [N]
        score = features.new_zeros(B * nx * ny)
        score[where] = self._score_rows(self._derived(cells))[inverse] * fitted
        return smooth_over_known(score.reshape(B, nx, ny), known, self.window)

    def _derived(self, cells: torch.Tensor) -> torch.Tensor:
        """Standardized cells [n, C] -> the score's derived features [n, C]."""
        return (self._raw(cells) - self.center) / self.spread

    def _score_rows(self, derived: torch.Tensor) -> torch.Tensor:
        """Derived features [n, C] -> each row's score [n] (``score``'s distances), a row's bits
        whatever its place: a one-row chunk is scored as two copies of it (a one-row product
        takes a vector kernel with other bits; measured: 463 of 2686 rows differed)."""
        c_sq = (self.centroids * self.centroids).sum(1)  # [K]
        score = derived.new_empty(len(derived))
        rows = score_chunk_rows(len(self.centroids))
        for first in range(0, len(derived), rows):
            x = derived[first : first + rows]
            m = len(x)
            x = x.repeat(2, 1) if m == 1 else x  # [max(m, 2), C]
            d2 = torch.addmm(c_sq, x, self.centroids.T, alpha=-2.0)  # [m, K]: |c|^2 - 2 x.c
            d2.add_((x * x).sum(1, keepdim=True)).clamp_(min=0.0).sqrt_().sub_(self.radius)
            score[first : first + m] = d2.amin(1)[:m]  # no indices (min's were 1/4 of it)
        return score.clamp_(min=0.0)

    def bounded(self, spread: torch.Tensor) -> torch.Tensor:
        """The members' std of the offsets, scale * n(x) [cost], saturated at ``max_std``:
        m tanh(spread / m) (equal to ``spread`` well below m, never above it; unchanged when
        ``max_std`` is None). The score grows without limit off the training cloud: unbounded,
        a few far-off cells reached member std 72 on the demo, walls at nu 0.9."""
        if self.max_std is None:
            return spread
        return self.max_std * torch.tanh(spread / self.max_std)

    def offsets(self, features: torch.Tensor, scale: float) -> torch.Tensor:
        """s_e * bounded(scale * n(x)): features [B, C, nx, ny] -> [B, E, nx, ny] (no gradient)."""
        return (
            self.slopes[None, :, None, None] * self.bounded(scale * self.score(features))[:, None]
        )

    def member_offset(
        self, features: torch.Tensor, scale: float, e: int, score: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Member e's slice of ``offsets``: features [B, C, nx, ny] -> [B, nx, ny]; ``score``:
        n(x) [B, nx, ny] computed before (a ``NoveltyCache``'s), else scored here."""
        n = self.score(features) if score is None else score
        return self.slopes[e] * self.bounded(scale * n)


def smooth_over_known(score: torch.Tensor, known: torch.Tensor, window: int) -> torch.Tensor:
    """Mean of per-cell scores over the known cells of each cell's window.

    score: [B, nx, ny] (float); known: bool [B, nx, ny]; window: w [cells], odd >= 1. Returns
    [B, nx, ny]: at cell c, sum(score * known) / sum(known) over the w x w cells centred on c
    (cells beyond the map's edge count as neither), 0 where none of them is known. An unknown
    cell's own score is never read (its features are fill values), and it takes its known
    neighbours' mean: the cells a heap of stones hides behind its visible tops.
    """
    check_novelty_options(0.0, 1, 1.0, None, window)
    if score.ndim != 3 or known.shape != score.shape:
        raise ValueError(
            f"score and known must both be [B, nx, ny], got {list(score.shape)} and "
            f"{list(known.shape)}"
        )
    weight = known.to(score.dtype)[:, None]  # [B, 1, nx, ny]
    pad = window // 2
    kernel = score.new_ones((1, 1, window, window))
    total = torch.nn.functional.conv2d(score[:, None] * weight, kernel, padding=pad)[:, 0]
    count = torch.nn.functional.conv2d(weight, kernel, padding=pad)[:, 0]  # [B, nx, ny]
    return torch.where(count > 0.5, total / count.clamp(min=1.0), torch.zeros_like(total))


def training_cells(maps: Iterable[np.ndarray], num_maps: int, border: int, seed: int) -> np.ndarray:
    """Up to ``FIT_CELLS`` interior cells of standardized maps [C, nx, ny] -> [n, C] float64:
    ceil(FIT_CELLS / num_maps) cells per map, drawn without replacement (seeded), the
    ``border``-cell frame of each map left out (of a map too small for it, none)."""
    per_map = -(-FIT_CELLS // max(num_maps, 1))
    rng = np.random.default_rng(seed)
    chosen = []
    for features in maps:
        f = np.asarray(features, dtype=np.float64)
        C, nx, ny = f.shape
        b = border if nx > 2 * border and ny > 2 * border else 0  # a map smaller than it: all
        inner = f[:, b : nx - b, b : ny - b].reshape(C, -1).T  # [n, C]
        take = rng.choice(len(inner), min(per_map, len(inner)), replace=False)
        chosen.append(inner[take])
    if not chosen:
        raise ValueError("no training maps to fit the novelty score to")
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
    net.fit_novelty(cells, feature_names, stats, seed)


def _features_of(sample: Any) -> np.ndarray:
    """A sample's standardized features [C, nx, ny] (a ``DrivingItem`` or a dict with them)."""
    return np.asarray(sample["features"] if isinstance(sample, Mapping) else sample.features)


NOVELTY_CACHE_MAPS = 2048
"""Most maps a ``NoveltyCache`` holds (100 kB each at 160 x 160 in float32); beyond, it scores."""


class NoveltyCache:
    """Novelty scores n(x) of maps seen before: a training map's score is the same in every
    epoch (the prior is fitted once, before the first), and scoring it is most of a member's
    forward (a [nx ny, K] distance block per map). Keyed by a digest (``_digest``) of the map's
    features and of the prior's buffers, so a changed map, a refit or a loaded checkpoint
    scores afresh; a hit returns the tensor the same ``NoveltyPrior.score`` call gave (bitwise)."""

    def __init__(self, max_maps: int = NOVELTY_CACHE_MAPS) -> None:
        if isinstance(max_maps, bool) or not (isinstance(max_maps, int) and max_maps >= 0):
            raise ValueError(f"max_maps must be an integer >= 0, got {max_maps!r}")
        self.max_maps = max_maps
        self._scores: dict[bytes, torch.Tensor] = {}
        self._prior = b""

    def __len__(self) -> int:
        return len(self._scores)

    def scores(self, net: Any, features: torch.Tensor) -> torch.Tensor | None:
        """n(x) [B, nx, ny] of features [B, C, nx, ny] under ``net``'s novelty prior, each map
        scored alone (``score(features[b : b + 1])``, as ``member`` does); None without one."""
        novelty = getattr(net, "novelty", None)
        if novelty is None:
            return None
        prior = _digest(*novelty.buffers(), torch.tensor(novelty.window))
        if prior != self._prior:
            self._scores.clear()
            self._prior = prior
        out = []
        for b in range(features.shape[0]):
            one = features[b : b + 1]
            key = _digest(one)
            score = self._scores.get(key)
            if score is None:
                score = novelty.score(one)  # [1, nx, ny]
                if len(self._scores) < self.max_maps:
                    self._scores[key] = score
            out.append(score)
        return torch.cat(out)


def _digest(*tensors: torch.Tensor) -> bytes:
    """A SHA-1 digest (a key, not a signature: the CPU's SHA instructions make it 2x BLAKE2b's
    speed, 0.7 ms for a 12 x 160 x 160 map) of tensors' dtypes, shapes and values."""
    h = hashlib.sha1(usedforsecurity=False)
    for t in tensors:
        h.update(f"{t.dtype}{tuple(t.shape)}".encode())
        h.update(t.detach().cpu().contiguous().numpy().data.cast("B"))
    return h.digest()
