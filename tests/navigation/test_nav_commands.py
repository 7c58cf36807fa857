"""`riskmap navigate` and `riskmap nav-table`: a tiny run per kind of method, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from riskmap.cli import main as _main


def test_oracle_run_writes_metrics_trajectory_and_figure(tmp_path: Path) -> None:
    out = tmp_path / "nav"
    argv = ["navigate", "--method", "oracle", "--preset", "tiny", "--out", str(out)]
    assert _main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "nav_oracle_nu0_course1.json",
        "nav_oracle_nu0_course1.png",
        "nav_oracle_nu0_course1.svg",  # every figure also as SVG
        "scene_course1.json",  # where the routes part and the course's site, for the report
        "scene_course1.npz",
        "site_course1.json",
        "site_course1.npz",
    ]
    data = json.loads((out / "nav_oracle_nu0_course1.json").read_text())
    scene = json.loads((out / "scene_course1.json").read_text())
    assert scene["meta"]["drives"] == ["nav_oracle_nu0_course1.json"]
    assert scene["meta"]["config"] == data["settings"]["config"]  # the drive's, not the preset's
    assert data["method"] == "oracle" and data["settings"]["course_seed"] == 1
    assert data["metrics"]["completed"] and len(data["trajectory"]["rows"]) > 10
    assert _main(["nav-table", str(out), "--out", str(out)]) == 0
    assert (out / "nav_table.json").is_file()


def test_learned_run_writes_into_the_run_folder(run_dir: Path) -> None:
    argv = ["navigate", "--run", str(run_dir), "--nu", "0.9", "--preset", "tiny", "--no-figure"]
    assert _main([*argv, "--costmap_scale", "2.5"]) == 0
    data = json.loads((run_dir / "nav_learned_nu0.9_course1.json").read_text())
    assert data["nu"] == 0.9 and data["settings"]["model"] == "linear"
    assert data["settings"]["config"]["costmap_scale"] == 2.5  # the drive's scale is recorded


def test_occupancy_records_its_threshold_source(tmp_path: Path, capsys) -> None:
    argv = ["navigate", "--preset", "tiny", "--out", str(tmp_path), "--no-figure"]
    assert _main([*argv, "--method", "occupancy_fixed"]) == 0
    data = json.loads((tmp_path / "nav_occupancy_fixed_nu0_course1.json").read_text())
    assert data["method"] == "occupancy_fixed"
    assert data["settings"]["height_threshold_m"] == 0.5
    assert data["settings"]["threshold_fit_on"].startswith("fixed")
    # The fitted baseline needs a training split to fit on.
    assert _main([*argv, "--method", "occupancy"]) == 2
    assert "occupancy_fixed" in capsys.readouterr().err
    assert not (tmp_path / "nav_occupancy_nu0_course1.json").exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--nu", "1.5"], "nu"),
        (["--nu", "nan"], "must be in [-1, 1], got nan"),
        (["--course-seed", "4"], "even"),
        (["--course-seed", "3"], "training split"),
        (["--method", "learned", "--run", "MISSING"], "does not exist"),
    ],
)
def test_bad_input_is_refused_and_nothing_is_written(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list, message: str
) -> None:
    before = sorted(p.name for p in run_dir.iterdir())
    extra = [str(tmp_path / e) if e == "MISSING" else e for e in extra]
    run = [] if "--run" in extra else ["--run", str(run_dir)]
    assert _main(["navigate", *run, "--preset", "tiny", *extra]) == 2
    assert message in capsys.readouterr().err
    assert sorted(p.name for p in run_dir.iterdir()) == before


def test_a_run_without_checkpoint_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "empty_run").mkdir()
    assert _main(["navigate", "--run", str(tmp_path / "empty_run"), "--preset", "tiny"]) == 2
    assert "holds no checkpoint.pt" in capsys.readouterr().err
    assert list((tmp_path / "empty_run").iterdir()) == []


def test_an_unwritable_output_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    argv = ["navigate", "--method", "oracle", "--preset", "tiny", "--out", str(blocker / "x")]
    assert _main(argv) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert _main(["navigate", "--method", "oracle", "--preset", "tiny"]) == 2  # no --out
    assert "needs --out" in capsys.readouterr().err


def test_even_seed_is_allowed_with_force(tmp_path: Path) -> None:
    argv = ["navigate", "--method", "oracle", "--preset", "tiny", "--course-seed", "2"]
    assert _main([*argv, "--force", "--no-figure", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "nav_oracle_nu0_course2.json").read_text())
    assert data["settings"]["forced"] is True


def test_a_result_made_with_other_settings_is_not_replaced(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """An earlier nav_*.json of another preset or seed is refused with the differences named
    (before any driving); it is left as it was."""
    earlier = tmp_path / "nav_oracle_nu0_course1.json"
    earlier.write_text(json.dumps({"settings": {"preset": "default", "seed": 0}}))
    before = earlier.read_bytes()
    argv = ["navigate", "--method", "oracle", "--preset", "tiny", "--out", str(tmp_path)]
    assert _main([*argv, "--seed", "2", "--no-figure"]) == 2
    message = capsys.readouterr().err
    assert str(earlier) in message and "preset: saved default, now tiny" in message
    assert "seed: saved 0, now 2" in message
    assert earlier.read_bytes() == before and sorted(tmp_path.iterdir()) == [earlier]
