"""The occupancy baseline: the authors' lethal-height costmap, from the ``diff`` layer alone.

A cell is an obstacle when its diff (height_high - terrain [m]) exceeds ``height_threshold_m``.
The obstacle mask is blurred by a Gaussian of ``blur_sigma_cells``, scaled so an isolated obstacle
cell reads 1 at its centre, and every cell whose blurred value reaches ``inflation_cutoff`` costs
``obstacle_cost``; the rest cost ``free_cost`` (the authors' "small values cut to 0, the others a
high constant"). That inflates each obstacle by about ``blur_sigma_cells`` cells, as a geometric
planner's costmap does.

The threshold is chosen once on training data (``fit_height_threshold``): the smallest value that
marks no more than ``max_expert_blocked`` of the cells the expert drove through as obstacles, so
the baseline is as sensitive as it can be without calling the expert's own route impassable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from scipy import ndimage

from riskmap.mapping.features import FEATURE_INDEX

if TYPE_CHECKING:
    from riskmap.data.dataset import DrivingDataset

DIFF = FEATURE_INDEX["diff"]


@dataclass(frozen=True)
class OccupancyConfig:
    """The lethal-height costmap's parameters."""

    height_threshold_m: float = 0.5
    """diff above this is an obstacle [m] (the authors' value; ``fit_height_threshold`` refits)."""
    blur_sigma_cells: float = 2.5
    """Gaussian inflation [cells] (the authors use 2-3)."""
    inflation_cutoff: float = 0.1
    """Blurred values at or above this (of an isolated obstacle's peak) cost ``obstacle_cost``."""
    obstacle_cost: float = 10.0
    """Cost of an inflated obstacle cell."""
    free_cost: float = 0.0
    """Cost of every other cell."""

    def __post_init__(self) -> None:
        for name in ("height_threshold_m", "blur_sigma_cells", "inflation_cutoff"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"OccupancyConfig.{name} must be finite and > 0, got {value}")


def occupancy_costmap(features: np.ndarray | torch.Tensor, config: OccupancyConfig) -> np.ndarray:
    """Costmaps [B, nx, ny] float32 from raw (not standardized) features [B, C, nx, ny]."""
    diff = np.asarray(features[:, DIFF], dtype=np.float64)  # [B, nx, ny]
    obstacle = (diff > config.height_threshold_m).astype(np.float64)
    sigma = (0.0, config.blur_sigma_cells, config.blur_sigma_cells)
    blurred = ndimage.gaussian_filter(obstacle, sigma=sigma, mode="constant")
    peak = _isolated_peak(config.blur_sigma_cells)
    inflated = blurred / peak >= config.inflation_cutoff
    return np.where(inflated, config.obstacle_cost, config.free_cost).astype(np.float32)


def fit_height_threshold(
    expert_cell_diffs: np.ndarray, max_expert_blocked: float = 0.01, floor_m: float = 0.1
) -> float:
    """Smallest diff threshold [m] marking at most ``max_expert_blocked`` of expert cells.

    expert_cell_diffs: [N] the diff layer at every cell the expert drove through (training split).
    """
    values = np.asarray(expert_cell_diffs, dtype=np.float64)
    values = values[np.isfinite(values)]
    if values.size == 0:
        raise ValueError("expert_cell_diffs holds no finite value: no expert cell to fit on")
    if not 0.0 <= max_expert_blocked < 1.0:
        raise ValueError(f"max_expert_blocked must be in [0, 1), got {max_expert_blocked}")
    return max(float(np.quantile(values, 1.0 - max_expert_blocked)), floor_m)


def _isolated_peak(sigma: float) -> float:
    """The blurred value at the centre of a single obstacle cell."""
    size = 2 * math.ceil(4 * sigma) + 1
    impulse = np.zeros((size, size))
    impulse[size // 2, size // 2] = 1.0
    return float(
        ndimage.gaussian_filter(impulse, sigma=sigma, mode="constant")[size // 2, size // 2]
    )


def expert_cell_diffs(dataset: DrivingDataset) -> np.ndarray:
    """The diff layer [m] at every distinct cell each expert path crosses: [N].

    dataset: raw features (``normalize=False``), usually the training split.
    """
    if dataset.stats is not None:
        raise ValueError("expert_cell_diffs needs raw features (normalize=False)")
    names = dataset.manifest.feature_names
    if "diff" not in names:
        raise ValueError(f"{str(dataset.root)!r} has no 'diff' feature layer; it has {names}")
    channel = names.index("diff")
    values: list[np.ndarray] = []
    for i in range(len(dataset)):
        sample = dataset[i]
        grid = sample["grid"]
        cells = grid.world_to_cell(np.asarray(sample["expert"][:, :2]))  # [T, 2]
        cells = np.unique(cells[grid.cell_in_bounds(cells)], axis=0)  # [N_i, 2]
        diff = np.asarray(sample["features"][channel], dtype=np.float64)  # [nx, ny]
        values.append(diff[cells[:, 0], cells[:, 1]])
    return np.concatenate(values) if values else np.empty(0)


def fit_occupancy_config(
    train: DrivingDataset, max_expert_blocked: float = 0.01
) -> OccupancyConfig:
    """The occupancy baseline with its height threshold fit on a training split.

    ``fit_height_threshold`` over ``expert_cell_diffs(train)``; ValueError if ``train`` is not a
    training split (the test split must not choose the threshold) or holds no sample.
    """
    if train.manifest.split != "train":
        raise ValueError(
            f"the occupancy threshold is fit on a training split; {str(train.root)!r} is a "
            f"{train.manifest.split!r} split"
        )
    if len(train) == 0:
        raise ValueError(f"training folder {str(train.root)!r} holds no samples")
    threshold = fit_height_threshold(expert_cell_diffs(train), max_expert_blocked)
    return OccupancyConfig(height_threshold_m=threshold)
