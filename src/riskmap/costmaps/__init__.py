"""Costmaps from features: ensembles of small FCNs and their CVaR fusion."""

from riskmap.costmaps.cvar import cvar
from riskmap.costmaps.networks import KINDS, CostmapNetConfig, build_costmap_net

__all__ = ["KINDS", "CostmapNetConfig", "build_costmap_net", "cvar"]
