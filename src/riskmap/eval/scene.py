"""The artifacts a figure needs, computed where the stages compute (``riskmap.eval.artifacts``
holds the records and their files; ``riskmap.report`` only reads and draws them).

- ``site_of(world)``: a world's classes and lethal hazards, drawn under routes.
- ``offline_scene(run, test, mppi_config)``: a learned run's costmaps at each nu on the test
  scene whose expert turns the most, MPPI's plan on each, the occupancy and oracle costmaps with
  theirs, the ensemble members, and the CVaR sweep (``riskmap evaluate --run`` writes it into the
  run: ``write_offline_scene``).
- ``course_scene(folder, world)``: where the routes of a course part, the feature map the
  reference drive built there (from scans at its logged states, with the navigation config it
  saved) and every drive's costmap on it (``riskmap navigate`` writes it after each drive, with
  the course's site: ``write_course_artifacts``).
- ``expert_site(split, world_config)``: the site of a simulated split's first world (``riskmap
  dataset stats`` writes it into the split: ``write_expert_site``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree

from riskmap.costmaps.run_folder import RunFolder
from riskmap.eval.artifacts import (
    EXPERT_SITE_STEM,
    OFFLINE_SCENE_STEM,
    CourseScene,
    OfflineScene,
    Site,
    course_scene_stem,
    expert_runs,
    site_stem,
)
from riskmap.eval.nav_config import NavigationConfig
from riskmap.eval.nav_results import NavigationResult, read_result
from riskmap.sim.config import CLASS_NAMES

SCENE_NUS: tuple[float, ...] = (-0.9, 0.0, 0.9)
"""Risk levels of the offline scene's costmaps."""
SWEEP_NUS: tuple[float, ...] = tuple(float(v) for v in np.linspace(-0.9, 0.9, 7))
"""Risk levels of the CVaR sweep."""
SWEEP_SAMPLES = 8
"""Test maps the CVaR sweep averages over (the first ones)."""
SCENE_LAYERS: tuple[str, ...] = ("height_high", "diff", "terrain")
"""Feature layers the offline scene keeps for its figure."""
DIVERGENCE_CAP_M = 20.0
"""``divergence_point`` caps each route-to-route distance here [m] (a route that skipped a stretch
by tele-operation does not dominate)."""
SCAN_STRIDE_STATES = 2
"""``scene_features`` scans every this many logged states (0.1 s apart: every 0.2 s)."""


def site_of(world: Any) -> Site:
    """The world's terrain classes and lethal hazard cells (no footprint) on its own grid."""
    from riskmap.eval.course import NONE, hazard_map

    hazards = hazard_map(world, 0.0).kind != NONE
    x0, x1, y0, y1 = (float(v) for v in world.extent)
    return Site(
        classes=np.asarray(world.classes, dtype=np.uint8),
        hazards=np.asarray(hazards, dtype=bool),
        extent=(x0, x1, y0, y1),
        class_names=CLASS_NAMES,
        world_seed=int(world.seed),
    )


def most_curved(data: Any) -> int:
    """Index of the sample of ``data`` whose expert turns the most (the most telling scene)."""
    best, best_turn = 0, -math.inf
    for i, info in enumerate(data.infos()):
        yaw = np.unwrap(np.asarray(info["expert"])[:, 2])
        turn = float(np.abs(np.diff(yaw)).sum())
        if turn > best_turn:
            best, best_turn = i, turn
    return best


