"""A tiny dataset written by DatasetWriter reads back through DrivingDataset and collate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from riskmap.data import DrivingDataset, NormalizationStats, collate, load_sample, read_manifest
from riskmap.data.format import SAMPLES_DIR, load_sample_info
from tests.data._synthetic import DT_S, SETTINGS, T, make_sample, open_writer, write_split


def test_samples_round_trip_exactly(tmp_path: Path) -> None:
    root = tmp_path / "train"
    written = write_split(root, 3)
    dataset = DrivingDataset(root, normalize=False, with_truth=True)
    assert len(dataset) == 3
    assert dataset.sample_ids == ["s0000", "s0001", "s0002"]
    for i, sample in enumerate(written):
        item = dataset[i]
        features = item["features"]
        assert features.dtype == torch.float32
        assert features.shape == (12, *sample.grid.shape)
        # Exactly the float16 rounding of what was written, and within its precision.
        f16 = sample.features.astype(np.float16).astype(np.float32)
        np.testing.assert_array_equal(features.numpy(), f16)
        np.testing.assert_allclose(features.numpy(), sample.features, rtol=2.0**-11, atol=2.0**-24)
        assert item["expert"].dtype == torch.float64
        np.testing.assert_array_equal(item["expert"].numpy(), sample.expert)
        np.testing.assert_array_equal(item["pose"].numpy(), sample.pose)
        assert sample.expert_z is not None
        np.testing.assert_array_equal(item["expert_z"].numpy(), sample.expert_z)
        assert item["grid"] == sample.grid
        assert (item["sample_id"], item["source"], item["time_s"]) == (
            sample.sample_id,
            sample.source,
            sample.time_s,
        )
        _, truth = make_sample(i)
        np.testing.assert_array_equal(item["truth_cost"].numpy(), truth.cost)
        np.testing.assert_array_equal(item["truth_lethal"].numpy(), truth.lethal)
        assert item["truth_lethal"].dtype == torch.bool


def test_manifest_records_what_made_the_split(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 1)
    m = read_manifest(root)
    assert (m.split, m.dt_s, m.horizon_steps, m.features_dtype) == ("train", DT_S, T, "float16")
    assert m.settings == SETTINGS
    assert m.format_version == 1 and m.riskmap_version and m.created


def test_float32_storage_is_exact(tmp_path: Path) -> None:
    root = tmp_path / "f32"
    writer = open_writer(root, "test", features_dtype="float32")
    sample, truth = make_sample(0)
    writer.write(sample, truth)
    np.testing.assert_array_equal(
        load_sample(writer.root / SAMPLES_DIR / "s0000.npz").features, sample.features
    )


def test_info_reads_small_members(tmp_path: Path) -> None:
    root = tmp_path / "train"
    (sample,) = write_split(root, 1)
    info = load_sample_info(root / SAMPLES_DIR / "s0000.npz")
    np.testing.assert_array_equal(info["expert"], sample.expert)
    assert info["grid"] == sample.grid and info["source"] == sample.source


def test_dataloader_batches_with_collate(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 3)
    loader = DataLoader(DrivingDataset(root), batch_size=2, collate_fn=collate)
    batches = list(loader)
    assert [b["features"].shape[0] for b in batches] == [2, 1]
    first = batches[0]
    assert first["features"].shape == (2, 12, 32, 28)
    assert first["expert"].shape == (2, T, 5)
    assert first["pose"].shape == (2, 4)
    assert isinstance(first["grid"], list) and len(first["grid"]) == 2
    assert first["sample_id"] == ["s0000", "s0001"]


def test_collate_refuses_mismatched_items(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 2)
    a, b = DrivingDataset(root)[0], DrivingDataset(root)[1]
    b_no_z = {k: v for k, v in b.items() if k != "expert_z"}
    with pytest.raises(ValueError, match=r"keys"):
        collate([a, b_no_z])
    b_small = dict(b, features=b["features"][:, :4])
    with pytest.raises(ValueError, match=r"'features'.*s0001"):
        collate([a, b_small])
    with pytest.raises(ValueError, match=r"empty"):
        collate([])


def test_test_split_uses_training_stats(tmp_path: Path) -> None:
    train, test = tmp_path / "train", tmp_path / "test"
    write_split(train, 3)
    write_split(test, 2, split="test", seed=1)
    with pytest.raises(ValueError, match=r"NormalizationStats.load"):
        DrivingDataset(test)
    stats = NormalizationStats.load(train)
    item = DrivingDataset(test, stats=stats)[0]
    raw = DrivingDataset(test, normalize=False)[0]["features"]
    torch.testing.assert_close(item["features"], stats.apply(raw))


def test_sample_members_are_numpys_at_the_fast_zip_level() -> None:
    import io
    import zipfile
    import zlib

    from riskmap.data.npz import ZIP_LEVEL, _savez

    arrays = {
        "features": np.arange(600, dtype=np.float16).reshape(2, 15, 20),
        "sample_id": np.asarray("w0000001-r00002-s00030"),
        "lethal": np.eye(7, dtype=bool),
    }
    ours, numpys = io.BytesIO(), io.BytesIO()
    _savez(ours, arrays)
    np.savez_compressed(numpys, allow_pickle=False, **arrays)
    with zipfile.ZipFile(ours) as a, zipfile.ZipFile(numpys) as b:
        assert a.namelist() == b.namelist() == [f"{k}.npy" for k in arrays]
        for name in a.namelist():
            assert a.getinfo(name).compress_type == zipfile.ZIP_DEFLATED
            assert a.read(name) == b.read(name)  # the same .npy bytes
        raw = a.read("features.npy")
        stored = a.getinfo("features.npy").compress_size
    packer = zlib.compressobj(ZIP_LEVEL, zlib.DEFLATED, -15)  # zipfile's raw deflate
    assert stored == len(packer.compress(raw) + packer.flush())
