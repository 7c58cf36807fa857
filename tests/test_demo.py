"""`riskmap demo --preset tiny` runs the whole pipeline and its report renders every figure."""

from pathlib import Path

from riskmap.cli import main


def test_tiny_demo_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--preset", "tiny", "--out", str(out)]) == 0
    report = out / "report"
    page = (report / "index.html").read_text()
    for figure in ("table1.png", "training.png", "scene.png", "cvar_sweep.png", "difficulty.png"):
        assert (report / figure).stat().st_size > 5_000, figure
        assert f'src="{figure}"' in page
    assert "Table I" in page and "Table II" in page
    assert (out / "tables" / "table.json").exists()
    # Rerunning resumes: nothing is simulated or trained again.
    assert main(["demo", "--preset", "tiny", "--out", str(out)]) == 0


def test_report_of_a_missing_folder_is_refused(tmp_path: Path, capsys) -> None:
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "does not exist" in capsys.readouterr().err
