"""Statistics over courses for Table III: a mean's CI, and paired bootstrap CIs of differences.

Courses are the unit of replication: every method drives the same courses, so a comparison
between two methods is over the per-course differences (paired), which removes the course-to-
course spread that is as large as the effects (a hard course is hard for every method).

- ``mean_ci(values)``: the mean and its two-sided Student-t interval (n - 1 degrees of freedom);
  no interval for n < 2.
- ``paired_bootstrap(a, b)``: the mean of a - b over courses with its percentile bootstrap
  interval (``BOOTSTRAP_SAMPLES`` resamples of the courses, a fixed seed), and the same resamples'
  interval of the relative change sum(a) / sum(b) - 1. Identical a and b give exactly [0, 0].
- ``resolved(lo, hi)``: whether an interval excludes 0, the one condition under which a table
  states a difference.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import stats

from riskmap.eval.statistics import BOOTSTRAP_SEED
from riskmap.eval.statistics import CONFIDENCE as CI_LEVEL

BOOTSTRAP_SAMPLES = 10_000
"""Resamples of the courses per paired bootstrap (courses are few, so resampling is cheap)."""


@dataclass(frozen=True)
class MeanCI:
    """A mean over courses and its CI_LEVEL interval (None below two courses)."""

    mean: float
    """The mean."""
    lo: float | None
    """Lower end of the interval."""
    hi: float | None
    """Upper end of the interval."""
    n: int
    """Courses."""
    std: float
    """Sample standard deviation (0 for one course)."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class PairedDiff:
    """Mean of per-course differences a - b with its bootstrap interval, over n shared courses."""

    mean: float
    """Mean of a - b."""
    lo: float
    """Lower end of the interval of the mean difference."""
    hi: float
    """Upper end."""
    n: int
    """Courses both drove."""
    mean_a: float
    """Mean of a."""
    mean_b: float
    """Mean of b."""
    relative: float | None
    """sum(a) / sum(b) - 1 (e.g. -0.6: 60% fewer), None where sum(b) is 0."""
    relative_lo: float | None
    """Lower end of its interval (resamples with sum(b) = 0 are left out), None as above."""
    relative_hi: float | None
    """Upper end."""

    @property
    def resolved(self) -> bool:
        """Whether the interval of the difference excludes 0."""
        return resolved(self.lo, self.hi)

    def to_json(self) -> dict[str, Any]:
        return asdict(self) | {"resolved": self.resolved}


def mean_ci(values: np.ndarray | list[float], level: float = CI_LEVEL) -> MeanCI:
    """The mean of values [n] (n >= 1, finite) and its Student-t interval."""
    x = _finite_1d(values, "values")
    n = len(x)
    mean = float(x.mean())
    if n < 2:
        return MeanCI(mean, None, None, n, 0.0)
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * std / math.sqrt(n)
    return MeanCI(mean, mean - half, mean + half, n, std)


def paired_bootstrap(
    a: np.ndarray | list[float],
    b: np.ndarray | list[float],
    level: float = CI_LEVEL,
    samples: int = BOOTSTRAP_SAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> PairedDiff:
    """Paired bootstrap of a - b over courses: a [n], b [n], course i of both the same."""
    a_, b_ = _finite_1d(a, "a"), _finite_1d(b, "b")
    if a_.shape != b_.shape:
        raise ValueError(f"a and b must pair course by course, got {len(a_)} and {len(b_)} values")
    n = len(a_)
    rows = np.random.default_rng(seed).integers(0, n, size=(samples, n))  # [S, n] courses
    diffs = (a_ - b_)[rows].mean(axis=1)  # [S]
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(diffs, [tail, 100 - tail])
    relative = relative_lo = relative_hi = None
    if b_.sum() > 0:
        relative = float(a_.sum() / b_.sum() - 1.0)
        sa, sb = a_[rows].sum(axis=1), b_[rows].sum(axis=1)
        ok = sb > 0
        rel = sa[ok] / sb[ok] - 1.0
        relative_lo, relative_hi = (float(v) for v in np.percentile(rel, [tail, 100 - tail]))
    return PairedDiff(
        mean=float((a_ - b_).mean()),
        lo=float(lo),
        hi=float(hi),
        n=n,
        mean_a=float(a_.mean()),
        mean_b=float(b_.mean()),
        relative=relative,
        relative_lo=relative_lo,
        relative_hi=relative_hi,
    )


def resolved(lo: float | None, hi: float | None) -> bool:
    """Whether the interval [lo, hi] excludes 0 (False without an interval)."""
    return lo is not None and hi is not None and (lo > 0 or hi < 0)


def _finite_1d(values: np.ndarray | list[float], name: str) -> np.ndarray:
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or len(x) < 1:
        raise ValueError(f"{name} must be a 1-d array of >= 1 values, got shape {list(x.shape)}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite, got {x.tolist()}")
    return x
