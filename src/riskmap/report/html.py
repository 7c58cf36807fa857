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
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import torch

from riskmap.costmaps.run_folder import RunFolder
from riskmap.io import write_text_atomic

matplotlib.use("Agg")
import matplotlib.pyplot as plt

NUS = (-0.9, 0.0, 0.9)
"""Risk levels shown in the costmap figures."""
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
    runs = root / "runs"
    if not runs.is_dir():
        return []
    return sorted(p for p in runs.iterdir() if RunFolder(p).checkpoint.exists())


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
    colours = [_TABLE_ONE_COLOURS.get(n, _TABLE_ONE_COLOURS["learned"]) for n in names]
    labels = [_TABLE_ONE_SHORT.get(n, n) for n in names]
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


_TABLE_ONE_COLOURS: dict[str, str] = {
    "zero": "#555555",
    "occupancy": "#999999",
    "occupancy_fixed": "#bbbbbb",
    "oracle": "#2a9d8f",
    "supervised": "#8ab17d",
    "learned": "#e76f51",
}
"""Bar colours of Table I: controls in greys and greens, IRL approximators in orange."""

_TABLE_ONE_SHORT: dict[str, str] = {
    "zero": "zero (floor)",
    "supervised": "supervised (ceiling,\nsees the truth)",
}
"""Bar labels where the row's full label is too long for the axis."""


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
    """One test scene: each learned run's costmaps at NUS, the height layer, truth, plans."""
    from riskmap.costmaps.costmapper import (
        OccupancyCostmapper,
        OracleCostmapper,
        load_learned,
    )
    from riskmap.data.dataset import DrivingDataset
    from riskmap.irl.trainer import _local_problems
    from riskmap.mapping.features import FEATURE_INDEX
    from riskmap.mppi import MPPI, MPPIConfig

    runs = _seed_zero_runs(root)
    test = root / "data" / "test"
    if not runs or not (test / "manifest.json").exists():
        return _section("Costmaps by risk level", "<p>Needs a training run and a test split.</p>")
    data = DrivingDataset(test, normalize=False, with_truth=True)
    index = _most_curved(data)
    item = data[index]
    features = torch.as_tensor(item["features"])[None]
    truth = torch.as_tensor(item["truth_cost"])[None]
    grid, x0, goal, expert = _local_problems([item])
    solver = MPPI(MPPIConfig.irl().with_(horizon=data.manifest.horizon_steps), seed=0)
    learned = [(run.name, load_learned(RunFolder(run).checkpoint)) for run in runs]
    columns = len(NUS) + 1
    fig, axes = plt.subplots(
        len(learned) + 1, columns, figsize=(3.3 * columns, 3.3 * (len(learned) + 1)), squeeze=False
    )
    extent = (0.0, grid.size_m[0], 0.0, grid.size_m[1])
    expert_xy = expert[0, :, :2].numpy()

    def show(ax: Any, image: Any, title: str, plan: Any | None = None, limits: Any = None) -> None:
        lo, hi = limits if limits is not None else (None, None)
        shown = ax.imshow(
            np.asarray(image).T, origin="lower", extent=extent, cmap="magma", vmin=lo, vmax=hi
        )
        fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
        ax.plot(expert_xy[:, 0], expert_xy[:, 1], color="#4cc9f0", lw=2, label="expert")
        if plan is not None:
            ax.plot(plan[:, 0], plan[:, 1], color="#80ff80", lw=1.5, ls="--", label="MPPI plan")
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])

    def plan_on(costmap: torch.Tensor) -> np.ndarray:
        return np.asarray(solver.solve(x0, goal, costmap, grid, seed=0).best_trajectory[0, :, :2])

    show(axes[0, 0], features[0, FEATURE_INDEX["height_high"]], "height_high [m] (BEV)")
    occupancy = OccupancyCostmapper().costmap(features)
    show(axes[0, 1], occupancy[0], "occupancy baseline", plan_on(occupancy))
    oracle = OracleCostmapper().costmap(features, truth=truth)
    show(axes[0, 2], oracle[0], "true cost (hidden)", plan_on(oracle))
    show(axes[0, 3], features[0, FEATURE_INDEX["diff"]], "diff [m]")
    axes[0, 1].legend(fontsize=7, loc="lower left")
    for row, (name, mapper) in enumerate(learned, start=1):
        show(axes[row, 0], features[0, FEATURE_INDEX["terrain"]], f"{name}: terrain [m]")
        costmaps = [mapper.costmap(features, nu) for nu in NUS]
        limits = (min(float(c.min()) for c in costmaps), max(float(c.max()) for c in costmaps))
        for col, (nu, costmap) in enumerate(zip(NUS, costmaps, strict=True), start=1):
            title = f"{name}: CVaR nu = {nu:g} (shared scale)"
            show(axes[row, col], costmap[0], title, plan_on(costmap), limits)
    fig.suptitle(f"test sample {item['sample_id']} (80 m x 80 m map, vehicle at the centre)")
    fig.tight_layout()
    figure = out / "scene.png"
    fig.savefig(figure, dpi=100)
    plt.close(fig)
    spread = _cvar_spread_figure(learned, data, out)
    body = f'<img src="{figure.name}" alt="scene">' + spread + _member_spread(learned, item, out)
    return _section("Costmaps by risk level (one test scene)", body)


