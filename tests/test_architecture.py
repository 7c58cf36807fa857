"""The shape of the package: stages import only what lies below them, no module import circle,
no source file over the length limit. Read from the source with ``ast`` (lazy imports count)."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "riskmap"

LAYERS: tuple[frozenset[str], ...] = (
    frozenset({"grid", "io", "provenance", "metrics"}),
    frozenset({"riskmap"}),
    frozenset({"mppi", "mapping"}),
    frozenset({"sim"}),
    frozenset({"data"}),
    frozenset({"ingest", "costmaps"}),
    frozenset({"irl", "export"}),
    frozenset({"eval"}),
    frozenset({"experiments"}),
    frozenset({"report", "bench"}),
    frozenset({"cli"}),
)
"""The stages bottom to top: a stage imports its own stage's package or lower stages only
(siblings in one layer do not import each other). ``riskmap`` is the package's ``__init__``.
A module's import of its own package (``from riskmap.sim import config``) is not an edge."""

MAX_LINES = 500
"""No source file longer than this many lines."""

OVER_LIMIT_TODAY: frozenset[str] = frozenset(
    {
        "data/format.py",
        "eval/closed_loop.py",
        "eval/nav_table.py",
        "eval/tables.py",
    }
)
"""Files still over MAX_LINES while the architecture step is under way; it only shrinks."""

KNOWN_UPWARD: frozenset[tuple[str, str]] = frozenset()
"""Imports that still run up a stage while the architecture step is under way; it only shrinks."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """The riskmap modules ``path`` imports, absolute (relative imports resolved); imports under
    ``if TYPE_CHECKING:`` are for the type checker only and do not count."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    pending: list[ast.AST] = [ast.parse(path.read_text(encoding="utf-8"))]
    while pending:
        node = pending.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            pending.extend(node.orelse)
            continue
        pending.extend(ast.iter_child_nodes(node))
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            targets = [target] + [f"{target}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            continue
        found |= {t for t in targets if t == "riskmap" or t.startswith("riskmap.")}
    return found


def _graph() -> dict[str, set[str]]:
    """Module -> the riskmap modules it imports (names that are modules of the package only)."""
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {
        m: {t for t in _imports(p) if t in files and not (m == t or m.startswith(t + "."))}
        for m, p in files.items()
    }


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "riskmap"


def _layer(stage: str) -> int:
    for index, layer in enumerate(LAYERS):
        if stage in layer:
            return index
    raise AssertionError(f"package riskmap.{stage} has no layer in LAYERS; add it")


def test_every_stage_imports_only_below_itself() -> None:
    wrong = []
    for module, targets in _graph().items():
        for target in targets:
            here, there = _stage(module), _stage(target)
            if here == there or (module, target) in KNOWN_UPWARD:
                continue
            if _layer(there) >= _layer(here):
                wrong.append(f"{module} -> {target}")
    assert not wrong, "imports up or across a stage:\n" + "\n".join(sorted(wrong))


def test_no_module_import_circle() -> None:
    graph = _graph()
    graph = {m: {t for t in ts if (m, t) not in KNOWN_UPWARD} for m, ts in graph.items()}
    state: dict[str, int] = defaultdict(int)  # 0 unseen, 1 on the path, 2 done
    path: list[str] = []
    circles: list[str] = []

    def visit(module: str) -> None:
        state[module] = 1
        path.append(module)
        for target in sorted(graph[module]):
            if state[target] == 1:
                circles.append(" -> ".join([*path[path.index(target) :], target]))
            elif state[target] == 0:
                visit(target)
        path.pop()
        state[module] = 2

    for module in sorted(graph):
        if state[module] == 0:
            visit(module)
    assert not circles, "import circles:\n" + "\n".join(circles)


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: p.name)
def test_no_source_file_is_over_the_limit(path: Path) -> None:
    relative = path.relative_to(PACKAGE).as_posix()
    lines = len(path.read_text(encoding="utf-8").splitlines())
    if relative in OVER_LIMIT_TODAY:
        assert lines > MAX_LINES, f"{relative} is {lines} lines now: drop it from OVER_LIMIT_TODAY"
        return
    assert lines <= MAX_LINES, f"{relative} has {lines} lines (at most {MAX_LINES}): split it"
