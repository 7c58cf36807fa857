"""Typed records of what the learner reads from a split: ``DrivingItem`` (one item of
``DrivingDataset``: tensors ready for a network) and ``SampleInfo`` (a sample's small members,
without its features, with ``to_json`` / ``from_json``).

Both are frozen. Read their fields (``item.features``, ``info.grid``). For code written when the
dataset yielded dicts, both still answer ``item["features"]``, ``"expert_z" in item``,
``item.get("truth_cost")``, ``item.keys()`` and ``item.items()``: the keys are the field names of
the fields that are set (an optional field that is None is absent, as its key was from the dict).
That read-only view is kept for old code; new code reads the fields.

``as_item`` turns such a dict (``features``, ``expert``, ``grid`` and any optional field) into a
``DrivingItem``; the consumers (trainer, evaluation) call it, so hand-built lists of dicts still
work.

A simulated sample's ``source`` is ``sim:world=<seed>:run=<run>`` (``sim_source``); ``world_seed``
and ``run_index`` read it back (None for other sources, e.g. a bag name).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch

from riskmap.data.layout import POSE_DIM, STATE_DIM
from riskmap.grid import GridSpec

SIM_SOURCE_PATTERN = re.compile(r"^sim:world=(\d+):run=(\d+)$")
"""``source`` of a simulated sample: the world's seed and the expert run's index in that world."""


def sim_source(world_seed: int, run: int) -> str:
    """The ``source`` of a sample of expert run ``run`` (>= 0) in world ``world_seed`` (>= 0)."""
    for name, value in (("world_seed", world_seed), ("run", run)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    return f"sim:world={int(world_seed)}:run={int(run)}"


def parse_sim_source(source: str) -> tuple[int, int] | None:
    """(world seed, run index) of a simulated sample's ``source``; None for any other source."""
    match = SIM_SOURCE_PATTERN.match(str(source))
    return None if match is None else (int(match.group(1)), int(match.group(2)))


class _KeyView:
    """The read-only dict view of a record (module docstring): keys are the set fields."""

    def keys(self) -> list[str]:
        """Names of the fields that are not None, in field order."""
        return [f.name for f in fields(self) if getattr(self, f.name) is not None]  # type: ignore[arg-type]

    def items(self) -> list[tuple[str, Any]]:
        """(name, value) of the fields that are not None."""
        return [(k, getattr(self, k)) for k in self.keys()]

    def values(self) -> list[Any]:
        """Values of the fields that are not None."""
        return [getattr(self, k) for k in self.keys()]

    def __getitem__(self, key: str) -> Any:
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    def __contains__(self, key: object) -> bool:
        return key in self.keys()

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def get(self, key: str, default: Any = None) -> Any:
        """The field ``key`` if it is set, else ``default``."""
        return getattr(self, key) if key in self.keys() else default


def _shape(value: Any) -> list[int]:
    return list(np.shape(value))


