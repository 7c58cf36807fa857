"""`riskmap report DIR`: an HTML page with PNG figures from a pipeline folder.

The folder is what `riskmap demo` writes (any part may be missing; its section then says so):

    DIR/data/train, DIR/data/test        dataset splits (riskmap simulate)
    DIR/runs/<name>/                     training runs (riskmap train), with eval_learned_nu*.json
    DIR/baselines/                       eval_occupancy_nu*.json, eval_oracle_nu*.json
    DIR/tables/table.json, table.md      paper Tables I and II (riskmap table)
    DIR/navigation/*.json                closed-loop results (riskmap navigate), if any

Figures: Table I as bars; training curves; one test scene's costmaps at nu = -0.9, 0, 0.9 for
each seed-0 learned run beside the map's height layer and the true cost, with each method's plan
on it; the CVaR spread of those runs over the test split (appendix figures); the expert's runs
over their world and the dataset-difficulty figure; Table III with the paper's claims checked,
per course every method's closed-loop route over the world, and where those routes part, each
method's costmap there (the paper's Fig. 4 and Fig. 5, left column); per seed-0 learned run, the
scene's member std beside its terrain class and true cost (``riskmap.report.uncertainty``).

The report only reads and draws: it runs no planner, simulator or mapper and loads no
checkpoint. What it draws the stages wrote (``riskmap.eval.artifacts``, made by
``riskmap.eval.scene``): ``RUN/scene.{npz,json}`` (``riskmap evaluate --run``),
``DIR/navigation/site_course<S>.*`` and ``scene_course<S>.*`` (``riskmap navigate``),
``DIR/data/train/expert_site.*`` (``riskmap dataset stats``). A figure whose files are missing
is replaced by a line saying which stage writes them.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from riskmap.costmaps.run_folder import RunFolder
from riskmap.eval.artifacts import (
    EXPERT_SITE_STEM,
    OFFLINE_SCENE_STEM,
    CourseScene,
    OfflineScene,
    Site,
    course_scene_stem,
    exists,
    site_stem,
)
from riskmap.eval.nav_results import NavigationResult
from riskmap.io import write_text_atomic
from riskmap.report.figure import figure_html, save_figure
from riskmap.report.header import header_html
from riskmap.report.names import model_label, row_label, run_label

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator

REPORT_NAME = "index.html"


def write_report(root: str | Path) -> Path:
    """Write DIR/report/index.html and its figures; returns the HTML path."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"report folder {root} does not exist")
    out = root / "report"
    out.mkdir(parents=True, exist_ok=True)
    sections = [
        _tables_section(root, out),
        _training_section(root, out),
        _scene_section(root, out),
        _difficulty_section(root, out),
        _navigation_section(root, out),
    ]
    page = _page("riskmap report", sections, header_html(root))
    path = out / REPORT_NAME
    write_text_atomic(path, page)
    return path


def _runs(root: Path) -> list[Path]:
    """The folders under root/runs."""
    runs = root / "runs"
    if not runs.is_dir():
        return []
    return sorted(p for p in runs.iterdir() if p.is_dir())


def _seed_zero_runs(root: Path) -> list[Path]:
    """The runs of training seed 0 (``riskmap.experiments.pipeline.run_name``: no ``-seed``
    suffix), so the costmap figures keep one row per approximator however many seeds were
    trained."""
    return [run for run in _runs(root) if "-seed" not in run.name]


def _tables_section(root: Path, out: Path) -> str:
    """Tables I and II (HTML, and CSV + LaTeX beside the page) and Table I as bars beside the
    paper's values."""
    from riskmap.report.tables import table_one, table_two, to_html, write_table

    table_json = root / "tables" / "table.json"
    if not table_json.exists():
        return _section("Tables I and II", "<p>No tables yet (run <code>riskmap table</code>).</p>")
    tables = _read_json(table_json)
    first, second = table_one(tables), table_two(tables)
    files = [write_table(t, out) for t in (first, second)]
    rows = [r for r in tables["table_1"]["rows"] if r.get("mean_m") is not None]
    body = (
        _table_one_figure(rows, out)
        + to_html(first)
        + _findings(tables)
        + to_html(second)
        + _list(tables.get("table_2", {}).get("notes", []))
        + _file_links(files)
    )
    return _section("Tables I and II", body)


def _findings(tables: dict[str, Any]) -> str:
    """Table I's notes, its paired differences and its results, as ``riskmap table`` wrote them."""
    from riskmap.eval.tables import paired_statement

    first = tables["table_1"]
    paired = [paired_statement(p) for p in first.get("paired", [])]
    statements = tables.get("results", {}).get("statements", [])
    heading = "<p><b>Paired differences</b> (learned minus reference, same test samples):</p>"
    return (
        _list(first.get("notes", []))
        + (heading if paired else "")
        + _list(paired)
        + ("<p><b>Results</b></p>" if statements else "")
        + _list(statements)
    )


