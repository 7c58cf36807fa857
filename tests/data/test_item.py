"""The typed dataset records: DrivingItem (what DrivingDataset yields) and SampleInfo."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.data import DrivingDataset, collate
from riskmap.data.item import (
    DrivingItem,
    SampleInfo,
    as_item,
    parse_sim_source,
    sim_source,
)
from riskmap.grid import GridSpec
from tests.data._synthetic import T, make_sample, write_split

GRID = GridSpec(origin=(10.0, -4.0), resolution=0.5, shape=(4, 3))


def _item(**changes: object) -> DrivingItem:
    values: dict[str, object] = {
        "features": torch.zeros(2, 4, 3),
        "expert": torch.zeros(6, 5, dtype=torch.float64),
        "grid": GRID,
    }
    values.update(changes)
    return DrivingItem(**values)  # type: ignore[arg-type]


def test_the_dataset_yields_typed_items_with_every_field(tmp_path: Path) -> None:
    root = tmp_path / "train"
    written = write_split(root, 2)
    item = DrivingDataset(root, normalize=False, with_truth=True)[1]
    sample, truth = written[1], make_sample(1)[1]
    assert isinstance(item, DrivingItem)
    assert item.features.shape == (12, *sample.grid.shape) and item.features.dtype == torch.float32
    np.testing.assert_array_equal(item.expert.numpy(), sample.expert)
    assert item.expert.dtype == torch.float64 and item.horizon_steps == T
    assert item.grid == sample.grid
    assert (item.sample_id, item.source, item.time_s) == ("s0001", sample.source, sample.time_s)
    np.testing.assert_array_equal(item.pose.numpy(), sample.pose)  # type: ignore[union-attr]
    np.testing.assert_array_equal(item.expert_z.numpy(), sample.expert_z)  # type: ignore[union-attr]
    np.testing.assert_array_equal(item.truth_cost.numpy(), truth.cost)  # type: ignore[union-attr]
    assert item.has_truth and item.truth_terrain is None
    with pytest.raises(AttributeError):
        item.sample_id = "other"  # type: ignore[misc]  # frozen


def test_without_truth_the_truth_fields_are_none_and_absent_from_the_keys(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 1)
    item = DrivingDataset(root, normalize=False)[0]
    assert item.truth_cost is None and item.truth_lethal is None and not item.has_truth
    assert item.keys() == [
        "features",
        "expert",
        "grid",
        "sample_id",
        "source",
        "time_s",
        "pose",
        "expert_z",
    ]
    assert "truth_cost" not in item and item.get("truth_cost", "none") == "none"
    with pytest.raises(KeyError):
        item["truth_cost"]
    assert item["sample_id"] == item.sample_id == "s0000"  # the old dict reads still work


def test_collate_batches_typed_items(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 3)
    data = DrivingDataset(root, normalize=False)
    batch = collate([data[0], data[2]])
    assert batch["features"].shape == (2, 12, 32, 28)
    assert batch["expert"].shape == (2, T, 5)
    assert batch["sample_id"] == ["s0000", "s0002"]
    assert "truth_cost" not in batch


def test_sample_info_round_trips_through_json(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 2)
    info = next(iter(DrivingDataset(root, normalize=False).infos()))
    assert isinstance(info, SampleInfo) and info.horizon_steps == T
    again = SampleInfo.from_json(json.loads(json.dumps(info.to_json())))
    assert again.grid == info.grid and again.sample_id == info.sample_id
    assert (again.source, again.time_s) == (info.source, info.time_s)
    np.testing.assert_array_equal(again.expert, info.expert)  # float64 survives exactly
    np.testing.assert_array_equal(again.pose, info.pose)
    np.testing.assert_array_equal(again.expert_z, info.expert_z)  # type: ignore[arg-type]
    no_z = SampleInfo.from_json({**info.to_json(), "expert_z": None})
    assert no_z.expert_z is None and "expert_z" not in no_z


def test_sample_info_from_json_names_what_is_wrong() -> None:
    good = SampleInfo("a", "bag", 0.0, GRID, np.zeros(4), np.zeros((3, 5))).to_json()
    with pytest.raises(ValueError, match=r"lacks the fields \['grid'\]"):
        SampleInfo.from_json({k: v for k, v in good.items() if k != "grid"})
    with pytest.raises(ValueError, match=r"expert must be \[T, 5\], got \[3, 4\]"):
        SampleInfo.from_json({**good, "expert": np.zeros((3, 4)).tolist()})
    with pytest.raises(ValueError, match="JSON object"):
        SampleInfo.from_json([1, 2])


def test_sim_sources_name_their_world_and_run() -> None:
    assert sim_source(12, 3) == "sim:world=12:run=3"
    assert parse_sim_source("sim:world=12:run=3") == (12, 3)
    assert parse_sim_source("drive_2026-01-01.bag") is None
    info = SampleInfo("a", sim_source(7, 2), 0.0, GRID, np.zeros(4), np.zeros((3, 5)))
    assert (info.world_seed, info.run_index) == (7, 2)
    assert _item(source="bag").world_seed is None and _item().world_seed is None
    assert _item(source=sim_source(5, 0)).world_seed == 5
    with pytest.raises(ValueError, match="run must be an integer >= 0"):
        sim_source(1, -1)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"features": torch.zeros(4, 3)}, r"features must be a tensor \[C, nx, ny\], got \[4, 3\]"),
        ({"features": torch.zeros(2, 3, 4)}, r"over \(3, 4\) cells but grid.shape is \(4, 3\)"),
        ({"expert": torch.zeros(6, 4)}, r"expert must be a tensor \[T, 5\]"),
        ({"grid": (4, 3)}, "grid must be a GridSpec"),
        ({"pose": torch.zeros(3)}, r"pose must be \[4\]"),
        ({"expert_z": torch.zeros(5)}, r"expert_z must be \[T\] = \[6\]"),
        ({"truth_cost": torch.zeros(3, 4)}, r"truth_cost must be over the grid's \(4, 3\) cells"),
    ],
)
def test_a_bad_item_names_the_field(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _item(**changes)


def test_as_item_takes_a_dict_of_the_fields() -> None:
    features, expert = np.ones((2, 4, 3), np.float32), np.zeros((6, 5))
    item = as_item({"features": features, "expert": expert, "grid": GRID})
    assert isinstance(item.features, torch.Tensor) and float(item.features.sum()) == 24.0
    assert item.sample_id is None and item.keys() == ["features", "expert", "grid"]
    assert as_item(item) is item
    with pytest.raises(ValueError, match=r"unknown DrivingItem fields \['feature'\]"):
        as_item({"feature": features, "expert": expert, "grid": GRID})
    with pytest.raises(ValueError, match=r"needs the fields \['expert'\]"):
        as_item({"features": features, "grid": GRID})
    changed = item.replace(sample_id="x")
    assert changed.sample_id == "x" and item.sample_id is None
