"""Per-channel feature standardization, with statistics from the training split.

Following the authors (REFERENCE_NOTES, "Features, normalization"): non-finite values become 0;
mean and standard deviation per channel over the training set's maps, ignoring a border of
``border_cells`` cells on each side; inputs standardized, then clipped to [-clip, clip].

A channel whose standard deviation is below ``MIN_STD`` (constant over the training set, like
``unknown`` on fully observed maps) gets std = 1: its training values map to 0 and any other value
keeps its raw units, instead of being blown up by a tiny divisor and always hitting the clip.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch

from riskmap.data.format import NORMALIZATION_FILE
from riskmap.io import write_atomic

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)

DEFAULT_BORDER_CELLS = 10
"""Cells left out on each side of a map when computing the statistics [cells]."""
DEFAULT_CLIP = 5.0
"""Standardized features are clipped to [-DEFAULT_CLIP, DEFAULT_CLIP] [standard deviations]."""
MIN_STD = 1e-6
"""Below this std [feature units] a channel counts as constant and is given std = 1."""


@dataclass(frozen=True)
class NormalizationStats:
    """Per-channel mean and std of the features of a training split."""

    feature_names: tuple[str, ...]
    """The C channel names the statistics belong to, in order."""
    mean: tuple[float, ...]
    """Per-channel mean [C] [feature units]."""
    std: tuple[float, ...]
    """Per-channel standard deviation [C] [feature units]; > 0 (see ``MIN_STD``)."""
    border_cells: int = DEFAULT_BORDER_CELLS
    """Border left out on each side when computing them [cells]."""
    clip: float = DEFAULT_CLIP
    """Standardized values are clipped to [-clip, clip]; > 0."""
    num_samples: int = 0
    """How many maps the statistics were computed over."""

    def __post_init__(self) -> None:
        names = tuple(self.feature_names)
        mean = tuple(float(v) for v in self.mean)
        std = tuple(float(v) for v in self.std)
        if not (len(names) == len(mean) == len(std) >= 1):
            raise ValueError(
                f"feature_names, mean and std must have one entry per channel, got lengths "
                f"{len(names)}, {len(mean)}, {len(std)}"
            )
        if not all(math.isfinite(v) for v in mean):
            raise ValueError(f"mean must be finite, got {mean}")
        if not all(math.isfinite(v) and v > 0 for v in std):
            raise ValueError(f"std must be finite and > 0, got {std}")
        if not (math.isfinite(self.clip) and self.clip > 0):
            raise ValueError(f"clip must be finite and > 0, got {self.clip!r}")
        if int(self.border_cells) != self.border_cells or self.border_cells < 0:
            raise ValueError(f"border_cells must be an integer >= 0, got {self.border_cells!r}")
        object.__setattr__(self, "feature_names", names)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "std", std)
        object.__setattr__(self, "clip", float(self.clip))
        object.__setattr__(self, "border_cells", int(self.border_cells))
        object.__setattr__(self, "num_samples", int(self.num_samples))

    def apply(self, features: ArrayT) -> ArrayT:
        """Standardize and clip: ``clip((nan_to_num(x, 0) - mean) / std, -clip, clip)``.

        features: [..., C, nx, ny] NumPy array or torch tensor (float). Returns float32 of the
        same library and shape (a new array).
        """
        C = len(self.mean)
        if features.ndim < 3 or features.shape[-3] != C:
            raise ValueError(
                f"features must be [..., C={C}, nx, ny], got shape {list(features.shape)}"
            )
        if isinstance(features, torch.Tensor):
            x = torch.nan_to_num(features.to(torch.float32), nan=0.0, posinf=0.0, neginf=0.0)
            mean_t = torch.tensor(self.mean, dtype=torch.float32, device=x.device)
            std_t = torch.tensor(self.std, dtype=torch.float32, device=x.device)
            z = (x - mean_t[:, None, None]) / std_t[:, None, None]
            return torch.clamp(z, -self.clip, self.clip)
        x_np = np.nan_to_num(
            np.asarray(features, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0
        )
        mean = np.asarray(self.mean, dtype=np.float32)[:, None, None]
        std = np.asarray(self.std, dtype=np.float32)[:, None, None]
        return np.clip((x_np - mean) / std, -self.clip, self.clip)

    @classmethod
    def compute(
        cls,
        features: Iterable[np.ndarray],
        feature_names: tuple[str, ...],
        border_cells: int = DEFAULT_BORDER_CELLS,
        clip: float = DEFAULT_CLIP,
    ) -> NormalizationStats:
        """Statistics of a stream of feature maps, one map in memory at a time.

        features: iterable of [C, nx, ny] arrays (the maps may differ in nx, ny); non-finite
        entries count as 0. Means and variances are merged map by map in float64 (Chan et al.'s
        pairwise update), over the cells ``[border_cells : nx - border_cells]`` x
        ``[border_cells : ny - border_cells]``. std is the population standard deviation.
        """
        C = len(feature_names)
        b = int(border_cells)
        if b != border_cells or b < 0:
            raise ValueError(f"border_cells must be an integer >= 0, got {border_cells!r}")
        count = 0
        mean = np.zeros(C)
        m2 = np.zeros(C)  # sum of squared deviations from the running mean, per channel
        num_maps = 0
        for i, f in enumerate(features):
            f = np.asarray(f)
            if f.ndim != 3 or f.shape[0] != C:
                raise ValueError(
                    f"features[{i}] must be [C={C}, nx, ny], got shape {list(f.shape)}"
                )
            nx, ny = f.shape[1:]
            if nx <= 2 * b or ny <= 2 * b:
                raise ValueError(
                    f"features[{i}] has {nx} x {ny} cells, no interior left inside a border of "
                    f"border_cells={b}; expected nx, ny > {2 * b}"
                )
            inner = f[:, b : nx - b, b : ny - b].astype(np.float64).reshape(C, -1)  # [C, n]
            inner = np.nan_to_num(inner, nan=0.0, posinf=0.0, neginf=0.0)
            n = inner.shape[1]
            batch_mean = inner.mean(axis=1)
            batch_m2 = ((inner - batch_mean[:, None]) ** 2).sum(axis=1)
            total = count + n
            delta = batch_mean - mean
            mean = mean + delta * (n / total)
            m2 = m2 + batch_m2 + delta**2 * (count * n / total)
            count = total
            num_maps += 1
        if num_maps == 0:
            raise ValueError("features is empty; the statistics need at least one map")
        std = np.sqrt(m2 / count)
        std = np.where(std < MIN_STD, 1.0, std)
        return cls(
            feature_names=tuple(feature_names),
            mean=tuple(mean.tolist()),
            std=tuple(std.tolist()),
            border_cells=b,
            clip=clip,
            num_samples=num_maps,
        )

    def to_json(self) -> dict[str, Any]:
        """The statistics as a JSON object (the content of ``normalization.json``)."""
        return {
            "feature_names": list(self.feature_names),
            "mean": list(self.mean),
            "std": list(self.std),
            "border_cells": self.border_cells,
            "clip": self.clip,
            "num_samples": self.num_samples,
        }

    def save(self, path: str | Path) -> Path:
        """Write ``normalization.json`` atomically; ``path`` is a folder or a file path.

        Returns the file written.
        """
        path = Path(path)
        if path.is_dir():
            path = path / NORMALIZATION_FILE
        text = json.dumps(self.to_json(), indent=2) + "\n"
        write_atomic(path, lambda f: f.write(text.encode("utf-8")))
        return path

    @classmethod
    def load(cls, path: str | Path) -> NormalizationStats:
        """Read statistics from a split folder (its ``normalization.json``) or a file path;
        ValueError naming the file if it is missing or damaged."""
        path = Path(path)
        if path.is_dir():
            path = path / NORMALIZATION_FILE
        if not path.is_file():
            raise ValueError(
                f"normalization statistics {str(path)!r} do not exist; they are written by "
                "DatasetWriter.finalize() on a training split"
            )
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return cls(
                feature_names=tuple(data["feature_names"]),
                mean=tuple(data["mean"]),
                std=tuple(data["std"]),
                border_cells=data["border_cells"],
                clip=data["clip"],
                num_samples=data.get("num_samples", 0),
            )
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as error:
            raise ValueError(
                f"normalization statistics {str(path)!r} are damaged: {error}"
            ) from error
