"""The paper's Tables I, II and III as typed tables: HTML with a caption, CSV and LaTeX.

A ``Table`` is columns (``Column``: text, an integer, a number or a 95% interval) and rows of
values, built from what the stages wrote (``table_one`` and ``table_two`` from ``DIR/tables/
table.json``, ``riskmap table``; ``table_three`` from ``nav_table``'s dict of the drives). Each
row has the paper's number beside ours where the paper has one (Triest et al., ICRA 2023: Table
I "Performance of various function approximators", Table II "Comparison of properties of
different IRL methods", Table III "Navigation metrics for each method"; the values are
``riskmap.eval.tables.PAPER_TABLE_ONE_MHD_M``, ``PAPER_SECONDS_PER_SAMPLE`` and
``riskmap.eval.nav_table.PAPER_TABLE_III``, copied from the paper's text).

``to_html``, ``to_latex`` and ``to_csv`` render a table; ``read_csv`` parses a CSV back into the
same rows (an interval is three columns: mean, CI low, CI high; a missing value is empty).
"""

from __future__ import annotations

import csv
import html
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from riskmap.io import write_text_atomic
from riskmap.report.names import row_label

KINDS = ("text", "int", "number", "interval")
"""What a column holds: a string, an int, a float, or (mean, CI low, CI high) floats; any but
text may be None (missing)."""
PAPER = "paper: "
"""Header prefix of a column holding the paper's value."""
PAPER_SOURCE = "Triest et al., ICRA 2023"
"""The paper the paper columns quote."""


@dataclass(frozen=True)
class Column:
    """One column of a ``Table``."""

    name: str
    """Its header, with its unit (``MHD [m]``); a paper column starts with ``PAPER``."""
    kind: str = "number"
    """One of ``KINDS``."""
    digits: int = 3
    """Decimals shown in HTML and LaTeX (the CSV keeps full precision)."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Column kind must be one of {KINDS}, got {self.kind!r}")


@dataclass(frozen=True)
class Table:
    """A captioned table: ``rows[i][j]`` is row i's value of ``columns[j]``."""

    key: str
    """Its file stem (``table_1``: ``table_1.csv``, ``table_1.tex``)."""
    title: str
    """``Table I: ...``."""
    caption: str
    """What the numbers are (n, CIs, what the paper column is)."""
    columns: tuple[Column, ...]
    """The columns, left to right."""
    rows: tuple[tuple[Any, ...], ...]
    """One tuple per row, a value per column."""


def _interval(mean: Any, low: Any = None, high: Any = None) -> tuple[Any, Any, Any]:
    return (_float(mean), _float(low), _float(high))


def _float(value: Any) -> float | None:
    return None if value is None else float(value)


def table_one(tables: dict[str, Any]) -> Table:
    """Table I from ``riskmap table``'s JSON: per row the MHD to the expert [m] with its 95%
    bootstrap CI, its seeds and test samples, and the paper's mean +- std over three seeds."""
    from riskmap.eval.tables import PAPER_TABLE_ONE_MHD_M

    first = tables["table_1"]
    rows = []
    for row in first["rows"]:
        low, high = (row.get("ci95_m") or [None, None])[:2]
        paper = PAPER_TABLE_ONE_MHD_M.get(row["method"], (None, None))
        truth = row.get("truth") or {}
        rows.append(
            (
                row_label(row["method"]),
                _interval(row.get("mean_m"), low, high),
                _float(row.get("std_m")),
                row.get("seeds"),
                row.get("samples"),
                _float(truth.get("spearman")),
                _float(truth.get("auroc_lethal")),
                _float(paper[0]),
                _float(paper[1]),
            )
        )
    columns = (
        Column("Method", "text"),
        Column("MHD [m] [95% CI]", "interval"),
        Column("std over seeds [m]"),
        Column("seeds", "int"),
        Column("test samples", "int"),
        Column("truth Spearman"),
        Column("lethal AUROC"),
        Column(PAPER + "MHD [m]"),
        Column(PAPER + "std [m]"),
    )
    caption = (
        f"Modified Hausdorff distance of MPPI's plan on each costmap to the expert's path on the "
        f"test split, at CVaR nu = {float(first.get('nu', 0.0)):g}: mean with its 95% bootstrap "
        "interval over training seeds and test samples; the std over seeds is empty with one "
        "seed. Truth columns: mean over test samples of the Spearman correlation of cost with "
        "the true cost (interior non-lethal cells) and of the AUROC of lethal cells (empty where "
        f"undefined or not measured). Paper columns: {PAPER_SOURCE}, Table I (mean ± std over "
        "three seeds, on real ATV data; it has no zero, oracle or supervised row)."
    )
    return Table("table_1", "Table I: MHD to the expert", caption, columns, tuple(rows))