def _list(lines: list[str]) -> str:
    """An HTML list of text lines (nothing if there are none)."""
    if not lines:
        return ""
    return "<ul>" + "".join(f"<li>{html.escape(str(line))}</li>" for line in lines) + "</ul>"


def _table_one_figure(rows: list[dict[str, Any]], out: Path) -> str:
    """Table I as bars with their 95% CI; beside it, on its own axis, the paper's mean +- std
    (real ATV data, its own scale)."""
    from riskmap.eval.tables import PAPER_TABLE_ONE_MHD_M

    quoted = [n for n in PAPER_TABLE_ONE_MHD_M if n in {r["method"] for r in rows}]
    fig, (ax, paper_ax) = plt.subplots(
        1, 2, figsize=(11, 4.0), gridspec_kw={"width_ratios": [max(len(rows), 1), 3 + len(quoted)]}
    )
    names = [r["method"] for r in rows]
    positions = np.arange(len(rows))
    means = [r["mean_m"] for r in rows]
    spread = np.array([_interval_bars(r) for r in rows]).T.reshape(2, len(rows))  # [2, rows]
    colours = [_row_method(n).colour for n in names]
    ax.bar(positions, means, yerr=spread, color=colours, capsize=4)
    ax.set_xticks(positions, [_short_label(n) for n in names], rotation=25, fontsize=8, ha="right")
    ax.set_title("riskmap, this folder (error bars: 95% bootstrap CI)", fontsize=10)
    paper = list(PAPER_TABLE_ONE_MHD_M)
    paper_ax.bar(
        np.arange(len(paper)),
        [PAPER_TABLE_ONE_MHD_M[n][0] for n in paper],
        yerr=[PAPER_TABLE_ONE_MHD_M[n][1] for n in paper],
        color=[_row_method(n).colour for n in paper],
        capsize=4,
    )
    paper_ax.set_xticks(
        np.arange(len(paper)), [_short_label(n) for n in paper], rotation=25, fontsize=8, ha="right"
    )
    paper_ax.set_title("paper, Table I (real ATV; error bars: std over 3 seeds)", fontsize=10)
    for axis in (ax, paper_ax):
        axis.set_xlabel("method")
        axis.set_ylabel("MHD to the expert [m]")
        axis.grid(axis="y", alpha=0.3)
    figure = save_figure(fig, out / "table1.png")
    caption = (
        "Table I as bars: left, this folder's rows; right, the paper's (Triest et al., ICRA 2023, "
        "Table I), each on its own axis (simulated worlds and real ATV data are not one scale)."
    )
    return figure_html(figure, "Table I as bars", caption)


def _row_method(row: str) -> Any:
    """The registry method of a Table I row (a learned row is a model kind: ``learned``)."""
    import riskmap.costmaps.registry as registry

    return next((m for m in registry.methods() if row in m.rows), registry.get("learned"))


def _short_label(row: str) -> str:
    """A Table I row's bar label: its method's short label where it has one, else the row."""
    method = _row_method(row)
    if row != method.name:
        return model_label(row)
    return method.short_label or row_label(row)


def _interval_bars(row: dict[str, Any]) -> tuple[float, float]:
    """(below, above) the mean [m] of a row's 95% CI; the standard error where it has none."""
    low, high = (row.get("ci95_m") or [None, None])[:2]
    if low is None or high is None:
        error = (row.get("per_sample_std_m") or 0.0) / math.sqrt(max(row.get("samples") or 1, 1))
        return error, error
    return max(row["mean_m"] - low, 0.0), max(high - row["mean_m"], 0.0)


TRAINING_CURVES: tuple[tuple[str, str], ...] = (
    ("mismatch", "visitation mismatch 0.5 |D_E - D_L| [-]"),
    ("validation_mhd_m", "validation MHD [m]"),
    ("ms_per_sample", "training time [ms per sample]"),
)
"""The training log's curves: (``log.jsonl`` key, y-axis label)."""
COMPILE_EPOCHS = 1
"""Epochs left out of the time curve (the first compiles the MPPI kernel; kept if it is the only
one)."""


