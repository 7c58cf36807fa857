"""`riskmap costmap` builds maps the size the run was trained on (tiny preset: 40 m)."""

from pathlib import Path

from riskmap.cli.ingest import _training_map
from riskmap.experiments.generate import SimulationConfig


def test_the_map_of_a_run_is_its_training_splits(tiny) -> None:
    trained = SimulationConfig.tiny().map
    assert _training_map(tiny.run) == {"size_m": trained.size_m, "resolution": trained.resolution}


def test_a_bare_checkpoint_or_missing_split_has_no_training_map(tmp_path: Path) -> None:
    assert _training_map(tmp_path / "checkpoint.pt") is None
    (tmp_path / "config.yaml").write_text(f"data: {tmp_path / 'gone'}\n", encoding="utf-8")
    assert _training_map(tmp_path) is None
