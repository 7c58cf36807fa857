"""``DrivingDataset``: a torch Dataset over one split folder, loading samples lazily as
``DrivingItem`` records (``riskmap.data.item``); ``collate`` batches them."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import torch
from torch.utils.data import Dataset

from riskmap.data.format import (
    NORMALIZATION_FILE,
    Manifest,
    list_sample_ids,
    load_sample,
    load_sample_info,
    load_truth,
    read_manifest,
    sample_path,
    truth_path,
)
from riskmap.data.item import DrivingItem, SampleInfo, as_item
from riskmap.data.normalization import NormalizationStats
from riskmap.data.shards import check_shards, sample_roots, shard_roots
from riskmap.data.validate import expert_off_map


class DrivingDataset(Dataset[DrivingItem]):
    """The samples of one split folder (see ``riskmap.data.format``), sorted by id.

    root: the split folder; ValueError if it or its manifest is missing or damaged. Or several
    folders, shards of one dataset (``riskmap.data.shards``): their manifests must agree (else
    ValueError naming the field), their ids are read as one sorted list, and their statistics
    are computed over all their samples (what one folder holding them all would hold).
    normalize: standardize the features with ``stats`` (default True); False gives them raw.
    stats: the statistics to standardize with; default: the folder's own ``normalization.json``
    (training split). For a test split pass the training split's
    ``NormalizationStats.load(train_dir)``. ValueError if normalize is True and none exist, or if
    their feature names differ from the manifest's.
    with_truth: also return each sample's ground truth (``truth_cost``, ``truth_lethal``).

    Each item is a ``DrivingItem`` (``riskmap.data.item``):

    - ``features``: float32 tensor [C, nx, ny] (standardized and clipped unless normalize=False)
    - ``expert``: float64 tensor [T, 5] (x [m], y [m], yaw [rad], v [m/s], delta [rad]), world
      frame, every ``manifest.dt_s`` seconds
    - ``pose``: float64 tensor [4] (x [m], y [m], z [m], yaw [rad]) when the map was made
    - ``grid``: the map's ``GridSpec``
    - ``sample_id`` (str), ``source`` (str), ``time_s`` (float)
    - ``expert_z``: float64 tensor [T] [m], or None if the sample does not store it
    - ``truth_cost`` float32 tensor [nx, ny] and ``truth_lethal`` bool tensor [nx, ny], set only
      if with_truth (ValueError naming the file if it is missing); ``truth_terrain`` uint8 tensor
      [nx, ny] (class ids) as well where the truth file holds it

    A missing or damaged sample file, or one whose expert starts off its map, raises ValueError
    naming it when the item is read.
    """

    def __init__(
        self,
        root: str | Path | Sequence[str | Path],
        normalize: bool = True,
        stats: NormalizationStats | None = None,
        with_truth: bool = False,
    ) -> None:
        self.roots: tuple[Path, ...] = shard_roots(root)
        """The folder, or the shards (``riskmap.data.shards``: they must agree)."""
        self.root = self.roots[0]
        self.manifests: list[Manifest] = (
            check_shards(self.roots) if len(self.roots) > 1 else [read_manifest(self.root)]
        )
        self.manifest: Manifest = self.manifests[0]
        ids = [list_sample_ids(r) for r in self.roots]
        self._where = sample_roots(self.roots, ids) if len(self.roots) > 1 else None
        self.sample_ids: list[str] = sorted(self._where) if self._where is not None else ids[0]
        self.with_truth = with_truth
        self.stats: NormalizationStats | None = None
        if normalize:
            self.stats = stats if stats is not None else self._own_stats()
            if self.stats.feature_names != self.manifest.feature_names:
                raise ValueError(
                    f"stats are for the features {self.stats.feature_names}; the dataset "
                    f"{str(self.root)!r} has {self.manifest.feature_names}"
                )

    def folder_of(self, sample_id: str) -> Path:
        """The folder (shard) holding ``sample_id``."""
        return self.root if self._where is None else self._where[sample_id]

    def _own_stats(self) -> NormalizationStats:
        if len(self.roots) > 1:
            return self._shard_stats()
        path = self.root / NORMALIZATION_FILE
        if not path.is_file():
            hint = (
                "run DatasetWriter.finalize() on it"
                if self.manifest.split == "train"
                else "for a test split pass stats=NormalizationStats.load(<training split folder>)"
            )
            raise ValueError(
                f"normalize=True but {str(path)!r} does not exist; {hint}, or pass normalize=False"
            )
        stats = NormalizationStats.load(path)
        if stats.num_samples != len(self.sample_ids):
            raise ValueError(
                f"{str(path)!r} was computed over {stats.num_samples} samples but the folder "
                f"holds {len(self.sample_ids)}; it is stale: run DatasetWriter.finalize() again"
            )
        return stats

    def _shard_stats(self) -> NormalizationStats:
        """The statistics over every shard's samples, computed as ``DatasetWriter.finalize``
        would over one folder holding them all (each shard must be finalized: its border and
        clip are used, and must agree)."""
        own = [NormalizationStats.load(r / NORMALIZATION_FILE) for r in self._finalized()]
        settings = {(s.border_cells, s.clip) for s in own}
        if len(settings) > 1:
            raise ValueError(
                f"--data shards normalize with different (border_cells, clip) {sorted(settings)}"
            )
        border, clip = settings.pop()
        features = (
            load_sample(sample_path(self.folder_of(i), i)).features for i in self.sample_ids
        )
        return NormalizationStats.compute(features, self.manifest.feature_names, border, clip)

    def _finalized(self) -> tuple[Path, ...]:
        for root in self.roots:
            if not (root / NORMALIZATION_FILE).is_file():
                raise ValueError(
                    f"normalize=True but shard {str(root)!r} has no {NORMALIZATION_FILE}; run "
                    "DatasetWriter.finalize() on it (riskmap simulate and ingest do), or pass "
                    "normalize=False"
                )
        return self.roots

    def __len__(self) -> int:
        return len(self.sample_ids)

    def __getitem__(self, index: int) -> DrivingItem:
        sample_id = self.sample_ids[index]
        folder = self.folder_of(sample_id)
        path = sample_path(folder, sample_id)
        sample = load_sample(path)
        if sample.feature_names != self.manifest.feature_names:
            raise ValueError(
                f"sample file {str(path)!r} has feature_names {sample.feature_names}; the "
                f"manifest says {self.manifest.feature_names}"
            )
        if sample.horizon_steps != self.manifest.horizon_steps:
            raise ValueError(
                f"sample file {str(path)!r} has {sample.horizon_steps} expert states; the "
                f"manifest says horizon_steps = {self.manifest.horizon_steps}"
            )
        off_map = expert_off_map(sample.expert, sample.grid)
        if off_map is not None:
            raise ValueError(f"sample file {str(path)!r}: {off_map}")
        features = torch.from_numpy(sample.features)  # [C, nx, ny] float32
        if self.stats is not None:
            features = self.stats.apply(features)
        truth: dict[str, torch.Tensor] = {}
        if self.with_truth:
            loaded = load_truth(truth_path(folder, sample_id))
            if loaded.cost.shape != sample.grid.shape:
                raise ValueError(
                    f"truth file {str(truth_path(folder, sample_id))!r} is over "
                    f"{loaded.cost.shape} cells; its sample's grid is {sample.grid.shape}"
                )
            truth["truth_cost"] = torch.from_numpy(loaded.cost)
            truth["truth_lethal"] = torch.from_numpy(loaded.lethal)
            if loaded.terrain is not None:
                truth["truth_terrain"] = torch.from_numpy(loaded.terrain)
        return DrivingItem(
            features=features,
            expert=torch.from_numpy(sample.expert),
            grid=sample.grid,
            sample_id=sample.sample_id,
            source=sample.source,
            time_s=sample.time_s,
            pose=torch.from_numpy(sample.pose),
            expert_z=None if sample.expert_z is None else torch.from_numpy(sample.expert_z),
            **truth,
        )

    def infos(self) -> Iterator[SampleInfo]:
        """Each sample's small members (``load_sample_info``), in id order, without features."""
        for sample_id in self.sample_ids:
            yield load_sample_info(sample_path(self.folder_of(sample_id), sample_id))


