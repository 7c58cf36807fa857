"""`riskmap bench train` runs end to end and checks its targets like for like (a smoke test:
the figures themselves come from the benchmark on a quiet machine, never from a test)."""

import json
from pathlib import Path

from riskmap.cli import main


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
