"""Tables I, II (``riskmap table``) and III (``riskmap nav-table``) from the files the stages
wrote.

``collect(paths)`` reads run folders (``riskmap.costmaps.run_folder``), folders of
``eval_*.json`` and evaluation files; ``write_tables(paths, nu, out)`` builds the tables
(``riskmap.eval.tables``) and writes ``table.md`` and ``table.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from riskmap.costmaps.run_folder import CHECKPOINT_FILE, LOG_FILE, RunFolder
from riskmap.experiments.evaluation import DEFAULT_ALGO, is_run_method
from riskmap.io import write_text_atomic

EVAL_PATTERN = "eval_*.json"
"""Evaluation files in a run or evaluation folder."""
NAV_PATTERN = "nav_*.json"
"""Navigation results in a folder."""
NAV_TABLE_FILE = "nav_table.json"
"""What nav-table writes (matches NAV_PATTERN, so a folder's own table is not read as a drive)."""


@dataclass(frozen=True)
class TablesRequest:
    """One ``riskmap table``: Tables I and II from which files, at which risk level."""

    runs: tuple[Path, ...]
    """Run folders, folders of eval_*.json, or evaluation JSON files."""
    nu: float = 0.0
    """The risk level Table I shows (CVaR nu in [-1, 1])."""
    out: Path | None = None
    """Folder for table.md and table.json (None: print only)."""


@dataclass(frozen=True)
class NavTableRequest:
    """One ``riskmap nav-table``: Table III from which drives."""

    paths: tuple[Path, ...]
    """nav_*.json files or their folders."""
    out: Path | None = None
    """Folder for nav_table.json and nav_table.md (None: print only)."""


def write_tables(
    paths: list[Path], nu: float, out: Path | None
) -> tuple[str, dict[str, Any], list[Path]]:
    """(Markdown, the tables as JSON, the files written) of Tables I and II at risk level nu;
    with ``out``: ``out/table.md`` and ``out/table.json``."""
    from riskmap.eval.tables import build_tables, render_markdown

    evaluations, runs = collect(paths)
    tables = build_tables(evaluations, runs, nu=nu)
    markdown = render_markdown(tables)
    written: list[Path] = []
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "table.md", markdown)
        write_text_atomic(out / "table.json", json.dumps(tables, indent=2) + "\n")
        written = [out / "table.md", out / "table.json"]
    return markdown, tables, written


def collect(paths: list[Path]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(evaluations, runs) from run folders, evaluation folders and evaluation JSON files.

    A learned evaluation found in a run folder is labelled with the run's model kind and seed
    from its checkpoint config; each evaluation gets ``source`` (its path). ValueError for a path
    that does not exist or holds neither.
    """
    evaluations: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    seen: set[Path] = set()
    for path in paths:
        if path.is_file():
            files, run = [path], None
        elif path.is_dir():
            files = sorted(path.glob(EVAL_PATTERN))
            run = read_run(path) if RunFolder(path).is_run() else None
            if not files and run is None:
                raise ValueError(
                    f"{path} holds no evaluation ({EVAL_PATTERN}) and no run ({CHECKPOINT_FILE} "
                    f"or {LOG_FILE})"
                )
        else:
            raise ValueError(f"{path} does not exist (expected a run folder or evaluation JSON)")
        if run is not None:
            runs.append(run)
        for file in files:
            if file.resolve() in seen:
                continue
            seen.add(file.resolve())
            evaluation = _read_evaluation(file)
            if run is not None and is_run_method(str(evaluation.get("method"))):
                settings = evaluation.setdefault("settings", {})
                settings["model"] = run["model"]
                settings["train_seed"] = run["seed"]
                settings["algo"] = run["algo"]
            evaluations.append(evaluation)
    return evaluations, runs


def read_run(run: Path) -> dict[str, Any]:
    """A run's table record: path, model kind, algo, seed (checkpoint config, else config.yaml)
    and its log entries."""
    folder = RunFolder(run)
    config: dict[str, Any] = {}
    if folder.checkpoint.is_file():
        from riskmap.costmaps.checkpoint import load_checkpoint

        config = dict(load_checkpoint(folder.checkpoint).get("config", {}))
    recorded = folder.read_config() or {}
    train = config or folder.train_settings()
    model = dict(train.get("model") or {}).get("kind", "unknown")
    algo = train.get("algo") or recorded.get("algo") or DEFAULT_ALGO
    seed = train.get("seed", recorded.get("seed"))
    return {
        "path": str(run),
        "model": str(model),
        "algo": str(algo),
        "seed": seed,
        "log": folder.read_log(),
    }


def _read_evaluation(path: Path) -> dict[str, Any]:
    from riskmap.eval.offline import EvaluationResult

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"evaluation {path} is unreadable or not JSON: {error}") from error
    if not isinstance(data, dict):
        raise ValueError(f"evaluation {path} is not a JSON object")
    EvaluationResult.from_json(data, source=str(path))  # validates the keys
    split = dict(data.get("settings") or {}).get("data_split", "test")
    if split != "test":
        raise ValueError(
            f"evaluation {path} was measured on a {split!r} split; Tables I and II report the "
            f"test split only (rerun riskmap evaluate --data on a test split)"
        )
    return data | {"source": str(path)}


def write_nav_table(paths: list[Path], out: Path | None) -> tuple[str, dict[str, Any]]:
    """(Markdown, JSON) of Table III from ``nav_*.json`` files and their folders (a folder's
    own nav_table.json is skipped); with ``out``: ``out/nav_table.json`` and ``nav_table.md``.
    Drives of different course or stack settings are refused, not mixed."""
    from riskmap.eval.navigation import nav_table, render_markdown

    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            files.extend(f for f in sorted(p.glob(NAV_PATTERN)) if f.name != NAV_TABLE_FILE)
        elif p.is_file():
            files.append(p)
        else:
            raise ValueError(f"{p} does not exist (expected a nav_*.json file or its folder)")
    if not files:
        raise ValueError(f"no navigation results ({NAV_PATTERN}) in {[str(p) for p in paths]}")
    results = []
    for f in files:
        try:
            results.append(json.loads(f.read_text(encoding="utf-8")))
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"cannot read navigation result {f}: {error}") from error
    try:
        table = nav_table(results)
    except ValueError as error:
        raise ValueError(f"{error} (files, in order: {[str(f) for f in files]})") from error
    markdown = render_markdown(table)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        table["sources"] = [str(f) for f in files]
        write_text_atomic(out / NAV_TABLE_FILE, json.dumps(table, indent=2) + "\n")
        write_text_atomic(out / "nav_table.md", markdown + "\n")
    return markdown, table


__all__ = [
    "EVAL_PATTERN",
    "NAV_TABLE_FILE",
    "NavTableRequest",
    "TablesRequest",
    "collect",
    "read_run",
    "write_nav_table",
    "write_tables",
]
