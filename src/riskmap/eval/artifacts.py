"""What the report's figures need, as files: the stages that compute write them, ``riskmap.report``
reads them and draws.

Each record is a pair of files beside each other, ``STEM.npz`` (the arrays) and ``STEM.json``
(the scalars, names and the resolved config they were made with), both written atomically; the
JSON is written last, so a record whose JSON is there is whole. This module holds no computing
code (that is ``riskmap.eval.scene``) and imports no planner, simulator, mapper or network.

- ``Site``: a world from above (terrain class and lethal hazards per cell), drawn under routes.
- ``OfflineScene``: one test scene of a learned run: its costmaps at each nu with MPPI's plan on
  each, the occupancy and oracle costmaps with theirs, the feature layers and truth shown beside
  them, the ensemble members, and the mean cost over test maps per nu (the CVaR sweep).
- ``CourseScene``: where the routes of one course part: the feature map the reference drive built
  there and every drive's costmap on it (the paper's Fig. 4).
- ``expert_runs``: the expert's driven states per run of a simulated split's first world.

File names: ``RUN/scene.{npz,json}`` (``OFFLINE_SCENE_STEM``), ``NAV/site_course<seed>.*`` and
``NAV/scene_course<seed>.*`` (``site_stem``, ``course_scene_stem``), ``TRAIN/expert_site.*``
(``EXPERT_SITE_STEM``).
"""

from __future__ import annotations

import io
import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.io import write_atomic, write_json_atomic

ARTIFACT_FORMAT = 1
"""Version of the records this module writes."""
OFFLINE_SCENE_STEM = "scene"
"""A run's offline scene: RUN/scene.npz and RUN/scene.json."""
EXPERT_SITE_STEM = "expert_site"
"""The site of a simulated training split's first world: TRAIN/expert_site.{npz,json}."""


def site_stem(folder: str | Path, course_seed: int) -> Path:
    """``folder/site_course<seed>``: the site of a course's world."""
    return Path(folder) / f"site_course{course_seed}"


def course_scene_stem(folder: str | Path, course_seed: int) -> Path:
    """``folder/scene_course<seed>``: where the routes of a course part."""
    return Path(folder) / f"scene_course{course_seed}"


