"""Tables I and II from hand-made evaluation and run records, against hand-computed numbers."""

from __future__ import annotations

from typing import Any

import pytest

from riskmap.eval.tables import (
    build_tables,
    render_markdown,
    results,
    run_seconds_per_sample,
    table_one,
    table_two,
)


def _evaluation(
    method: str,
    mean: float,
    model: str | None = None,
    nu: float = 0.0,
    seed: int = 0,
    fingerprint: str = "abc",
) -> dict[str, Any]:
    settings: dict[str, Any] = {"data_fingerprint": fingerprint, "train_seed": seed}
    if model is not None:
        settings["model"] = model
    per_sample = [
        {"sample_id": "s0", "mhd_m": mean - 0.1},
        {"sample_id": "s1", "mhd_m": mean + 0.1},
    ]
    return {
        "method": method,
        "nu": nu,
        "mean": mean,
        "std": 0.2**0.5,
        "n": 2,
        "per_sample": per_sample,
        "settings": settings,
        "source": f"{model or method}-{seed}",
    }


def _paper_like() -> list[dict[str, Any]]:
    return [
        _evaluation("occupancy", 2.0),
        *(_evaluation("learned", m, "linear", seed=s) for s, m in enumerate((1.0, 1.2, 1.1))),
        _evaluation("learned", 1.5, "resnet"),
        _evaluation("learned", 0.2, "linear", nu=0.5),  # another risk level: not in the nu=0 table
        _evaluation("oracle", 0.5),
    ]


def test_rows_are_mean_and_sample_std_over_seeds() -> None:
    table = table_one(_paper_like(), nu=0.0)
    rows = {row["method"]: row for row in table["rows"]}
    assert [row["method"] for row in table["rows"]] == [
        "zero",
        "occupancy",
        "occupancy_fixed",
        "linear",
        "linear_sigmoid",
        "resnet",
        "resnet_sigmoid",
        "oracle",
        "supervised",
    ]
    assert rows["linear"]["mean_m"] == pytest.approx(1.1)
    assert rows["linear"]["std_m"] == pytest.approx(0.1)  # ddof 1 over 1.0, 1.2, 1.1
    assert rows["linear"]["seeds"] == 3
    assert rows["linear"]["train_seeds"] == [0, 1, 2]
    assert rows["resnet"]["seeds"] == 1 and rows["resnet"]["std_m"] is None
    assert rows["resnet_sigmoid"]["mean_m"] is None and rows["resnet_sigmoid"]["seeds"] == 0
    assert any("another nu" in note for note in table["notes"])


def test_results_give_reduction_gap_closed_and_the_44_percent_verdict() -> None:
    out = results(table_one(_paper_like()))
    assert out["best_method"] == "linear"
    assert out["reduction_vs_occupancy"] == pytest.approx(1 - 1.1 / 2.0)  # 45%
    assert out["gap_closed"] == pytest.approx((2.0 - 1.1) / (2.0 - 0.5))  # 60%
    assert out["target_met"] is True
    assert "45.0%" in out["statements"][0] and "meets" in out["statements"][0]


def test_a_missed_target_is_said_plainly_with_numbers() -> None:
    evaluations = [_evaluation("occupancy", 1.5), _evaluation("learned", 1.0, "resnet_sigmoid")]
    out = results(table_one(evaluations))
    assert out["target_met"] is False
    assert out["reduction_vs_occupancy"] == pytest.approx(1 / 3)
    statement = out["statements"][0]
    assert "MISSES" in statement and "33.3%" in statement and "1.000 m" in statement
    assert "short by 10.7 points" in statement
    assert any("no oracle" in s for s in out["statements"])


