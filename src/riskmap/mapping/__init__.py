"""Lidar mapping: registered point clouds to the paper's 12-layer BEV feature map (Table I)."""

from riskmap.mapping.features import (
    FEATURE_INDEX,
    FEATURE_NAMES,
    Features,
    MapConfig,
    build_features,
    map_grid,
)
from riskmap.mapping.rolling import RollingMapper

__all__ = [
    "FEATURE_INDEX",
    "FEATURE_NAMES",
    "Features",
    "MapConfig",
    "RollingMapper",
    "build_features",
    "map_grid",
]
