"""What ``riskmap sim render`` draws, computed: a generated world, one lidar scan along a trail,
the mapper's features from a few scans there and the hidden true cost of the same cells
(``riskmap.report.world.plot_world_view`` draws it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from riskmap.mapping import MapConfig, RollingMapper
from riskmap.sim import World
from riskmap.sim.config import CLASS_NAMES, WorldConfig
from riskmap.sim.lidar import Lidar
from riskmap.sim.truth import LETHAL_COST

N_SCANS = 5
"""Scans the mapper aggregates for the feature panels."""
SCAN_SPACING_M = 2.0
"""Distance between consecutive scan poses along the trail [m]."""
TRAIL_POINT_SPACING_M = 0.1
"""Trails are sampled about this far apart [m]."""
SITE_PIXELS = 800
"""The site panel is subsampled to at most this many cells a side."""
NEAR_M = 15.0
"""Radius around the last scan's pose of the tall-grass diff share [m]."""
TALL_DIFF_M = 0.5
"""The diff [m] a tall-grass cell must exceed to count in the share."""


@dataclass(frozen=True, eq=False)
class WorldView:
    """One world, one scan and the map around it, as plain arrays (world frame, metres)."""

    seed: int
    """The world's seed."""
    site_size_m: float
    """Side of the square site [m]."""
    site_extent: tuple[float, float, float, float]
    """(x0, x1, y0, y1) [m] of the site."""
    site_cell_m: float
    """Cell size of ``heights`` and ``classes`` [m] (subsampled)."""
    heights: np.ndarray
    """[sx, sy] terrain height [m], subsampled."""
    classes: np.ndarray
    """[sx, sy] terrain class id, subsampled (``class_names`` order)."""
    trails: tuple[np.ndarray, ...]
    """Each trail's points [M, 2] [m]."""
    tree_xy: np.ndarray
    """[n, 2] trunk positions [m]."""
    canopy_radius_m: np.ndarray
    """[n] canopy radii [m]."""
    rock_xy: np.ndarray
    """[r, 2] rock positions [m]."""
    rock_hidden: np.ndarray
    """bool [r] rocks hidden in tall grass."""
    map_extent: tuple[float, float, float, float]
    """(x0, x1, y0, y1) [m] of the feature map's grid."""
    scan_points: np.ndarray
    """[N, 3] the last scan's points inside the map [m]."""
    scan_total: int
    """Points in the whole last scan."""
    pose: tuple[float, float, float, float]
    """Pose of the last scan (x [m], y [m], z [m], yaw [rad])."""
    map_classes: np.ndarray
    """[nx, ny] terrain class per map cell (0 outside the site)."""
    diff: np.ndarray
    """[nx, ny] the mapper's diff layer [m], NaN where unknown."""
    slope_deg: np.ndarray
    """[nx, ny] the mapper's slope [deg], NaN where unknown."""
    cost: np.ndarray
    """[nx, ny] the hidden true cost."""
    lethal: np.ndarray
    """bool [nx, ny] lethal cells."""
    lethal_cost: float
    """The true cost of a lethal cell."""
    tall_grass_diff_share: float
    """Share of the known tall-grass cells within ``NEAR_M`` whose diff exceeds ``TALL_DIFF_M``."""
    class_names: tuple[str, ...] = CLASS_NAMES
    """Name of each class id."""


def pick_pose(world: Any, radius_m: float = 30.0) -> tuple[np.ndarray, int]:
    """A trail point (and its index on trail 0) with much tall grass within ``radius_m``, at least
    45 m inside the site so the 80 m map fits."""
    line = world.trails[0]
    x0, x1, y0, y1 = world.extent
    margin = 45.0
    step = max(1, len(line) // 60)
    best, best_i = -1.0, len(line) // 2
    centres = world.grid.cell_centers()[::8, ::8]
    tall = world.classes[::8, ::8] == CLASS_NAMES.index("tall_grass")
    for i in range(step * 3, len(line) - step * 3, step):
        x, y = line[i]
        if not (x0 + margin < x < x1 - margin and y0 + margin < y < y1 - margin):
            continue
        near = np.hypot(centres[..., 0] - x, centres[..., 1] - y) < radius_m
        share = float(tall[near].mean()) if near.any() else 0.0
        if share > best:
            best, best_i = share, i
    return line[best_i], best_i


def world_view(seed: int, preset: str = "default") -> WorldView:
    """Generate the world of ``seed`` and ``preset``, scan it along trail 0 and map it."""
    world = World.generate(seed, WorldConfig.from_preset(preset))
    lidar = Lidar()
    mapper = RollingMapper(MapConfig.paper(), n_scans=N_SCANS)
    line = world.trails[0]
    _, i_end = pick_pose(world)
    spacing = max(1, round(SCAN_SPACING_M / TRAIL_POINT_SPACING_M))
    scan = None
    for k in range(N_SCANS):
        i = max(0, i_end - (N_SCANS - 1 - k) * spacing)
        p, q = line[i], line[min(i + 5, len(line) - 1)]
        yaw = float(np.arctan2(q[1] - p[1], q[0] - p[0]))
        scan = lidar.scan(world, (p[0], p[1], None, yaw), k)
        mapper.add(scan.points, scan.pose)
    assert scan is not None
    features = mapper.features()
    grid = features.grid
    cost, lethal = world.truth(grid)
    classes = world.classes_on(grid)
    known = features.known
    diff = np.where(known, features.layer("diff"), np.nan)
    tall = (classes == CLASS_NAMES.index("tall_grass")) & known
    centres = grid.cell_centers()
    near = np.hypot(*(centres - np.asarray(scan.pose[:2])).transpose(2, 0, 1)) < NEAR_M
    share = float(np.mean(diff[tall & near] > TALL_DIFF_M)) if (tall & near).any() else math.nan
    stride = max(1, world.grid.shape[0] // SITE_PIXELS)
    x0, x1, y0, y1 = (float(v) for v in world.extent)
    gx0, gx1, gy0, gy1 = (float(v) for v in grid.extent)
    px, py, pz, pyaw = (float(v) for v in scan.pose)
    return WorldView(
        seed=int(seed),
        site_size_m=float(world.config.extent_m),
        site_extent=(x0, x1, y0, y1),
        site_cell_m=float(stride * world.grid.resolution),
        heights=np.asarray(world.heights[:-1:stride, :-1:stride]),
        classes=np.asarray(world.classes[::stride, ::stride]),
        trails=tuple(np.asarray(t) for t in world.trails),
        tree_xy=np.asarray(world.trees.xy).reshape(-1, 2),
        canopy_radius_m=np.asarray(world.trees.canopy_radius),
        rock_xy=np.asarray(world.rocks.xy).reshape(-1, 2),
        rock_hidden=np.asarray(world.rocks.hidden, dtype=bool),
        map_extent=(gx0, gx1, gy0, gy1),
        scan_points=np.asarray(scan.points[grid.contains(scan.points[:, :2])]),
        scan_total=len(scan),
        pose=(px, py, pz, pyaw),
        map_classes=np.where(classes < 0, 0, classes),
        diff=diff,
        slope_deg=np.degrees(np.arctan(np.where(known, features.layer("slope"), np.nan))),
        cost=np.asarray(cost),
        lethal=np.asarray(lethal, dtype=bool),
        lethal_cost=float(LETHAL_COST),
        tall_grass_diff_share=share,
    )