def offline_scene(run: str | Path, test: str | Path, mppi_config: Any) -> OfflineScene:
    """The offline scene of the learned run folder ``run`` on the test split ``test`` (with
    truth), planned with ``mppi_config`` at the split's horizon, MPPI seed 0."""
    from riskmap.costmaps.costmapper import OccupancyCostmapper, OracleCostmapper, load_learned
    from riskmap.data.dataset import DrivingDataset
    from riskmap.irl.trainer import local_problems
    from riskmap.mapping.features import FEATURE_INDEX
    from riskmap.mppi import MPPI
    from riskmap.sim.config import NOVEL_CLASS, terrain_class_names
    from riskmap.sim.novel import OUTSIDE_ID

    run = Path(run)
    data = DrivingDataset(test, normalize=False, with_truth=True)
    item = data[most_curved(data)]
    features = torch.as_tensor(item["features"])[None]  # [1, C, nx, ny]
    truth = torch.as_tensor(item["truth_cost"])[None]  # [1, nx, ny]
    grid, x0, goal, expert = local_problems([item])
    config = mppi_config.with_(horizon=data.manifest.horizon_steps)
    solver = MPPI(config, seed=0)
    mapper = load_learned(RunFolder(run).checkpoint)

    def plan_on(costmap: torch.Tensor) -> np.ndarray:
        return np.asarray(solver.solve(x0, goal, costmap, grid, seed=0).best_trajectory[0, :, :2])

    with torch.no_grad():
        occupancy_mapper = OccupancyCostmapper()
        occupancy = occupancy_mapper.costmap(features)
        oracle = OracleCostmapper(truth).costmap(features)
        costmaps = [mapper.costmap(features, nu) for nu in SCENE_NUS]
        members = mapper.net(mapper.stats.apply(features))[0].numpy()  # [E, nx, ny]
        count = min(len(data), SWEEP_SAMPLES)
        sweep = [
            float(
                np.mean(
                    [
                        float(mapper.costmap(torch.as_tensor(data[i]["features"])[None], nu).mean())
                        for i in range(count)
                    ]
                )
            )
            for nu in SWEEP_NUS
        ]
    terrain = item.get("truth_terrain")
    names = {int(k): str(v) for k, v in terrain_class_names().items()}
    names.setdefault(OUTSIDE_ID, "outside")
    return OfflineScene(
        run=run.name,
        sample_id=str(item["sample_id"]),
        size_m=(float(grid.size_m[0]), float(grid.size_m[1])),
        resolution_m=float(grid.resolution),
        layers={k: features[0, FEATURE_INDEX[k]].numpy() for k in SCENE_LAYERS},
        expert_xy=expert[0, :, :2].numpy(),
        truth_cost=np.asarray(item["truth_cost"], dtype=np.float32),
        truth_terrain=None if terrain is None else np.asarray(terrain, dtype=np.uint8),
        baselines={
            "occupancy": (occupancy[0].numpy(), plan_on(occupancy)),
            "oracle": (oracle[0].numpy(), plan_on(oracle)),
        },
        nus=SCENE_NUS,
        costmaps=np.stack([c[0].numpy() for c in costmaps]),
        plans=np.stack([plan_on(c) for c in costmaps]),
        members=np.asarray(members, dtype=np.float32),
        sweep_nus=np.asarray(SWEEP_NUS),
        sweep_means=np.asarray(sweep),
        sweep_samples=count,
        terrain_names=names,
        novel_class=int(NOVEL_CLASS),
        config={
            "mppi": _plain(asdict(config)),
            "occupancy": _plain(asdict(occupancy_mapper.config)),
            "test": str(Path(test)),
            "checkpoint": str(RunFolder(run).checkpoint),
        },
    )


def write_offline_scene(run: str | Path, test: str | Path, mppi_config: Any) -> Path:
    """``offline_scene`` written into the run (RUN/scene.{npz,json}); returns the JSON path."""
    return offline_scene(run, test, mppi_config).save(Path(run) / OFFLINE_SCENE_STEM)