def test_missing_rows_and_an_oracle_worse_than_occupancy_are_reported() -> None:
    assert "cannot compare" in results(table_one([_evaluation("oracle", 1.0)]))["statements"][0]
    evaluations = [
        _evaluation("occupancy", 1.0),
        _evaluation("learned", 0.8, "linear"),
        _evaluation("oracle", 1.2),
    ]
    out = results(table_one(evaluations))
    assert out["gap_closed"] is None
    assert any("undefined" in s for s in out["statements"])


def test_evaluations_of_different_test_splits_are_refused() -> None:
    evaluations = [_evaluation("occupancy", 1.0), _evaluation("oracle", 0.5, fingerprint="other")]
    with pytest.raises(ValueError, match="2 different test splits"):
        table_one(evaluations)


def test_table_two_uses_the_epochs_after_the_first_and_says_vi_is_not_measured() -> None:
    log = [{"ms_per_sample": 100.0}, {"ms_per_sample": 10.0}, {"ms_per_sample": 12.0}]
    ours = {"path": "r0", "model": "linear", "algo": "maxent_mppi", "seed": 0, "log": log}
    assert run_seconds_per_sample(ours) == pytest.approx(0.011)
    assert run_seconds_per_sample({"log": [{"ms_per_sample": 7.0}]}) == pytest.approx(0.007)
    table = table_two([ours])
    rows = {row["algo"]: row for row in table["rows"]}
    assert rows["ours"]["seconds_per_sample"] == pytest.approx(0.011)
    assert (rows["ours"]["kinematics"], rows["ours"]["dynamics"]) == (True, True)
    assert rows["vi"]["seconds_per_sample"] is None
    assert (rows["vi"]["kinematics"], rows["vi"]["dynamics"]) == (False, False)
    markdown = render_markdown(build_tables([], [ours]))
    assert "| value iteration | not measured | 0 | no | no |" in markdown


def test_table_two_measures_value_iteration_runs_when_present() -> None:
    vi = [
        {
            "path": f"v{s}",
            "model": "linear",
            "algo": "vi",
            "seed": s,
            "log": [{"ms_per_sample": ms}],
        }
        for s, ms in enumerate((900.0, 1100.0))
    ]
    rows = {row["algo"]: row for row in table_two(vi)["rows"]}
    assert rows["vi"]["seconds_per_sample"] == pytest.approx(1.0)
    assert rows["vi"]["std_s"] == pytest.approx(2**0.5 * 0.1)
    assert rows["vi"]["runs"] == 2


def test_markdown_shows_every_row_the_results_and_the_papers_figures() -> None:
    markdown = render_markdown(build_tables(_paper_like(), []))
    assert "| linear | 1.100 +- 0.100 | [" in markdown and "| 3 | 2 |" in markdown
    assert "| resnet | 1.500 +- n/a | [1.400, 1.600] | 1 |" in markdown  # 1.4 and 1.6
    assert "| linear_sigmoid | not evaluated | - | 0 |" in markdown
    assert "| oracle (true cost) | 0.500 +- n/a | [0.400, 0.600] | 1 |" in markdown
    assert "| supervised (ceiling, sees the truth) | not evaluated |" in markdown
    assert "44%" in markdown and "0.3 s" in markdown and "2.0 s" in markdown
    assert "MHD reduction 45.0%" in markdown


def test_value_iteration_evaluations_are_not_mixed_into_our_rows() -> None:
    vi = _evaluation("learned", 0.1, "linear")
    vi["settings"]["algo"] = "vi"
    table = table_one([_evaluation("occupancy", 2.0), vi])
    rows = {row["method"]: row for row in table["rows"]}
    assert rows["linear"]["seeds"] == 0
    assert any("linear (value iteration)" in note for note in table["notes"])


def test_a_run_without_an_evaluation_at_nu_gets_a_note() -> None:
    evaluation = _evaluation("learned", 1.0, "linear")
    evaluation["source"] = "runs/a/eval_learned_nu0.json"
    runs = [
        {"path": "runs/a", "model": "linear", "algo": "maxent_mppi", "log": []},
        {"path": "runs/b", "model": "linear", "algo": "maxent_mppi", "log": []},
    ]
    notes = build_tables([evaluation], runs)["table_1"]["notes"]
    assert notes == [
        "run runs/b has no evaluation at nu = 0: run riskmap evaluate --run runs/b --nu 0"
    ]


