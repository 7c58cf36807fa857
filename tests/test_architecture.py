"""The shape of the package: stages import only what lies below them, no module import circle,
no source file over the length limit. Read from the source with ``ast`` (lazy imports count)."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "riskmap"

LAYERS: tuple[frozenset[str], ...] = (
    frozenset({"grid", "io", "provenance", "metrics", "simd", "device", "parallel"}),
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

OVER_LIMIT_TODAY: frozenset[str] = frozenset({})
"""Files still over MAX_LINES while the architecture step is under way; it only shrinks."""

KNOWN_UPWARD: frozenset[tuple[str, str]] = frozenset()
"""Imports that still run up a stage while the architecture step is under way; it only shrinks."""


REPORT_MAY_NOT_IMPORT: tuple[str, ...] = (
    "riskmap.mppi",
    "riskmap.irl",
    "riskmap.sim",
    "riskmap.mapping",
    "riskmap.costmaps",
    "torch",
)
"""The report only draws: no planner, trainer, simulator, mapper, costmapper (where checkpoints
are loaded) or torch; what it draws the stages wrote (``riskmap.eval.artifacts``)."""
REPORT_MAY_READ: tuple[str, ...] = ("riskmap.costmaps.registry", "riskmap.costmaps.run_folder")
"""The exceptions: the method registry, for each method's label and colour, and the run-folder
type, for a run's file names (neither builds a costmapper here)."""
REPORT_MAY_NOT_CALL: tuple[str, ...] = (
    "load_learned",
    "load_run",
    "load_checkpoint",
    "load_state_dict",
)
"""Function or method names whose call in report/ would load a checkpoint (``torch.load`` is
ruled out with the torch import)."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, prefix: str = "riskmap") -> set[str]:
    """The ``prefix`` modules ``path`` imports, absolute (relative imports resolved); imports under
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
        found |= {t for t in targets if t == prefix or t.startswith(prefix + ".")}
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


@pytest.mark.parametrize("path", sorted((PACKAGE / "report").rglob("*.py")), ids=lambda p: p.name)
def test_the_report_only_draws(path: Path) -> None:
    imported = _imports(path) | _imports(path, "torch")
    wrong = sorted(
        t
        for t in imported
        for banned in REPORT_MAY_NOT_IMPORT
        if (t == banned or t.startswith(banned + "."))
        and not any(t == ok or t.startswith(ok + ".") for ok in REPORT_MAY_READ)
    )
    assert not wrong, f"report/{path.name} imports {wrong}: write what it needs in a stage"
    calls = [
        node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
        if isinstance(node, ast.Call)
    ]
    loads = sorted({c for c in calls if c in REPORT_MAY_NOT_CALL})
    assert not loads, f"report/{path.name} calls {loads}: the report loads no checkpoint"
    assert "checkpoint.pt" not in path.read_text(encoding="utf-8")


def test_the_report_check_sees_a_banned_import(tmp_path: Path) -> None:
    """The check above is not vacuous: a lazy import of the planner inside a function is found."""
    source = tmp_path / "riskmap" / "report" / "bad.py"
    source.parent.mkdir(parents=True)
    source.write_text("def f():\n    from riskmap.mppi import MPPI\n    import torch\n")
    assert "riskmap.mppi" in _imports_at(source, tmp_path)
    assert "torch" in _imports_at(source, tmp_path, "torch")


def _imports_at(path: Path, root: Path, prefix: str = "riskmap") -> set[str]:
    """``_imports`` of a file laid out under ``root`` as the package is under PACKAGE.parent."""
    global PACKAGE
    saved = PACKAGE
    PACKAGE = root / "riskmap"
    try:
        return _imports(path, prefix)
    finally:
        PACKAGE = saved


def _private_imports(path: Path) -> list[tuple[str, str]]:
    """(module, name) of each private name (``_x``, not ``__x__``) ``path`` imports from riskmap."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not (isinstance(node, ast.ImportFrom) and not node.level and node.module):
            continue
        if node.module == "riskmap" or node.module.startswith("riskmap."):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.endswith("__"):
                    found.append((node.module, alias.name))
    return found


def test_no_stage_imports_another_stages_private_names() -> None:
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        here = _stage(_module_name(path))
        for module, name in _private_imports(path):
            if _stage(module) != here:
                wrong.append(f"{_module_name(path)} imports {module}.{name}")
    assert not wrong, "private names used across stages (make them public):\n" + "\n".join(wrong)


def test_the_private_import_check_sees_one(tmp_path: Path) -> None:
    source = tmp_path / "probe.py"
    source.write_text("def f():\n    from riskmap.irl.trainer import _local_problems, Trainer\n")
    assert _private_imports(source) == [("riskmap.irl.trainer", "_local_problems")]
