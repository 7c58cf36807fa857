"""`riskmap bench ingest` runs on real-size clouds and reports scans per second (a smoke test:
the figures come from the benchmark itself, never from a test)."""

import json
from pathlib import Path

import pytest

from riskmap.cli import main


@pytest.mark.slow
def test_bench_ingest_reports_scans_per_second_on_real_size_clouds(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    out = tmp_path / "ingest.json"
    assert main(["bench", "ingest", "--repeats", "1", "--threads", "1", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["bag"]["cloud_shape"] == [32, 1800]
    assert report["bag"]["points_per_cloud"] == 57_600
    assert 0 < report["bag"]["returns_per_cloud"]["mean"] <= 57_600
    assert set(report["scans_per_s"]) == {"median", "min", "max"}
    assert report["threads"] == 1 and report["machine"]["threads"] == 1
    for kind in ("ros1", "sqlite3", "mcap"):
        r = report["results"][kind]
        assert r["scans_per_s"]["min"] <= r["scans_per_s"]["median"] <= r["scans_per_s"]["max"]
        assert r["samples_per_run"] == 3
    worst = min(r["scans_per_s"]["median"] for r in report["results"].values())
    assert report["meets_target"] == (worst >= report["target_scans_per_s"])
