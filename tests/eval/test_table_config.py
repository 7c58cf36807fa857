"""`riskmap table` and `riskmap nav-table`'s config: ``TablesRequest`` and ``NavTableRequest``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import riskmap.experiments.tables as tables
from riskmap.cli import main
from riskmap.cli.evaluate import parse_table
from riskmap.cli.navigate import parse_nav_table
from riskmap.experiments.tables import NavTableRequest, TablesRequest


@pytest.mark.parametrize(
    ("command", "words"),
    [
        ("table", ["--runs PATH [PATH ...]", "(type: float, default: 0.0)", "table.md"]),
        ("nav-table", ["paths", "Folder for nav_table.json and nav_table.md", "default: null"]),
    ],
)
def test_help_lists_the_fields_with_defaults(
    command: str, words: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--config CONFIG" in text and "--out OUT" in text
    assert all(w in text for w in words), text


def test_the_old_flags_and_a_config_file(tmp_path: Path) -> None:
    assert parse_table(["--runs", "a", "b", "--nu", "-0.9", "--out", "t"]) == TablesRequest(
        runs=(Path("a"), Path("b")), nu=-0.9, out=Path("t")
    )
    assert parse_nav_table(["a", "b", "--out", "t"]) == NavTableRequest(
        paths=(Path("a"), Path("b")), out=Path("t")
    )
    path = tmp_path / "t.yaml"
    path.write_text("runs: [x, y]\nnu: 0.5\nout: tables\n")
    assert parse_table(["--config", str(path), "--nu", "0.9"]) == TablesRequest(
        runs=(Path("x"), Path("y")), nu=0.9, out=Path("tables")
    )
    path.write_text("out: tables\n")  # the paths are positional: on the command line
    assert parse_nav_table(["--config", str(path), "nav"]) == NavTableRequest(
        paths=(Path("nav"),), out=Path("tables")
    )


def test_the_settings_reach_the_library_calls(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: list[tuple[Any, ...]] = []
    monkeypatch.setattr(tables, "write_tables", lambda *a: seen.append(a) or ("| T1 |", {}, []))
    monkeypatch.setattr(tables, "write_nav_table", lambda *a: seen.append(a) or ("| T3 |", {}))
    assert main(["table", "--runs", "r0", "r1", "--nu", "0.9", "--out", "t"]) == 0
    assert main(["nav-table", "nav", "--out", "t"]) == 0
    assert seen == [([Path("r0"), Path("r1")], 0.9, Path("t")), ([Path("nav")], Path("t"))]
    assert "| T1 |" in capsys.readouterr().out
    assert main(["table", "--runs", "r0", "--nu", "2"]) == 2  # checked before any table
    assert "--nu must be a CVaR risk level in [-1, 1]" in capsys.readouterr().err