def table_two(tables: dict[str, Any]) -> Table:
    """Table II from ``riskmap table``'s JSON: training time per sample [s] of ours per model
    and of value iteration, beside the paper's (ours 0.3 s; value iteration on a grid, Zhang et
    al., 2.0 s; Zhu et al., 0.9 s, a row of the paper's alone)."""
    from riskmap.eval.tables import PAPER_SECONDS_PER_SAMPLE

    paper = dict(PAPER_SECONDS_PER_SAMPLE)
    grid_vi = next((k for k in paper if k.startswith("Zhang")), None)
    rows = []
    for row in tables.get("table_2", {}).get("rows", []):
        quoted = paper.get("ours") if row.get("algo") == "ours" else paper.get(grid_vi or "")
        name = str(row["method"])
        if name.startswith("ours (") and name.endswith(")"):
            name = f"ours ({row_label(name[6:-1]).removeprefix('IRL ')})"
        rows.append(
            (
                name,
                _float(row.get("seconds_per_sample")),
                _float(row.get("std_s")),
                row.get("runs"),
                "yes" if row.get("kinematics") else "no",
                "yes" if row.get("dynamics") else "no",
                _float(quoted),
            )
        )
    for name, seconds in paper.items():
        if name not in ("ours", grid_vi):
            rows.append((f"{name} (paper only)", None, None, None, "yes", "no", float(seconds)))
    columns = (
        Column("Method", "text"),
        Column("s per sample", digits=3),
        Column("std over runs [s]", digits=3),
        Column("runs", "int"),
        Column("kinematics", "text"),
        Column("dynamics", "text"),
        Column(PAPER + "s per sample", digits=1),
    )
    caption = (
        "Training time per sample [s]: the mean ms_per_sample of each run's log over its epochs "
        "after the first (the first compiles the MPPI kernel), mean over runs, on the machine "
        f"that trained it. Paper column: {PAPER_SOURCE}, Table II (ours on an Intel Xeon CPU; "
        "riskmap's value iteration is on an 8-connected grid, as Zhang et al.'s, whose 2.0 s "
        "stands beside it)."
    )
    return Table("table_2", "Table II: training time per sample", caption, columns, tuple(rows))


TABLE_THREE_METRICS: tuple[tuple[str, str, int], ...] = (
    ("interventions", "Interventions", 2),
    ("autonomous_distance_m", "Auto. dist. [m]", 0),
    ("autonomous_speed_mps", "Auto. speed [m/s]", 2),
    ("true_cost_per_km", "True cost / km", 0),
    ("tall_grass_distance_m", "Tall grass [m]", 0),
    ("hidden_risk_distance_m", "Hidden risk [m]", 0),
    ("min_lethal_distance_m", "Closest lethal [m]", 2),
    ("distance_per_intervention_m", "Dist. / intervention [m]", 0),
)
"""Table III's measured columns: (``nav_table`` row key, header, decimals shown)."""


def _paper_three(method: str, nu: Any) -> tuple[float, float, int] | None:
    """The paper's Table III row of a (method, nu): Baseline for occupancy, IRL (CVaR nu) for
    the learned method."""
    from riskmap.eval.nav_table import PAPER_TABLE_III

    for name, values in PAPER_TABLE_III.items():
        if method == "occupancy" and name == "Baseline":
            return values
        learned = method == "learned" and name.startswith("IRL (CVaR ") and nu is not None
        if learned and math.isclose(float(name[10:-1]), float(nu), abs_tol=1e-6):
            return values
    return None


def table_three(table: dict[str, Any]) -> Table:
    """Table III from ``nav_table``'s dict: per (method, nu) the courses and each metric's mean
    with its 95% bootstrap CI over courses, and the paper's distance, speed and interventions."""
    from riskmap.eval.nav_table import method_label, method_order
    from riskmap.eval.safety import CAUSES

    rows = []
    for r in sorted(table["rows"], key=method_order):
        causes = r["interventions_by_cause"]
        paper = _paper_three(str(r["method"]), r.get("nu"))
        stats = [r.get(key) or {} for key, _, _ in TABLE_THREE_METRICS]
        rows.append(
            (
                method_label(r),
                int(r["n"]),
                *(_interval(s.get("mean"), s.get("lo"), s.get("hi")) for s in stats),
                " / ".join(f"{causes[c]['mean']:.2f}" for c in CAUSES),
                *((None, None, None) if paper is None else (paper[0], paper[1], int(paper[2]))),
            )
        )
    columns = (
        Column("Method", "text"),
        Column("courses", "int"),
        *(Column(name, "interval", digits) for _, name, digits in TABLE_THREE_METRICS),
        Column("obstacle / hidden rock / missed / stuck", "text"),
        Column(PAPER + "Auto. dist. [m]", digits=0),
        Column(PAPER + "Auto. speed [m/s]", digits=2),
        Column(PAPER + "Interventions", "int"),
    )
    caption = (
        "Closed-loop drives in simulation: mean [95% bootstrap CI] over courses (no interval "
        "with one course); distance, speed and exposure exclude tele-operated moves. Paper "
        f"columns: {PAPER_SOURCE}, Table III (a real ATV, one 1.6 km course, one drive per "
        "method; its Baseline is occupancy)."
    )
    return Table("table_3", "Table III: closed-loop navigation", caption, columns, tuple(rows))


