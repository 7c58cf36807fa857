"""validate_split and `riskmap dataset stats` list damaged samples instead of summarizing them;
an expert off its map is refused by the reader (so by train) too."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from riskmap.cli import main
from riskmap.data import DrivingDataset
from riskmap.data.format import SAMPLES_DIR
from riskmap.data.validate import check_split, expert_off_map, validate_split
from riskmap.grid import GridSpec
from tests.data._synthetic import write_split

EAST_100_KM = np.array([1e5, 0.0, 0.0, 0.0, 0.0])
"""Added to expert states [T, 5]: 100 km east of the map."""


def rewrite(path: Path, **changes: Any) -> None:
    """Rewrite a sample file by hand (bypassing Sample's checks) with some arrays changed."""
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays.update(changes)
    with path.open("wb") as f:
        np.savez_compressed(f, **arrays)


def damaged_split(root: Path) -> dict[str, str]:
    """Six samples, five damaged one way each: {file name: what the report must say}."""
    write_split(root, 6)
    samples = root / SAMPLES_DIR
    raw = bytearray((samples / "s0000.npz").read_bytes())
    raw[len(raw) // 2] ^= 0xFF  # one flipped byte inside the compressed features: CRC error
    (samples / "s0000.npz").write_bytes(bytes(raw))
    with np.load(samples / "s0001.npz") as npz:
        features, expert, z = npz["features"].copy(), npz["expert"].copy(), npz["expert_z"]
    features[3, 2, 2] = np.nan
    rewrite(samples / "s0001.npz", features=features)
    rewrite(samples / "s0002.npz", features=features[:, :4, :3])
    rewrite(samples / "s0003.npz", expert=expert[:10], expert_z=z[:10])
    rewrite(samples / "s0004.npz", expert=expert + EAST_100_KM)  # 100 km east
    return {
        "s0000.npz": "damaged",
        "s0001.npz": "finite",
        "s0002.npz": "shape",
        "s0003.npz": "10 expert states; the manifest says horizon_steps = 75",
        "s0004.npz": "outside its map",
    }


def test_every_damaged_sample_is_listed_with_its_file(tmp_path: Path) -> None:
    expected = damaged_split(tmp_path / "train")
    problems = validate_split(tmp_path / "train")
    by_file = {Path(p.path).name: p.problem for p in problems}
    assert sorted(by_file) == sorted(expected)
    for name, words in expected.items():
        assert words in by_file[name], (name, by_file[name])
    with pytest.raises(ValueError, match="5 problems in 5 files"):
        check_split(tmp_path / "train")


def test_dataset_stats_reports_problems_not_a_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    damaged_split(tmp_path / "train")
    out = tmp_path / "difficulty.png"
    assert main(["dataset", "stats", str(tmp_path / "train"), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "s0004.npz: its expert starts at" in captured.err and "CRC" in captured.err
    assert captured.out == "" and not out.exists()


def test_a_sound_split_has_no_problems(tmp_path: Path) -> None:
    write_split(tmp_path / "train", 2)
    assert validate_split(tmp_path / "train") == []
    check_split(tmp_path / "train")


def test_expert_off_map_by_hand() -> None:
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(4, 3))  # x [0, 2), y [0, 1.5)
    on = np.array([[1.9, 1.4, 0, 0, 0], [50.0, 50.0, 0, 0, 0]])  # only the start must be on it
    assert expert_off_map(on, grid) is None
    off = expert_off_map(np.array([[2.0, 0.5, 0, 0, 0]]), grid)  # the max edge is excluded
    assert off is not None and "x in [0, 2), y in [0, 1.5) m" in off


def test_train_refuses_an_expert_off_its_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "train"
    write_split(root, 2)
    with np.load(root / SAMPLES_DIR / "s0000.npz") as npz:
        expert = npz["expert"].copy()
    rewrite(root / SAMPLES_DIR / "s0000.npz", expert=expert + EAST_100_KM)
    with pytest.raises(ValueError, match=r"s0000\.npz.*outside its map"):
        DrivingDataset(root)[0]
    argv = ["train", "--data", str(root), "--model", "linear", "--ensemble", "2", "--epochs", "1"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 2
    assert "outside its map" in capsys.readouterr().err