def write_record(stem: str | Path, kind: str, arrays: dict[str, np.ndarray], meta: Any) -> Path:
    """Write ``stem.npz`` (arrays, compressed) then ``stem.json`` ({format, kind, arrays, meta});
    returns the JSON path. The folder is made if missing."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    np.savez_compressed(buffer, **named)
    data = buffer.getvalue()
    write_atomic(stem.with_suffix(".npz"), lambda f: f.write(data))
    header = {"format": ARTIFACT_FORMAT, "kind": kind, "arrays": sorted(arrays), "meta": meta}
    write_json_atomic(stem.with_suffix(".json"), header)
    return stem.with_suffix(".json")


def read_record(stem: str | Path, kind: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays, meta) of the record ``write_record`` wrote at stem; ValueError naming the file
    when it is missing, damaged, of another kind or format, or lacks an array."""
    stem = Path(stem)
    path = stem.with_suffix(".json")
    try:
        header = json.loads(path.read_text(encoding="utf-8"))
        with np.load(stem.with_suffix(".npz"), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as error:
        raise ValueError(f"cannot read the {kind} record {path}: {error}") from error
    if not isinstance(header, dict) or header.get("kind") != kind:
        raise ValueError(f"{path} is not a {kind} record (kind {header.get('kind')!r})")
    if header.get("format") != ARTIFACT_FORMAT:
        raise ValueError(
            f"{path} has format {header.get('format')!r}; this riskmap reads {ARTIFACT_FORMAT} "
            "(rerun the stage that wrote it)"
        )
    missing = sorted(set(header.get("arrays", [])) - set(arrays))
    if missing:
        raise ValueError(f"{stem.with_suffix('.npz')} lacks arrays {missing}")
    return arrays, dict(header.get("meta", {}))


def exists(stem: str | Path) -> bool:
    """Whether the record at stem is whole (both files there)."""
    stem = Path(stem)
    return stem.with_suffix(".json").is_file() and stem.with_suffix(".npz").is_file()


@dataclass(frozen=True, eq=False)
class Site:
    """A world from above, on its own grid."""

    classes: np.ndarray
    """uint8 [nx, ny] terrain class id per world cell (``class_names`` order)."""
    hazards: np.ndarray
    """bool [nx, ny] cells of a lethal hazard (trunk, rock, slope), no footprint grown."""
    extent: tuple[float, float, float, float]
    """(x0, x1, y0, y1) [m] of the grid's outer edges."""
    class_names: tuple[str, ...]
    """Name of each class id (dirt, trail, ...)."""
    world_seed: int
    """The world's seed."""

    def __post_init__(self) -> None:
        if self.classes.ndim != 2 or self.hazards.shape != self.classes.shape:
            raise ValueError(
                f"classes and hazards must be [nx, ny] of one shape, got {self.classes.shape} "
                f"and {self.hazards.shape}"
            )

    def save(self, stem: str | Path) -> Path:
        arrays = {"classes": self.classes.astype(np.uint8), "hazards": self.hazards.astype(bool)}
        meta = {
            "extent_m": list(self.extent),
            "class_names": list(self.class_names),
            "world_seed": self.world_seed,
        }
        return write_record(stem, "site", arrays, meta)

    @classmethod
    def load(cls, stem: str | Path) -> Site:
        arrays, meta = read_record(stem, "site")
        x0, x1, y0, y1 = (float(v) for v in meta["extent_m"])
        return cls(
            classes=arrays["classes"],
            hazards=arrays["hazards"].astype(bool),
            extent=(x0, x1, y0, y1),
            class_names=tuple(meta["class_names"]),
            world_seed=int(meta["world_seed"]),
        )


@dataclass(frozen=True, eq=False)
class OfflineScene:
    """One test scene of a learned run, as the report's costmap figures show it. Every map is
    [nx, ny] on the sample's grid in its map frame (origin (0, 0), ``size_m``); every plan and the
    expert are xy [T, 2] [m] in that frame."""

    run: str
    """The run's folder name."""
    sample_id: str
    """The test sample shown (the one whose expert turns the most)."""
    size_m: tuple[float, float]
    """The map's side lengths [m]."""
    resolution_m: float
    """Cell size [m/cell]."""
    layers: dict[str, np.ndarray]
    """Feature layers shown beside the costmaps, by name (height_high, diff, terrain) [m]."""
    expert_xy: np.ndarray
    """[T, 2] the expert's path [m]."""
    truth_cost: np.ndarray
    """[nx, ny] the hidden true cost."""
    truth_terrain: np.ndarray | None
    """uint8 [nx, ny] terrain class per cell, or None (a split made before truth had it)."""
    baselines: dict[str, tuple[np.ndarray, np.ndarray]]
    """name (occupancy, oracle) -> (costmap [nx, ny], MPPI plan on it [T, 2])."""
    nus: tuple[float, ...]
    """R risk levels of ``costmaps``."""
    costmaps: np.ndarray
    """[R, nx, ny] the run's fused costmap at each nu."""
    plans: np.ndarray
    """[R, T, 2] MPPI's plan on each costmap [m]."""
    members: np.ndarray
    """[E, nx, ny] the ensemble's anchored member costmaps on this scene."""
    sweep_nus: np.ndarray
    """[S] risk levels of the CVaR sweep."""
    sweep_means: np.ndarray
    """[S] mean cost of the fused costmap over the first ``sweep_samples`` test maps, per nu."""
    sweep_samples: int
    """Test maps the sweep averages over."""
    terrain_names: dict[int, str] = field(default_factory=dict)
    """Name of each terrain class id (the novel and outside ids included)."""
    novel_class: int = -1
    """The id of the novel terrain class (named "(novel)" in the legend)."""
    config: dict[str, Any] = field(default_factory=dict)
    """The resolved settings the scene was made with (MPPI, occupancy, horizon, test split)."""

    def save(self, stem: str | Path) -> Path:
        arrays: dict[str, np.ndarray] = {
            "expert_xy": self.expert_xy,
            "truth_cost": self.truth_cost,
            "costmaps": self.costmaps,
            "plans": self.plans,
            "members": self.members,
            "sweep_nus": self.sweep_nus,
            "sweep_means": self.sweep_means,
            **{f"layer_{k}": v for k, v in self.layers.items()},
        }
        for name, (costmap, plan) in self.baselines.items():
            arrays[f"baseline_{name}"], arrays[f"baseline_{name}_plan"] = costmap, plan
        if self.truth_terrain is not None:
            arrays["truth_terrain"] = self.truth_terrain
        meta = {
            "run": self.run,
            "sample_id": self.sample_id,
            "size_m": list(self.size_m),
            "resolution_m": self.resolution_m,
            "layers": list(self.layers),
            "baselines": list(self.baselines),
            "nus": list(self.nus),
            "sweep_samples": self.sweep_samples,
            "terrain_names": {str(k): v for k, v in self.terrain_names.items()},
            "novel_class": self.novel_class,
            "config": self.config,
        }
        return write_record(stem, "offline_scene", arrays, meta)

    @classmethod
    def load(cls, stem: str | Path) -> OfflineScene:
        a, meta = read_record(stem, "offline_scene")
        width, height = (float(v) for v in meta["size_m"])
        return cls(
            run=str(meta["run"]),
            sample_id=str(meta["sample_id"]),
            size_m=(width, height),
            resolution_m=float(meta["resolution_m"]),
            layers={k: a[f"layer_{k}"] for k in meta["layers"]},
            expert_xy=a["expert_xy"],
            truth_cost=a["truth_cost"],
            truth_terrain=a.get("truth_terrain"),
            baselines={k: (a[f"baseline_{k}"], a[f"baseline_{k}_plan"]) for k in meta["baselines"]},
            nus=tuple(float(v) for v in meta["nus"]),
            costmaps=a["costmaps"],
            plans=a["plans"],
            members=a["members"],
            sweep_nus=a["sweep_nus"],
            sweep_means=a["sweep_means"],
            sweep_samples=int(meta["sweep_samples"]),
            terrain_names={int(k): str(v) for k, v in meta.get("terrain_names", {}).items()},
            novel_class=int(meta.get("novel_class", -1)),
            config=dict(meta.get("config", {})),
        )


@dataclass(frozen=True, eq=False)
class CourseScene:
    """Where the routes of one course part, and each drive's costmap there."""

    world_seed: int
    """The course's world seed."""
    centre: tuple[float, float]
    """xy [m] on the reference drive's route where the other routes lie farthest from it."""
    drives: tuple[str, ...]
    """D result file names (nav_*.json in the scene's folder), in the order of ``costmaps``."""
    reference: int
    """Index in ``drives`` of the drive whose scans built the map (IRL at CVaR 0 if present)."""
    extent: tuple[float, float, float, float]
    """(x0, x1, y0, y1) [m] of the map's grid, world frame."""
    features: np.ndarray
    """float32 [C, nx, ny] the feature map there (``feature_names`` order)."""
    feature_names: tuple[str, ...]
    """C layer names."""
    costmaps: np.ndarray
    """float32 [D, nx, ny] each drive's costmap of ``features`` at its own nu."""
    config: dict[str, Any] = field(default_factory=dict)
    """The reference drive's resolved navigation config the map was built with."""

    def save(self, stem: str | Path) -> Path:
        arrays = {
            "centre": np.asarray(self.centre, np.float64),
            "features": self.features,
            "costmaps": self.costmaps,
        }
        meta = {
            "world_seed": self.world_seed,
            "drives": list(self.drives),
            "reference": self.reference,
            "extent_m": list(self.extent),
            "feature_names": list(self.feature_names),
            "config": self.config,
        }
        return write_record(stem, "course_scene", arrays, meta)

    @classmethod
    def load(cls, stem: str | Path) -> CourseScene:
        a, meta = read_record(stem, "course_scene")
        x0, x1, y0, y1 = (float(v) for v in meta["extent_m"])
        cx, cy = (float(v) for v in a["centre"])
        return cls(
            world_seed=int(meta["world_seed"]),
            centre=(cx, cy),
            drives=tuple(meta["drives"]),
            reference=int(meta["reference"]),
            extent=(x0, x1, y0, y1),
            features=a["features"],
            feature_names=tuple(meta["feature_names"]),
            costmaps=a["costmaps"],
            config=dict(meta.get("config", {})),
        )


def expert_runs(split: Any) -> tuple[int, dict[int, np.ndarray]] | None:
    """(world seed, run -> states [N, 5] (x, y, yaw, v, delta) every dt) of the first world of
    ``split`` (a ``DrivingDataset``), or None when its samples are not simulated. A run's states
    are the first second of each of its samples (one second apart, ``riskmap simulate``'s
    default) and the whole window of its last."""
    steps = round(1.0 / split.manifest.dt_s)  # states per second
    parts: dict[int, list[tuple[float, np.ndarray]]] = defaultdict(list)
    seed = None
    for info in split.infos():
        world, run = info.world_seed, info.run_index
        if world is None or run is None:
            return None
        seed = world if seed is None else seed
        if world == seed:
            parts[run].append((float(info.time_s), np.asarray(info.expert)))
    if seed is None:
        return None
    runs = {}
    for run, samples in parts.items():
        windows = [states for _, states in sorted(samples, key=lambda x: x[0])]
        runs[run] = np.vstack([w[:steps] for w in windows[:-1]] + [windows[-1]])
    return seed, runs