def _member_spread(learned: list[tuple[str, Any]], item: dict[str, Any], out: Path) -> str:
    """Per learned run, the scene's member std beside its terrain class and true cost."""
    from riskmap.report.uncertainty import plot_member_spread

    images = []
    features = torch.as_tensor(item["features"])[None]
    terrain = item.get("truth_terrain")
    for name, mapper in learned:
        with torch.no_grad():
            members = mapper.net(mapper.stats.apply(features))[0].numpy()  # [E, nx, ny]
        if members.shape[0] < 2:
            continue
        path = plot_member_spread(
            members,
            np.asarray(item["truth_cost"]),
            None if terrain is None else np.asarray(terrain),
            out / f"member_spread_{name}.png",
            item["grid"].resolution,
            title=f"{name}: where the members disagree, test sample {item['sample_id']}",
        )
        images.append(f'<img src="{path.name}" alt="member spread {html.escape(name)}">')
    return "".join(images)


def _cvar_spread_figure(learned: list[tuple[str, Any]], data: Any, out: Path) -> str:
    """Mean |CVaR_0.9 - CVaR_-0.9| per cell over test maps, per run: how much risk moves cost."""
    nus = np.linspace(-0.9, 0.9, 7)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    count = min(len(data), 8)
    for name, mapper in learned:
        means = []
        for nu in nus:
            values = [
                float(mapper.costmap(torch.as_tensor(data[i]["features"])[None], float(nu)).mean())
                for i in range(count)
            ]
            means.append(np.mean(values))
        ax.plot(nus, means, marker="o", label=name)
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
    runs = plot_expert_runs(DrivingDataset(train, normalize=False), out / "expert_runs.png")
    figure = plot_difficulty(dataset_difficulty(train), out / "difficulty.png")
    images = f'<img src="{Path(figure).name}" alt="difficulty">'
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
    first course also the close-up where the routes part, with each method's costmap there."""
    from riskmap.eval.navigation import NavigationConfig, method_order
    from riskmap.report.navigation import plot_navigation
    from riskmap.sim.config import WorldConfig
    from riskmap.sim.world import World

    by_course: dict[int, list[dict[str, Any]]] = {}
    for result in results:
        by_course.setdefault(int(result["course"]["world_seed"]), []).append(result)
    images = []
    for n, (seed, drives) in enumerate(sorted(by_course.items())):
        config = NavigationConfig.from_preset(str(drives[0].get("settings", {}).get("preset")))
        world = World.generate(seed, WorldConfig.from_preset(config.course.world_preset))
        drives.sort(key=method_order)
        if n == 0:
            scene = out / "navigation_scene.png"
            images.append(_scene_figure(root, world, drives, config, scene))
        figure = plot_navigation(world, drives, out / f"navigation_course{seed}.png")
        images.append(f'<img src="{figure.name}" alt="routes on course {seed}">')
    return "".join(images)


