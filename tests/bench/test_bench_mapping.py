"""`riskmap bench mapping` writes its growth over points and the machine's load (a smoke test:
the figures come from the benchmark, never from a test)."""

import json
from pathlib import Path

from riskmap.bench.mapping import GROWTH_POINTS
from riskmap.cli import main


def test_bench_mapping_writes_growth_over_points(tmp_path: Path) -> None:
    out = tmp_path / "mapping.json"
    assert main(["bench", "mapping", "--repeats", "1", "--threads", "1", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    rows = report["growth"]["over_points"]
    assert [r["points"] for r in rows] == list(GROWTH_POINTS)
    assert all(r["cpu_median_ms"] > 0 and r["min_ms"] <= r["max_ms"] for r in rows)
    first, last = rows[0], rows[-1]
    ratio = (last["median_ms"] / first["median_ms"]) / (last["points"] / first["points"])
    assert report["growth"]["points_time_ratio_over_size_ratio"] == ratio
    assert set(report["machine"]["load_average_1min"]) == {"before", "after"}
