"""Table III's statistics over courses, now in ``riskmap.eval.statistics`` (one resampler for
Tables I and III); this module keeps the names it had.

- ``mean_ci(values)``: the mean and its percentile bootstrap interval over courses (inside the
  values' range, so a count's never reaches below 0); no interval for n < 2.
- ``paired_bootstrap(a, b)``: the mean of a - b over courses with its paired bootstrap interval,
  and the same resamples' interval of sum(a) / sum(b) - 1. Identical a and b give [0, 0].
- ``resolved(lo, hi)``: whether an interval excludes 0.
"""

from __future__ import annotations

from riskmap.eval.statistics import (
    BOOTSTRAP_SEED,
    MeanCI,
    PairedDiff,
    mean_ci,
    paired_bootstrap,
    resolved,
)
from riskmap.eval.statistics import CONFIDENCE as CI_LEVEL
from riskmap.eval.statistics import COURSE_RESAMPLES as BOOTSTRAP_SAMPLES

__all__ = [
    "BOOTSTRAP_SAMPLES",
    "BOOTSTRAP_SEED",
    "CI_LEVEL",
    "MeanCI",
    "PairedDiff",
    "mean_ci",
    "paired_bootstrap",
    "resolved",
]
