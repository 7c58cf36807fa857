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

matplotlib.use("Agg")
import matplotlib.pyplot as plt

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
    page = _page("riskmap report", sections)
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
    table_json = root / "tables" / "table.json"
    if not table_json.exists():
        return _section("Tables I and II", "<p>No tables yet (run <code>riskmap table</code>).</p>")
    tables = _read_json(table_json)
    markdown = (
        (root / "tables" / "table.md").read_text()
        if (root / "tables" / "table.md").exists()
        else ""
    )
    rows = [r for r in tables["table_1"]["rows"] if r.get("mean_m") is not None]
    figure = out / "table1.png"
    fig, ax = plt.subplots(figsize=(8, 3.6))
    names = [r["method"] for r in rows]
    means = [r["mean_m"] for r in rows]
    spread = np.array([_interval_bars(r) for r in rows]).T.reshape(2, len(rows))  # [2, rows]
    colours = [_row_method(n).colour for n in names]
    labels = [_short_label(n) for n in names]
    ax.bar(labels, means, yerr=spread, color=colours, capsize=4)
    ax.tick_params(axis="x", labelrotation=20, labelsize=8)
    ax.set_ylabel("MHD to the expert [m]")
    ax.set_title("Table I: MHD on the test split (error bars: 95% bootstrap CI)")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(figure, dpi=110)
    plt.close(fig)
    body = f'<img src="{figure.name}" alt="Table I">' + f"<pre>{html.escape(markdown)}</pre>"
    return _section("Tables I and II", body)


def _row_method(row: str) -> Any:
    """The registry method of a Table I row (a learned row is a model kind: ``learned``)."""
    import riskmap.costmaps.registry as registry

    return next((m for m in registry.methods() if row in m.rows), registry.get("learned"))


def _short_label(row: str) -> str:
    """A Table I row's bar label: its method's short label where it has one, else the row."""
    method = _row_method(row)
    return method.short_label if row == method.name and method.short_label else row


def _interval_bars(row: dict[str, Any]) -> tuple[float, float]:
    """(below, above) the mean [m] of a row's 95% CI; the standard error where it has none."""
    low, high = (row.get("ci95_m") or [None, None])[:2]
    if low is None or high is None:
        error = (row.get("per_sample_std_m") or 0.0) / math.sqrt(max(row.get("samples") or 1, 1))
        return error, error
    return max(row["mean_m"] - low, 0.0), max(high - row["mean_m"], 0.0)


def _training_section(root: Path, out: Path) -> str:
    logs = {run.name: _read_jsonl(RunFolder(run).log) for run in _runs(root)}
    logs = {name: entries for name, entries in logs.items() if entries}
    if not logs:
        return _section("Training curves", "<p>No training runs yet.</p>")
    figure = out / "training.png"
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    for name, entries in logs.items():
        epochs = [e["epoch"] for e in entries]
        for ax, key in zip(axes, ("mismatch", "validation_mhd_m", "ms_per_sample"), strict=True):
            ax.plot(epochs, [e.get(key) for e in entries], marker="o", label=name)
    held_out = all("held out" in str(e.get("validation_on", "")) for v in logs.values() for e in v)
    where = "held-out worlds" if held_out else "some on training samples"
    titles = ("visitation mismatch 0.5|D_E - D_L|", f"validation MHD [m] ({where})", "ms/sample")
    for ax, title in zip(axes, titles, strict=True):
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(figure, dpi=110)
    plt.close(fig)
    used = sorted({str(e.get("validation_on", "not recorded")) for v in logs.values() for e in v})
    text = "".join(f"<li>validation: {html.escape(u)}</li>" for u in used)
    body = f'<img src="{figure.name}" alt="training curves"><ul>{text}</ul>'
    return _section("Training curves", body)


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
    first = scenes[0]
    columns = max(len(first.nus) + 1, 4)
    fig, axes = plt.subplots(
        len(scenes) + 1, columns, figsize=(3.3 * columns, 3.3 * (len(scenes) + 1)), squeeze=False
    )

    def show(
        ax: Any, scene: OfflineScene, image: Any, title: str, plan: Any = None, limits: Any = None
    ) -> None:
        lo, hi = limits if limits is not None else (None, None)
        extent = (0.0, scene.size_m[0], 0.0, scene.size_m[1])
        shown = ax.imshow(
            np.asarray(image).T, origin="lower", extent=extent, cmap="magma", vmin=lo, vmax=hi
        )
        fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
        expert = scene.expert_xy
        ax.plot(expert[:, 0], expert[:, 1], color="#4cc9f0", lw=2, label="expert")
        if plan is not None:
            ax.plot(plan[:, 0], plan[:, 1], color="#80ff80", lw=1.5, ls="--", label="MPPI plan")
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])

    show(axes[0, 0], first, first.layers["height_high"], "height_high [m] (BEV)")
    occupancy, occupancy_plan = first.baselines["occupancy"]
    show(axes[0, 1], first, occupancy, "occupancy baseline", occupancy_plan)
    oracle, oracle_plan = first.baselines["oracle"]
    show(axes[0, 2], first, oracle, "true cost (hidden)", oracle_plan)
    show(axes[0, 3], first, first.layers["diff"], "diff [m]")
    axes[0, 1].legend(fontsize=7, loc="lower left")
    for ax in axes[0, 4:]:
        ax.axis("off")
    for row, scene in enumerate(scenes, start=1):
        show(axes[row, 0], scene, scene.layers["terrain"], f"{scene.run}: terrain [m]")
        limits = (float(scene.costmaps.min()), float(scene.costmaps.max()))
        for col, (nu, costmap, plan) in enumerate(
            zip(scene.nus, scene.costmaps, scene.plans, strict=True), start=1
        ):
            label = f"{scene.run}: CVaR nu = {nu:g} (shared scale)"
            show(axes[row, col], scene, costmap, label, plan, limits)
        for ax in axes[row, len(scene.nus) + 1 :]:
            ax.axis("off")
    size = f"{first.size_m[0]:.0f} m x {first.size_m[1]:.0f} m"
    fig.suptitle(f"test sample {first.sample_id} ({size} map, vehicle at the centre)")
    fig.tight_layout()
    figure = out / "scene.png"
    fig.savefig(figure, dpi=100)
    plt.close(fig)
    body = f'<img src="{figure.name}" alt="scene">' + _cvar_spread_figure(scenes, out)
    return _section(title, body + _member_spread(scenes, out))