def divergence_point(results: Sequence[NavigationResult], reference: int = 0) -> np.ndarray:
    """xy [2] [m] on result ``reference``'s route where the other routes lie farthest from it:
    per point, the mean over the others of the distance to their nearest point (each capped at
    ``DIVERGENCE_CAP_M``); the point with the largest mean."""
    ref = results[reference].xy
    others = [r.xy for k, r in enumerate(results) if k != reference and len(r.xy)]
    if not others or not len(ref):
        return ref[len(ref) // 2] if len(ref) else np.zeros(2)
    gaps = np.mean([np.minimum(cKDTree(o).query(ref)[0], DIVERGENCE_CAP_M) for o in others], axis=0)
    return np.asarray(ref[int(np.argmax(gaps))])


def scene_features(
    world: Any, result: NavigationResult, centre: np.ndarray, config: NavigationConfig
) -> Any:
    """The feature map the vehicle of ``result`` built at its closest point to ``centre``: the
    navigation config's mapper over scans at its logged states of the second before."""
    from riskmap.mapping.rolling import RollingMapper
    from riskmap.sim.lidar import Lidar

    xy = result.xy
    k = int(np.argmin(np.linalg.norm(xy - centre, axis=1)))
    first = max(0, k - SCAN_STRIDE_STATES * (config.n_scans - 1))
    x, y, yaw = (result.column(c) for c in ("x", "y", "yaw"))
    picked = range(first, k + 1, SCAN_STRIDE_STATES)
    lidar = Lidar(config.lidar)
    mapper = RollingMapper(config.map, n_scans=len(picked), skip=1)
    pose = (x[k], y[k], float(world.height_at(np.array([x[k], y[k]]))), yaw[k])
    for index, j in enumerate(picked):
        mapper.add(lidar.scan(world, (x[j], y[j], None, yaw[j]), index=index).points, pose)
    return mapper.features()


def course_drives(folder: str | Path, course_seed: int) -> list[tuple[str, NavigationResult]]:
    """(file name, result) of every drive of course ``course_seed`` in ``folder``, in Table III's
    order (zero, occupancy, occupancy_fixed, learned by nu, oracle)."""
    from riskmap.eval.nav_table import method_order

    drives = []
    for path in sorted(Path(folder).glob(f"nav_*_course{course_seed}.json")):
        result = read_result(path)
        if result.course.world_seed == course_seed:
            drives.append((path.name, result))
    drives.sort(key=lambda d: method_order({"method": d[1].method, "nu": d[1].nu}))
    return drives


def course_scene(folder: str | Path, world: Any) -> CourseScene | None:
    """Where the drives in ``folder`` of the course in ``world`` part; None without a drive.
    The map is built as the reference drive (IRL at CVaR 0 if present, else the first) built
    it, with the navigation config that drive saved; each drive's costmapper is rebuilt from its
    saved settings (the occupancy config, the run's checkpoint)."""
    drives = course_drives(folder, int(world.seed))
    if not drives:
        return None
    results = [r for _, r in drives]
    reference = next((k for k, r in enumerate(results) if r.method == "learned" and r.nu == 0.0), 0)
    centre = divergence_point(results, reference)
    saved = results[reference].settings.get("config")
    config = NavigationConfig.from_json(saved) if saved is not None else NavigationConfig.default()
    features = scene_features(world, results[reference], centre, config)
    raw = torch.from_numpy(np.ascontiguousarray(features.data[None], dtype=np.float32))
    learned: dict[Path, Any] = {}
    costmaps = []
    for result in results:
        mapper = _costmapper_of(result, world, features.grid, Path(folder), learned)
        with torch.no_grad():
            costmap = mapper.costmap(raw, float(result.nu))
        costmaps.append(np.asarray(costmap[0].numpy(), dtype=np.float32))
    x0, x1, y0, y1 = (float(v) for v in features.grid.extent)
    return CourseScene(
        world_seed=int(world.seed),
        centre=(float(centre[0]), float(centre[1])),
        drives=tuple(name for name, _ in drives),
        reference=reference,
        extent=(x0, x1, y0, y1),
        features=np.asarray(features.data, dtype=np.float32),
        feature_names=tuple(features.names),
        costmaps=np.stack(costmaps),
        config=_plain(asdict(config)),
    )


def write_course_artifacts(folder: str | Path, world: Any, site: Site | None = None) -> Path:
    """The course's site and, from the drives now in ``folder``, its scene where the routes
    part (``NAV/site_course<seed>``, ``NAV/scene_course<seed>``); returns the site's JSON."""
    seed = int(world.seed)
    path = (site if site is not None else site_of(world)).save(site_stem(folder, seed))
    scene = course_scene(folder, world)
    if scene is not None:
        scene.save(course_scene_stem(folder, seed))
    return path


def expert_site(split: Any, world_config: Any) -> Site | None:
    """The site of the first world of the simulated ``split`` (a ``DrivingDataset``) generated
    with ``world_config``; None when the split is not simulated."""
    from riskmap.sim.world import World

    found = expert_runs(split)
    if found is None:
        return None
    return site_of(World.generate(found[0], world_config))


def write_expert_site(split_dir: str | Path) -> Path | None:
    """``expert_site`` of the split folder (its world config the one its manifest saved, else its
    preset's), written as SPLIT/expert_site.{npz,json}; None (nothing written) for a split
    without one."""
    from riskmap.data.dataset import DrivingDataset
    from riskmap.eval.nav_config import dataclass_from_json
    from riskmap.sim.config import WorldConfig

    split = DrivingDataset(split_dir, normalize=False)
    settings = split.manifest.settings if isinstance(split.manifest.settings, dict) else {}
    world = settings.get("simulation", {}).get("world")
    if isinstance(world, dict):  # the resolved config the split was simulated with
        config = dataclass_from_json(WorldConfig, world, "manifest settings.simulation.world")
    elif settings.get("preset") is not None:
        config = WorldConfig.from_preset(str(settings["preset"]))
    else:
        return None
    site = expert_site(split, config)
    return None if site is None else site.save(Path(split_dir) / EXPERT_SITE_STEM)


def _costmapper_of(
    result: NavigationResult, world: Any, grid: Any, folder: Path, cache: dict[Path, Any]
) -> Any:
    """The costmapper of a drive, from its saved settings (the oracle holds the world's truth)."""
    from riskmap.costmaps.costmapper import (
        OccupancyCostmapper,
        OracleCostmapper,
        ZeroCostmapper,
        load_learned,
    )
    from riskmap.costmaps.occupancy import OccupancyConfig

    settings = result.settings
    if result.method in ("occupancy", "occupancy_fixed"):
        return OccupancyCostmapper(OccupancyConfig(**settings["occupancy"]))
    if result.method == "oracle":
        return OracleCostmapper(torch.from_numpy(world.truth(grid)[0][None]))
    if result.method == "zero":
        return ZeroCostmapper()
    run = _run_folder(folder, Path(settings["run"]))
    if run not in cache:
        cache[run] = load_learned(RunFolder(run).checkpoint)
    return cache[run]


def _run_folder(folder: Path, recorded: Path) -> Path:
    """The run a drive recorded, or the run of that name under the navigation folder's
    ``../runs`` (a moved pipeline folder)."""
    moved = folder.parent / "runs" / recorded.name
    return recorded if RunFolder(recorded).checkpoint.exists() or not moved.is_dir() else moved


def _plain(value: Any) -> Any:
    """value as JSON-ready built-ins (tuples to lists)."""
    import json

    return json.loads(json.dumps(value))


__all__ = [
    "DIVERGENCE_CAP_M",
    "SCENE_NUS",
    "SWEEP_NUS",
    "course_drives",
    "course_scene",
    "divergence_point",
    "expert_site",
    "most_curved",
    "offline_scene",
    "scene_features",
    "site_of",
    "write_course_artifacts",
    "write_expert_site",
    "write_offline_scene",
]
