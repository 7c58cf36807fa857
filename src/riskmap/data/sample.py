"""The in-memory records of a split's files: ``Sample`` (a sample file) and ``Truth`` (its
ground-truth file), each validated field by field when built (``riskmap.data.format``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from riskmap.data.layout import POSE_DIM, STATE_DIM, check_sample_id
from riskmap.grid import GridSpec


def check_finite_array(name: str, array: np.ndarray) -> None:
    """Raise ValueError naming ``name`` if ``array`` holds NaN or inf (counting them)."""
    if not np.all(np.isfinite(array)):
        bad = int(np.size(array) - np.count_nonzero(np.isfinite(array)))
        raise ValueError(f"{name} must be finite, got {bad} NaN or inf entries")


@dataclass(frozen=True, eq=False)
class Sample:
    """One training sample: a feature map and the expert's driving that followed it."""

    sample_id: str
    """Unique id within its split; the file stem (letters, digits, ``_ . -``)."""
    features: np.ndarray
    """Floating [C, nx, ny] feature layers, indexed [layer, ix, iy]; finite."""
    feature_names: tuple[str, ...]
    """The C layer names, in ``features`` order (``FEATURE_NAMES`` for riskmap's maps)."""
    grid: GridSpec
    """The map's cells; ``grid.shape == features.shape[1:]``."""
    expert: np.ndarray
    """float64 [T, 5] expert states after the map (x [m], y [m], yaw [rad], v [m/s],
    delta [rad]) in the world frame, one every ``Manifest.dt_s`` seconds; finite."""
    pose: np.ndarray
    """float64 [4] vehicle (x [m], y [m], z [m], yaw [rad]) when the map was made."""
    source: str
    """Where the sample came from, e.g. ``"sim:seed=12"`` or a bag name; non-empty."""
    time_s: float
    """Time of the map within its source [s]; finite."""
    expert_z: np.ndarray | None = field(default=None)
    """Optional float64 [T] ground height under each expert state [m, world z]; used for the
    integrated height change of the dataset-difficulty figure."""

    def __post_init__(self) -> None:
        check_sample_id(self.sample_id)
        features = np.asarray(self.features)
        if features.ndim != 3 or not np.issubdtype(features.dtype, np.floating):
            raise ValueError(
                f"features must be a floating array [C, nx, ny], got {features.dtype} "
                f"{list(features.shape)}"
            )
        names = tuple(self.feature_names)
        if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
            raise ValueError(f"feature_names must be distinct non-empty strings, got {names!r}")
        if len(names) != features.shape[0]:
            raise ValueError(
                f"feature_names has {len(names)} names but features has {features.shape[0]} "
                f"channels (shape {list(features.shape)}); they must agree"
            )
        if not isinstance(self.grid, GridSpec):
            raise ValueError(f"grid must be a GridSpec, got {type(self.grid).__name__}")
        self.grid.check_array(features, "features")
        check_finite_array("features", features)
        expert = np.asarray(self.expert, dtype=np.float64)
        if expert.ndim != 2 or expert.shape[0] < 1 or expert.shape[1] != STATE_DIM:
            raise ValueError(
                f"expert must be [T, {STATE_DIM}] states (x, y, yaw, v, delta) with T >= 1, "
                f"got shape {list(np.shape(self.expert))}"
            )
        check_finite_array("expert", expert)
        pose = np.asarray(self.pose, dtype=np.float64)
        if pose.shape != (POSE_DIM,):
            raise ValueError(
                f"pose must be [{POSE_DIM}] (x, y, z, yaw), got shape {list(np.shape(self.pose))}"
            )
        check_finite_array("pose", pose)
        if not isinstance(self.source, str) or not self.source:
            raise ValueError(f"source must be a non-empty string, got {self.source!r}")
        time_s = float(self.time_s)
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite [s], got {self.time_s!r}")
        expert_z = None
        if self.expert_z is not None:
            expert_z = np.asarray(self.expert_z, dtype=np.float64)
            if expert_z.shape != (expert.shape[0],):
                raise ValueError(
                    f"expert_z must be [T] = [{expert.shape[0]}] heights (one per expert state), "
                    f"got shape {list(np.shape(self.expert_z))}"
                )
            check_finite_array("expert_z", expert_z)
        object.__setattr__(self, "features", features)
        object.__setattr__(self, "feature_names", names)
        object.__setattr__(self, "expert", expert)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "expert_z", expert_z)

    @property
    def horizon_steps(self) -> int:
        """T, the number of expert states."""
        return int(self.expert.shape[0])


@dataclass(frozen=True, eq=False)
class Truth:
    """The hidden ground truth over a sample's cells; for evaluation only, stored apart."""

    cost: np.ndarray
    """float32 [nx, ny] true traversal cost per cell (dimensionless); finite."""
    lethal: np.ndarray
    """bool [nx, ny]: cells the vehicle must never enter."""
    terrain: np.ndarray | None = None
    """uint8 [nx, ny] terrain class id per cell, or None (splits written before it existed)."""

    def __post_init__(self) -> None:
        cost = np.asarray(self.cost)
        if cost.ndim != 2 or not np.issubdtype(cost.dtype, np.floating):
            raise ValueError(
                f"cost must be a floating array [nx, ny], got {cost.dtype} {list(cost.shape)}"
            )
        check_finite_array("cost", cost)
        lethal = np.asarray(self.lethal)
        if lethal.dtype != np.bool_ or lethal.shape != cost.shape:
            raise ValueError(
                f"lethal must be a bool array of cost's shape {list(cost.shape)}, got "
                f"{lethal.dtype} {list(lethal.shape)}"
            )
        object.__setattr__(self, "cost", cost.astype(np.float32, copy=False))
        object.__setattr__(self, "lethal", lethal)
        if self.terrain is not None:
            terrain = np.asarray(self.terrain)
            if terrain.dtype != np.uint8 or terrain.shape != cost.shape:
                raise ValueError(
                    f"terrain must be a uint8 array of cost's shape {list(cost.shape)}, got "
                    f"{terrain.dtype} {list(terrain.shape)}"
                )
