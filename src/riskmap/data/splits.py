"""What identifies a split folder: its data fingerprint and the worlds it was simulated in.

Training records the fingerprint in each checkpoint (a resume on other data is refused), and
evaluation in each result (an evaluation is replaced only on the same test data).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from riskmap.data.dataset import DrivingDataset

SIMULATE_REPORT_FILE = "simulate_report.json"
"""The report ``riskmap simulate`` writes into a split folder (runs, worlds, driving time)."""


def data_fingerprint(dataset: DrivingDataset) -> str:
    """sha256 (16 hex digits) of a split's manifest settings, split, features and sample ids
    (for shards, every shard's settings too; one folder's fingerprint is as before)."""
    manifest = dataset.manifest
    identity = {
        "split": manifest.split,
        "settings": manifest.settings,
        "feature_names": list(manifest.feature_names),
        "horizon_steps": manifest.horizon_steps,
        "sample_ids": list(dataset.sample_ids),
    }
    shards = getattr(dataset, "manifests", [manifest])
    if len(shards) > 1:  # shards (riskmap.data.shards): every writer's settings count
        identity["shard_settings"] = [m.settings for m in shards]
    text = json.dumps(identity, sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def split_worlds(split: Path) -> list[int]:
    """World seeds a simulated split was made in (its simulate report), else []."""
    path = Path(split) / SIMULATE_REPORT_FILE
    if not path.is_file():
        return []
    return [int(w) for w in json.loads(path.read_text(encoding="utf-8")).get("worlds", [])]


__all__ = ["SIMULATE_REPORT_FILE", "data_fingerprint", "split_worlds"]
