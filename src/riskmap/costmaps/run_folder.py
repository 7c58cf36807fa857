"""A training run's folder: the one place its file names are defined.

``riskmap train`` (``riskmap.irl.train_run``) writes it; evaluate, navigate, table, the costmap
export and the report read it. Lives at the costmaps stage (below ``irl``) because loading a
run's costmapper (``costmaps.costmapper.load_run``) reads it too::

    RUN/config.yaml      the resolved config (``riskmap train --config RUN/config.yaml`` reruns it)
    RUN/checkpoint.pt    weights, optimizer, epoch, normalization, provenance (each epoch)
    RUN/log.jsonl        one JSON line per epoch (mismatch, ESS, time, validation MHD)
    RUN/provenance.json  git revision, versions, data fingerprint of the latest epoch
    RUN/tensorboard/     the log's scalars as TensorBoard events (if tensorboard is installed)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CHECKPOINT_FILE = "checkpoint.pt"
"""A run's checkpoint (``riskmap.costmaps.checkpoint`` format), rewritten after each epoch."""
LOG_FILE = "log.jsonl"
"""A run's per-epoch training log, one JSON object per line with an integer ``epoch``."""
CONFIG_FILE = "config.yaml"
"""A run's resolved configuration; ``data`` names its training split."""
PROVENANCE_FILE = "provenance.json"
"""Where a run's code and data came from (git revision, versions, data fingerprint)."""
TENSORBOARD_DIR = "tensorboard"
"""A run's TensorBoard event folder."""


@dataclass(frozen=True)
class RunFolder:
    """The paths of one run folder and the readers of its small files (no torch needed)."""

    root: Path
    """The run's folder."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def checkpoint(self) -> Path:
        return self.root / CHECKPOINT_FILE

    @property
    def log(self) -> Path:
        return self.root / LOG_FILE

    @property
    def config(self) -> Path:
        return self.root / CONFIG_FILE

    @property
    def provenance(self) -> Path:
        return self.root / PROVENANCE_FILE

    @property
    def tensorboard(self) -> Path:
        return self.root / TENSORBOARD_DIR

    def is_run(self) -> bool:
        """Whether the folder holds any of a run's files (checkpoint, log or config)."""
        return any(p.is_file() for p in (self.checkpoint, self.log, self.config))

    def read_config(self) -> dict[str, Any] | None:
        """config.yaml as a mapping (None if absent or not a mapping); ValueError naming the
        file if it is damaged."""
        from riskmap.io import read_yaml

        if not self.config.is_file():
            return None
        loaded = read_yaml(self.config)
        return loaded if isinstance(loaded, dict) else None

    def training_split(self) -> Path | None:
        """The training split config.yaml names (``data``; of shards, the first), or None. The
        folder may no longer exist; callers check."""
        loaded = self.read_config()
        named = loaded.get("data") if loaded is not None else None
        if isinstance(named, list):  # shards (riskmap.data.shards)
            named = named[0] if named else None
        return Path(str(named)) if named else None

    def train_settings(self) -> dict[str, Any]:
        """The ``TrainConfig`` fields config.yaml records: top level (this version's layout,
        which ``riskmap train --config`` reads back) or under ``train`` (earlier runs)."""
        loaded = self.read_config() or {}
        if isinstance(loaded.get("train"), dict):
            return dict(loaded["train"])
        return {k: v for k, v in loaded.items() if k not in ("data", "val_data", "out")}

    def read_log(self) -> list[dict[str, Any]]:
        """The log's entries in file order ([] if there is no log); ValueError naming the file
        and line for a line that is not JSON."""
        if not self.log.is_file():
            return []
        entries = []
        for number, line in enumerate(self.log.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                entries.append(json.loads(line))
            except json.JSONDecodeError as error:
                raise ValueError(f"{self.log} line {number} is not JSON: {error}") from error
        return entries


__all__ = [
    "CHECKPOINT_FILE",
    "CONFIG_FILE",
    "LOG_FILE",
    "PROVENANCE_FILE",
    "TENSORBOARD_DIR",
    "RunFolder",
]