def _training_section(root: Path, out: Path) -> str:
    logs = {run.name: _read_jsonl(RunFolder(run).log) for run in _runs(root)}
    logs = {name: entries for name, entries in logs.items() if entries}
    if not logs:
        return _section("Training curves", "<p>No training runs yet.</p>")
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for name, entries in logs.items():
        for ax, (key, _) in zip(axes, TRAINING_CURVES, strict=True):
            shown = (
                entries[COMPILE_EPOCHS:] if key == "ms_per_sample" and len(entries) > 1 else entries
            )
            points = [(e["epoch"], e[key]) for e in shown if e.get(key) is not None]
            if points:
                ax.plot(*zip(*points, strict=True), marker="o", label=run_label(name))
    held_out = all("held out" in str(e.get("validation_on", "")) for v in logs.values() for e in v)
    where = "held-out worlds" if held_out else "some on training samples"
    titles = (
        "visitation mismatch",
        f"validation MHD ({where})",
        "time per sample (log axis, epoch 1 left out)",
    )
    for ax, title, (_, unit) in zip(axes, titles, TRAINING_CURVES, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("epoch")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=8)
    figure = save_figure(fig, out / "training.png")
    used = sorted({str(e.get("validation_on", "not recorded")) for v in logs.values() for e in v})
    text = "".join(f"<li>validation: {html.escape(u)}</li>" for u in used)
    caption = (
        "Training curves per run. The time curve is on a log axis (value iteration is far "
        "slower) and leaves out epoch 1, which includes compiling the MPPI kernel (Table II "
        "leaves it out too); a run of one epoch shows it."
    )
    return _section(
        "Training curves", figure_html(figure, "training curves", caption) + f"<ul>{text}</ul>"
    )


def _scene_section(root: Path, out: Path) -> str:
    """One test scene: each learned run's costmaps at its nus, the height layer, truth, plans
    (the offline scenes ``riskmap evaluate --run`` wrote)."""
    title = "Costmaps by risk level (one test scene)"
    scenes = [
        OfflineScene.load(run / OFFLINE_SCENE_STEM)
        for run in _seed_zero_runs(root)
        if exists(run / OFFLINE_SCENE_STEM)
    ]
    if not scenes:
        return _section(
            title, "<p>No scene yet (<code>riskmap evaluate --run RUN</code> writes one).</p>"
        )
    from riskmap.report.scene import scene_figures

    return _section(title, scene_figures(scenes, out))


def _difficulty_section(root: Path, out: Path) -> str:
    """The training split's expert runs over their world, and the dataset-difficulty figure."""
    from riskmap.data import dataset_difficulty
    from riskmap.data.dataset import DrivingDataset
    from riskmap.report.dataset import plot_difficulty
    from riskmap.report.expert import plot_expert_runs

    title = "Dataset: the expert's driving and its difficulty"
    train = root / "data" / "train"
    if not (train / "manifest.json").exists():
        return _section(title, "<p>No training split.</p>")
    figure = plot_difficulty(dataset_difficulty(train), out / "difficulty.png")
    images = figure_html(Path(figure), "difficulty", "Dataset difficulty of the training split.")
    if not exists(train / EXPERT_SITE_STEM):
        stage = "<code>riskmap dataset stats</code>"
        note = f"<p>No site of the expert's world ({stage} writes it).</p>"
        return _section(title, note + images)
    site = Site.load(train / EXPERT_SITE_STEM)
    runs = plot_expert_runs(DrivingDataset(train, normalize=False), site, out / "expert_runs.png")
    if runs is not None:
        images = figure_html(runs, "expert runs", "The expert's runs over its world.") + images
    return _section(title, images)


def _navigation_section(root: Path, out: Path) -> str:
    """Table III over every course driven, the paper's claims checked, and per course the routes
    of every method over the world (the closed-loop counterpart of the paper's Fig. 4)."""
    from riskmap.eval.nav_table import PAIRED_HEADER, findings_text, nav_table, paired_rows
    from riskmap.report.tables import table_three, to_html, write_table

    title = "Table III: closed-loop navigation"
    folder = root / "navigation"
    files = sorted(folder.glob("nav_*.json")) if folder.is_dir() else []
    if not files:
        return _section(title, "<p>Not run yet (<code>riskmap navigate</code>).</p>")
    results = [_read_nav_result(path) for path in files]
    try:
        table = nav_table(results)
    except ValueError as error:
        return _section(title, f"<p>Not comparable: {html.escape(str(error))}</p>")
    third = table_three(table)
    written = write_table(third, out)
    paired_caption = (
        "<b>Paired differences.</b> Row minus baseline, course by course: mean [95% paired "
        "bootstrap CI]."
    )
    findings = "".join(f"<li>{html.escape(line)}</li>" for line in findings_text(table["findings"]))
    body = (
        to_html(third)
        + _file_links([written])
        + _html_table(PAIRED_HEADER, paired_rows(table["paired"]), paired_caption)
        + f"<ul>{findings}</ul>"
        + _course_figures(root, results, out)
    )
    return _section(title, body)