def _member_spread(scenes: list[OfflineScene], out: Path) -> str:
    """Per learned run, the scene's member std beside its terrain class and true cost."""
    from riskmap.report.uncertainty import plot_member_spread

    images = []
    for scene in scenes:
        if scene.members.shape[0] < 2:
            continue
        path = plot_member_spread(
            scene.members,
            scene.truth_cost,
            scene.truth_terrain,
            out / f"member_spread_{scene.run}.png",
            scene.resolution_m,
            title=f"{scene.run}: where the members disagree, test sample {scene.sample_id}",
            terrain_names=scene.terrain_names,
            novel_class=scene.novel_class,
        )
        images.append(f'<img src="{path.name}" alt="member spread {html.escape(scene.run)}">')
    return "".join(images)


def _cvar_spread_figure(scenes: list[OfflineScene], out: Path) -> str:
    """Mean cost of the fused costmap over test maps vs nu, per run: how much risk moves cost."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for scene in scenes:
        ax.plot(scene.sweep_nus, scene.sweep_means, marker="o", label=scene.run)
    ax.set_xlabel("risk level nu")
    ax.set_ylabel("mean cost over the map")
    ax.set_title("CVaR sweep: mean cost of the fused costmap vs nu", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    figure = out / "cvar_sweep.png"
    fig.savefig(figure, dpi=110)
    plt.close(fig)
    return f'<img src="{figure.name}" alt="CVaR sweep">'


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
    images = f'<img src="{Path(figure).name}" alt="difficulty">'
    if not exists(train / EXPERT_SITE_STEM):
        stage = "<code>riskmap dataset stats</code>"
        note = f"<p>No site of the expert's world ({stage} writes it).</p>"
        return _section(title, note + images)
    site = Site.load(train / EXPERT_SITE_STEM)
    runs = plot_expert_runs(DrivingDataset(train, normalize=False), site, out / "expert_runs.png")
    if runs is not None:
        images = f'<img src="{runs.name}" alt="expert runs">' + images
    return _section(title, images)


def _navigation_section(root: Path, out: Path) -> str:
    """Table III over every course driven, the paper's claims checked, and per course the routes
    of every method over the world (the closed-loop counterpart of the paper's Fig. 4)."""
    from riskmap.eval.navigation import (
        PAIRED_HEADER,
        PAPER_TABLE_III,
        TABLE_III_HEADER,
        findings_text,
        nav_table,
        paired_rows,
        table_three,
    )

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
    paper = "; ".join(
        f"{name}: {d:.0f} m, {v:.2f} m/s, {n}" for name, (d, v, n) in PAPER_TABLE_III.items()
    )
    findings = "".join(f"<li>{html.escape(line)}</li>" for line in findings_text(table["findings"]))
    body = (
        _html_table(TABLE_III_HEADER, table_three(table["rows"]))
        + "<p>Mean [95% CI] over courses; distance, speed and exposure exclude tele-operated "
        + "moves.</p>"
        + _html_table(PAIRED_HEADER, paired_rows(table["paired"]))
        + "<p>Row minus baseline, course by course: mean [95% paired bootstrap CI]. "
        + f"Paper (real ATV, one 1.6 km course): {html.escape(paper)}.</p>"
        + f"<ul>{findings}</ul>"
        + _course_figures(root, results, out)
    )
    return _section(title, body)


def _course_figures(root: Path, results: list[dict[str, Any]], out: Path) -> str:
    """Per course: every method's route over the world (occupancy, IRL by nu, oracle); for the
    first course also the close-up where the routes part, with each method's costmap there (the
    site and scene ``riskmap navigate`` wrote beside the drives)."""
    from riskmap.eval.navigation import method_order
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
                images.append(f'<img src="{figure.name}" alt="where the routes part">')
        figure = plot_navigation(site, drives, out / f"navigation_course{seed}.png")
        images.append(f'<img src="{figure.name}" alt="routes on course {seed}">')
    return "".join(images)


def _html_table(header: tuple[str, ...] | list[str], cells: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in cells
    )
    return f"<table><tr>{head}</tr>{body}</table>"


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


def _page(title: str, sections: list[str]) -> str:
    style = (
        "body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em}"
        "img{max-width:100%;border:1px solid #ddd}pre{background:#f6f6f6;padding:1em;"
        "overflow-x:auto}section{margin-bottom:2.5em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:0.3em 0.6em;text-align:right}"
    )
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title><style>{style}</style></head><body><h1>{html.escape(title)}</h1>"
        + "".join(sections)
        + "</body></html>\n"
    )
