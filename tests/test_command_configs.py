"""The configs of `riskmap report`, `demo`, `reproduce`, `sim render` and `map`: each is one
frozen request parsed by jsonargparse; ``--help`` lists its fields with their defaults,
``--config FILE.yaml`` sets them, the old flags keep working."""

from __future__ import annotations

from pathlib import Path

import pytest

import riskmap.cli.commands as commands
from riskmap.cli import main
from riskmap.cli.commands import (
    DemoRequest,
    ReportRequest,
    ReproduceRequest,
    parse_demo,
    parse_report,
)
from riskmap.cli.ingest import MapRequest, parse_map
from riskmap.cli.main import SimRenderRequest, parse_sim_render


def help_of(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main([*argv, "--help"])
    assert info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of(["report"], capsys)
    assert "dir a folder laid out as `riskmap demo` writes it" in text
    assert "--config CONFIG" in text
    assert parse_report(["runs/demo"]) == ReportRequest(dir=Path("runs/demo"))
    path = tmp_path / "report.yaml"
    path.write_text("dir: runs/x\n")
    assert parse_report(["--config", str(path)]) == ReportRequest(dir=Path("runs/x"))
    assert parse_report(["--config", str(path), "runs/y"]) == ReportRequest(dir=Path("runs/y"))


def test_demo_and_reproduce(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of(["demo"], capsys)
    assert "--preset {tiny,demo} The plan" in text and "default: demo)" in text
    assert "--out OUT The pipeline folder" in text and "default: runs/demo)" in text
    text = help_of(["reproduce"], capsys)
    assert "--preset paper" in text and "default: runs/paper)" in text
    assert parse_demo(["--preset", "tiny", "--out", "o"]) == DemoRequest("tiny", Path("o"))
    assert parse_demo([], reproduce=True) == ReproduceRequest("paper", Path("runs/paper"))
    path = tmp_path / "demo.yaml"
    path.write_text("preset: tiny\nout: runs/t\n")
    assert parse_demo(["--config", str(path)]) == DemoRequest("tiny", Path("runs/t"))
    assert parse_demo(["--config", str(path), "--out", "u"]) == DemoRequest("tiny", Path("u"))
    with pytest.raises(SystemExit) as info:  # not a plan of this command: usage error
        parse_demo(["--preset", "paper"])
    assert info.value.code == 2


def test_demo_reaches_the_pipeline(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    seen: list[object] = []
    monkeypatch.setattr(commands, "run_demo", lambda r: seen.append(r) or 0)
    path = tmp_path / "p.yaml"
    path.write_text("out: runs/p2\n")
    assert main(["reproduce", "--config", str(path), "-q"]) == 0
    assert main(["demo", "-v", "--preset", "tiny"]) == 0
    assert seen == [ReproduceRequest(out=Path("runs/p2")), DemoRequest(preset="tiny")]
    assert main(["demo", "-v", "-q"]) == 2  # -v/-q still read and checked


def test_sim_render(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of(["sim", "render"], capsys)
    assert "--seed SEED World seed (integer >= 0). (type: int, default: 0)" in text
    assert "default: world.png)" in text and "(type: str, default: default)" in text
    old = ["--seed", "3", "--out", "w.png", "--preset", "tiny"]
    assert parse_sim_render(old) == SimRenderRequest(3, Path("w.png"), "tiny")
    path = tmp_path / "render.yaml"
    path.write_text("seed: 7\npreset: tiny\n")
    assert parse_sim_render(["--config", str(path)]) == SimRenderRequest(7, preset="tiny")
    assert parse_sim_render(["--config", str(path), "--seed", "8"]).seed == 8


def test_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of(["map"], capsys)
    assert "file .las, .laz, .bin (KITTI) or .npy" in text
    assert "--out OUT The features .npz. (required" in text
    assert "--map_size MAP_SIZE alias --map-size: map edge [m] (null: the paper's 80)" in text
    assert "(type: float, default: null)" in text
    old = ["c.las", "--out", "f.npz", "--map-size", "40", "--resolution", "0.25"]
    assert parse_map([*old, "--pose", "1,2,3,0"]) == MapRequest(
        file=Path("c.las"), out=Path("f.npz"), map_size=40.0, resolution=0.25, pose="1,2,3,0"
    )
    path = tmp_path / "map.yaml"
    path.write_text("out: g.npz\nmap_size: 20\npng: g.png\n")
    assert parse_map(["c.las", "--config", str(path)]) == MapRequest(
        file=Path("c.las"), out=Path("g.npz"), png=Path("g.png"), map_size=20.0
    )
    request = parse_map(["c.las", "--config", str(path), "--map-size", "30"])
    assert request.map_size == 30.0 and request.out == Path("g.npz")


def test_map_config_reaches_the_mapper(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A --config map_size too large is refused by the same check as --map-size."""
    path = tmp_path / "map.yaml"
    path.write_text(f"out: {tmp_path / 'f.npz'}\nmap_size: 1.0e+5\n")
    assert main(["map", str(tmp_path / "c.las"), "--config", str(path)]) == 2
    assert "--map-size 100000 m at --resolution 0.5 m/cell" in capsys.readouterr().err
    assert not (tmp_path / "f.npz").exists()


def test_a_map_size_of_nan_reaches_the_map_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``nan`` is a float to the parser (as with argparse's ``float``): MapConfig names it."""
    argv = ["map", str(tmp_path / "c.npy"), "--out", str(tmp_path / "f.npz"), "--map-size", "nan"]
    assert main(argv) == 2
    assert "size_m must be two finite lengths > 0 [m], got (nan, nan)" in capsys.readouterr().err


def test_bench_reads_its_settings_from_flags_or_a_config_file(
    tmp_path, capsys, monkeypatch
) -> None:
    """``riskmap bench NAME``: the benchmark's flags with defaults in --help, --config sets them."""
    import argparse

    from riskmap.bench import costmap
    from riskmap.cli import main as cli_main

    with pytest.raises(SystemExit):
        cli_main(["bench", "costmap", "--help"])
    assert "--repeats REPEATS" in capsys.readouterr().out
    seen: list[argparse.Namespace] = []
    monkeypatch.setattr(costmap, "run", lambda args: seen.append(args) or 0)
    config = tmp_path / "bench.yaml"
    config.write_text("repeats: 3\nthreads: 1\n")
    assert cli_main(["bench", "costmap", "--config", str(config), "--threads", "2"]) == 0
    assert (seen[0].repeats, seen[0].threads, seen[0].out) == (3, 2, "benchmarks/costmap.json")
