"""Does the ensemble's disagreement follow the data, and does CVaR reshape the map?

Three numbers over the test split's interior cells (the ``border``-cell frame of every map
excluded: there the features see little), from each sample's member costmaps as the planner
fuses them (anchored, ``CostmapNetConfig.anchor``) and its hidden truth:

- ``spread_novel_over_familiar``: mean member std on cells of the novel terrain class (one the
  training worlds never contain, ``riskmap.sim.config.NOVEL_CLASS``) over the mean member std on
  all other interior cells, pooled over samples; None where the split has no novel cell (or no
  terrain in its truth).
- ``spread_error_spearman``: per sample, the Spearman correlation across interior cells of the
  member std with |rank of the ensemble mean - rank of the true cost| (ranks as fractions of
  the cell count, ties averaged); the mean over samples. High: the members disagree where the
  mean is wrong.
- ``cvar_reshape``: per sample, the interior non-lethal cells ranked by true cost; the mean of
  CVaR_0.9 - CVaR_-0.9 over the ``top`` share (20%) with the highest true cost over its mean over
  the ``bottom`` share (30%) with the lowest, cells pooled over samples. 1: a higher nu shifts the
  whole map; > 1: it prices risky terrain up more than safe terrain.

Member std is the population standard deviation over the E members (ddof 0).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from scipy import stats as scipy_stats

from riskmap.costmaps.cvar import cvar

INTERIOR_BORDER_CELLS = 10
"""Cells of each map's border left out of every metric (as the truth metrics do)."""
CVAR_HIGH, CVAR_LOW = 0.9, -0.9
"""The risk levels ``cvar_reshape`` compares."""
TOP_SHARE, BOTTOM_SHARE = 0.2, 0.3
"""Shares of interior non-lethal cells with the highest and the lowest true cost."""


def interior_mask(shape: tuple[int, int], border: int = INTERIOR_BORDER_CELLS) -> np.ndarray:
    """bool [nx, ny]: True on cells at least ``border`` cells from every edge."""
    if border < 0:
        raise ValueError(f"border must be >= 0 cells, got {border}")
    nx, ny = shape
    mask = np.zeros((nx, ny), dtype=bool)
    if nx > 2 * border and ny > 2 * border:
        mask[border : nx - border, border : ny - border] = True
    return mask


def spread_novel_over_familiar(
    std: np.ndarray, terrain: np.ndarray, novel_class: int, border: int = INTERIOR_BORDER_CELLS
) -> float | None:
    """std, terrain: [N, nx, ny] (member std; uint8 class ids). None without novel cells."""
    inside = interior_mask(std.shape[1:], border)[None]
    novel = inside & (terrain == novel_class)
    familiar = inside & (terrain != novel_class)
    if not novel.any() or not familiar.any():
        return None
    below = float(std[familiar].mean())
    return float(std[novel].mean()) / below if below > 0 else None


def spread_by_class(
    std: np.ndarray, terrain: np.ndarray, border: int = INTERIOR_BORDER_CELLS
) -> dict[int, tuple[float, int]]:
    """std, terrain: [N, nx, ny] or [nx, ny] (member std; uint8 class ids) -> class id ->
    (mean member std over its interior cells, cell count), classes in id order; a class with
    no interior cell is left out. What the report's member-spread figure draws beside the map:
    does the spread follow the terrain classes?"""
    std, terrain = np.asarray(std, dtype=np.float64), np.asarray(terrain)
    if std.shape != terrain.shape or std.ndim not in (2, 3):
        raise ValueError(
            f"std and terrain must both be [N, nx, ny] or [nx, ny], got {list(std.shape)} and "
            f"{list(terrain.shape)}"
        )
    inside = np.broadcast_to(interior_mask(std.shape[-2:], border), std.shape)
    out: dict[int, tuple[float, int]] = {}
    for c in np.unique(terrain[inside]):
        cells = inside & (terrain == c)
        out[int(c)] = (float(std[cells].mean()), int(cells.sum()))
    return out


def spread_error_spearman(
    std: np.ndarray, mean: np.ndarray, truth: np.ndarray, border: int = INTERIOR_BORDER_CELLS
) -> float | None:
    """std, mean (ensemble mean cost), truth (true cost): [N, nx, ny]. None if no sample has a
    defined correlation (a constant std or rank error)."""
    inside = interior_mask(std.shape[1:], border)
    values = []
    for s, m, t in zip(std, mean, truth, strict=True):
        n = int(inside.sum())
        error = np.abs(scipy_stats.rankdata(m[inside]) - scipy_stats.rankdata(t[inside])) / n
        spread = s[inside]
        if n < 2 or np.ptp(spread) == 0 or np.ptp(error) == 0:
            continue
        values.append(float(scipy_stats.spearmanr(spread, error).statistic))
    return float(np.mean(values)) if values else None


