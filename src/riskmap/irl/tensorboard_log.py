"""TensorBoard events of a training run and of the commands run on it.

``train_run`` (``riskmap.irl.run``) writes with these; ``log_summary`` puts an evaluation's or a
drive's summary beside them. tensorboard is optional (``pip install 'riskmap[tensorboard]'``):
``open_writer`` returns None without it, ``log_summary`` refuses with the install line.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from riskmap.costmaps.run_folder import RunFolder

if TYPE_CHECKING:
    from riskmap.irl.trainer import TrainConfig

logger = logging.getLogger(__name__)

TENSORBOARD_IMAGE_EVERY = 5
"""Epochs between two sets of costmap images in TensorBoard (also the first and last epoch)."""
TENSORBOARD_IMAGE_NUS = (-0.9, 0.0, 0.9)
"""CVaR risk levels nu of the costmap images."""
TENSORBOARD_IMAGE_SCENES = 2
"""Validation samples drawn as images (the first ones: the same scenes every epoch)."""
CI_LEVEL = 0.95
"""Level of the validation MHD's Student-t interval."""


def open_writer(folder: Path, first_step: int, note: Any) -> Any:
    """A TensorBoard writer (events from first_step on replace a resumed run's), or None if the
    optional ``tensorboard`` package is not installed (the JSONL log holds the same scalars)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        note("tensorboard is not installed: scalars go to the JSONL log only")
        return None
    return SummaryWriter(log_dir=str(folder), purge_step=first_step)


def mean_ci(values: list[float], level: float = CI_LEVEL) -> tuple[float | None, float | None]:
    """Student-t interval (low, high) of the mean of values [n]; (None, None) for n < 2."""
    import numpy as np
    from scipy import stats

    x = np.asarray(values, dtype=np.float64)
    if len(x) < 2:
        return None, None
    half = float(stats.t.ppf(0.5 + level / 2, len(x) - 1)) * float(x.std(ddof=1))
    half /= math.sqrt(len(x))
    return float(x.mean()) - half, float(x.mean()) + half


def hparams_of(config: TrainConfig) -> dict[str, bool | int | float | str]:
    """The config as TensorBoard hyperparameters: nested fields as dotted names
    (``model.kind``, ``mppi.noise.alpha``), values other than bool/int/float/str as text."""
    flat: dict[str, bool | int | float | str] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                walk(f"{prefix}{key}.", item)
        elif isinstance(value, bool | int | float | str):
            flat[prefix[:-1]] = value
        else:
            flat[prefix[:-1]] = str(value)

    walk("", asdict(config))
    return flat


def final_metrics(entry: Mapping[str, Any], distances: list[float]) -> dict[str, float]:
    """The hparams view's metrics: the last epoch's mismatch and validation MHD [m] with its
    95% CI (NaN where n < 2)."""
    low, high = mean_ci(distances)
    return {
        "hparam/mismatch": float(entry["mismatch"]),
        "hparam/validation_mhd_m": float(entry["validation_mhd_m"]),
        "hparam/validation_mhd_ci95_low_m": math.nan if low is None else low,
        "hparam/validation_mhd_ci95_high_m": math.nan if high is None else high,
    }


def costmap_image(costmaps: Any) -> Any:
    """Costmaps of one scene [R, nx, ny] (R risk levels) -> images [R, 1, ny, nx] in [0, 1],
    scaled together (one colour scale across risk levels), x to the right and y up."""
    import numpy as np

    c = np.asarray(costmaps, dtype=np.float64)
    low, high = float(np.nanmin(c)), float(np.nanmax(c))
    scaled = (c - low) / (high - low) if high > low else np.zeros_like(c)
    return np.ascontiguousarray(scaled.transpose(0, 2, 1)[:, None, ::-1, :])


def costmap_images(writer: Any, trainer: Any, validation: list[Any], epoch: int) -> None:
    """``costmap/scene<i>/nu<nu>`` images of the first ``TENSORBOARD_IMAGE_SCENES`` validation
    samples at each of ``TENSORBOARD_IMAGE_NUS``."""
    import numpy as np
    import torch

    from riskmap.data.item import as_item

    scenes = [as_item(s) for s in validation[:TENSORBOARD_IMAGE_SCENES]]
    if not scenes:
        return
    features = torch.stack([torch.as_tensor(s.features) for s in scenes])  # [B, C, nx, ny]
    maps = np.stack([trainer.costmaps(features, nu).numpy() for nu in TENSORBOARD_IMAGE_NUS])
    for b in range(len(scenes)):  # maps [R, B, nx, ny]
        images = costmap_image(maps[:, b])
        for nu, image in zip(TENSORBOARD_IMAGE_NUS, images, strict=True):
            writer.add_image(f"costmap/scene{b}/nu{nu:+.1f}", image, epoch, dataformats="CHW")


def log_summary(run: Path | str, name: str, summary: Mapping[str, Any], step: int = 0) -> Path:
    """Write a command's summary (``riskmap evaluate``'s or ``navigate``'s JSON) into the run's
    TensorBoard folder, ``RUN/tensorboard/<name>``: every number as a scalar ``<name>/<key>``
    (nested keys joined by '/'), the whole summary as text. Returns that folder; ValueError if
    the optional tensorboard package is missing."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as error:
        raise ValueError(
            "--tensorboard needs the optional tensorboard package: "
            "pip install 'riskmap[tensorboard]'"
        ) from error
    folder = RunFolder(Path(run)).tensorboard / name
    writer = SummaryWriter(log_dir=str(folder))
    try:

        def walk(prefix: str, value: Any) -> None:
            if isinstance(value, Mapping):
                for key, item in value.items():
                    walk(f"{prefix}/{key}", item)
            elif (
                isinstance(value, int | float)
                and not isinstance(value, bool)
                and math.isfinite(value)
            ):
                writer.add_scalar(prefix, value, step)

        walk(name, summary)
        text = json.dumps(summary, indent=2, default=str)
        writer.add_text(name, "    " + text.replace("\n", "\n    "), step)
    finally:
        writer.close()
    logger.debug("wrote the %s summary to %s", name, folder)
    return folder


__all__ = [
    "CI_LEVEL",
    "TENSORBOARD_IMAGE_EVERY",
    "TENSORBOARD_IMAGE_NUS",
    "TENSORBOARD_IMAGE_SCENES",
    "costmap_image",
    "costmap_images",
    "final_metrics",
    "hparams_of",
    "log_summary",
    "mean_ci",
    "open_writer",
]
