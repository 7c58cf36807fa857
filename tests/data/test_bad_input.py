"""Bad input: Sample / Truth validation, missing or damaged folders and files named."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from riskmap.data import DrivingDataset, Manifest, Sample, Truth
from riskmap.data.format import MANIFEST_FILE, SAMPLES_DIR
from riskmap.grid import GridSpec
from tests.data._synthetic import make_sample, open_writer, write_split

GRID = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(4, 3))
GOOD: dict[str, Any] = {
    "sample_id": "a-1",
    "features": np.zeros((2, 4, 3), np.float32),
    "feature_names": ("x", "y"),
    "grid": GRID,
    "expert": np.zeros((6, 5)),
    "pose": np.zeros(4),
    "source": "sim:seed=1",
    "time_s": 0.0,
}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"sample_id": ".tmp-1"}, "sample_id must be"),
        ({"sample_id": "a/b"}, "sample_id must be"),
        ({"features": np.zeros((2, 4), np.float32)}, r"features must be a floating array"),
        ({"features": np.zeros((2, 4, 3), np.int32)}, r"features must be a floating array"),
        (
            {"features": np.zeros((2, 3, 4), np.float32)},
            r"features has shape .* \(nx, ny\) = \(4, 3\)",
        ),
        ({"feature_names": ("x",)}, "feature_names has 1 names but features has 2 channels"),
        ({"feature_names": ("x", "x")}, "distinct"),
        ({"features": np.full((2, 4, 3), np.nan, np.float32)}, "features must be finite, got 24"),
        ({"expert": np.zeros((6, 4))}, r"expert must be \[T, 5\]"),
        ({"expert": np.full((6, 5), np.inf)}, "expert must be finite"),
        ({"pose": np.zeros(3)}, r"pose must be \[4\]"),
        ({"source": ""}, "source must be a non-empty string"),
        ({"time_s": float("nan")}, "time_s must be finite"),
        ({"expert_z": np.zeros(5)}, r"expert_z must be \[T\] = \[6\]"),
        ({"grid": (4, 3)}, "grid must be a GridSpec"),
    ],
)
def test_sample_validation(change: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Sample(**{**GOOD, **change})


def test_sample_converts_to_float64() -> None:
    s = Sample(**{**GOOD, "expert": np.zeros((6, 5), np.float32), "pose": [1, 2, 3, 4]})
    assert s.expert.dtype == np.float64 and s.pose.dtype == np.float64 and s.horizon_steps == 6


def test_truth_validation() -> None:
    with pytest.raises(ValueError, match=r"lethal must be a bool array"):
        Truth(cost=np.zeros((4, 3), np.float32), lethal=np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"lethal must be a bool array of cost's shape"):
        Truth(cost=np.zeros((4, 3), np.float32), lethal=np.zeros((3, 4), bool))
    with pytest.raises(ValueError, match=r"cost must be finite"):
        Truth(cost=np.full((4, 3), np.inf, np.float32), lethal=np.zeros((4, 3), bool))


def test_manifest_validation() -> None:
    kw: dict[str, Any] = {
        "split": "train",
        "settings": {},
        "dt_s": 0.1,
        "horizon_steps": 75,
        "feature_names": ("a",),
    }
    for change, message in [
        ({"split": "val"}, "split must be one of"),
        ({"dt_s": 0.0}, "dt_s must be"),
        ({"horizon_steps": 0}, "horizon_steps must be"),
        ({"settings": {"x": float("nan")}}, "settings must be plain JSON"),
        ({"settings": {"x": object()}}, "settings must be plain JSON"),
        ({"features_dtype": "int8"}, "features_dtype must be one of"),
        ({"format_version": 99}, "format_version 99 is not supported"),
    ]:
        with pytest.raises(ValueError, match=message):
            Manifest(**{**kw, **change})


def test_missing_folder_and_manifest_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    with pytest.raises(ValueError, match=f"{missing}.*does not exist"):
        DrivingDataset(missing, normalize=False)
    with pytest.raises(ValueError, match=f"{tmp_path / MANIFEST_FILE}.*is missing"):
        DrivingDataset(tmp_path, normalize=False)
    (tmp_path / MANIFEST_FILE).write_text('{"split": "train"')
    with pytest.raises(ValueError, match=f"manifest .*{MANIFEST_FILE}.* is damaged"):
        DrivingDataset(tmp_path, normalize=False)


@pytest.mark.parametrize("keep", [0.0, 0.5, 0.97])
def test_truncated_sample_named(tmp_path: Path, keep: float) -> None:
    root = tmp_path / "train"
    write_split(root, 2)
    path = root / SAMPLES_DIR / "s0001.npz"
    data = path.read_bytes()
    path.write_bytes(data[: int(keep * len(data))])
    dataset = DrivingDataset(root)  # listing works; the damage shows when the sample is read
    dataset[0]
    with pytest.raises(ValueError, match=r"s0001\.npz.*damaged or truncated"):
        dataset[1]


def test_renamed_sample_named(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 1)
    (root / SAMPLES_DIR / "s0000.npz").rename(root / SAMPLES_DIR / "other.npz")
    with pytest.raises(ValueError, match=r"other.npz.*holds sample_id 's0000'"):
        DrivingDataset(root, normalize=False)[0]


def test_sample_missing_a_member_named(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 1)
    path = root / SAMPLES_DIR / "s0000.npz"
    sample, _ = make_sample(0)
    np.savez(path, features=sample.features)  # no expert, grid, ...
    with pytest.raises(ValueError, match=r"s0000\.npz.*damaged"):
        DrivingDataset(root, normalize=False)[0]


def test_other_format_version_refused(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 1)
    path = root / MANIFEST_FILE
    data = json.loads(path.read_text())
    path.write_text(json.dumps({**data, "format_version": 2}))
    with pytest.raises(ValueError, match=r"format_version 2 is not supported"):
        DrivingDataset(root, normalize=False)
    with pytest.raises(ValueError, match=r"format_version 2 is not supported"):
        open_writer(root)