def _per_sample(method: str, values: list[float], model: str | None = None, seed: int = 0):
    evaluation = _evaluation(method, float(sum(values) / len(values)), model, seed=seed)
    evaluation["per_sample"] = [
        {"sample_id": f"s{i:02d}", "mhd_m": v} for i, v in enumerate(values)
    ]
    evaluation["n"] = len(values)
    return evaluation


def test_rows_carry_a_bootstrap_interval_around_their_mean() -> None:
    values = [1.0 + 0.1 * (i % 5) for i in range(20)]  # mean 1.2
    table = table_one([_per_sample("zero", values)])
    row = {r["method"]: r for r in table["rows"]}["zero"]
    low, high = row["ci95_m"]
    assert low < 1.2 < high and high - low < 0.2
    assert row["ci_over"] == "test samples" and row["label"] == "zero (floor: goal cost only)"


def test_an_identical_learned_and_occupancy_result_claims_no_improvement() -> None:
    values = [1.0 + 0.1 * (i % 5) for i in range(20)]
    table = table_one(
        [_per_sample("occupancy", values), _per_sample("learned", values, "resnet_sigmoid")]
    )
    (pair,) = table["paired"]
    assert (pair["method"], pair["reference"]) == ("resnet_sigmoid", "occupancy")
    assert pair["difference_m"] == 0.0 and pair["claim"] == "no claim"
    out = results(table)
    assert out["claims"] == {"resnet_sigmoid vs occupancy": "no claim"}
    assert out["target_met"] is False
    assert any("no improvement is claimed" in s for s in out["statements"])
    assert "no improvement is claimed" in render_markdown(
        build_tables(
            [_per_sample("occupancy", values), _per_sample("learned", values, "resnet_sigmoid")], []
        )
    )


def test_a_large_reduction_whose_paired_ci_holds_zero_misses_the_target() -> None:
    occupancy = [2.0, 0.1, 2.0, 0.1, 2.0, 0.1]  # mean 1.05
    learned = [0.1, 2.0, 0.1, 0.1, 0.1, 0.1]  # mean 2.5 / 6: -60%, sample by sample noisy
    out = results(
        table_one([_per_sample("occupancy", occupancy), _per_sample("learned", learned, "linear")])
    )
    assert out["reduction_vs_occupancy"] == pytest.approx(1 - (2.5 / 6) / 1.05)
    assert out["claims"]["linear vs occupancy"] == "no claim"
    assert out["target_met"] is False and "CI holds 0" in out["statements"][0]


def test_results_state_headroom_and_the_zero_to_oracle_gap_closed() -> None:
    evaluations = [
        _per_sample("zero", [1.0, 1.2, 1.1, 1.3]),  # 1.15
        _per_sample("oracle", [0.5, 0.6, 0.5, 0.7]),  # 0.575
        _per_sample("occupancy", [2.0, 2.2, 2.1, 2.3]),
        _per_sample("learned", [0.7, 0.8, 0.8, 0.9], "resnet"),  # 0.8
    ]
    out = results(table_one(evaluations))
    assert out["headroom_zero_over_oracle"] == pytest.approx(1.15 / 0.575)
    assert out["gap_closed_zero_to_oracle"] == pytest.approx((1.15 - 0.8) / (1.15 - 0.575))
    assert out["claims"]["resnet vs zero"] == "improvement"
    assert any(s.startswith("headroom") and "2.00x" in s for s in out["statements"])
    assert any("zero - oracle +0.575 m, paired 95% CI [+" in s for s in out["statements"])


