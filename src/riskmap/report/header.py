"""The report's header: when and from which code it was drawn, on which machine, and the
resolved configs the stages saved (each in a collapsible ``<details>``).

``header_html(root)`` reads only files: every run's ``config.yaml`` (``riskmap train``, with the
git revision it trained at) and the first navigation drive's saved settings (``riskmap
navigate``). The date, the report's own git revision (``riskmap.provenance.git_revision``) and
the machine (``machine()``) are of the drawing.
"""

from __future__ import annotations

import html
import json
import os
import platform
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from riskmap.provenance import git_revision

CONFIG_FILE = "config.yaml"
"""A run folder's resolved training config (``riskmap train``)."""
REVISION_KEY = "git_revision:"
"""The line of ``config.yaml`` holding the revision the run trained at."""


def machine() -> dict[str, Any]:
    """The machine drawing the report: host, OS, processor, CPU count and Python version."""
    return {
        "host": platform.node(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def _run_configs(root: Path) -> list[tuple[str, str]]:
    runs = root / "runs"
    if not runs.is_dir():
        return []
    return [
        (run.name, (run / CONFIG_FILE).read_text(encoding="utf-8"))
        for run in sorted(runs.iterdir())
        if (run / CONFIG_FILE).is_file()
    ]


def _revisions(configs: list[tuple[str, str]]) -> dict[str, str]:
    """Run name -> the git revision its config.yaml records."""
    found = {}
    for name, text in configs:
        for line in text.splitlines():
            if line.startswith(REVISION_KEY):
                found[name] = line[len(REVISION_KEY) :].strip()
    return found


def _navigation_config(root: Path) -> str | None:
    """The first navigation drive's saved settings (pretty JSON), or None."""
    folder = root / "navigation"
    drives = sorted(folder.glob("nav_*.json")) if folder.is_dir() else []
    for path in drives:
        try:
            settings = json.loads(path.read_text(encoding="utf-8")).get("settings")
        except (OSError, json.JSONDecodeError, AttributeError):
            continue
        if settings:
            return json.dumps(settings, indent=2, sort_keys=True)
    return None


def header_html(root: str | Path, now: datetime | None = None) -> str:
    """The header block: date [UTC], revisions, machine, configs (collapsible)."""
    root = Path(root)
    now = now or datetime.now(UTC)
    configs = _run_configs(root)
    revisions = _revisions(configs)
    trained = ", ".join(f"{n}: {r}" for n, r in revisions.items()) or "not recorded"
    facts = machine()
    host = ", ".join(f"{k} {v}" for k, v in facts.items())
    rows = [
        ("drawn", now.strftime("%Y-%m-%d %H:%M UTC")),
        ("folder", str(root.resolve())),
        ("report code git revision", git_revision()),
        ("runs trained at git revision", trained),
        ("machine drawing the report", host),
        ("timings", "as logged on the machine that trained or drove (Table II, navigation)"),
    ]
    table = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    blocks = [
        f"<details><summary>resolved config of run {html.escape(name)} "
        f"(<code>{CONFIG_FILE}</code>)</summary><pre>{html.escape(text)}</pre></details>"
        for name, text in configs
    ]
    navigation = _navigation_config(root)
    if navigation is not None:
        blocks.append(
            "<details><summary>navigation settings (saved with the first drive)</summary>"
            f"<pre>{html.escape(navigation)}</pre></details>"
        )
    if not blocks:
        blocks.append("<p>No resolved config in the folder (no run, no drive).</p>")
    return f'<header><table class="meta">{table}</table>{"".join(blocks)}</header>'
