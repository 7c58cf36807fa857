"""Bootstrap intervals, paired claims and the truth metrics, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.eval.statistics import (
    bootstrap_ci,
    bootstrap_mean_ci,
    cluster_bootstrap_ci,
    improvement_claim,
    interior_mask,
    mean_defined,
    paired_difference_ci,
    truth_auroc_lethal,
    truth_spearman,
)


def test_the_interval_of_a_known_sample_covers_its_mean_and_shrinks_with_n() -> None:
    rng = np.random.default_rng(7)
    widths = []
    for n in (20, 80, 320):
        values = rng.normal(3.0, 1.0, size=n)
        interval = bootstrap_mean_ci(values, seed=0)
        assert interval.estimate == pytest.approx(values.mean())
        assert interval.low < values.mean() < interval.high
        assert interval.low < 3.0 < interval.high  # the true mean, at these seeds
        widths.append(interval.high - interval.low)
    # the width goes as 1 / sqrt(n): about halves for 4x the samples
    assert widths[1] < 0.7 * widths[0] and widths[2] < 0.7 * widths[1]


def test_the_interval_is_reproducible_from_its_seed() -> None:
    values = np.arange(10.0)
    assert bootstrap_mean_ci(values, seed=3) == bootstrap_mean_ci(values, seed=3)
    assert bootstrap_mean_ci(values, seed=3) != bootstrap_mean_ci(values, seed=4)


def test_one_sample_has_no_interval_and_makes_no_claim() -> None:
    interval = paired_difference_ci([1.0], [2.0])
    assert interval.estimate == -1.0 and interval.low is None and interval.high is None
    assert improvement_claim(interval) == "no claim"


def test_two_identical_result_sets_make_no_claim() -> None:
    values = np.random.default_rng(1).uniform(0.5, 2.0, size=50)
    interval = paired_difference_ci(values, values.copy())
    assert (interval.estimate, interval.low, interval.high) == (0.0, 0.0, 0.0)
    assert not interval.excludes_zero()
    assert improvement_claim(interval) == "no claim"


def test_a_consistent_paired_gain_is_claimed_and_a_loss_is_called_worse() -> None:
    rng = np.random.default_rng(2)
    reference = rng.uniform(1.0, 3.0, size=40)  # samples differ a lot from each other ...
    better = reference - 0.2 + rng.normal(0.0, 0.02, size=40)  # ... but pairwise by ~0.2 m
    interval = paired_difference_ci(better, reference)
    assert interval.high < 0 and improvement_claim(interval) == "improvement"
    assert improvement_claim(paired_difference_ci(reference, better)) == "worse"
    # unpaired, the spread between samples would hide it: the separate intervals overlap
    a, b = bootstrap_mean_ci(better), bootstrap_mean_ci(reference)
    assert a.high > b.low


def test_seeds_and_samples_are_resampled_together() -> None:
    matrix = np.array([[1.0, 2.0, 3.0], [2.0, 3.0, 4.0]])  # [S=2, N=3], mean 2.5
    interval = bootstrap_mean_ci(matrix)
    assert interval.estimate == pytest.approx(2.5)
    assert (interval.seeds, interval.samples) == (2, 3)
    assert 1.0 <= interval.low < 2.5 < interval.high <= 4.0
    with pytest.raises(ValueError, match="same test samples"):
        paired_difference_ci(matrix, [1.0, 2.0])
    with pytest.raises(ValueError, match="non-finite"):
        bootstrap_mean_ci([1.0, float("nan")])


def _four_by_four() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 6 x 6 map whose 4 x 4 interior (border 1) holds costs 0..15; the frame holds values
    that would change every metric if it were counted."""
    cost = np.full((6, 6), 100.0)
    truth = np.full((6, 6), -100.0)
    lethal = np.zeros((6, 6), dtype=bool)
    lethal[0, :3] = True
    inner = np.arange(16.0).reshape(4, 4)
    cost[1:5, 1:5] = inner
    truth[1:5, 1:5] = inner
    truth[1, 1], truth[1, 2] = 1.0, 0.0  # the cells of cost 0 and 1 swap their true rank
    lethal[2, 3] = True  # the cell of cost 6
    lethal[4, 4] = True  # the cell of cost 15
    return cost, truth, lethal


def test_truth_spearman_matches_the_hand_computed_value() -> None:
    cost, truth, lethal = _four_by_four()
    # 14 non-lethal interior cells, ranks equal but for one swapped pair: sum d^2 = 2
    expected = 1.0 - 6.0 * 2.0 / (14 * (14**2 - 1))
    assert truth_spearman(cost, truth, lethal, border=1) == pytest.approx(expected, abs=1e-12)


def test_truth_auroc_matches_the_hand_computed_value() -> None:
    cost, _, lethal = _four_by_four()
    # lethal costs 15 and 6 against 14 others: 15 beats all 14, 6 beats 0..5 (6): U = 20
    assert truth_auroc_lethal(cost, lethal, border=1) == pytest.approx(20 / 28, abs=1e-12)


def test_truth_metrics_of_a_constant_costmap() -> None:
    _, truth, lethal = _four_by_four()
    zero = np.zeros((6, 6))
    assert truth_spearman(zero, truth, lethal, border=1) is None  # undefined
    assert truth_auroc_lethal(zero, lethal, border=1) == pytest.approx(0.5)  # all ties
    assert truth_auroc_lethal(zero, np.zeros((6, 6), dtype=bool), border=1) is None
    assert mean_defined([None, 0.2, 0.4]) == (pytest.approx(0.3), 2)
    assert mean_defined([None]) == (None, 0)


def test_the_border_must_leave_an_interior() -> None:
    assert interior_mask((6, 6), 1).sum() == 16
    with pytest.raises(ValueError, match="border"):
        interior_mask((6, 6), 3)
    cost, truth, lethal = _four_by_four()
    with pytest.raises(ValueError, match="one shape"):
        truth_spearman(cost, truth[:5], lethal, border=1)


def test_the_cluster_bootstrap_resamples_whole_groups() -> None:
    # Two runs of 10 windows each, every window of run a at 0 and of run b at 1. Resampling the
    # 2 runs gives means 0 (a, a), 0.5 (a, b or b, a) and 1 (b, b), each pure pair with chance
    # 1/4 > 2.5%: the interval is [0, 1]. Resampling the 20 windows alone it would be narrow.
    values = np.array([0.0] * 10 + [1.0] * 10)
    groups = ["a"] * 10 + ["b"] * 10
    assert cluster_bootstrap_ci(values, groups) == (0.0, 1.0)
    lo, hi = bootstrap_ci(values)
    assert 0.2 < lo < hi < 0.8


def test_the_cluster_bootstrap_of_one_group_is_the_statistic_itself() -> None:
    values = np.array([[1.0, 2.0], [3.0, 2.0], [2.0, 2.0]])  # rows kept together
    ratio = lambda rows: rows[:, 0].mean() / rows[:, 1].mean()  # noqa: E731
    assert cluster_bootstrap_ci(values, ["run"] * 3, ratio) == (1.0, 1.0)
    with pytest.raises(ValueError, match="groups"):
        cluster_bootstrap_ci(values, ["run"] * 2)
