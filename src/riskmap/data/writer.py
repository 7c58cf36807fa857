"""Write a dataset split folder: atomic, resumable, and refusing to mix settings.

Usage by a producer (the simulator, a bag ingester)::

    writer = DatasetWriter(out, "train", settings, dt_s=0.1, horizon_steps=75)
    for sample_id in planned_ids:
        if sample_id in writer.existing_ids():   # resume: skip what a previous run wrote
            continue
        writer.write(sample, truth)
    writer.finalize()                            # training split: normalization.json

One writer per folder at a time: opening a writer deletes the ``.tmp-*`` files a killed run left,
which would break another writer's in-flight file. Parallel producers hand their samples to one
writer.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import riskmap
from riskmap.data.format import (
    FEATURE_DTYPES,
    MANIFEST_FILE,
    NORMALIZATION_FILE,
    SAMPLES_DIR,
    TRUTH_DIR,
    Manifest,
    Sample,
    Truth,
    list_sample_ids,
    load_sample,
    read_manifest,
    sample_path,
    save_sample,
    save_truth,
    truth_path,
)
from riskmap.data.normalization import DEFAULT_BORDER_CELLS, NormalizationStats
from riskmap.io import TEMP_PREFIX, write_atomic
from riskmap.mapping.features import FEATURE_NAMES


def remove_temp_files(root: str | Path) -> list[Path]:
    """Delete the writer's leftover ``.tmp-*`` files in split folder ``root``; return them."""
    root = Path(root)
    removed = []
    for folder in (root, root / SAMPLES_DIR, root / TRUTH_DIR):
        if folder.is_dir():
            for p in folder.iterdir():
                if p.name.startswith(TEMP_PREFIX) and p.is_file():
                    p.unlink(missing_ok=True)
                    removed.append(p)
    return removed


@dataclass(frozen=True)
class EncodedSample:
    """One sample's files as bytes, ready to write (``DatasetWriter.write_encoded``)."""

    sample_id: str
    """The sample's id (its file names)."""
    sample: bytes
    """The content of ``samples/<sample_id>.npz``."""
    truth: bytes | None
    """The content of ``truth/<sample_id>.npz``, or None (no truth)."""


def encode_sample(manifest: Manifest, sample: Sample, truth: Truth | None = None) -> EncodedSample:
    """The files of ``sample`` (and ``truth``) for a split with ``manifest``, as bytes; a
    worker process encodes, the folder's one writer writes. ValueError if the sample's feature
    names or number of expert states disagree with the manifest, or the truth is not over the
    sample's grid."""
    if sample.feature_names != manifest.feature_names:
        raise ValueError(
            f"sample {sample.sample_id!r} has feature_names {sample.feature_names}; this "
            f"dataset's are {manifest.feature_names}"
        )
    if sample.horizon_steps != manifest.horizon_steps:
        raise ValueError(
            f"sample {sample.sample_id!r} has {sample.horizon_steps} expert states; this "
            f"dataset's horizon_steps is {manifest.horizon_steps}"
        )
    if truth is not None and truth.cost.shape != sample.grid.shape:
        raise ValueError(
            f"truth of sample {sample.sample_id!r} is over {truth.cost.shape} cells; it must "
            f"be over the sample's grid {sample.grid.shape}"
        )
    truth_bytes = None
    if truth is not None:
        buffer = io.BytesIO()
        save_truth(buffer, truth)
        truth_bytes = buffer.getvalue()
    buffer = io.BytesIO()
    save_sample(buffer, sample, manifest.features_dtype)
    return EncodedSample(sample.sample_id, buffer.getvalue(), truth_bytes)


