"""Synthetic samples for the dataset tests: small maps, a smooth expert arc, seeded."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from riskmap.data import DatasetWriter, Sample, Truth
from riskmap.grid import GridSpec
from riskmap.mapping.features import FEATURE_NAMES

DT_S = 0.1
T = 75
NX, NY = 32, 28
SETTINGS: dict[str, Any] = {"preset": "tiny", "seeds": [1, 2, 3], "map": {"resolution": 0.5}}
CHANNEL_MEAN = np.arange(len(FEATURE_NAMES), dtype=np.float64) - 4.0
CHANNEL_SCALE = 0.5 + 0.25 * np.arange(len(FEATURE_NAMES))


def make_sample(index: int, *, with_z: bool = True, seed: int = 0) -> tuple[Sample, Truth]:
    rng = np.random.default_rng(1000 * seed + index)
    C = len(FEATURE_NAMES)
    features = CHANNEL_MEAN[:, None, None] + CHANNEL_SCALE[:, None, None] * rng.standard_normal(
        (C, NX, NY)
    )
    features[FEATURE_NAMES.index("unknown")] = 0.0  # constant channel: fully observed map
    pose = np.array([3.0 * index, -2.0, 1.5, 0.3])
    grid = GridSpec.centered(center=(pose[0], pose[1]), size_m=(NX * 0.5, NY * 0.5), resolution=0.5)
    t = DT_S * np.arange(1, T + 1)
    v = 2.0 + 0.5 * index + 0.2 * np.sin(t)
    yaw_rate = 0.3 * np.cos(0.5 * t + index)
    yaw = pose[3] + np.cumsum(yaw_rate * DT_S)
    yaw = np.angle(np.exp(1j * yaw))  # wrapped to (-pi, pi]
    x = pose[0] + np.cumsum(v * np.cos(yaw) * DT_S)
    y = pose[1] + np.cumsum(v * np.sin(yaw) * DT_S)
    delta = np.arctan(3.0 * yaw_rate / v)
    expert = np.stack([x, y, yaw, v, delta], axis=1)
    expert_z = pose[2] + 0.1 * np.sin(t + index) if with_z else None
    sample = Sample(
        sample_id=f"s{index:04d}",
        features=features.astype(np.float32),
        feature_names=FEATURE_NAMES,
        grid=grid,
        expert=expert,
        pose=pose,
        source=f"sim:seed={seed}",
        time_s=float(index),
        expert_z=expert_z,
    )
    cost = rng.uniform(0.0, 5.0, size=(NX, NY)).astype(np.float32)
    lethal = cost > 4.5
    return sample, Truth(cost=cost, lethal=lethal)


def open_writer(root: Path, split: str = "train", **overrides: Any) -> DatasetWriter:
    kwargs: dict[str, Any] = {"dt_s": DT_S, "horizon_steps": T}
    kwargs.update(overrides)
    settings = kwargs.pop("settings", SETTINGS)
    return DatasetWriter(root, split, settings, **kwargs)


def write_split(root: Path, n: int, split: str = "train", seed: int = 0) -> list[Sample]:
    writer = open_writer(root, split)
    samples = []
    for i in range(n):
        sample, truth = make_sample(i, seed=seed)
        writer.write(sample, truth)
        samples.append(sample)
    writer.finalize()
    return samples