STACKED_KEYS: tuple[str, ...] = (
    "features",
    "expert",
    "pose",
    "expert_z",
    "truth_cost",
    "truth_lethal",
    "truth_terrain",
)
"""Item keys whose tensors ``collate`` stacks along a new first axis B."""


def collate(items: Sequence[DrivingItem | dict[str, Any]]) -> dict[str, Any]:
    """Batch ``DrivingDataset`` items for a DataLoader (``collate_fn=collate``).

    Returns a dict keyed by the items' set fields (``DrivingItem.keys()``): the tensors of
    ``STACKED_KEYS`` stacked (features [B, C, nx, ny], expert [B, T, 5], pose [B, 4], ...), the
    rest (``grid``, ``sample_id``, ``source``, ``time_s``) as lists of length B. Dicts of the
    same keys are accepted too. ValueError if the items disagree on their keys or on a tensor's
    shape.
    """
    if not items:
        raise ValueError("items is empty; a batch needs at least one item")
    items = [dict(item.items()) for item in items]
    keys = set(items[0])
    for item in items[1:]:
        if set(item) != keys:
            raise ValueError(
                f"items disagree on their keys: {sorted(keys)} vs {sorted(item)} (sample "
                f"{item.get('sample_id')!r})"
            )
    batch: dict[str, Any] = {}
    for key in items[0]:
        values = [item[key] for item in items]
        if key in STACKED_KEYS:
            shapes = {tuple(v.shape) for v in values}
            if len(shapes) > 1:
                ids = [item.get("sample_id") for item in items]
                raise ValueError(
                    f"cannot stack {key!r}: shapes {sorted(shapes)} differ across samples {ids}"
                )
            batch[key] = torch.stack(values)
        else:
            batch[key] = values
    return batch


__all__ = ["STACKED_KEYS", "DrivingDataset", "DrivingItem", "SampleInfo", "as_item", "collate"]