class DatasetWriter:
    """Writes samples into one split folder, creating it or resuming a compatible one.

    root: the split folder. New or empty: created, and its manifest written. Holding a manifest:
    resumed if the manifest agrees with these arguments (``Manifest.COMPARED``), else ValueError
    listing each difference with both values. Holding other files but no manifest: refused.
    split: ``"train"`` or ``"test"``.
    settings: the producer's settings as plain JSON (preset, seeds, dt, horizon, MapConfig as a
    dict, ...); must match exactly to resume.
    dt_s: time between expert states [s]. horizon_steps: T, the expert states per sample.
    feature_names: the C layer names (default ``FEATURE_NAMES``).
    features_dtype: on-disk dtype of the features, ``"float16"`` (default) or ``"float32"``.
    """

    def __init__(
        self,
        root: str | Path,
        split: str,
        settings: dict[str, Any],
        *,
        dt_s: float,
        horizon_steps: int,
        feature_names: tuple[str, ...] = FEATURE_NAMES,
        features_dtype: str = "float16",
    ) -> None:
        if features_dtype not in FEATURE_DTYPES:
            raise ValueError(
                f"features_dtype must be one of {FEATURE_DTYPES}, got {features_dtype!r}"
            )
        self.root = Path(root)
        wanted = Manifest(
            split=split,
            settings=settings,
            dt_s=dt_s,
            horizon_steps=horizon_steps,
            feature_names=tuple(feature_names),
            features_dtype=features_dtype,
            created=datetime.now(UTC).isoformat(timespec="seconds"),
            riskmap_version=riskmap.__version__,
        )
        if self.root.exists() and not self.root.is_dir():
            raise ValueError(f"root {str(self.root)!r} exists and is not a folder")
        if (self.root / MANIFEST_FILE).exists():
            existing = read_manifest(self.root)
            differences = existing.differences(wanted)
            if differences:
                raise ValueError(
                    f"{str(self.root)!r} holds a dataset made with other settings; refusing to "
                    "mix or overwrite it. Differences (in the folder vs requested):\n  "
                    + "\n  ".join(differences)
                    + "\nUse another output folder, or delete this one to start over."
                )
            self.manifest = existing
        else:
            if self.root.is_dir() and any(self.root.iterdir()):
                raise ValueError(
                    f"root {str(self.root)!r} is not empty and has no {MANIFEST_FILE}: it is not "
                    "a riskmap dataset; refusing to write into it"
                )
            self.root.mkdir(parents=True, exist_ok=True)
            text = json.dumps(wanted.to_json(), indent=2) + "\n"
            write_atomic(self.root / MANIFEST_FILE, lambda f: f.write(text.encode("utf-8")))
            self.manifest = wanted
        (self.root / SAMPLES_DIR).mkdir(exist_ok=True)
        (self.root / TRUTH_DIR).mkdir(exist_ok=True)
        remove_temp_files(self.root)
        self._stats_invalidated = False

    @classmethod
    def attach(cls, root: str | Path) -> DatasetWriter:
        """A writer into the split folder ``root`` that another writer (the command's) has
        opened: its manifest read, nothing created or cleaned up (so it never touches another
        writer's temporary files). For workers writing disjoint sample ids into one folder, each
        file atomically under a temporary name of its own. ValueError if ``root`` has no
        manifest."""
        writer = cls.__new__(cls)
        writer.root = Path(root)
        writer.manifest = read_manifest(writer.root)
        writer._stats_invalidated = False
        return writer

    def existing_ids(self) -> set[str]:
        """Ids of the complete samples already in the folder (temporary files never count)."""
        return set(list_sample_ids(self.root))

    def write(self, sample: Sample, truth: Truth | None = None) -> Path:
        """Write one sample (and its truth, first), each atomically; return the sample's path.

        Refuses (ValueError) a sample whose id is already in the folder, whose feature names or
        number of expert states disagree with the manifest, or whose truth is not over its grid.
        The first write of a session deletes ``normalization.json`` (it no longer covers the
        folder); ``finalize()`` writes it again.
        """
        return self.write_encoded(encode_sample(self.manifest, sample, truth))

    def write_encoded(self, encoded: EncodedSample) -> Path:
        """Write a sample ``encode_sample`` made (in this process or a worker's): the truth
        file first, then the sample file, each atomically; return the sample's path. ValueError
        if the id is already in the folder."""
        path = sample_path(self.root, encoded.sample_id)
        if path.exists():
            raise ValueError(
                f"sample {encoded.sample_id!r} already exists in {str(self.root)!r}; skip the "
                "ids in existing_ids() when resuming"
            )
        if not self._stats_invalidated:
            (self.root / NORMALIZATION_FILE).unlink(missing_ok=True)
            self._stats_invalidated = True
        if encoded.truth is not None:
            truth_bytes = encoded.truth
            write_atomic(truth_path(self.root, encoded.sample_id), lambda f: f.write(truth_bytes))
        write_atomic(path, lambda f: f.write(encoded.sample))
        return path

    def finalize(self, border_cells: int = DEFAULT_BORDER_CELLS) -> NormalizationStats | None:
        """Training split: compute the normalization statistics over every sample in the folder
        (as stored, one at a time), write ``normalization.json`` atomically and return them.
        Test split: nothing to do; returns None."""
        if self.manifest.split != "train":
            return None
        ids = list_sample_ids(self.root)
        if not ids:
            raise ValueError(f"{str(self.root)!r} holds no samples; nothing to normalize over")

        def stream() -> Iterator[Any]:
            for sample_id in ids:
                yield load_sample(sample_path(self.root, sample_id)).features

        stats = NormalizationStats.compute(stream(), self.manifest.feature_names, border_cells)
        stats.save(self.root / NORMALIZATION_FILE)
        return stats


__all__ = ["DatasetWriter", "EncodedSample", "encode_sample", "remove_temp_files"]
