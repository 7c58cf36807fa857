"""`riskmap ingest` and `riskmap costmap`'s config: ``IngestConfig`` with every field a flag."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

import riskmap.ingest.rosbag as rosbag
from riskmap.cli import main
from riskmap.cli.ingest import parse_costmap, parse_ingest
from riskmap.ingest.config import IngestConfig
from riskmap.ingest.frames import Transform
from riskmap.mapping.features import MapConfig


@pytest.mark.parametrize("command", ["ingest", "costmap"])
def test_help_lists_the_ingest_fields_with_defaults(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--n_scans N_SCANS Scans the mapper buffers. (type: int, default: 10)" in text
    assert "--map.resolution RESOLUTION" in text and "default: 0.5)" in text
    assert "--horizon_steps HORIZON_STEPS T, expert states per sample." in text
    assert "--config CONFIG" in text and "--map-size S (--map.size_m [S, S])" in text


def test_the_old_flags_are_aliases_of_the_fields() -> None:
    argv = ["a.bag", "k", "--out", "o", "--points", "/p", "--odom", "/o", "--steer", "/s"]
    argv += ["--map-size", "40", "--resolution", "0.25", "--horizon", "10", "--split", "test"]
    config, logs, out = parse_ingest([*argv, "--sensor-to-base", "1,2,3,0,0,0"])
    assert (logs, out) == ([Path("a.bag"), Path("k")], Path("o"))
    assert config == IngestConfig(
        points_topic="/p",
        odom_topic="/o",
        steer_topic="/s",
        sensor_to_base=Transform((1.0, 2.0, 3.0)),
        map=replace(MapConfig.paper(), size_m=(40.0, 40.0), resolution=0.25),
        horizon_steps=10,
        split="test",
    )
    config, _, _ = parse_ingest(["a.bag", "--out", "o", "--preset", "tartandrive2"])
    assert config == IngestConfig.tartandrive2()


def test_a_config_file_sets_the_fields_and_later_flags_override_it(tmp_path: Path) -> None:
    path = tmp_path / "ingest.yaml"
    path.write_text("odom_topic: /mine\nn_scans: 6\nmap:\n  resolution: 0.25\n  size_m: [40, 40]\n")
    argv = ["a.bag", "--out", "o", "--preset", "rellis3d", "--config", str(path)]
    config, _, _ = parse_ingest([*argv, "--horizon", "20", "--map.inflate_cells", "1"])
    rellis = IngestConfig.rellis3d()
    assert config == rellis.with_(
        odom_topic="/mine",
        n_scans=6,
        horizon_steps=20,
        map=replace(rellis.map, resolution=0.25, size_m=(40.0, 40.0), inflate_cells=1),
    )


def test_a_dotted_override_reaches_the_ingestion(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: list[IngestConfig] = []

    def fake(log: Path, writer: Any, config: IngestConfig, **_: Any) -> Any:
        seen.append(config)
        return SimpleNamespace(
            warnings=lambda: [],
            to_json=lambda: {},
            clouds_read=3,
            samples_written=1,
            samples_skipped_existing=0,
            scans_per_s=1.0,
            seconds=3.0,
            odom_span_s=3.0,
        )

    monkeypatch.setattr(rosbag, "ingest_bag", fake)
    argv = ["ingest", str(tmp_path / "a.bag"), "--out", str(tmp_path / "d"), "--points", "/p"]
    argv += ["--odom", "/o", "--sample_every_s", "0.5", "--map.max_height", "7"]
    assert main(argv) == 0
    assert (seen[0].sample_every_s, seen[0].map.max_height) == (0.5, 7.0)
    assert (seen[0].points_topic, seen[0].odom_topic) == ("/p", "/o")
    assert "1 samples written" in capsys.readouterr().out


def test_costmap_takes_the_trained_map_unless_a_flag_sets_it(tmp_path: Path) -> None:
    argv = ["--run", "r", "--bag", "b.bag", "--out", "o.bag", "--nu", "-0.9", "0"]
    argv += ["--occupancy-grid", "--preset", "tartandrive2"]
    trained = {"size_m": (40.0, 40.0), "resolution": 1.0}
    settings, config = parse_costmap(argv, trained)
    assert (settings.nu, settings.occupancy_grid, settings.run) == ([-0.9, 0.0], "", Path("r"))
    paper = MapConfig.paper()
    assert config == IngestConfig.tartandrive2().with_(map=replace(paper, **trained))
    _, config = parse_costmap([*argv, "--resolution", "0.25", "--n_scans", "4"], trained)
    assert config.map == replace(paper, size_m=(40.0, 40.0), resolution=0.25)
    assert config.n_scans == 4
    path = tmp_path / "c.yaml"
    path.write_text("map:\n  size_m: [20, 20]\n")
    _, config = parse_costmap([*argv, "--config", str(path)], trained)
    assert config.map == replace(paper, size_m=(20.0, 20.0), resolution=1.0)
