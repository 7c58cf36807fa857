"""Terrain the training data does not cover: rubble, for test worlds made with ``--world novel``.

``add_rubble(world)`` turns patches of the site (``RUBBLE_SHARE`` of its off-trail area, where a
smooth patch field of corner wavelength ``RUBBLE_PATCH_M`` is highest) into rubble: class
``RUBBLE`` (``riskmap.sim.config``), no vegetation, and a heap of stones in the ground itself,
``RUBBLE_RELIEF_M`` times |a smooth field of wavelength ``RUBBLE_STONE_M``| added to the
heightfield, so the lidar sees solid, bumpy ground: steps of a few decimetres within a cell that
no training class has: a solid heap, as tall as tall grass above the ground beneath, but opaque
(grass is soft and tall, so its returns scatter through a volume; dirt and trails are smooth;
rocks are sparse). Measured on demo worlds (README, ensembles section): standardized ``diff``
+1.4 as on tall grass, but scattering (``svd3``) 0.0 where tall grass reads +1.5, and the
highest linearity (``svd1``) of any class. Its hidden true cost is ``RUBBLE_COST`` per cell
(``riskmap.sim.truth.CLASS_COST``) plus the slope of the ground *beneath* the stones
(``RubbleWorld.truth``): loose stones are crawled over at that price, so the bumps make no cell
lethal. Everything else (trails, trees, rocks, tall grass's risk) is the world as generated;
rocks inside a patch keep their height above the original ground.

Training presets never call this; ``riskmap simulate --world novel`` refuses the train split.
``terrain_ids(world, grid)`` is the truth files' ``terrain`` layer: uint8 class ids per grid
cell, ``OUTSIDE_ID`` outside the site.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from riskmap.grid import GridSpec
from riskmap.sim import config as cfg
from riskmap.sim import terrain
from riskmap.sim.world import World

RUBBLE_SHARE = 0.15
"""Share of the site's off-trail area that becomes rubble."""
RUBBLE_PATCH_M = 30.0
"""Corner wavelength of the field whose highest part is rubble [m] (patches of ~10-20 m)."""
RUBBLE_STONE_M = 0.5
"""Corner wavelength of the rubble's bumps [m] (stones of a quarter to half a metre)."""
RUBBLE_RELIEF_M = 0.8
"""Scale of the stones [m]: heights 0.8 |N(0, 1)| above the ground (0.64 m mean, about 2 m at
the 99th percentile): the lidar's geometry signature above. (0.25 m, the first choice, read like
low grass in the features; 0.5 and 0.6 m in between: README.)"""
RUBBLE_COST = 1.8
"""Hidden true cost of a rubble cell (between tall grass's mean and a bush)."""
RUBBLE_SEED_TAG = 31_337
"""The rubble of world seed s is drawn from ``np.random.default_rng([s, RUBBLE_SEED_TAG])``."""
OUTSIDE_ID = 255
"""``terrain`` id of grid cells outside the site."""
WORLD_VARIANTS: tuple[str, ...] = ("standard", "novel")
"""``riskmap simulate --world``: the presets' worlds, or with rubble (test splits only)."""


@dataclass(frozen=True, eq=False)
class RubbleWorld(World):
    """A world with rubble: the lidar sees ``heights`` (stones included); the truth prices the
    slope of ``ground``, the heights without the stones."""

    ground: np.ndarray
    """float64 [n + 1, n + 1] vertex heights [m] of the ground beneath the stones."""

    def truth(self, grid: GridSpec) -> tuple[np.ndarray, np.ndarray]:
        """True cost and lethal mask (``World.truth``) with the slope of the ground beneath the
        stones: rubble costs ``RUBBLE_COST`` plus that slope's cost, wherever it lies."""
        beneath = {f.name: getattr(self, f.name) for f in fields(World)}
        return World(**(beneath | {"heights": self.ground})).truth(grid)


def add_rubble(world: World, share: float = RUBBLE_SHARE) -> RubbleWorld:
    """The world with rubble patches (module docstring); a pure function of the world's seed."""
    if not 0.0 < share < 1.0:
        raise ValueError(
            f"share (of the off-trail area that is rubble) must be in (0, 1), got {share}"
        )
    rng = np.random.default_rng([world.seed, RUBBLE_SEED_TAG])
    n = world.grid.shape[0]
    res = world.grid.resolution
    patch = terrain.smooth_field(rng, n, res, RUBBLE_PATCH_M)
    off_trail = world.classes != cfg.TRAIL
    rubble = off_trail & (patch > np.quantile(patch[off_trail], 1.0 - share))  # [n, n] cells
    stones = RUBBLE_RELIEF_M * np.abs(terrain.smooth_field(rng, n, res, RUBBLE_STONE_M, 2.0))
    stones = np.pad(stones, ((0, 1), (0, 1)), mode="wrap")  # [n + 1, n + 1] vertices
    padded = np.pad(rubble, 1, constant_values=False)  # [n + 2, n + 2]
    # a vertex rises only where all four cells around it are rubble: no other cell changes shape
    inner = padded[:-1, :-1] & padded[1:, :-1] & padded[:-1, 1:] & padded[1:, 1:]  # [n + 1, n + 1]
    classes = world.classes.copy()
    classes[rubble] = cfg.RUBBLE
    veg_height = world.veg_height.copy()
    veg_density = world.veg_density.copy()
    veg_height[rubble] = 0.0
    veg_density[rubble] = 0.0
    kept = {f.name: getattr(world, f.name) for f in fields(World)}
    changed = {
        "heights": world.heights + np.where(inner, stones, 0.0),
        "classes": classes,
        "veg_height": veg_height,
        "veg_density": veg_density,
    }
    return RubbleWorld(**(kept | changed), ground=world.heights)


def make_variant(world: World, variant: str) -> World:
    """The world of a ``WORLD_VARIANTS`` name."""
    if variant not in WORLD_VARIANTS:
        raise ValueError(f"world must be one of {', '.join(WORLD_VARIANTS)}, got {variant!r}")
    return add_rubble(world) if variant == "novel" else world


def terrain_ids(world: World, grid: GridSpec) -> np.ndarray:
    """uint8 [nx, ny]: the class id of the world cell under each grid cell's centre
    (``riskmap.sim.config.terrain_class_names``), ``OUTSIDE_ID`` outside the site."""
    classes = world.classes_on(grid).astype(np.int16)  # -1 outside
    return np.where(classes < 0, OUTSIDE_ID, classes).astype(np.uint8)
