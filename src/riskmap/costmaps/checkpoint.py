"""Checkpoints of trained costmap ensembles: a dict of tensors and plain data, never a pickled
object, written atomically and read with ``weights_only=True``.

Keys: ``format`` (``CHECKPOINT_FORMAT``), ``epoch``, ``config`` (the training config as a dict),
``feature_names``, ``net`` (state_dict), ``optimizer`` (state_dict), and, from ``riskmap train``,
``normalization`` (the training split's statistics) and ``git_revision``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from riskmap.io import write_atomic

CHECKPOINT_FORMAT = 1
"""Version of the checkpoint layout."""


def save_checkpoint(state: dict[str, Any], path: str | Path) -> None:
    """Write a checkpoint atomically (a temp file beside it, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda handle: torch.save(state, handle))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint; a missing or corrupt file is a ValueError naming it."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:
        raise ValueError(
            f"checkpoint {path} is corrupt or not a riskmap checkpoint: {error}"
        ) from error
    if not isinstance(state, dict) or "format" not in state:
        raise ValueError(f"checkpoint {path} is not a riskmap checkpoint (no format field)")
    return state
