"""Tables I-III as the report writes them: HTML with captions and the paper's values beside,
CSV that parses back to the same rows and numbers, LaTeX; the header; readable names; every
figure as a 150 dpi PNG with an SVG beside it."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from tests.report.test_report_draws import _folder, no_compute  # noqa: F401 (a fixture)

TABLES: dict[str, Any] = {
    "table_1": {
        "nu": 0.0,
        "rows": [
            {"method": "occupancy", "mean_m": 2.5, "std_m": None, "ci95_m": [2.0, 3.0],
             "seeds": 1, "samples": 4},
            {"method": "occupancy_fixed", "mean_m": None, "ci95_m": [None, None], "seeds": 0},
            {"method": "resnet_sigmoid", "mean_m": 1.25, "std_m": 0.125, "ci95_m": [1.0, 1.5],
             "seeds": 3, "samples": 12, "truth": {"spearman": 0.5, "auroc_lethal": 0.75}},
        ],
    },
    "table_2": {
        "rows": [
            {"method": "ours (resnet_sigmoid)", "algo": "ours", "seconds_per_sample": 0.2,
             "std_s": 0.01, "runs": 3, "kinematics": True, "dynamics": True},
            {"method": "value iteration", "algo": "vi", "seconds_per_sample": 4.0,
             "std_s": None, "runs": 1, "kinematics": False, "dynamics": False},
        ]
    },
}  # fmt: skip
"""A hand-made ``riskmap table`` JSON (the numbers are exact in binary)."""


def _report(root: Path) -> str:
    from riskmap.report.html import write_report

    _folder(root)
    (root / "tables" / "table.json").write_text(json.dumps(TABLES))
    (root / "runs" / "linear" / "config.yaml").write_text("seed: 0\ngit_revision: abc123\n")
    return write_report(root).read_text()


def test_tables_parse_back_from_their_csv(tmp_path: Path, no_compute: None) -> None:  # noqa: F811
    from riskmap.report.tables import read_csv, table_one, table_three, table_two

    _report(tmp_path)
    out = tmp_path / "report"
    first = read_csv(out / "table_1.csv", table_one(TABLES).columns)
    # method, MHD (mean, CI low, CI high), std over seeds, seeds, samples, Spearman, AUROC,
    # paper mean, paper std
    assert first == (
        ("occupancy", (2.5, 2.0, 3.0), None, 1, 4, None, None, 3.220, 0.027),
        ("occupancy (0.5 m)", (None, None, None), None, 0, None, None, None, None, None),
        ("IRL ResNet Sigmoid", (1.25, 1.0, 1.5), 0.125, 3, 12, 0.5, 0.75, 1.794, 0.033),
    )
    second = read_csv(out / "table_2.csv", table_two(TABLES).columns)
    assert second == (
        ("ours (ResNet Sigmoid)", 0.2, 0.01, 3, "yes", "yes", 0.3),
        ("value iteration", 4.0, None, 1, "no", "no", 2.0),
        ("Zhu et al. 2020 (value iteration, kinematics) (paper only)",
         None, None, None, "yes", "no", 0.9),
    )  # fmt: skip
    from riskmap.eval.navigation import nav_table

    drives = [json.loads(p.read_text()) for p in sorted((tmp_path / "navigation").glob("nav_*"))]
    table = table_three(nav_table(drives))
    third = read_csv(out / "table_3.csv", table.columns)
    assert third == table.rows
    learned = next(r for r in third if r[0].startswith("IRL"))
    # one course: no interval; one intervention; 20 m autonomous at 1 m/s; paper CVaR 0 row
    assert learned[1] == 1 and learned[2] == (1.0, None, None)
    assert learned[3] == (20.0, None, None) and learned[-3:] == (1498.0, 3.29, 3)
    zero = next(r for r in third if r[0].startswith("Zero"))
    assert zero[-3:] == (None, None, None)  # the paper has no zero costmap


def test_a_csv_of_another_table_is_refused(tmp_path: Path) -> None:
    from riskmap.report.tables import read_csv, table_one, table_two, to_csv

    path = tmp_path / "t.csv"
    path.write_text(to_csv(table_two(TABLES)))
    with pytest.raises(ValueError, match="header is"):
        read_csv(path, table_one(TABLES).columns)


def test_the_page_has_captioned_tables_a_header_and_vector_figures(
    tmp_path: Path,
    no_compute: None,  # noqa: F811
) -> None:
    page = _report(tmp_path)
    out = tmp_path / "report"
    assert "<pre>| Method" not in page  # no raw Markdown
    for key, title in (("table_1", "Table I"), ("table_2", "Table II"), ("table_3", "Table III")):
        assert f'<table id="{key}"><caption><b>{title}: ' in page
        assert (out / f"{key}.tex").read_text().count(r"\begin{tabular}") == 1
    assert '<th class="paper">paper: MHD [m]</th>' in page and "3.220" in page
    assert r"occupancy (0.5 m)" in (out / "table_1.tex").read_text()
    assert "git_revision: abc123" in page and "runs trained at git revision" in page
    assert "<details><summary>resolved config of run linear" in page
    assert "machine drawing the report" in page and " UTC" in page
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) >= 7
    for png in pngs:
        assert png.with_suffix(".svg").read_text().lstrip().startswith("<?xml"), png.name
        assert Image.open(png).info["dpi"] == pytest.approx((150, 150), abs=0.1), png.name
        assert f'<a href="{png.with_suffix(".svg").name}">SVG</a>' in page


def test_the_header_names_date_revision_and_machine(tmp_path: Path) -> None:
    from riskmap.report.header import header_html

    text = header_html(tmp_path, now=datetime(2026, 12, 16, 18, 30, tzinfo=UTC))
    assert "2026-12-16 18:30 UTC" in text and "not recorded" in text
    assert "No resolved config in the folder" in text


def test_readable_names() -> None:
    from riskmap.report.names import plural, row_label, run_label

    assert plural(1, "intervention") == "1 intervention"
    assert plural(0, "intervention") == "0 interventions"
    assert plural(2, "intervention") == "2 interventions"
    assert run_label("resnet_sigmoid_vi-seed2") == "ResNet Sigmoid (value iteration, seed 2)"
    assert run_label("linear") == "Linear"
    assert row_label("occupancy_fixed") == "occupancy (0.5 m)"
    assert row_label("linear_sigmoid") == "IRL Linear Sigmoid"
    assert row_label("oracle") == "oracle (true cost)"


def test_the_page_check_finds_a_missing_figure(tmp_path: Path, no_compute: None) -> None:  # noqa: F811
    from riskmap.report.check import page_problems

    _report(tmp_path)
    index = tmp_path / "report" / "index.html"
    assert page_problems(index) == []
    (tmp_path / "report" / "scene.svg").unlink()
    index.write_text(index.read_text().replace("<caption>", "", 1))
    assert page_problems(index) == ["missing file scene.svg", "1 of 4 tables have no caption"]
