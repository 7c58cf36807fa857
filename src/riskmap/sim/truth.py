"""The hidden ground truth: a true traversal cost and a lethal mask on any ``GridSpec``.

Never given to the learner; datasets store it beside their features to score a costmap.

Cost table (dimensionless, per cell; the cost of driving across the cell):

=================  ==============================================================================
term               value
=================  ==============================================================================
trail              0.0 (cleared and levelled)
dirt (open)        0.15
low grass          0.30
tall grass         ``tall_grass_cost[0] + (tall_grass_cost[1] - tall_grass_cost[0]) * risk``
                   (default 0.3 to 2.0; risk in [0, 1] is the world's hidden per-cell field, only
                   partly visible in the grass's height and density; mean about 1.15)
bush               4.0 (passable, but it scratches, hides the ground and slows the vehicle)
rubble             1.8 (``--world novel`` test worlds only: ``riskmap.sim.novel``; its slope
                   term is the ground's beneath the stones, ``RubbleWorld.truth``)
+ slope            ``SLOPE_COST * (slope / SLOPE_LIMIT_RAD)^2`` (slope [rad] over
                   ``SLOPE_BASELINE_M``; +3 just below the limit): low ground can still be risky
+ near a rock      ``ROCK_NEAR_COST`` within ``ROCK_NEAR_M`` of a rock's lethal footprint
lethal             ``LETHAL_COST`` (10): trunks, rocks taller than the vehicle's clearance,
                   slopes steeper than ``SLOPE_LIMIT_RAD``, and cells outside the site (its fence)
=================  ==============================================================================

The non-lethal terms add up to at most 4 + 3 + 1 = 8 < LETHAL_COST, so ``cost == LETHAL_COST``
exactly on the lethal mask. Canopies cost nothing (the vehicle drives under them).

Sampling onto a grid: the class and the risk are those of the world cell under each grid cell's
centre; the slope is the terrain gradient at the centre by central differences over
SLOPE_BASELINE_M; a trunk or a rock is lethal in every grid cell its disc (the trunk's radius, the
rock's ``lethal_radius``) overlaps, so a coarse grid never loses a trunk between its centres.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from riskmap.grid import GridSpec
from riskmap.sim import config as cfg

if TYPE_CHECKING:
    from riskmap.sim.world import World

CLASS_COST: dict[int, float] = {
    cfg.DIRT: 0.15,
    cfg.TRAIL: 0.0,
    cfg.LOW_GRASS: 0.30,
    cfg.TALL_GRASS: 0.0,  # set per cell from the hidden risk
    cfg.BUSH: 4.0,
    cfg.RUBBLE: 1.8,  # riskmap.sim.novel.RUBBLE_COST; only in --world novel test worlds
}
"""Base cost per terrain class (tall grass: see the table in the module docstring). The contrast
between classes is large against the expert's price of a metre (``ExpertConfig.length_cost``), so
the terrain, not the distance, decides its path within a window (realism traded for signal: a
human driver's taste is milder and noisier; see the README's simulator section)."""
SLOPE_COST = 3.0
"""Slope cost just below the slope limit (it grows as (slope / limit)^2)."""
ROCK_NEAR_M = 1.0
"""Reach of a rock's extra cost beyond its lethal footprint [m]."""
ROCK_NEAR_COST = 1.0
"""Extra cost of cells near a rock (a wheel may still climb it)."""
LETHAL_COST = 10.0
"""The cost of a lethal cell; above every non-lethal cost."""


def true_cost(world: World, grid: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """True cost and lethal mask of ``world`` on ``grid``'s cells.

    Returns (cost float32 [nx, ny], lethal bool [nx, ny]); cells whose centre lies outside the
    world are lethal.
    """
    centres = world._centres(grid)  # [nx, ny, 2]
    outside = ~world.contains(centres)
    x0, x1, y0, y1 = world.extent
    centres = np.stack(
        [np.clip(centres[..., 0], x0, x1), np.clip(centres[..., 1], y0, y1)], axis=-1
    )
    ix, iy = world.cells_of(centres)
    classes = world.classes[ix, iy]
    base = np.zeros(grid.shape)
    for cid, value in CLASS_COST.items():
        base[classes == cid] = value
    lo, hi = world.config.tall_grass_cost
    tall = classes == cfg.TALL_GRASS
    base[tall] = lo + (hi - lo) * world.risk[ix, iy][tall]

    slope = terrain_slope(world, centres)  # [rad]
    cost = base + SLOPE_COST * (slope / cfg.SLOPE_LIMIT_RAD) ** 2

    rocks = world.rocks
    r_lethal = rocks.lethal_radius
    near = discs_on_grid(grid, rocks.xy, r_lethal + ROCK_NEAR_M)
    cost = cost + ROCK_NEAR_COST * near
    lethal = (
        outside
        | (slope > cfg.SLOPE_LIMIT_RAD)
        | discs_on_grid(grid, world.trees.xy, world.trees.trunk_radius)
        | discs_on_grid(grid, rocks.xy, r_lethal)
    )
    cost = np.where(lethal, LETHAL_COST, cost)
    return cost.astype(np.float32), lethal


def terrain_slope(world: World, xy: np.ndarray) -> np.ndarray:
    """Terrain inclination [rad] at points xy [..., 2] [m], by central differences over
    ``SLOPE_BASELINE_M`` (stencil points clamped into the world); float64 [...]."""
    d = 0.5 * cfg.SLOPE_BASELINE_M
    x0, x1, y0, y1 = world.extent

    def h(dx: float, dy: float) -> np.ndarray:
        p = np.stack([np.clip(xy[..., 0] + dx, x0, x1), np.clip(xy[..., 1] + dy, y0, y1)], axis=-1)
        return world.height_at(p)

    gx = (h(d, 0.0) - h(-d, 0.0)) / (2.0 * d)
    gy = (h(0.0, d) - h(0.0, -d)) / (2.0 * d)
    return np.asarray(np.arctan(np.hypot(gx, gy)))


def discs_on_grid(grid: GridSpec, xy: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """bool [nx, ny]: cells of ``grid`` overlapping any disc (centres xy [M, 2] [m], radii [M] [m]).

    A cell overlaps a disc when the point of its square nearest the centre is within the radius.
    """
    out = np.zeros(grid.shape, dtype=bool)
    if len(xy) == 0:
        return out
    gx0, gx1, gy0, gy1 = grid.extent
    res = grid.resolution
    inside = (
        (xy[:, 0] + radius > gx0)
        & (xy[:, 0] - radius < gx1)
        & (xy[:, 1] + radius > gy0)
        & (xy[:, 1] - radius < gy1)
    )
    nx, ny = grid.shape
    for (cx, cy), r in zip(xy[inside], radius[inside], strict=True):
        lo = grid.world_to_cell(np.array([cx - r, cy - r]))
        hi = grid.world_to_cell(np.array([cx + r, cy + r]))
        i0, j0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
        i1, j1 = min(int(hi[0]), nx - 1), min(int(hi[1]), ny - 1)
        if i1 < i0 or j1 < j0:
            continue
        xs = grid.origin[0] + np.arange(i0, i1 + 1) * res  # low edges [m]
        ys = grid.origin[1] + np.arange(j0, j1 + 1) * res
        ddx = np.maximum(np.maximum(xs - cx, cx - (xs + res)), 0.0)
        ddy = np.maximum(np.maximum(ys - cy, cy - (ys + res)), 0.0)
        out[i0 : i1 + 1, j0 : j1 + 1] |= ddx[:, None] ** 2 + ddy[None, :] ** 2 < r * r
    return out
