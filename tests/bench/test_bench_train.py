"""`riskmap bench train` runs end to end and checks its targets like for like (a smoke test:
the figures themselves come from the benchmark on a quiet machine, never from a test)."""

import json
from pathlib import Path

import pytest

from riskmap.cli import main


@pytest.mark.slow
def test_bench_train_writes_every_entry_and_target(tmp_path: Path) -> None:
    out = tmp_path / "train.json"
    assert main(["bench", "train", "--repeats", "1", "--threads", "1", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    results = report["results"]
    assert results["train_step_resnet_vi"]["algo"] == "vi"
    assert results["train_step_resnet"]["algo"] == "mppi"
    ratio = report["targets"]["value_iteration_over_ours"]
    vi = results["train_step_resnet_vi"]["median_ms_per_problem"]
    ours = results["train_step_resnet"]["median_ms_per_problem"]
    assert ratio["got"] == vi / ours and ratio["met"] == (vi / ours >= 10)
    profile = report["profile"]
    stages = profile["stages_ms_per_sample"]
    assert set(stages) == {
        "mppi",
        "visitation",
        "novelty",
        "forward",
        "backward",
        "optimizer",
        "other",
    }
    assert all(stages[k]["cpu"] > 0 for k in ("mppi", "visitation", "forward", "backward"))
    assert profile["route_guide"] and results["train_step_resnet"]["route_guide"]
    assert profile["novelty_cold_ms_per_sample"]["cpu"] > 0
    guide = profile["within_mppi_ms_per_sample"]["route_guide"]
    assert 0 < guide["cpu"] < stages["mppi"]["cpu"]
    loading = report["loading"]
    assert loading["samples"] == 12 and loading["features"] == [12, 160, 160]
    assert loading["file"]["cpu_median_ms"] > 0 and loading["cached"]["repeats"] == 1
    assert profile["kind"] == "resnet_sigmoid" and profile["batch"] == 12
    rows = report["growth"]["over_samples"]
    assert [r["samples"] for r in rows] == [12, 24, 48]
    assert all(r["cpu_median_ms"] > 0 for r in rows)
    assert report["machine"]["threads"] == 1
    assert set(report["machine"]["load_average_1min"]) == {"before", "after"}
