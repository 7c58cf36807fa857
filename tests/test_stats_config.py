"""`riskmap dataset stats`'s config: ``DatasetStatsRequest``."""

from __future__ import annotations

from pathlib import Path

import pytest

import riskmap.cli.commands as commands
from riskmap.cli import main
from riskmap.cli.commands import DatasetStatsRequest, parse_stats


def test_help_lists_the_fields_with_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["dataset", "stats", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--json JSON Also write the counts and measures as JSON here" in text
    assert "--no_headroom alias --no-headroom" in text and "(default: False)" in text
    assert "--config CONFIG" in text and "(type: Path | null, default: null)" in text


def test_the_old_flags_and_a_config_file(tmp_path: Path) -> None:
    argv = ["d", "--out", "f.png", "--no-headroom", "--json", "s.json"]
    assert parse_stats(argv) == DatasetStatsRequest(
        dir=Path("d"), out=Path("f.png"), no_headroom=True, json=Path("s.json")
    )
    assert parse_stats(["d"]) == DatasetStatsRequest(dir=Path("d"))
    path = tmp_path / "stats.yaml"
    path.write_text("json: s.json\nno_headroom: true\n")
    assert parse_stats(["d", "--config", str(path), "--json", "t.json"]) == DatasetStatsRequest(
        dir=Path("d"), no_headroom=True, json=Path("t.json")
    )


def test_the_request_reaches_the_stats(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[DatasetStatsRequest] = []
    monkeypatch.setattr(commands, "dataset_stats_of", lambda r: seen.append(r) or 0)
    assert main(["dataset", "stats", "split", "--no-headroom", "--out", "f.png"]) == 0
    assert seen == [DatasetStatsRequest(dir=Path("split"), out=Path("f.png"), no_headroom=True)]
