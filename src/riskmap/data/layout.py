"""The on-disk layout of a riskmap dataset split: its file names, its sample ids, the paths of a
sample's files and the list of complete samples (the format is described in
``riskmap.data.format``)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

FORMAT_VERSION = 1
"""Version of the layout above; a manifest with another version is refused."""

MANIFEST_FILE = "manifest.json"
"""The split's manifest, in the split folder."""
SAMPLES_DIR = "samples"
"""Folder of the sample files, in the split folder."""
TRUTH_DIR = "truth"
"""Folder of the ground-truth files, in the split folder."""
NORMALIZATION_FILE = "normalization.json"
"""Per-channel statistics of a training split, in the split folder."""
SAMPLE_SUFFIX = ".npz"
"""Suffix of sample and truth files."""

SPLITS: tuple[str, ...] = ("train", "test")
"""The allowed ``Manifest.split`` values."""
FEATURE_DTYPES: tuple[str, ...] = ("float16", "float32")
"""The allowed on-disk dtypes of ``features``."""
STATE_DIM = 5
"""Columns of an expert state: x [m], y [m], yaw [rad], v [m/s], delta [rad]."""
POSE_DIM = 4
"""Entries of a pose: x [m], y [m], z [m], yaw [rad]."""

SAMPLE_ID_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}")
"""Allowed sample ids: a file stem of letters, digits, ``_ . -``, not starting with ``.``."""


def check_sample_id(sample_id: Any) -> str:
    """Return ``sample_id`` if it can name a sample file, else raise ValueError."""
    if not isinstance(sample_id, str) or not SAMPLE_ID_PATTERN.fullmatch(sample_id):
        raise ValueError(
            f"sample_id must be 1-128 characters of letters, digits, '_', '.', '-' not starting "
            f"with '.', got {sample_id!r}"
        )
    return sample_id


def sample_path(root: str | Path, sample_id: str) -> Path:
    """Path of sample ``sample_id``'s file in split folder ``root``."""
    return Path(root) / SAMPLES_DIR / f"{check_sample_id(sample_id)}{SAMPLE_SUFFIX}"


def truth_path(root: str | Path, sample_id: str) -> Path:
    """Path of sample ``sample_id``'s ground-truth file in split folder ``root``."""
    return Path(root) / TRUTH_DIR / f"{check_sample_id(sample_id)}{SAMPLE_SUFFIX}"


def list_sample_ids(root: str | Path) -> list[str]:
    """Sorted ids of the complete samples in split folder ``root`` (temporary files excluded)."""
    folder = Path(root) / SAMPLES_DIR
    if not folder.is_dir():
        return []
    ids = [
        p.name[: -len(SAMPLE_SUFFIX)]
        for p in folder.iterdir()
        if p.name.endswith(SAMPLE_SUFFIX) and not p.name.startswith(".") and p.is_file()
    ]
    return sorted(i for i in ids if SAMPLE_ID_PATTERN.fullmatch(i))