def test_a_headroom_within_noise_computes_no_gap_closed() -> None:
    evaluations = [
        _per_sample("zero", [1.0, 0.2, 1.1, 0.3]),  # 0.65
        _per_sample("oracle", [0.2, 1.0, 0.3, 1.0]),  # 0.625: lower, but not sample by sample
        _per_sample("occupancy", [2.0, 2.2, 2.1, 2.3]),
        _per_sample("learned", [0.7, 0.6, 0.8, 0.5], "resnet"),
    ]
    table = table_one(evaluations)
    assert table["headroom"]["claim"] == "no claim"
    out = results(table)
    assert out["gap_closed_zero_to_oracle"] is None
    assert any("not measurably better" in s for s in out["statements"])


def test_several_seeds_widen_the_interval_over_seeds_and_samples() -> None:
    base = [1.0 + 0.05 * (i % 4) for i in range(12)]
    one = table_one([_per_sample("learned", base, "linear")])
    spread = table_one(
        [
            _per_sample("learned", [v + shift for v in base], "linear", seed=s)
            for s, shift in enumerate((-0.3, 0.0, 0.3))
        ]
    )
    row_one = {r["method"]: r for r in one["rows"]}["linear"]
    row_three = {r["method"]: r for r in spread["rows"]}["linear"]
    assert row_three["ci_over"] == "training seeds and test samples"
    width = lambda row: row["ci95_m"][1] - row["ci95_m"][0]  # noqa: E731
    assert width(row_three) > 2 * width(row_one)


def test_truth_metrics_reach_the_rows_and_the_results() -> None:
    learned = _per_sample("learned", [1.0, 1.1, 1.2], "resnet_sigmoid")
    learned["truth"] = {"spearman": 0.4, "auroc_lethal": 0.9}
    ceiling = _per_sample("supervised", [0.9, 1.0, 1.1])
    ceiling["truth"] = {"spearman": 0.8, "auroc_lethal": 0.95}
    occupancy = _per_sample("occupancy", [2.0, 2.1, 2.2])
    table = table_one([learned, ceiling, occupancy])
    rows = {r["method"]: r for r in table["rows"]}
    assert rows["supervised"]["truth"] == {"spearman": 0.8, "auroc_lethal": 0.95}
    assert [p["reference"] for p in table["paired"]] == ["occupancy"]  # never vs supervised
    statements = results(table)["statements"]
    assert any("0.50x the ceiling's Spearman" in s for s in statements)


def test_a_learner_no_better_than_the_floor_is_said_so() -> None:
    zero = [0.5, 0.6, 0.7, 0.8]
    evaluations = [
        _per_sample("zero", zero),
        _per_sample("oracle", [0.6, 0.7, 0.8, 0.9]),  # worse than zero: no headroom
        _per_sample("occupancy", [2.0, 2.2, 2.1, 2.3]),
        _per_sample("learned", zero, "resnet_sigmoid"),
    ]
    out = results(table_one(evaluations))
    assert out["beats_floor"] is False and out["claims"]["resnet_sigmoid vs zero"] == "no claim"
    assert any("not shown better than the zero costmap" in s for s in out["statements"])
    assert any("no headroom" in s for s in out["statements"])
    assert out["gap_closed_zero_to_oracle"] is None


def test_evaluation_records_and_their_json_make_the_same_table() -> None:
    from riskmap.eval.offline import EvaluationResult

    data = _paper_like()
    records = [EvaluationResult.from_json(e) for e in data]
    assert [r.source for r in records] == [e["source"] for e in data]
    assert "source" not in records[0].to_json()  # where it was read from, not what it holds
    assert table_one(records) == table_one(data)
    with pytest.raises(ValueError, match=r"linear-9 is not a riskmap evaluation: it lacks \['n'\]"):
        table_one(
            [{k: v for k, v in _evaluation("learned", 1.0, "linear", seed=9).items() if k != "n"}]
        )
