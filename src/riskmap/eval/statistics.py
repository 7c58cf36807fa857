"""Statistics of Tables I and III as pure functions: bootstrap confidence intervals of a mean,
paired differences between two methods on the same test samples or courses, and the quality of a
costmap against the hidden truth (Spearman correlation, AUROC of lethal cells).

One resampler serves every interval (``resample_indices``: items drawn with replacement). Table
III's are over courses, the unit of replication there: ``mean_ci`` (a column's mean) and
``paired_bootstrap`` (a - b course by course, and the relative change sum(a) / sum(b) - 1 on the
same resamples, plus the exact sign-flip test ``sign_flip_p``: a difference counts as resolved
only where both the interval and the test exclude 0). A percentile interval lies inside the
range of the resampled statistic, so the interval of a mean count never reaches below 0 (a
Student-t interval of 0, 0, 0, 4 does). With few courses (4) a percentile interval is narrower
than its nominal 95%, hence the test beside it.

Every bootstrap takes an explicit ``seed`` (``numpy.random.default_rng(seed)``), so a table is
reproducible. Intervals are percentile bootstrap intervals (Efron and Tibshirani 1993, ch. 13):
the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of the resampled statistic.

Results of one method are a matrix ``values [S, N]``: S evaluations (training seeds of one
approximator, or one row for a baseline) over the same N test samples, in one sample order. The
resampling draws seeds and samples independently with replacement (a two-level bootstrap); the
statistic is the mean of the resampled matrix. With S = 1 it is the plain bootstrap over samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

CONFIDENCE = 0.95
"""Level of every interval Table I shows."""
BOOTSTRAP_RESAMPLES = 2000
"""Bootstrap resamples per interval."""
BOOTSTRAP_SEED = 0
"""Default seed of the bootstrap generator."""
COURSE_RESAMPLES = 10_000
"""Resamples of the courses per Table III interval (courses are few, so resampling is cheap)."""
EXACT_SIGN_FLIPS = 16
"""Up to this many courses the sign-flip test enumerates all 2^n sign patterns (65 536)."""
TRUTH_BORDER_CELLS = 10
"""Cells left out on each side of a map by the truth metrics (the normalization's border)."""


@dataclass(frozen=True)
class Interval:
    """A statistic and its bootstrap confidence interval."""

    estimate: float
    """The statistic on the data itself (a mean MHD [m], or a mean difference [m])."""
    low: float | None
    """Lower bound; None when there is too little data to resample (N < 2)."""
    high: float | None
    """Upper bound; None when N < 2."""
    level: float
    """Confidence level, e.g. 0.95."""
    seeds: int
    """S, evaluations (training seeds) resampled."""
    samples: int
    """N, test samples resampled."""

    def excludes_zero(self) -> bool:
        """True where the whole interval lies on one side of 0 (a bound of exactly 0 does not)."""
        if self.low is None or self.high is None:
            return False
        return self.high < 0.0 or self.low > 0.0

    def to_json(self) -> dict[str, Any]:
        """Plain JSON data."""
        return {
            "estimate": self.estimate,
            "low": self.low,
            "high": self.high,
            "level": self.level,
            "seeds": self.seeds,
            "samples": self.samples,
        }


def resample_indices(rng: np.random.Generator, n: int, resamples: int) -> np.ndarray:
    """int [R, n]: ``resamples`` draws of n of the items 0..n-1 with replacement, the one
    resampler of every interval in this module (test samples, seeds, groups or courses)."""
    if n < 1:
        raise ValueError(f"n (items to resample) must be >= 1, got {n}")
    return rng.integers(0, n, size=(resamples, n))


def bootstrap_mean_ci(
    values: np.ndarray | Sequence[float] | Sequence[Sequence[float]],
    level: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Interval:
    """Mean of values [N] (or [S, N]: seeds x samples) with its bootstrap interval.

    [S, N] draws S seeds and N samples with replacement per resample (the same sample columns for
    every drawn seed: they are evaluations of the same test samples).
    """
    matrix = _matrix(values, "values")
    _check_level(level, resamples)
    rng = np.random.default_rng(seed)
    estimate = float(matrix.mean())
    seeds, samples = matrix.shape
    if samples < 2:
        return Interval(estimate, None, None, level, seeds, samples)
    rows = resample_indices(rng, seeds, resamples)  # [R, S]
    columns = resample_indices(rng, samples, resamples)  # [R, N]
    draws = _resampled_means(matrix, rows, columns)  # [R]
    low, high = _quantiles(draws, level)
    return Interval(estimate, low, high, level, seeds, samples)


def bootstrap_ci(
    values: np.ndarray | Sequence[float],
    statistic: Any = np.mean,
    level: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """Percentile bootstrap interval of any ``statistic`` over values [N] (or [N, k]: rows
    resampled together, e.g. paired measurements); (nan, nan) for N = 0."""
    _check_level(level, resamples)
    data = np.asarray(values, dtype=np.float64)
    n = len(data)
    if n == 0:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    picks = resample_indices(rng, n, resamples)  # [R, N]
    draws = np.array([statistic(data[p]) for p in picks])  # [R]
    return _quantiles(draws, level)


def cluster_bootstrap_ci(
    values: np.ndarray | Sequence[float],
    groups: Sequence[Any],
    statistic: Any = np.mean,
    level: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` over values [N] (or [N, k], rows kept
    together) that resamples whole groups: each resample draws G of the G distinct ``groups``
    [N] labels with replacement and takes every row of each drawn group.

    For rows that are not independent, such as the overlapping windows of one expert run: the
    run is the unit that was sampled, so the interval is as wide as the runs vary. (nan, nan)
    for N = 0; with one group every resample is the data itself.
    """
    _check_level(level, resamples)
    data = np.asarray(values, dtype=np.float64)
    labels = list(groups)
    if len(labels) != len(data):
        raise ValueError(f"groups must label each of the {len(data)} rows, got {len(labels)}")
    if len(data) == 0:
        return (float("nan"), float("nan"))
    _, index = np.unique(np.asarray([str(g) for g in labels]), return_inverse=True)
    members = [np.flatnonzero(index == g) for g in range(int(index.max()) + 1)]  # G x [n_g]
    rng = np.random.default_rng(seed)
    picks = resample_indices(rng, len(members), resamples)  # [R, G]
    draws = np.array([statistic(data[np.concatenate([members[g] for g in p])]) for p in picks])
    return _quantiles(draws, level)


def paired_difference_ci(
    a: np.ndarray | Sequence[float] | Sequence[Sequence[float]],
    b: np.ndarray | Sequence[float] | Sequence[Sequence[float]],
    level: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Interval:
    """mean(a) - mean(b) with a paired bootstrap interval.

    a: [N] or [S_a, N], b: [N] or [S_b, N], column j of both the same test sample. Each resample
    draws one set of N sample columns for both (the pairing) and seeds of a and of b
    independently. A negative difference of MHDs is an improvement of a over b.
    """
    first, second = _matrix(a, "a"), _matrix(b, "b")
    if first.shape[1] != second.shape[1]:
        raise ValueError(
            f"a and b must hold the same test samples (columns); got {first.shape[1]} and "
            f"{second.shape[1]}"
        )
    _check_level(level, resamples)
    rng = np.random.default_rng(seed)
    estimate = float(first.mean() - second.mean())
    samples = first.shape[1]
    seeds = max(first.shape[0], second.shape[0])
    if samples < 2:
        return Interval(estimate, None, None, level, seeds, samples)
    rows_a = resample_indices(rng, first.shape[0], resamples)  # [R, S_a]
    rows_b = resample_indices(rng, second.shape[0], resamples)  # [R, S_b]
    columns = resample_indices(rng, samples, resamples)  # [R, N]
    draws = _resampled_means(first, rows_a, columns) - _resampled_means(second, rows_b, columns)
    low, high = _quantiles(draws, level)
    return Interval(estimate, low, high, level, seeds, samples)


def improvement_claim(difference: Interval) -> str:
    """What a paired MHD difference (method minus reference) lets one say.

    ``"improvement"`` where the interval lies below 0, ``"worse"`` where it lies above, and
    ``"no claim"`` where it holds 0 (or could not be computed).
    """
    if not difference.excludes_zero():
        return "no claim"
    return "improvement" if difference.estimate < 0 else "worse"


@dataclass(frozen=True)
class MeanCI:
    """A mean over courses (Table III) and its CONFIDENCE bootstrap interval (None below two)."""

    mean: float
    """The mean."""
    lo: float | None
    """Lower end of the interval (never below the smallest value: a count's is >= 0)."""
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
    p_sign_flip: float = 1.0
    """Two-sided p of the paired sign-flip test that the mean difference is 0
    (``sign_flip_p``)."""
    level: float = CONFIDENCE
    """The interval's confidence level."""

    @property
    def resolved(self) -> bool:
        """Whether the difference is evidence: its interval excludes 0 and the sign-flip test
        rejects 0 at 1 - level. With few courses a percentile interval excludes 0 whenever
        every course's difference shares a sign (4 courses: a 1 in 8 chance under no effect),
        so the interval alone over-claims; the exact test needs 6 courses at 95% (p >= 2 / 2^n).
        """
        return (
            self.n >= 2
            and resolved(self.lo, self.hi)
            and self.p_sign_flip <= 1.0 - self.level + 1e-12
        )

    def to_json(self) -> dict[str, Any]:
        return asdict(self) | {"resolved": self.resolved}


def mean_ci(
    values: np.ndarray | Sequence[float],
    level: float = CONFIDENCE,
    resamples: int = COURSE_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> MeanCI:
    """The mean of values [n] (n >= 1, finite: one per course) and its percentile bootstrap
    interval over the courses (``bootstrap_mean_ci``), inside [min, max] of the values."""
    x = _finite_1d(values, "values")
    interval = bootstrap_mean_ci(x, level, resamples, seed)
    std = float(x.std(ddof=1)) if len(x) > 1 else 0.0
    return MeanCI(interval.estimate, interval.low, interval.high, len(x), std)


def paired_bootstrap(
    a: np.ndarray | Sequence[float],
    b: np.ndarray | Sequence[float],
    level: float = CONFIDENCE,
    samples: int = COURSE_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> PairedDiff:
    """Paired bootstrap of a - b over courses: a [n], b [n], course i of both the same; each
    resample draws n courses (``resample_indices``) for both. Identical a and b give [0, 0]."""
    a_, b_ = _finite_1d(a, "a"), _finite_1d(b, "b")
    if a_.shape != b_.shape:
        raise ValueError(f"a and b must pair course by course, got {len(a_)} and {len(b_)} values")
    _check_level(level, samples)
    n = len(a_)
    rows = resample_indices(np.random.default_rng(seed), n, samples)  # [R, n] courses
    lo, hi = _quantiles((a_ - b_)[rows].mean(axis=1), level)  # of [R] mean differences
    relative = relative_lo = relative_hi = None
    if b_.sum() > 0:
        relative = float(a_.sum() / b_.sum() - 1.0)
        sa, sb = a_[rows].sum(axis=1), b_[rows].sum(axis=1)  # [R], [R]
        ok = sb > 0
        relative_lo, relative_hi = _quantiles(sa[ok] / sb[ok] - 1.0, level)
    return PairedDiff(
        p_sign_flip=sign_flip_p(a_ - b_, samples, seed),
        level=level,
        mean=float((a_ - b_).mean()),
        lo=lo,
        hi=hi,
        n=n,
        mean_a=float(a_.mean()),
        mean_b=float(b_.mean()),
        relative=relative,
        relative_lo=relative_lo,
        relative_hi=relative_hi,
    )


def sign_flip_p(
    differences: np.ndarray | Sequence[float],
    resamples: int = COURSE_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> float:
    """Two-sided p of the paired sign-flip (randomization) test of mean 0 over differences [n].

    Under no effect each course's difference is as likely with either sign, so p is the share
    of sign patterns whose |mean| reaches the observed |mean|: all 2^n patterns for n <=
    ``EXACT_SIGN_FLIPS`` (exact; its smallest value is 2 / 2^n), else ``resamples`` random ones
    plus the observed (seeded). 1.0 for an all-zero difference.
    """
    d = _finite_1d(differences, "differences")
    n = len(d)
    observed = abs(d.mean()) - 1e-12 * (1.0 + np.abs(d).max())  # ties count as reaching it
    if n <= EXACT_SIGN_FLIPS:
        bits = (np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1  # [2^n, n]
        means = np.abs(((1 - 2 * bits) * d).mean(axis=1))  # [2^n]
        return float((means >= observed).mean())
    signs = np.random.default_rng(seed).choice([-1.0, 1.0], size=(resamples, n))
    reached = int((np.abs((signs * d).mean(axis=1)) >= observed).sum())
    return (reached + 1) / (resamples + 1)


def resolved(lo: float | None, hi: float | None) -> bool:
    """Whether the interval [lo, hi] excludes 0 (False without an interval)."""
    return lo is not None and hi is not None and (lo > 0 or hi < 0)


def _finite_1d(values: np.ndarray | Sequence[float], name: str) -> np.ndarray:
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or len(x) < 1:
        raise ValueError(f"{name} must be a 1-d array of >= 1 values, got shape {list(x.shape)}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite, got {x.tolist()}")
    return x


def interior_mask(shape: tuple[int, int], border: int = TRUTH_BORDER_CELLS) -> np.ndarray:
    """bool [nx, ny]: True away from the ``border``-cell frame of the map."""
    nx, ny = shape
    if border < 0 or 2 * border >= min(nx, ny):
        raise ValueError(
            f"border must be in [0, {(min(nx, ny) - 1) // 2}] cells for a {nx} x {ny} map, "
            f"got {border}"
        )
    mask = np.zeros((nx, ny), dtype=bool)
    mask[border : nx - border, border : ny - border] = True
    return mask


def truth_spearman(
    cost: np.ndarray, truth_cost: np.ndarray, lethal: np.ndarray, border: int = TRUTH_BORDER_CELLS
) -> float | None:
    """Spearman rank correlation between a costmap and the true cost, over interior non-lethal
    cells.

    cost, truth_cost: float [nx, ny]; lethal: bool [nx, ny]. None where it is undefined (fewer
    than 2 cells, or either map constant over them, as the zero costmap is).
    """
    from scipy.stats import spearmanr

    cells = _interior(cost, truth_cost, lethal, border) & ~np.asarray(lethal, dtype=bool)
    x = np.asarray(cost, dtype=np.float64)[cells]
    y = np.asarray(truth_cost, dtype=np.float64)[cells]
    if x.size < 2 or np.ptp(x) == 0.0 or np.ptp(y) == 0.0:
        return None
    return float(spearmanr(x, y).statistic)


def truth_auroc_lethal(
    cost: np.ndarray, lethal: np.ndarray, border: int = TRUTH_BORDER_CELLS
) -> float | None:
    """AUROC of the cost as a score of lethal cells against the other interior cells.

    The Mann-Whitney statistic U / (n_lethal n_other) with average ranks (a tie counts one half):
    the chance that a random lethal cell costs more than a random other one. cost: float [nx, ny];
    lethal: bool [nx, ny]. None where the interior holds no lethal cell or no other cell.
    """
    from scipy.stats import rankdata

    cells = _interior(cost, cost, lethal, border)
    scores = np.asarray(cost, dtype=np.float64)[cells]
    positive = np.asarray(lethal, dtype=bool)[cells]
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    ranks = rankdata(scores)  # average ranks, 1-based
    u = ranks[positive].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def mean_defined(values: Sequence[float | None]) -> tuple[float | None, int]:
    """(mean of the values that are not None, how many there were); (None, 0) for none."""
    kept = [float(v) for v in values if v is not None]
    return (float(np.mean(kept)) if kept else None), len(kept)


def _interior(
    cost: np.ndarray, truth_cost: np.ndarray, lethal: np.ndarray, border: int
) -> np.ndarray:
    shapes = {np.shape(cost), np.shape(truth_cost), np.shape(lethal)}
    if len(shapes) != 1 or len(np.shape(cost)) != 2:
        raise ValueError(
            f"cost, truth cost and lethal must be maps [nx, ny] of one shape; got "
            f"{[np.shape(cost), np.shape(truth_cost), np.shape(lethal)]}"
        )
    if not np.all(np.isfinite(cost)):
        raise ValueError("cost holds non-finite values")
    nx, ny = np.shape(cost)
    return interior_mask((nx, ny), border)


def _matrix(values: Any, name: str) -> np.ndarray:
    matrix = np.asarray(values, dtype=np.float64)
    if matrix.ndim == 1:
        matrix = matrix[None, :]
    if matrix.ndim != 2 or matrix.shape[0] < 1 or matrix.shape[1] < 1:
        raise ValueError(f"{name} must be [N] or [S, N] with S, N >= 1, got {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} holds non-finite values")
    return matrix


def _check_level(level: float, resamples: int) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples!r}")


def _resampled_means(matrix: np.ndarray, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """matrix [S, N], rows [R, S], columns [R, N] -> [R]: the mean of each resampled matrix."""
    picked = matrix[rows]  # [R, S, N]
    picked = np.take_along_axis(picked, columns[:, None, :], axis=2)  # [R, S, N]
    return picked.mean(axis=(1, 2))


def _quantiles(draws: np.ndarray, level: float) -> tuple[float, float]:
    low, high = np.quantile(draws, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(low), float(high)


__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "CONFIDENCE",
    "COURSE_RESAMPLES",
    "TRUTH_BORDER_CELLS",
    "Interval",
    "MeanCI",
    "PairedDiff",
    "bootstrap_ci",
    "bootstrap_mean_ci",
    "cluster_bootstrap_ci",
    "improvement_claim",
    "interior_mask",
    "mean_ci",
    "mean_defined",
    "paired_bootstrap",
    "paired_difference_ci",
    "resample_indices",
    "resolved",
    "truth_auroc_lethal",
    "truth_spearman",
]