@dataclass(frozen=True, eq=False)
class SampleInfo(_KeyView):
    """A sample's small members (``riskmap.data.npz.load_sample_info``): all but its features."""

    sample_id: str
    """Unique id within its split (the file stem)."""
    source: str
    """Where it came from: ``sim:world=<seed>:run=<run>`` (``sim_source``) or e.g. a bag name."""
    time_s: float
    """Time of the map within its source [s]."""
    grid: GridSpec
    """The map's cells."""
    pose: np.ndarray
    """float64 [4] vehicle (x [m], y [m], z [m], yaw [rad]) when the map was made."""
    expert: np.ndarray
    """float64 [T, 5] expert states (x [m], y [m], yaw [rad], v [m/s], delta [rad]), world
    frame, one every ``Manifest.dt_s`` seconds."""
    expert_z: np.ndarray | None = None
    """float64 [T] ground height under each expert state [m, world z], or None."""

    def __post_init__(self) -> None:
        if not isinstance(self.grid, GridSpec):
            raise ValueError(f"grid must be a GridSpec, got {type(self.grid).__name__}")
        expert = np.asarray(self.expert, dtype=np.float64)
        if expert.ndim != 2 or expert.shape[1] != STATE_DIM:
            raise ValueError(f"expert must be [T, {STATE_DIM}], got {_shape(self.expert)}")
        pose = np.asarray(self.pose, dtype=np.float64)
        if pose.shape != (POSE_DIM,):
            raise ValueError(f"pose must be [{POSE_DIM}] (x, y, z, yaw), got {_shape(self.pose)}")
        object.__setattr__(self, "expert", expert)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "time_s", float(self.time_s))
        if self.expert_z is not None:
            expert_z = np.asarray(self.expert_z, dtype=np.float64)
            if expert_z.shape != (expert.shape[0],):
                raise ValueError(
                    f"expert_z must be [T] = [{expert.shape[0]}], got {_shape(self.expert_z)}"
                )
            object.__setattr__(self, "expert_z", expert_z)

    @property
    def horizon_steps(self) -> int:
        """T, the number of expert states."""
        return int(self.expert.shape[0])

    @property
    def world_seed(self) -> int | None:
        """The seed of a simulated sample's world; None for other sources."""
        parsed = parse_sim_source(self.source)
        return None if parsed is None else parsed[0]

    @property
    def run_index(self) -> int | None:
        """The expert run of a simulated sample within its world; None for other sources."""
        parsed = parse_sim_source(self.source)
        return None if parsed is None else parsed[1]

    def to_json(self) -> dict[str, Any]:
        """The info as plain JSON (arrays as nested lists, the grid as origin, resolution, shape);
        ``from_json`` reads it back exactly (float64 survives JSON's repr round trip)."""
        return {
            "sample_id": self.sample_id,
            "source": self.source,
            "time_s": self.time_s,
            "grid": {
                "origin": list(self.grid.origin),
                "resolution": self.grid.resolution,
                "shape": list(self.grid.shape),
            },
            "pose": self.pose.tolist(),
            "expert": self.expert.tolist(),
            "expert_z": None if self.expert_z is None else self.expert_z.tolist(),
        }

    @classmethod
    def from_json(cls, data: Any) -> SampleInfo:
        """Parse ``to_json``'s object; ValueError naming a missing or bad field."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a sample info must be a JSON object, got {type(data).__name__}")
        missing = [
            k for k in ("sample_id", "source", "time_s", "grid", "pose", "expert") if k not in data
        ]
        if missing:
            raise ValueError(f"the sample info lacks the fields {missing}")
        grid = data["grid"]
        if not isinstance(grid, Mapping) or {"origin", "resolution", "shape"} - set(grid):
            raise ValueError(f"grid must be an object with origin, resolution, shape; got {grid!r}")
        time_s = float(data["time_s"])
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite [s], got {data['time_s']!r}")
        return cls(
            sample_id=str(data["sample_id"]),
            source=str(data["source"]),
            time_s=time_s,
            grid=GridSpec(
                origin=tuple(grid["origin"]),
                resolution=grid["resolution"],
                shape=tuple(grid["shape"]),
            ),
            pose=np.asarray(data["pose"], dtype=np.float64),
            expert=np.asarray(data["expert"], dtype=np.float64),
            expert_z=None
            if data.get("expert_z") is None
            else np.asarray(data["expert_z"], dtype=np.float64),
        )


@dataclass(frozen=True, eq=False)
class DrivingItem(_KeyView):
    """One item of ``DrivingDataset``: a feature map, the expert's driving after it and, for
    evaluation, the hidden truth over the map's cells. Arrays are torch tensors (numpy arrays
    given are wrapped without a copy).

    Only ``features``, ``expert`` and ``grid`` are needed to train (a hand-built item may leave
    the rest at their defaults); the dataset fills every field it has.
    """

    features: torch.Tensor
    """float32 [C, nx, ny] feature layers, indexed [layer, ix, iy] (standardized and clipped
    unless the dataset was opened with normalize=False)."""
    expert: torch.Tensor
    """float64 [T, 5] expert states (x [m], y [m], yaw [rad], v [m/s], delta [rad]), world
    frame, one every ``Manifest.dt_s`` seconds."""
    grid: GridSpec
    """The map's cells (world frame); ``grid.shape == features.shape[1:]``."""
    sample_id: str | None = None
    """Unique id within its split (the file stem); None for a hand-built item."""
    source: str | None = None
    """Where it came from (``sim:world=<seed>:run=<run>``, a bag name); None if unknown."""
    time_s: float | None = None
    """Time of the map within its source [s]; None if unknown."""
    pose: torch.Tensor | None = None
    """float64 [4] vehicle (x [m], y [m], z [m], yaw [rad]) when the map was made, or None."""
    expert_z: torch.Tensor | None = None
    """float64 [T] ground height under each expert state [m, world z], or None."""
    truth_cost: torch.Tensor | None = None
    """float32 [nx, ny] hidden true traversal cost per cell; None unless read with truth."""
    truth_lethal: torch.Tensor | None = None
    """bool [nx, ny]: cells the vehicle must never enter; None unless read with truth."""
    truth_terrain: torch.Tensor | None = None
    """uint8 [nx, ny] terrain class ids (``riskmap.sim.config``); None where not stored."""

    def __post_init__(self) -> None:
        if not isinstance(self.grid, GridSpec):
            raise ValueError(f"grid must be a GridSpec, got {type(self.grid).__name__}")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                object.__setattr__(self, f.name, torch.from_numpy(value))
        features, expert = self.features, self.expert
        if not isinstance(features, torch.Tensor) or features.ndim != 3:
            raise ValueError(f"features must be a tensor [C, nx, ny], got {_shape(features)}")
        if tuple(features.shape[1:]) != self.grid.shape:
            raise ValueError(
                f"features are over {tuple(features.shape[1:])} cells but grid.shape is "
                f"{self.grid.shape}; they must agree"
            )
        if not isinstance(expert, torch.Tensor) or expert.ndim != 2 or expert.shape[1] != STATE_DIM:
            raise ValueError(
                f"expert must be a tensor [T, {STATE_DIM}] (x, y, yaw, v, delta), got "
                f"{_shape(expert)}"
            )
        if self.pose is not None and tuple(self.pose.shape) != (POSE_DIM,):
            raise ValueError(f"pose must be [{POSE_DIM}] (x, y, z, yaw), got {_shape(self.pose)}")
        if self.expert_z is not None and tuple(self.expert_z.shape) != (expert.shape[0],):
            raise ValueError(
                f"expert_z must be [T] = [{expert.shape[0]}], got {_shape(self.expert_z)}"
            )
        for name in ("truth_cost", "truth_lethal", "truth_terrain"):
            value = getattr(self, name)
            if value is not None and tuple(value.shape) != self.grid.shape:
                raise ValueError(
                    f"{name} must be over the grid's {self.grid.shape} cells, got {_shape(value)}"
                )

    @property
    def horizon_steps(self) -> int:
        """T, the number of expert states."""
        return int(self.expert.shape[0])

    @property
    def has_truth(self) -> bool:
        """Whether the item holds its hidden truth (``truth_cost`` and ``truth_lethal``)."""
        return self.truth_cost is not None and self.truth_lethal is not None

    @property
    def world_seed(self) -> int | None:
        """The seed of a simulated sample's world; None for other (or unknown) sources."""
        parsed = None if self.source is None else parse_sim_source(self.source)
        return None if parsed is None else parsed[0]

    def replace(self, **changes: Any) -> DrivingItem:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)


def as_item(item: DrivingItem | Mapping[str, Any]) -> DrivingItem:
    """``item`` as a ``DrivingItem``: itself, or one built from a dict with the field names as
    keys (``features``, ``expert``, ``grid`` at least). ValueError naming unknown or missing
    keys."""
    if isinstance(item, DrivingItem):
        return item
    if not isinstance(item, Mapping):
        raise ValueError(
            f"a sample must be a DrivingItem or a dict of its fields, got {type(item).__name__}"
        )
    known = {f.name for f in fields(DrivingItem)}
    unknown = sorted(set(item) - known)
    if unknown:
        raise ValueError(f"unknown DrivingItem fields {unknown}; fields are {sorted(known)}")
    missing = [k for k in ("features", "expert", "grid") if k not in item]
    if missing:
        raise ValueError(f"a sample needs the fields {missing} (features, expert, grid)")
    values: dict[str, Any] = {
        k: torch.as_tensor(v) if isinstance(v, np.ndarray | list) else v for k, v in item.items()
    }
    return DrivingItem(**values)
