"""The writer's resume primitives: existing ids, refusal of other settings, atomic files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from riskmap.data import DrivingDataset
from riskmap.data.format import MANIFEST_FILE, SAMPLES_DIR, TRUTH_DIR
from riskmap.data.writer import remove_temp_files
from riskmap.io import write_atomic
from tests.data._synthetic import SETTINGS, make_sample, open_writer, write_split


def test_existing_ids_and_resume(tmp_path: Path) -> None:
    root = tmp_path / "train"
    writer = open_writer(root)
    assert writer.existing_ids() == set()
    for i in range(2):
        writer.write(*make_sample(i))
    manifest_before = (root / MANIFEST_FILE).read_text()
    resumed = open_writer(root)  # same settings: resumes
    assert resumed.existing_ids() == {"s0000", "s0001"}
    assert (root / MANIFEST_FILE).read_text() == manifest_before  # never rewritten
    with pytest.raises(ValueError, match=r"already exists.*existing_ids"):
        resumed.write(*make_sample(1))
    resumed.write(*make_sample(2))
    resumed.finalize()
    assert len(DrivingDataset(root)) == 3


def test_tuples_in_settings_compare_as_their_json(tmp_path: Path) -> None:
    root = tmp_path / "train"
    open_writer(root, settings={"size_m": (80.0, 80.0)})
    open_writer(root, settings={"size_m": [80.0, 80.0]})  # no error: the same JSON


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"settings": dict(SETTINGS, preset="demo")}, ["settings.preset", "'tiny'", "'demo'"]),
        (
            {"settings": {**SETTINGS, "map": {"resolution": 0.25}}},
            ["settings.map.resolution", "0.5", "0.25"],
        ),
        ({"settings": {**SETTINGS, "extra": 1}}, ["settings.extra", "(absent)", "1"]),
        ({"split": "test"}, ["split", "'train'", "'test'"]),
        ({"dt_s": 0.2}, ["dt_s", "0.1", "0.2"]),
        ({"horizon_steps": 50}, ["horizon_steps", "75", "50"]),
        ({"features_dtype": "float32"}, ["features_dtype", "'float16'", "'float32'"]),
        ({"feature_names": ("a", "b")}, ["feature_names", "height_low", "'a', 'b'"]),
    ],
)
def test_other_settings_refused_naming_both_values(
    tmp_path: Path, change: dict, named: list[str]
) -> None:
    root = tmp_path / "out"
    write_split(root, 1)
    before = sorted(p.name for p in (root / SAMPLES_DIR).iterdir())
    split = change.pop("split", "train")
    with pytest.raises(ValueError, match=r"other settings") as info:
        open_writer(root, split, **change)
    for text in named:
        assert text in str(info.value)
    assert str(root) in str(info.value)
    assert sorted(p.name for p in (root / SAMPLES_DIR).iterdir()) == before  # untouched


def test_foreign_folder_refused(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"not empty and has no manifest.json"):
        open_writer(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValueError, match=r"not a folder"):
        open_writer(f)


def test_empty_existing_folder_is_used(tmp_path: Path) -> None:
    open_writer(tmp_path)
    assert (tmp_path / MANIFEST_FILE).is_file()


def test_leftover_temp_files_ignored_and_cleaned(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 2)
    # What a run killed mid-write leaves: half-written temporaries beside complete files.
    leftovers = [
        root / SAMPLES_DIR / ".tmp-abc123",
        root / SAMPLES_DIR / ".tmp-def456.npz",
        root / TRUTH_DIR / ".tmp-xyz",
        root / ".tmp-manifest",
    ]
    for p in leftovers:
        p.write_bytes(b"PK\x03\x04 truncated")
    assert len(DrivingDataset(root)) == 2  # the reader never counts them
    writer = open_writer(root)
    assert writer.existing_ids() == {"s0000", "s0001"}
    assert not any(p.exists() for p in leftovers)  # the writer removed them on open
    assert remove_temp_files(root) == []


def test_failed_write_leaves_no_file(tmp_path: Path) -> None:
    target = tmp_path / "x.npz"

    def crash(f: object) -> None:
        f.write(b"partial")  # type: ignore[attr-defined]
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        write_atomic(target, crash)
    assert list(tmp_path.iterdir()) == []
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        write_atomic(target, crash)
    assert target.read_bytes() == b"old"  # the old file survives a failed replace


def test_truth_written_before_sample(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import riskmap.data.writer as writer_module

    writer = open_writer(tmp_path / "train")
    order: list[str] = []
    real = writer_module.write_atomic

    def spy(path: Path, write: object) -> None:
        order.append(path.parent.name)
        real(path, write)  # type: ignore[arg-type]

    monkeypatch.setattr(writer_module, "write_atomic", spy)
    writer.write(*make_sample(0))
    assert order == [TRUTH_DIR, SAMPLES_DIR]


def test_write_refuses_inconsistent_samples(tmp_path: Path) -> None:
    writer = open_writer(tmp_path / "train")
    sample, truth = make_sample(0)
    short = type(sample)(**{**sample.__dict__, "expert": sample.expert[:10], "expert_z": None})
    with pytest.raises(ValueError, match=r"10 expert states.*horizon_steps is 75"):
        writer.write(short, truth)
    small_truth = type(truth)(cost=truth.cost[:4], lethal=truth.lethal[:4])
    with pytest.raises(ValueError, match=r"truth of sample 's0000'"):
        writer.write(sample, small_truth)
    huge = type(sample)(**{**sample.__dict__, "features": sample.features * 1e5})
    with pytest.raises(ValueError, match=r"float16's range.*float32"):
        writer.write(huge, truth)
    assert writer.existing_ids() == set()
    names = type(sample)(**{**sample.__dict__, "feature_names": tuple(f"n{i}" for i in range(12))})
    with pytest.raises(ValueError, match=r"feature_names"):
        writer.write(names, truth)


def test_sample_without_truth_or_z(tmp_path: Path) -> None:
    root = tmp_path / "test"
    writer = open_writer(root, "test")
    sample, _ = make_sample(0, with_z=False)
    writer.write(sample)
    assert writer.finalize() is None  # test split: no statistics
    item = DrivingDataset(root, normalize=False)[0]
    assert "expert_z" not in item
    with pytest.raises(ValueError, match=r"truth file .*s0000\.npz.* does not exist"):
        DrivingDataset(root, normalize=False, with_truth=True)[0]


def test_manifest_is_json(tmp_path: Path) -> None:
    open_writer(tmp_path / "t")
    data = json.loads((tmp_path / "t" / MANIFEST_FILE).read_text())
    assert data["settings"] == SETTINGS and np.isclose(data["dt_s"], 0.1)
