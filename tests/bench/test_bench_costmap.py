"""`python -m riskmap.bench.costmap` writes the closed loop's whole costmap stage with its parts
(a smoke test: the figures come from the benchmark, never from a test)."""

import json
from pathlib import Path

import pytest

from riskmap.bench.costmap import main


@pytest.mark.slow
def test_bench_costmap_writes_the_stage_and_its_parts(tmp_path: Path) -> None:
    out = tmp_path / "costmap.json"
    assert main(["--repeats", "1", "--threads", "1", "--out", str(out)]) == 0
    results = json.loads(out.read_text())["results"]
    stage = results["stage_160_t1"]
    assert set(stage["parts"]) == {"standardize", "members_with_median_anchor", "cvar", "footprint"}
    assert stage["cpu_median_ms"] > 0 and stage["map"] == [12, 160, 160]
    assert results["max_abs_difference_160_t1"] < 1e-5
    assert "cpu_median_ms" in results["inference_160_t1"]
