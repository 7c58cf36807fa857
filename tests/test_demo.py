"""`riskmap demo --preset tiny` runs the whole pipeline and its report renders every figure."""

import json
from pathlib import Path

from riskmap.cli import main
from riskmap.experiments.pipeline import NAV_CONTROLS, NAV_NUS


def test_tiny_demo_end_to_end(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--preset", "tiny", "--out", str(out)]) == 0
    report = out / "report"
    page = (report / "index.html").read_text()
    figures = (
        "table1.png",
        "training.png",
        "scene.png",
        "cvar_sweep.png",
        "difficulty.png",
        "expert_runs.png",
    )
    for figure in (*figures, "navigation_course1.png", "navigation_scene.png"):
        assert (report / figure).stat().st_size > 5_000, figure
        assert f'src="{figure}"' in page
    assert "Table I" in page and "Table II" in page and "Table III" in page
    assert (out / "tables" / "table.json").exists()
    drives = sorted(p.name for p in (out / "navigation").glob("nav_*.json"))
    learned = [f"nav_learned_nu{nu:g}_course1.json" for nu in NAV_NUS]
    baselines = [f"nav_{m}_nu0_course1.json" for m in NAV_CONTROLS]
    assert drives == sorted([*learned, *baselines])
    table = json.loads((out / "tables" / "nav_table.json").read_text())
    assert {(r["method"], r["nu"]) for r in table["rows"]} == {
        ("zero", None),
        ("occupancy", None),
        ("occupancy_fixed", None),
        ("oracle", None),
        *(("learned", nu) for nu in NAV_NUS),
    }
    assert "Baseline (occupancy, fitted)" in page and "Baseline (occupancy, 0.5 m)" in page
    assert "IRL (CVaR 0.9)" in page
    # Rerunning resumes: nothing is simulated, trained or driven again.
    capsys.readouterr()
    assert main(["demo", "--preset", "tiny", "--out", str(out)]) == 0
    assert capsys.readouterr().out.count("(kept: ") == len(drives)


def test_report_of_a_missing_folder_is_refused(tmp_path: Path, capsys) -> None:
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "does not exist" in capsys.readouterr().err