def cvar_reshape(
    high: np.ndarray,
    low: np.ndarray,
    truth: np.ndarray,
    lethal: np.ndarray,
    border: int = INTERIOR_BORDER_CELLS,
    top: float = TOP_SHARE,
    bottom: float = BOTTOM_SHARE,
) -> float | None:
    """high, low: CVaR at nu = 0.9 and -0.9; truth: true cost; lethal: bool; all [N, nx, ny].

    Per sample the k = max(1, round(share * n)) cells of the n interior non-lethal ones (by true
    cost, ties in index order); None if no cell qualifies or the bottom's mean gap is <= 0.
    """
    if not (0 < top <= 1 and 0 < bottom <= 1):
        raise ValueError(f"top and bottom must be shares in (0, 1], got {top} and {bottom}")
    inside = interior_mask(high.shape[1:], border)
    top_gaps, bottom_gaps = [], []
    for h, lo, t, dead in zip(high, low, truth, lethal, strict=True):
        cells = inside & ~dead
        n = int(cells.sum())
        if n == 0:
            continue
        gap = (h - lo)[cells]
        order = np.argsort(-t[cells], kind="stable")  # highest true cost first
        top_gaps.append(gap[order[: max(1, round(top * n))]])
        bottom_gaps.append(gap[order[::-1][: max(1, round(bottom * n))]])
    if not top_gaps:
        return None
    below = float(np.concatenate(bottom_gaps).mean())
    return float(np.concatenate(top_gaps).mean()) / below if below > 0 else None


def member_summary(members: torch.Tensor | np.ndarray) -> dict[str, np.ndarray]:
    """members [E, nx, ny] -> ``std``, ``mean``, ``high`` (CVaR 0.9) and ``low`` (CVaR -0.9),
    each float64 [nx, ny]."""
    m = np.asarray(members, dtype=np.float64)
    return {
        "std": m.std(axis=0),
        "mean": m.mean(axis=0),
        "high": np.asarray(cvar(m, CVAR_HIGH)),
        "low": np.asarray(cvar(m, CVAR_LOW)),
    }


def uncertainty_metrics(
    costmapper: Any, dataset: Any, border: int = INTERIOR_BORDER_CELLS, batch_size: int = 8
) -> dict[str, Any]:
    """The three metrics of a ``LearnedCostmapper`` on a split with truth (``with_truth``).

    dataset: raw features (``normalize=False``). Returns a JSON-ready dict: the metrics (None
    where undefined), ``n`` samples, ``border_cells``, ``novel_cells`` and ``members``.
    """
    from riskmap.sim.config import NOVEL_CLASS

    if not dataset.with_truth:
        raise ValueError("uncertainty metrics need the split's truth (with_truth=True)")
    if len(dataset) == 0:
        raise ValueError(f"split {str(dataset.root)!r} holds no samples")
    keys = ("std", "mean", "high", "low")
    pooled: dict[str, list[np.ndarray]] = {k: [] for k in (*keys, "truth", "lethal", "terrain")}
    has_terrain = True
    for first in range(0, len(dataset), batch_size):
        batch = [dataset[i] for i in range(first, min(first + batch_size, len(dataset)))]
        features = torch.stack([torch.as_tensor(s.features) for s in batch])  # [B, C, nx, ny]
        with torch.no_grad():
            ensemble = costmapper.net(costmapper.stats.apply(features))  # [B, E, nx, ny]
        for b, sample in enumerate(batch):
            summary = member_summary(ensemble[b])
            for k in keys:
                pooled[k].append(summary[k])
            pooled["truth"].append(np.asarray(sample.truth_cost, dtype=np.float64))
            pooled["lethal"].append(np.asarray(sample.truth_lethal, dtype=bool))
            terrain = sample.truth_terrain
            has_terrain &= terrain is not None
            if terrain is not None:
                pooled["terrain"].append(np.asarray(terrain))
    arrays = {k: np.stack(v) for k, v in pooled.items() if v}
    novel = None
    novel_cells = 0
    if has_terrain and "terrain" in arrays:
        novel = spread_novel_over_familiar(arrays["std"], arrays["terrain"], NOVEL_CLASS, border)
        inside = interior_mask(arrays["std"].shape[1:], border)[None]
        novel_cells = int((inside & (arrays["terrain"] == NOVEL_CLASS)).sum())
    result = {
        "spread_novel_over_familiar": novel,
        "spread_error_spearman": spread_error_spearman(
            arrays["std"], arrays["mean"], arrays["truth"], border
        ),
        "cvar_reshape": cvar_reshape(
            arrays["high"], arrays["low"], arrays["truth"], arrays["lethal"], border
        ),
        "n": len(dataset),
        "border_cells": border,
        "novel_cells": novel_cells,
        "members": int(ensemble.shape[1]),
        "mean_member_std": float(
            arrays["std"][:, interior_mask(arrays["std"].shape[1:], border)].mean()
        ),
    }
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in result.items()
    }


def split_uncertainty(
    costmapper: Any, data: Any, border: int = INTERIOR_BORDER_CELLS
) -> dict[str, Any] | None:
    """``uncertainty_metrics`` of an ensemble on the split folder ``data``, or None where the
    split has no truth for every sample or the costmapper is not an ensemble of E >= 2."""
    from pathlib import Path

    from riskmap.data.dataset import DrivingDataset
    from riskmap.data.format import truth_path

    net = getattr(costmapper, "net", None)
    if net is None or getattr(net, "num_members", 1) < 2:
        return None
    folders = tuple(data) if isinstance(data, tuple | list) else Path(data)  # shards, or one
    dataset = DrivingDataset(folders, normalize=False, with_truth=True)
    if len(dataset) == 0 or not all(
        truth_path(dataset.folder_of(i), i).is_file() for i in dataset.sample_ids
    ):
        return None
    return uncertainty_metrics(costmapper, dataset, border)
