"""Bad input to the commands: one line naming the argument or file and what is allowed, exit 2,
never a traceback (issue 19's "Tracebacks instead of messages")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from riskmap.cli import main


def error_of(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("riskmap: error: ")
    return err


@pytest.fixture
def points(tmp_path: Path) -> Path:
    path = tmp_path / "pts.npy"
    np.save(path, np.random.default_rng(0).normal(size=(200, 3)) * 5.0)
    return path


def test_map_out_must_be_a_file_in_an_existing_folder(
    points: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "missing" / "x.npz"
    err = error_of(["map", str(points), "--out", str(missing)], capsys)
    assert f"--out {str(missing)!r}: its folder" in err and "does not exist" in err
    err = error_of(["map", str(points), "--out", str(tmp_path)], capsys)
    assert f"--out {str(tmp_path)!r} is a folder" in err
    err = error_of(["map", str(points), "--out", str(tmp_path / "a.npz"), "--png", "/"], capsys)
    assert "--png '/' is a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pts.npy"]


def test_map_of_an_npz_renamed_npy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fake = tmp_path / "cloud.npy"
    with fake.open("wb") as f:
        np.savez(f, points=np.zeros((10, 3)))
    err = error_of(["map", str(fake), "--out", str(tmp_path / "f.npz")], capsys)
    assert f"{str(fake)!r} is a .npz archive, not a .npy array" in err
    fake.write_bytes(b"\x93NUMPY garbage")
    err = error_of(["map", str(fake), "--out", str(tmp_path / "f.npz")], capsys)
    assert f"cannot read {str(fake)!r} as a .npy array" in err


@pytest.mark.parametrize(
    ("flags", "words"),
    [
        (["--map-size", "1e5"], "--map-size 100000 m at --resolution 0.5 m/cell is 4e+10 cells"),
        (["--resolution", "1e-6"], "--map-size 80 m at --resolution 1e-06 m/cell is 6.4e+15"),
    ],
)
def test_a_map_too_large_is_refused_with_its_memory(
    points: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list, words: str
) -> None:
    """Checked before any allocation; 4e10 cells x 12 float32 layers = 1.92e12 B = 1.75 TiB."""
    err = error_of(["map", str(points), "--out", str(tmp_path / "f.npz"), *flags], capsys)
    assert words in err and "at most 16777216" in err
    if flags[0] == "--map-size":
        assert "would take 1.75 TiB of memory" in err
    out = tmp_path / "data"
    err = error_of(["ingest", str(tmp_path / "any.bag"), "--out", str(out), *flags], capsys)
    assert words in err and not out.exists()


def test_simulate_into_an_unusable_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    err = error_of(["simulate", "--out", str(blocker / "x"), "--preset", "tiny"], capsys)
    assert f"cannot use {str(blocker / 'x')!r}: Not a directory" in err
    if Path("/proc/self").is_dir():
        err = error_of(["simulate", "--out", "/proc/x", "--preset", "tiny"], capsys)
        assert "cannot use '/proc/x'" in err


def test_train_ensemble_beyond_memory_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["train", "--data", str(tmp_path), "--out", str(tmp_path / "run")]
    err = error_of([*argv, "--ensemble", "1000000000"], capsys)
    assert "--ensemble (members E) must be an integer in [1, 1024], got 1000000000" in err
    assert "[1, 1024]" in error_of([*argv, "--ensemble", "0"], capsys)
    with pytest.raises(SystemExit) as info:  # not an integer: argparse's usage error, exit 2
        main([*argv, "--ensemble", "1e9"])
    assert info.value.code == 2
    assert "invalid int value: '1e9'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("data: [unclosed\n", "config.yaml is not valid YAML: while parsing a flow sequence"),
        ('data: !!python/object/apply:os.system ["echo hi"]\n', "holds a YAML tag riskmap does"),
    ],
)
def test_a_damaged_or_unsafe_config_yaml_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, words: str
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(text)
    assert words in error_of(["table", "--runs", str(run)], capsys)
    assert words in error_of(["navigate", "--run", str(run), "--preset", "tiny"], capsys)


def test_report_names_a_corrupt_navigation_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    nav = tmp_path / "navigation"
    nav.mkdir()
    bad = nav / "nav_oracle_nu0_course1.json"
    bad.write_text('{"method": "oracle", "nu": 0, "metr')
    assert f"cannot read {bad} for the report" in error_of(["report", str(tmp_path)], capsys)
    bad.write_text(json.dumps({"method": "oracle"}))
    err = error_of(["report", str(tmp_path)], capsys)
    assert f"{bad} is not a riskmap navigation result" in err and "'metrics'" in err
