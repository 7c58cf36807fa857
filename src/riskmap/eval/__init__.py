"""Evaluation: trajectory metrics (and, as they land, the offline tables and closed loop)."""

from riskmap.metrics import modified_hausdorff

__all__ = ["modified_hausdorff"]
