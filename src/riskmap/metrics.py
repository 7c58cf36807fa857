"""Trajectory metrics."""

from __future__ import annotations

import numpy as np
import torch


def modified_hausdorff(a: np.ndarray | torch.Tensor, b: np.ndarray | torch.Tensor) -> float:
    """Modified Hausdorff distance [m] between xy paths a [T, 2+] and b [S, 2+].

    Dubuisson and Jain (1994): max(d(a, b), d(b, a)) with d(a, b) the mean over the points of a of
    the Euclidean distance to the closest point of b. Extra columns (yaw, v, ...) are ignored.
    """
    a_xy = _xy(a, "a")
    b_xy = _xy(b, "b")
    distance = np.linalg.norm(a_xy[:, None, :] - b_xy[None, :, :], axis=-1)  # [T, S]
    return float(max(distance.min(axis=1).mean(), distance.min(axis=0).mean()))


def _xy(path: np.ndarray | torch.Tensor, name: str) -> np.ndarray:
    array = path.detach().cpu().numpy() if isinstance(path, torch.Tensor) else np.asarray(path)
    if array.ndim != 2 or array.shape[1] < 2 or array.shape[0] < 1:
        raise ValueError(f"{name} must have shape [T, 2+] with T >= 1, got {array.shape}")
    xy = array[:, :2].astype(np.float64)
    if not np.all(np.isfinite(xy)):
        raise ValueError(f"{name} holds non-finite positions")
    return xy