def _course_figures(root: Path, results: list[dict[str, Any]], out: Path) -> str:
    """Per course: every method's route over the world (occupancy, IRL by nu, oracle); for the
    first course also the close-up where the routes part, with each method's costmap there (the
    site and scene ``riskmap navigate`` wrote beside the drives)."""
    from riskmap.eval.nav_summary import method_order
    from riskmap.report.navigation import plot_navigation, plot_scene

    folder = root / "navigation"
    by_course: dict[int, list[dict[str, Any]]] = {}
    for result in results:
        by_course.setdefault(int(result["course"]["world_seed"]), []).append(result)
    images = []
    for n, (seed, drives) in enumerate(sorted(by_course.items())):
        if not exists(site_stem(folder, seed)):
            images.append(f"<p>Course {seed}: no site (rerun <code>riskmap navigate</code>).</p>")
            continue
        site = Site.load(site_stem(folder, seed))
        drives.sort(key=method_order)
        if n == 0 and exists(course_scene_stem(folder, seed)):
            scene = CourseScene.load(course_scene_stem(folder, seed))
            named = {str(d["_file"]): d for d in drives}
            shown = [named[name] for name in scene.drives if name in named]
            if len(shown) == len(scene.drives):
                figure = plot_scene(site, shown, scene, out / "navigation_scene.png")
                images.append(figure_html(figure, "where the routes part", _SCENE_CAPTION))
        figure = plot_navigation(site, drives, out / f"navigation_course{seed}.png")
        images.append(figure_html(figure, f"routes on course {seed}", _ROUTES_CAPTION))
    return "".join(images)


_SCENE_CAPTION = (
    "Where the routes part (the paper's Fig. 4): every route over the site, then each method's "
    "costmap there with its own route."
)
_ROUTES_CAPTION = (
    "Every method's route over the course (the paper's Fig. 5, left column): start square, end "
    "triangle, intervention X, waypoint yellow star with its reach circle."
)


def _html_table(header: tuple[str, ...] | list[str], cells: list[list[str]], caption: str) -> str:
    """A table of text cells with an HTML caption (already escaped)."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in cells
    )
    return f"<table><caption>{caption}</caption><thead><tr>{head}</tr></thead>{body}</table>"


def _file_links(files: list[dict[str, Path]]) -> str:
    """Links to the tables' CSV and LaTeX files."""
    links = ", ".join(f'<a href="{p.name}">{p.name}</a>' for paths in files for p in paths.values())
    return f'<p class="files">As files: {links}.</p>'


def _read_json(path: Path) -> Any:
    """A JSON file's value; ValueError naming the file if it is unreadable or not JSON."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"cannot read {path} for the report: {error}") from error


NAV_RESULT_KEYS = ("method", "nu", "course", "metrics")
"""Keys every nav_*.json holds (``NavigationResult.to_json``)."""


def _read_nav_result(path: Path) -> dict[str, Any]:
    """A navigation result's JSON (checked by ``NavigationResult.from_json``) with ``_file``, its
    file name, added; ValueError naming the file if it is damaged or not a result."""
    data = _read_json(path)
    missing = [k for k in NAV_RESULT_KEYS if not isinstance(data, dict) or k not in data]
    if missing:
        raise ValueError(
            f"{path} is not a riskmap navigation result (it lacks {missing}); rerun "
            f"riskmap navigate for it or remove it"
        )
    try:
        NavigationResult.from_json(data)
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{path} is not a readable navigation result: {error}") from error
    return dict(data) | {"_file": path.name}


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    """The entries of a JSON-lines file ([] if it is missing); a partial last line (a write cut
    short) is skipped, any other damaged line is a ValueError naming the file and line."""
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()
    entries = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            entries.append(json.loads(line))
        except json.JSONDecodeError as error:
            if number == len(lines):
                continue
            raise ValueError(f"{path} line {number} is not JSON: {error}") from error
    return entries


def _section(title: str, body: str) -> str:
    return f"<section><h2>{html.escape(title)}</h2>{body}</section>"


PAGE_STYLE = (
    "body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;color:#222}"
    "img{max-width:100%;border:1px solid #ddd}pre{background:#f6f6f6;padding:1em;"
    "overflow-x:auto;font-size:0.8em}section{margin-bottom:2.5em}"
    "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
    "caption{caption-side:top;text-align:left;padding:0.4em 0;max-width:70em}"
    "td,th{border:1px solid #ccc;padding:0.3em 0.6em;text-align:right}"
    "td:first-child,th:first-child{text-align:left}th{background:#f0f0f0}"
    ".paper{background:#fff6e0}table.meta th{text-align:left}"
    "figure{margin:1em 0}figcaption{font-size:0.9em;color:#444;max-width:70em}"
    "details{margin:0.3em 0}.files{font-size:0.85em}"
)
"""The page's CSS (paper columns shaded)."""


def _page(title: str, sections: list[str], header: str = "") -> str:
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title><style>{PAGE_STYLE}</style></head><body><h1>{html.escape(title)}</h1>"
        + header
        + "".join(sections)
        + "</body></html>\n"
    )
