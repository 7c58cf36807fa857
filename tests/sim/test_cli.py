"""`riskmap sim render` end to end on the tiny world, and its bad input."""

from pathlib import Path

import pytest

from riskmap.cli import main


@pytest.mark.slow
def test_render_writes_a_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "world.png"
    assert main(["sim", "render", "--seed", "1", "--preset", "tiny", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "tall grass" in capsys.readouterr().out


def test_render_with_an_unknown_preset_lists_the_valid_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sim", "render", "--preset", "huge", "--out", str(tmp_path / "w.png")]) == 2
    err = capsys.readouterr().err
    assert "default" in err and "tiny" in err