def _cell(column: Column, value: Any) -> str:
    """A value as shown in HTML and LaTeX (``-`` where missing)."""
    if column.kind == "text":
        return str(value)
    if column.kind == "interval":
        mean, low, high = value
        if mean is None:
            return "-"
        text = f"{mean:.{column.digits}f}"
        if low is not None and high is not None:
            text += f" [{low:.{column.digits}f}, {high:.{column.digits}f}]"
        return text
    if value is None:
        return "-"
    return str(int(value)) if column.kind == "int" else f"{value:.{column.digits}f}"


def to_html(table: Table) -> str:
    """The table as HTML: a caption (title and what the numbers are), paper columns shaded."""
    head = "".join(f"<th{_paper_class(c)}>{html.escape(c.name)}</th>" for c in table.columns)
    body = "".join(
        "<tr>"
        + "".join(
            f"<td{_paper_class(c)}>{html.escape(_cell(c, v))}</td>"
            for c, v in zip(table.columns, row, strict=True)
        )
        + "</tr>"
        for row in table.rows
    )
    caption = f"<b>{html.escape(table.title)}.</b> {html.escape(table.caption)}"
    return (
        f'<table id="{table.key}"><caption>{caption}</caption><thead><tr>{head}</tr></thead>'
        f"<tbody>{body}</tbody></table>"
    )


def _paper_class(column: Column) -> str:
    return ' class="paper"' if column.name.startswith(PAPER) else ""


LATEX_SPECIAL = {"&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "$": r"\$", "±": r"$\pm$"}
"""Characters escaped in LaTeX cells."""


def _latex(text: str) -> str:
    return "".join(LATEX_SPECIAL.get(ch, ch) for ch in text)


def to_latex(table: Table) -> str:
    """The table as a LaTeX ``table`` (booktabs rules, caption, label ``tab:<key>``)."""
    align = "l" + "r" * (len(table.columns) - 1)
    lines = [
        r"\begin{table}[t]",
        r"\centering",
        r"\caption{" + _latex(f"{table.title}. {table.caption}") + "}",
        r"\label{tab:" + table.key.replace("_", "") + "}",
        r"\begin{tabular}{" + align + "}",
        r"\toprule",
        " & ".join(_latex(c.name) for c in table.columns) + r" \\",
        r"\midrule",
        *(
            " & ".join(_latex(_cell(c, v)) for c, v in zip(table.columns, row, strict=True))
            + r" \\"
            for row in table.rows
        ),
        r"\bottomrule",
        r"\end{tabular}",
        r"\end{table}",
        "",
    ]
    return "\n".join(lines)


def csv_header(columns: Sequence[Column]) -> list[str]:
    """The CSV's header: an interval column is three (``<name> mean``, ``CI low``, ``CI high``)."""
    names: list[str] = []
    for c in columns:
        if c.kind == "interval":
            names += [f"{c.name} mean", f"{c.name} CI low", f"{c.name} CI high"]
        else:
            names.append(c.name)
    return names


def _csv_number(value: Any) -> str:
    return "" if value is None else repr(value)


def to_csv(table: Table) -> str:
    """The table as CSV: the ``csv_header`` line, then its rows at full precision (``repr``)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(csv_header(table.columns))
    for row in table.rows:
        cells: list[str] = []
        for c, v in zip(table.columns, row, strict=True):
            if c.kind == "text":
                cells.append(str(v))
            elif c.kind == "interval":
                cells += [_csv_number(x) for x in v]
            else:
                cells.append(_csv_number(v))
        writer.writerow(cells)
    return buffer.getvalue()


def _parse(kind: str, text: str) -> Any:
    if kind == "text":
        return text
    if text == "":
        return None
    return int(text) if kind == "int" else float(text)


def read_csv(path: str | Path, columns: Sequence[Column]) -> tuple[tuple[Any, ...], ...]:
    """The rows of a table's CSV (``to_csv``), typed as ``Table.rows``; ValueError naming the
    file if its header is not ``csv_header(columns)`` or a cell is not a number."""
    path = Path(path)
    lines = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))
    if not lines or lines[0] != csv_header(columns):
        found = lines[0] if lines else []
        raise ValueError(f"{path} header is {found}, expected {csv_header(columns)}")
    rows = []
    for number, cells in enumerate(lines[1:], start=2):
        values: list[Any] = []
        cursor = iter(cells)
        try:
            for c in columns:
                if c.kind == "interval":
                    values.append(tuple(_parse("number", next(cursor)) for _ in range(3)))
                else:
                    values.append(_parse(c.kind, next(cursor)))
        except (StopIteration, ValueError) as error:
            raise ValueError(f"{path} line {number} does not parse: {error}") from error
        rows.append(tuple(values))
    return tuple(rows)


def write_table(table: Table, folder: str | Path) -> dict[str, Path]:
    """Write ``<key>.csv`` and ``<key>.tex`` into ``folder``; returns them by suffix."""
    folder = Path(folder)
    paths = {"csv": folder / f"{table.key}.csv", "tex": folder / f"{table.key}.tex"}
    write_text_atomic(paths["csv"], to_csv(table))
    write_text_atomic(paths["tex"], to_latex(table))
    return paths
