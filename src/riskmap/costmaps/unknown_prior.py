"""A fixed price for unknown cells (``CostmapNetConfig.unknown_cost``).

Every member's costmap gains ``unknown_cost`` [cost] in the cells no lidar point fell in, after
the activation and before the anchor, in training and at inference alike. It is not trained: a
constant offset on a fixed set of cells has no gradient, but it changes where the learner's
planner drives during training, so the IRL gradient on the ``unknown`` layer's weight starts
from that level instead of from the initial weights' (about 0 relative to seen cells).

Which cells are unknown is read from the ``unknown`` layer (``FEATURE_INDEX``): raw it is 1 in
unknown and 0 in known cells; standardized (``riskmap.data.normalization``) it is
(1 - mean) / std > 0 in unknown and -mean / std <= 0 in known cells (mean in [0, 1), std > 0;
a split without unknown cells has mean 0, std 1). So "the layer is > 0" marks unknown cells on
either scale, and the offset needs no normalization statistics.
"""

from __future__ import annotations

import math

import torch

from riskmap.mapping.features import FEATURE_INDEX, FEATURE_NAMES

UNKNOWN_CHANNEL = FEATURE_INDEX["unknown"]
"""Index of the ``unknown`` layer in a feature map [C] in the order ``FEATURE_NAMES``."""


def check_unknown_cost(unknown_cost: float, in_channels: int | None = None) -> float:
    """``unknown_cost`` as a float; ValueError unless it is a finite number >= 0 [cost], or, with
    in_channels, if it is > 0 and the maps do not hold the ``FEATURE_NAMES`` layers."""
    ok = isinstance(unknown_cost, int | float) and not isinstance(unknown_cost, bool)
    if not (ok and math.isfinite(unknown_cost) and unknown_cost >= 0.0):
        raise ValueError(f"unknown_cost must be a finite number >= 0 [cost], got {unknown_cost!r}")
    if in_channels is not None and unknown_cost > 0 and in_channels != len(FEATURE_NAMES):
        raise ValueError(
            f"unknown_cost > 0 reads the 'unknown' layer of maps with the {len(FEATURE_NAMES)} "
            f"layers FEATURE_NAMES; these maps have in_channels={in_channels}"
        )
    return float(unknown_cost)


def unknown_offset(features: torch.Tensor, unknown_cost: float) -> torch.Tensor:
    """features [B, C, nx, ny] (raw or standardized) -> offset [B, nx, ny]: unknown_cost [cost]
    where the ``unknown`` layer is > 0, else 0; zeros [1, 1, 1] if unknown_cost is 0 (no layer
    read; broadcasts as [B, nx, ny])."""
    if unknown_cost == 0.0:
        return features.new_zeros((1, 1, 1))
    return unknown_cost * (features[:, UNKNOWN_CHANNEL] > 0).to(features.dtype)  # [B, nx, ny]


def with_unknown_cost(
    costs: torch.Tensor, features: torch.Tensor, unknown_cost: float, in_place: bool = False
) -> torch.Tensor:
    """costs [B, nx, ny] or [B, E, nx, ny] plus ``unknown_offset`` (every member alike), of
    features [B, C, nx, ny]; costs itself, untouched, when unknown_cost is 0 (off: no pass over
    the map). in_place adds into costs."""
    if unknown_cost == 0.0:
        return costs
    offset = unknown_offset(features, unknown_cost).to(costs.dtype)  # [B, nx, ny]
    offset = offset[:, None] if costs.ndim == 4 else offset
    return costs.add_(offset) if in_place else costs + offset
