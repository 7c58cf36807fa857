"""How aggressive the expert's driving is: the quantities of the paper's dataset-difficulty figure.

The appendix of Triest et al. (ICRA 2023, "Comparison of Dataset Difficulty") compares datasets by
the distributions of speed, yaw rate and integrated change in height. Here, per expert window
(the T states after a map, 7.5 s at the paper's settings):

- speed: the state's ``v`` [m/s], one value per state;
- yaw rate: ``diff(unwrap(yaw)) / dt`` [rad/s], one value per consecutive pair of states;
- integrated height change: ``sum |diff(z)|`` over the window [m], one value per window, from the
  ground height under each state (``expert_z``); windows without heights are left out.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.data.dataset import DrivingDataset
from riskmap.data.format import STATE_DIM

SPEED_COLUMN = 3
"""Column of v [m/s] in an expert state (x, y, yaw, v, delta)."""
YAW_COLUMN = 2
"""Column of yaw [rad] in an expert state."""


def _check_window(expert: np.ndarray) -> np.ndarray:
    expert = np.asarray(expert, dtype=np.float64)
    if expert.ndim != 2 or expert.shape[1] != STATE_DIM or expert.shape[0] < 1:
        raise ValueError(
            f"expert must be [T, {STATE_DIM}] states with T >= 1, got shape {list(expert.shape)}"
        )
    return expert


def speeds(expert: np.ndarray) -> np.ndarray:
    """Speed of each state [m/s]: float64 [T] (the ``v`` column). expert: [T, 5]."""
    return _check_window(expert)[:, SPEED_COLUMN].copy()


def yaw_rates(expert: np.ndarray, dt_s: float) -> np.ndarray:
    """Yaw rate between consecutive states [rad/s]: float64 [T - 1], ``diff(unwrap(yaw)) / dt_s``.

    expert: [T, 5]; dt_s: time between states [s], > 0. Unwrapping makes a turn through +-pi
    read as the small step it is.
    """
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0 [s], got {dt_s!r}")
    yaw = np.unwrap(_check_window(expert)[:, YAW_COLUMN])
    return np.diff(yaw) / dt_s


def integrated_height_change(expert_z: np.ndarray) -> float:
    """Total climb plus descent over a window [m]: ``sum |diff(z)|``. expert_z: [T] heights [m]."""
    z = np.asarray(expert_z, dtype=np.float64)
    if z.ndim != 1 or z.shape[0] < 1:
        raise ValueError(f"expert_z must be [T] heights with T >= 1, got shape {list(z.shape)}")
    return float(np.abs(np.diff(z)).sum())


def difficulty(
    windows: Iterable[tuple[np.ndarray, np.ndarray | None]], dt_s: float
) -> dict[str, np.ndarray]:
    """The difficulty quantities of a set of expert windows.

    windows: (expert [T, 5], expert_z [T] or None) pairs; dt_s: time between states [s].
    Returns ``speed`` [m/s] (every state of every window), ``yaw_rate`` [rad/s] (every step),
    ``height_change`` [m] (one per window that has heights), float64 1-D arrays, and
    ``num_windows`` / ``num_windows_without_z`` (int64 scalars as 0-d arrays).
    """
    speed: list[np.ndarray] = []
    yaw_rate: list[np.ndarray] = []
    height: list[float] = []
    count = missing = 0
    for expert, expert_z in windows:
        speed.append(speeds(expert))
        yaw_rate.append(yaw_rates(expert, dt_s))
        if expert_z is None:
            missing += 1
        else:
            height.append(integrated_height_change(expert_z))
        count += 1
    return {
        "speed": np.concatenate(speed) if speed else np.zeros(0),
        "yaw_rate": np.concatenate(yaw_rate) if yaw_rate else np.zeros(0),
        "height_change": np.asarray(height, dtype=np.float64),
        "num_windows": np.asarray(count),
        "num_windows_without_z": np.asarray(missing),
    }


def dataset_difficulty(root: str | Path) -> dict[str, Any]:
    """``difficulty`` of every sample in split folder ``root`` (features are not read), plus
    ``window_s``: the length of an expert window, horizon_steps * dt_s [s]."""
    dataset = DrivingDataset(root, normalize=False)
    m = dataset.manifest
    windows = ((info.expert, info.expert_z) for info in dataset.infos())
    result: dict[str, Any] = difficulty(windows, m.dt_s)
    result["window_s"] = np.asarray(m.horizon_steps * m.dt_s)
    return result
