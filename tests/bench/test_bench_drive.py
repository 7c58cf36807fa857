"""`riskmap bench drive`: one seeded drive, its real-time factor and stage CPU times as JSON."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from riskmap.cli import main


def test_bench_drive_writes_the_real_time_factor_per_process(tmp_path: Path) -> None:
    out = tmp_path / "drive.json"
    flags = ["--preset", "tiny", "--course-seed", "1", "--repeats", "2", "--out", str(out)]
    assert main(["bench", "drive", *flags]) == 0
    report = json.loads(out.read_text())
    a, b = report["drives"]
    assert a["autonomous_distance_m"] == b["autonomous_distance_m"] > 0  # seeded: the same drive
    assert a["interventions"] == b["interventions"]
    assert a["trajectory_sha256"] == b["trajectory_sha256"] and len(a["trajectory_sha256"]) == 64
    assert a["exposure"] == b["exposure"] and a["waypoints_reached"] == b["waypoints_reached"]
    for d in report["drives"]:
        assert math.isclose(d["real_time_factor_cpu"], d["autonomous_time_s"] / d["cpu_s"])
        stages = d["stage_cpu_s"]
        assert set(stages) >= {"lidar", "mapping", "costmap", "goal", "mppi", "vehicle", "setup"}
        loop = sum(v for k, v in stages.items() if k != "setup")
        assert 0 < loop <= d["cpu_s"] + 1e-6  # CPU clock: the stages fit in the loop's CPU time
    factors = [d["real_time_factor_cpu"] for d in report["drives"]]
    assert report["real_time_factor_cpu"]["min"] == min(factors)
    assert report["machine"]["threads"] == 1
    assert report["meets_target"] == (report["real_time_factor_cpu"]["median"] >= 15.0)


@pytest.mark.parametrize("flags", [["--repeats", "0"], ["--threads", "0"]])
def test_bench_drive_refuses_no_repeats(flags: list[str], capsys: pytest.CaptureFixture) -> None:
    assert main(["bench", "drive", *flags]) == 2
    assert "--repeats and --threads must be >= 1" in capsys.readouterr().err


def test_the_trajectory_digest_sees_one_bit_of_one_state() -> None:
    import dataclasses

    import numpy as np

    from riskmap.bench.drive import trajectory_digest

    @dataclasses.dataclass
    class _Result:
        times: np.ndarray
        states: np.ndarray
        segments: np.ndarray
        interventions: list

    states = np.arange(15.0).reshape(3, 5)
    base = _Result(np.arange(3.0), states, np.zeros(3, np.int32), [])
    moved = states.copy()
    moved[2, 0] = np.nextafter(moved[2, 0], np.inf)  # one ulp
    assert trajectory_digest(base) == trajectory_digest(_Result(*dataclasses.astuple(base)))
    assert trajectory_digest(base) != trajectory_digest(
        _Result(base.times, moved, base.segments, [])
    )


def test_bench_drive_takes_the_map_refresh_rate(tmp_path: Path) -> None:
    out = tmp_path / "drive.json"
    flags = ["--preset", "tiny", "--course-seed", "1", "--map-refresh-hz", "1", "--out", str(out)]
    assert main(["bench", "drive", *flags]) == 0
    report = json.loads(out.read_text())
    assert report["map_refresh_hz"] == 1.0  # the preset's 2 Hz otherwise
    default = tmp_path / "default.json"
    assert main(["bench", "drive", "--preset", "tiny", "--out", str(default)]) == 0
    assert json.loads(default.read_text())["map_refresh_hz"] == 2.0
    assert (
        report["drives"][0]["trajectory_sha256"]
        != json.loads(default.read_text())["drives"][0]["trajectory_sha256"]
    )  # another rate, another drive