def _run_folder(root: Path, recorded: Path) -> Path:
    """The run a drive recorded, or the run of that name under root/runs (a moved folder)."""
    moved = root / "runs" / recorded.name
    return recorded if RunFolder(recorded).checkpoint.exists() or not moved.is_dir() else moved


def _scene_figure(
    root: Path, world: Any, drives: list[dict[str, Any]], config: Any, path: Path
) -> str:
    """The paper's Fig. 4 from closed-loop drives: where the routes part, each method's costmap
    there (as the reference drive, IRL at CVaR 0 if present, mapped it) with its own route."""
    from riskmap.costmaps.costmapper import (
        OccupancyCostmapper,
        OracleCostmapper,
        ZeroCostmapper,
        load_learned,
    )
    from riskmap.costmaps.occupancy import OccupancyConfig
    from riskmap.report.navigation import divergence_point, plot_scene, scene_features

    reference = next(
        (k for k, r in enumerate(drives) if r["method"] == "learned" and float(r["nu"]) == 0.0), 0
    )
    centre = divergence_point(drives, reference)
    features = scene_features(world, drives[reference], centre, config)
    raw = torch.from_numpy(np.ascontiguousarray(features.data[None], dtype=np.float32))
    learned: dict[Path, Any] = {}
    costmaps = []
    for drive in drives:
        settings = drive.get("settings", {})
        if drive["method"] in ("occupancy", "occupancy_fixed"):
            mapper: Any = OccupancyCostmapper(OccupancyConfig(**settings["occupancy"]))
            truth = None
        elif drive["method"] == "oracle":
            mapper = OracleCostmapper()
            truth = torch.from_numpy(world.truth(features.grid)[0][None])
        elif drive["method"] == "zero":
            mapper, truth = ZeroCostmapper(), None
        else:
            run = _run_folder(root, Path(settings["run"]))
            if run not in learned:
                learned[run] = load_learned(RunFolder(run).checkpoint)
            mapper = learned[run]
            truth = None
        with torch.no_grad():
            costmap = mapper.costmap(raw, float(drive["nu"]), truth=truth)
        costmaps.append((costmap[0].numpy(), features.grid))
    figure = plot_scene(world, drives, costmaps, centre, path)
    return f'<img src="{figure.name}" alt="where the routes part">'


def _html_table(header: tuple[str, ...] | list[str], cells: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in cells
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _most_curved(data: Any) -> int:
    """Index of the test sample whose expert turns the most (the most telling scene)."""
    best, best_turn = 0, -math.inf
    for i, info in enumerate(data.infos()):
        yaw = np.unwrap(np.asarray(info["expert"])[:, 2])
        turn = float(np.abs(np.diff(yaw)).sum())
        if turn > best_turn:
            best, best_turn = i, turn
    return best


def _read_json(path: Path) -> Any:
    """A JSON file's value; ValueError naming the file if it is unreadable or not JSON."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"cannot read {path} for the report: {error}") from error


NAV_RESULT_KEYS = ("method", "nu", "course", "metrics")
"""Keys every nav_*.json holds (``NavigationResult.to_json``)."""


def _read_nav_result(path: Path) -> dict[str, Any]:
    """A navigation result; ValueError naming the file if it is damaged or not a result."""
    data = _read_json(path)
    missing = [k for k in NAV_RESULT_KEYS if not isinstance(data, dict) or k not in data]
    if missing:
        raise ValueError(
            f"{path} is not a riskmap navigation result (it lacks {missing}); rerun "
            f"riskmap navigate for it or remove it"
        )
    return dict(data)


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
