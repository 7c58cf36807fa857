"""Table III's statistics on hand-made drive JSONs: CIs, paired differences, claims, refusals."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from riskmap.eval.nav_stats import mean_ci, paired_bootstrap, resolved
from riskmap.eval.navigation import (
    check_comparable,
    findings_text,
    nav_table,
    render_markdown,
    summarize,
)
from riskmap.eval.statistics import sign_flip_p

SIX_COURSES = (1, 3, 5, 7, 9, 11)
"""The fewest courses on which a shift of one sign can be resolved: the exact sign-flip test's
smallest p is 2 / 2^n, 0.031 at n = 6 (0.125 at 4)."""


def _drive(
    method: str,
    course: int,
    interventions: int,
    nu: float = 0.0,
    grass: float = 100.0,
    hidden: float = 50.0,
    distance: float = 800.0,
    config: dict | None = None,
) -> dict[str, Any]:
    return {
        "method": method,
        "nu": nu,
        "course": {"world_seed": course, "waypoints": [[float(course), 0.0]]},
        "metrics": {
            "interventions": interventions,
            "interventions_by_cause": {"obstacle": interventions},
            "autonomous_distance_m": distance,
            "autonomous_speed_mps": 3.0,
            "true_cost_per_km": 500.0,
            "tall_grass_distance_m": grass,
            "hidden_risk_distance_m": hidden,
            "min_lethal_distance_m": 1.0,
            "autonomous_time_s": distance / 3.0,
            "real_time_factor": 5.0,
        },
        "settings": {"config": config or {"course": {"total_length_m": 800.0}, "threads": 1}},
    }


def test_mean_ci_is_the_percentile_bootstrap_over_courses() -> None:
    # Two courses 0 and 2: a resample's mean is 0, 1 or 2 with chances 1/4, 1/2, 1/4, so the
    # 2.5% and 97.5% quantiles are 0 and 2 (a Student-t interval: 1 +- 12.7 * sqrt(2) / sqrt(2)).
    got = mean_ci([0.0, 2.0])
    assert (got.mean, got.lo, got.hi, got.n) == (1.0, 0.0, 2.0, 2)
    assert got.std == pytest.approx(math.sqrt(2.0))
    one = mean_ci([4.0])
    assert (one.mean, one.lo, one.hi, one.std) == (4.0, None, None, 0.0)


def test_the_ci_of_a_count_never_reaches_below_zero() -> None:
    # 0, 0, 0, 4 interventions: mean 1, Student-t interval 1 +- 3.18 * 2 / 2 = [-2.18, 4.18].
    got = mean_ci([0.0, 0.0, 0.0, 4.0])
    assert got.mean == 1.0 and got.lo == 0.0 and got.hi is not None and 0.0 < got.hi <= 4.0
    same = mean_ci([3.0, 3.0, 3.0])
    assert (same.lo, same.hi) == (3.0, 3.0)


def test_table_iii_and_table_i_share_one_resampler() -> None:
    # The same seed and resamples: Table III's mean_ci is Table I's bootstrap_mean_ci.
    from riskmap.eval.statistics import bootstrap_mean_ci

    values = [1.0, 5.0, 2.0, 8.0, 0.0]
    interval = bootstrap_mean_ci(values, resamples=500, seed=3)
    got = mean_ci(values, resamples=500, seed=3)
    assert (got.lo, got.hi) == (interval.low, interval.high)


def test_the_paired_ci_of_identical_results_is_zero_and_makes_no_claim() -> None:
    a = [3.0, 0.0, 7.0, 1.0]
    diff = paired_bootstrap(a, a)
    assert (diff.mean, diff.lo, diff.hi) == (0.0, 0.0, 0.0)
    assert not diff.resolved and diff.relative == 0.0
    courses = zip((1, 3, 5, 7), a, strict=True)
    results = [_drive(m, c, n) for c, n in courses for m in ("occupancy", "learned")]
    findings = nav_table(results)["findings"]
    r = findings["interventions_cvar0_vs_baseline"]["occupancy"]
    assert (r["lo"], r["hi"], r["resolved"], r["met"]) == (0.0, 0.0, False, False)
    text = "\n".join(findings_text(findings))
    assert "not resolved" in text and "fewer" not in text


def test_a_shift_on_every_course_is_resolved_and_stated() -> None:
    # Learned has 2 fewer interventions than the baseline on each of 6 courses (6, 4, 8, 2, 6, 4).
    base, courses = [6, 4, 8, 2, 6, 4], (1, 3, 5, 7, 9, 11)
    results = [_drive("occupancy", c, n) for c, n in zip(courses, base, strict=True)]
    results += [_drive("learned", c, n - 2) for c, n in zip(courses, base, strict=True)]
    r = nav_table(results)["findings"]["interventions_cvar0_vs_baseline"]["occupancy"]
    assert r["mean"] == -2.0 and r["lo"] == -2.0 and r["hi"] == -2.0 and r["resolved"]
    assert r["p_sign_flip"] == pytest.approx(2 / 64)  # only all-minus and all-plus reach |2|
    assert r["fewer_fraction"] == pytest.approx(12 / 30)  # 18 of 30 left: 40% fewer
    assert not r["met"]  # the paper's 57% is not reached
    text = "\n".join(findings_text(nav_table(results)["findings"]))
    assert "40% fewer interventions" in text and "NOT met" in text


def test_four_courses_sharing_a_sign_are_not_yet_evidence() -> None:
    # The same shift on 4 courses: the percentile CI is [-2, -2], but under no effect all four
    # signs agree with probability 2 / 16, so the exact sign-flip test cannot reject at 5%.
    base, courses = [6, 4, 8, 2], (1, 3, 5, 7)
    results = [_drive("occupancy", c, n) for c, n in zip(courses, base, strict=True)]
    results += [_drive("learned", c, n - 2) for c, n in zip(courses, base, strict=True)]
    findings = nav_table(results)["findings"]
    r = findings["interventions_cvar0_vs_baseline"]["occupancy"]
    assert (r["lo"], r["hi"], r["p_sign_flip"], r["resolved"]) == (-2.0, -2.0, 0.125, False)
    text = "\n".join(findings_text(findings))
    assert "not resolved (the sign-flip test's p 0.125 > 0.05 with 4 courses)" in text
    assert "fewer interventions" not in text


def test_the_sign_flip_p_is_exact_for_few_courses_and_sampled_for_many() -> None:
    # d = 1, 2, 3: |mean| 2 is reached only by +++ and ---; |mean| of +,+,- is 0 etc.
    assert sign_flip_p([1.0, 2.0, 3.0]) == pytest.approx(2 / 8)
    # d = 3, -1: patterns (3,-1) (-3,1) reach |1|; (3,1) (-3,-1) reach |2|: all 4 reach 1
    assert sign_flip_p([3.0, -1.0]) == 1.0
    assert sign_flip_p([0.0, 0.0, 0.0]) == 1.0
    many = sign_flip_p(np.ones(30), resamples=2000, seed=1)  # exact p: 2 / 2^30
    assert many == pytest.approx(1 / 2001)  # no random pattern reaches it but the observed
    noise = sign_flip_p(np.random.default_rng(0).normal(size=40), resamples=2000, seed=1)
    assert 0.05 < noise <= 1.0


def test_one_course_resolves_nothing() -> None:
    diff = paired_bootstrap([0.0], [5.0])  # every resample is the one course: [-5, -5]
    assert (diff.lo, diff.hi, diff.n) == (-5.0, -5.0, 1) and not diff.resolved


def test_a_mixed_difference_is_not_resolved() -> None:
    diff = paired_bootstrap([0.0, 5.0, 1.0, 6.0], [3.0, 2.0, 4.0, 3.0])  # -3, +3, -3, +3
    assert diff.mean == 0.0 and diff.lo < 0 < diff.hi and not diff.resolved
    assert resolved(0.5, 2.0) and resolved(-2.0, -0.1) and not resolved(None, None)


def test_summarize_gives_a_ci_per_column_and_orders_rows() -> None:
    results = [_drive("oracle", c, n) for c, n in ((1, 0), (3, 1))]
    results += [_drive("zero", c, 9) for c in (1, 3)]
    results += [_drive("learned", 1, 2, nu=0.9), _drive("learned", 1, 2, nu=-0.9)]
    rows = summarize(results)
    assert [(r["method"], r["nu"]) for r in rows] == [
        ("zero", None),
        ("learned", -0.9),
        ("learned", 0.9),
        ("oracle", None),
    ]
    oracle = rows[-1]["interventions"]
    assert oracle["mean"] == 0.5 and oracle["n"] == 2
    # Courses 0 and 1: resampled means 0, 0.5, 1 (chances 1/4, 1/2, 1/4): the interval [0, 1].
    assert (oracle["lo"], oracle["hi"]) == (0.0, 1.0)
    assert rows[0]["interventions_by_cause"]["obstacle"]["mean"] == 9.0
    assert rows[0]["interventions_by_cause"]["hidden_rock"]["mean"] == 0.0  # an absent cause


def test_trends_over_nu_are_paired_course_by_course() -> None:
    results = []
    offsets = ((1, 0.0), (3, 400.0), (5, 100.0), (7, 250.0), (9, 50.0), (11, 150.0))
    for course, offset in offsets:  # hard and easy courses
        for nu, grass in ((-0.9, 300.0), (0.0, 250.0), (0.9, 200.0)):
            results.append(_drive("learned", course, 2, nu=nu, grass=grass + offset, hidden=60.0))
    findings = nav_table(results)["findings"]
    grass = findings["tall_grass_falls_with_nu"]
    assert grass["met"] and grass["monotone_courses"] == 6
    assert grass["end_difference"]["mean"] == -100.0 and grass["end_difference"]["hi"] == -100.0
    hidden = findings["hidden_risk_falls_with_nu"]
    assert not hidden["met"] and not hidden["end_difference"]["resolved"]  # flat: 0 difference
    assert "hidden-risk distance falls as nu rises: not resolved" in "\n".join(
        findings_text(findings)
    )


def test_the_oracle_target_is_checked_with_its_numbers() -> None:
    results = [_drive("oracle", c, n) for c, n in ((1, 0), (3, 1), (5, 0), (7, 0))]
    oracle = nav_table(results)["findings"]["oracle"]
    assert oracle["mean"] == 0.25 and oracle["met"] and oracle["by_cause"]["obstacle"] == 0.25
    assert "Oracle: 0.25" in render_markdown(nav_table(results))


def test_drives_of_different_settings_or_courses_are_refused() -> None:
    a = _drive("oracle", 1, 0)
    longer = _drive("zero", 3, 0, config={"course": {"total_length_m": 1600.0}, "threads": 1})
    with pytest.raises(ValueError, match="different course settings"):
        check_comparable([a, longer])
    moved = copy.deepcopy(_drive("zero", 1, 0))
    moved["course"]["waypoints"] = [[9.0, 9.0]]
    with pytest.raises(ValueError, match="different waypoints"):
        check_comparable([a, moved])
    with pytest.raises(ValueError, match="one drive per method and course"):
        check_comparable([a, copy.deepcopy(a)])
    threads = _drive("zero", 1, 0, config={"course": {"total_length_m": 800.0}, "threads": 2})
    check_comparable([a, threads])  # the thread count does not change what is driven


def test_the_markdown_names_every_row_and_its_paired_differences() -> None:
    results = []
    for c in SIX_COURSES:
        results += [_drive(m, c, 6) for m in ("zero", "occupancy", "occupancy_fixed")]
        results += [_drive("learned", c, 2, nu=nu) for nu in (-0.9, 0.0, 0.9)]
        results.append(_drive("oracle", c, 0))
    text = render_markdown(nav_table(results))
    order = ["Zero costmap", "fitted", "0.5 m", "CVaR -0.9", "CVaR 0)", "CVaR 0.9", "Oracle"]
    positions = [text.index(name) for name in order]
    assert positions == sorted(positions)
    assert "| IRL (CVaR 0) | Baseline (occupancy, fitted) | 6 | -4.00 [-4.00, -4.00]" in text
    assert "67% fewer interventions" in text and "target met" in text
    pairs = [(c["method"], c["nu"], c["baseline"]) for c in nav_table(results)["paired"]]
    assert ("zero", None, "occupancy") not in pairs  # each pair of baselines once
    assert ("occupancy", None, "zero") in pairs and len(pairs) == len(set(pairs)) == 6 + 5 + 4
    assert np.isfinite(nav_table(results)["paired"][0]["interventions"]["lo"])


def test_a_paired_difference_uses_only_the_courses_both_drove() -> None:
    # occupancy on 1, 3, 5, 7 (5, 5, 5, 100); learned on 1, 3, 5 only (3, 3, 3): the pair is
    # -2 on each of the three shared courses, course 7's 100 never enters.
    results = [_drive("occupancy", c, n) for c, n in ((1, 5), (3, 5), (5, 5), (7, 100))]
    results += [_drive("learned", c, 3) for c in (1, 3, 5)]
    r = nav_table(results)["findings"]["interventions_cvar0_vs_baseline"]["occupancy"]
    assert (r["mean"], r["lo"], r["hi"], r["n"]) == (-2.0, -2.0, -2.0, 3)
    assert r["courses"] == [1, 3, 5]
    assert r["fewer_fraction"] == pytest.approx(6 / 15)  # 9 of 15 left


def test_more_interventions_than_the_baseline_is_no_reduction_claim() -> None:
    results = [_drive("occupancy", c, 2) for c in SIX_COURSES]
    results += [_drive("learned", c, 5) for c in SIX_COURSES]
    findings = nav_table(results)["findings"]
    r = findings["interventions_cvar0_vs_baseline"]["occupancy"]
    assert r["resolved"] and r["lo"] == 3.0 and not r["met"]
    text = "\n".join(findings_text(findings))
    assert "more interventions than the baseline" in text and "fewer" not in text


def test_distance_per_intervention_rising_and_a_resolved_wrong_trend() -> None:
    # Per course, interventions 4, 2, 1 at nu -0.9, 0, 0.9 over 800 m: 200, 400, 800 m each;
    # tall grass rises 100, 150, 200 m: resolved, but the wrong way ("no").
    results = []
    for course in SIX_COURSES:
        for nu, n, grass in ((-0.9, 4, 100.0), (0.0, 2, 150.0), (0.9, 1, 200.0)):
            results.append(_drive("learned", course, n, nu=nu, grass=grass))
    findings = nav_table(results)["findings"]
    per = findings["distance_per_intervention_grows_with_nu"]
    assert per["met"] and per["mean"] == [200.0, 400.0, 800.0] and per["monotone_courses"] == 6
    grass = findings["tall_grass_falls_with_nu"]
    assert not grass["met"] and grass["end_difference"]["lo"] == 100.0
    assert grass["monotone_courses"] == 0
    text = "\n".join(findings_text(findings))
    assert "tall-grass distance falls as nu rises: no (" in text
    assert "distance per intervention grows with nu: yes (" in text


def test_tall_grass_per_km_separates_route_choice_from_route_length() -> None:
    """The demo's pattern: at higher nu the drives are longer (800, 1000, 1250 m), so the
    tall-grass distance rises (200, 220, 250 m: the wrong way) while the share per km driven
    falls (250, 220, 200 m/km) on every course: resolved, with its numbers."""
    results = []
    for course in SIX_COURSES:
        for nu, grass, distance in (
            (-0.9, 200.0, 800.0),
            (0.0, 220.0, 1000.0),
            (0.9, 250.0, 1250.0),
        ):
            results.append(_drive("learned", course, 1, nu=nu, grass=grass, distance=distance))
    findings = nav_table(results)["findings"]
    assert not findings["tall_grass_falls_with_nu"]["met"]
    share = findings["tall_grass_per_km_falls_with_nu"]
    assert share["mean"] == pytest.approx([250.0, 220.0, 200.0])
    assert share["met"] and share["monotone_courses"] == 6
    assert share["end_difference"]["mean"] == pytest.approx(-50.0)
    hidden = findings["hidden_risk_per_km_falls_with_nu"]  # 50 m each: 62.5, 50, 40 m/km
    assert hidden["mean"] == pytest.approx([62.5, 50.0, 40.0])
    text = "\n".join(findings_text(findings))
    assert "tall grass per km driven falls as nu rises: yes (250 m/km (nu -0.9)" in text
