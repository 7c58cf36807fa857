"""Every method drives the same course (world, waypoints, seeds); mixed setups are refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from riskmap.cli import main as _main


@pytest.fixture(scope="module")
def two_methods(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("paired")
    for method in ("zero", "oracle"):
        argv = ["navigate", "--method", method, "--preset", "tiny", "--course-seed", "1"]
        assert _main([*argv, "--out", str(out), "--no-figure"]) == 0
    return out


def test_two_methods_on_one_course_seed_see_the_same_world_and_waypoints(two_methods: Path) -> None:
    zero = json.loads((two_methods / "nav_zero_nu0_course1.json").read_text())
    oracle = json.loads((two_methods / "nav_oracle_nu0_course1.json").read_text())
    assert zero["course"] == oracle["course"]  # world seed, start, waypoints, mix
    assert zero["settings"]["config"] == oracle["settings"]["config"]
    assert zero["settings"]["seed"] == oracle["settings"]["seed"] == 0
    assert zero["method"] == "zero" and oracle["method"] == "oracle"


def test_nav_table_refuses_drives_of_different_course_settings(
    two_methods: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    (mixed / "nav_zero_nu0_course1.json").write_text(
        (two_methods / "nav_zero_nu0_course1.json").read_text()
    )
    other = json.loads((two_methods / "nav_oracle_nu0_course1.json").read_text())
    other["settings"]["config"]["course"]["total_length_m"] = 1600.0
    (mixed / "nav_oracle_nu0_course1.json").write_text(json.dumps(other))
    assert _main(["nav-table", str(mixed), "--out", str(mixed)]) == 2
    assert "different course settings" in capsys.readouterr().err
    assert not (mixed / "nav_table.json").exists()  # nothing mixed is written


def test_an_unknown_method_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        _main(["navigate", "--method", "lidar_magic", "--preset", "tiny"])
    assert "invalid choice" in capsys.readouterr().err


def test_nav_table_rerun_into_the_drives_folder_does_not_read_its_own_table(
    two_methods: Path,
) -> None:
    for _ in range(2):  # the second run finds nav_table.json beside the drives
        assert _main(["nav-table", str(two_methods), "--out", str(two_methods)]) == 0
    table = json.loads((two_methods / "nav_table.json").read_text())
    assert {r["method"] for r in table["rows"]} == {"zero", "oracle"}
