"""World: a seeded procedural off-road test site (terrain, trails, vegetation, trees, rocks).

``World.generate(seed, config)`` builds, deterministically from the seed:

1. **Terrain**: fractal hills (``riskmap.sim.terrain.hills``: slopes from flat plains to about
   ``max_slope_deg``) plus a few centimetres of fine roughness, on the vertices of the world grid.
2. **Trails** (``riskmap.sim.trails``): ``n_trails`` smooth curves (cubic splines through
   jittered control points) from edge to edge, with local bends of ``trail_bend_m`` every
   ``TRAIL_BEND_SPACING_M``. Within ``trail_half_width_m`` of a centre line the ground is levelled
   to the smoothed height of the nearest centre-line point (smooth along) blended with the
   smoothed terrain
   (``TRAIL_LEVELLING`` of the cross-slope removed); the levelling fades out by
   ``trail_flatten_m``. Trails are clear: no vegetation, trunks or rocks.
3. **Vegetation classes** per cell from two smooth fields: bushes where a patch field is highest
   (``class_shares[3]``; the field is raised near trails, ``trails.brush_along_trails``, so
   brush lines them), then dirt < low grass < tall grass along a second field by the shares
   asked for. Heights and densities vary per cell within the config's ranges from smooth fields.
4. **Tall grass's hidden risk** in [0, 1] per cell: the normal CDF of a sum of the grass height's
   field (weight 0.45), its density's own field (0.3) and a field the lidar never sees (0.84), so
   the lidar shows about a quarter of its variance (``RISK_WEIGHTS``). It sets tall grass's true
   cost.
5. **Trees** in forest patches (a third of the site) and a few elsewhere, at least 2.5 m apart and
   off the trails: a trunk (a vertical solid cylinder from 1 m underground into the canopy) and a
   canopy (a solid ellipsoid between ``canopy_bottom_m`` and ``canopy_top_m`` above the ground).
6. **Rocks**: half-buried solid ellipsoids; ``hidden_rock_share`` of them placed in tall grass and
   lower than 0.7x the grass height there, the rest on dirt and low grass.

The world's cells are ``World.grid`` (a ``GridSpec`` centred on the origin); every array over them
is indexed [ix, iy]. The solid geometry the lidar sees is exactly: the triangulated heightfield
(``riskmap.sim.terrain``), the trunks' cylinders, the canopies' and rocks' ellipsoids. The
vegetation volume of a cell is the space between the ground and ground + ``veg_height``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from riskmap.grid import GridSpec
from riskmap.sim import config as cfg
from riskmap.sim import terrain
from riskmap.sim.config import WorldConfig
from riskmap.sim.trails import (  # noqa: F401  (named here before the trails had a module)
    TRAIL_BEND_SPACING_M,
    TRAIL_BRUSH_M,
    TRAIL_BRUSH_WEIGHT,
    TRAIL_LEVELLING,
    brush_along_trails,
    level_along_trails,
    trail_lines,
)

MIN_TREE_SPACING_M = 2.5
"""Least distance between two trunks [m]."""
TRUNK_DEPTH_M = 1.0
"""Trunks start this far below the ground at their centre [m] (so a slope never undercuts them)."""
TRAIL_OBJECT_MARGIN_M = 1.5
"""Trunks and rocks keep at least this far from a trail's edge [m]."""
STRAY_TREE_SHARE = 0.1
"""Share of the trees placed anywhere off the trails rather than in forest patches."""
FOREST_SHARE = 1.0 / 3.0
"""Share of the site that is forest patch."""
HIDDEN_ROCK_GRASS_FRACTION = 0.7
"""A hidden rock stands at most this fraction of its tall grass's height above the ground."""
HIDDEN_ROCK_MIN_PROTRUSION_M = 0.25
"""A hidden rock stands at least this high [m] (above the vehicle's clearance, so it is lethal)."""
M2_PER_HECTARE = 1e4
"""Square metres in a hectare [m^2/ha] (tree and rock densities are per hectare)."""
OUTSIDE = -1
"""Class id ``classes_on`` gives grid cells whose centre lies outside the site."""
ROCK_BURIAL = 0.5
"""A rock's centre lies this fraction of its protrusion below the ground (vertical radius 1.5 p)."""
ROUGHNESS_WAVELENGTH_M = 3.0
"""Corner wavelength of the fine ground roughness [m] (``WorldConfig.roughness_m`` its size)."""
ROUGHNESS_ORDER = 2.0
"""Spectral order of the roughness field [1] (``terrain.smooth_field``; 2 keeps more small bumps
than the hills' 3)."""
PATCH_ORDER = 3.0
"""Spectral order of the two class fields (bush patches, dirt-to-tall-grass) [1]."""
GRASS_FIELD_SCALE = 1.5
"""The dirt-to-tall-grass class field's wavelength in ``WorldConfig.patch_size_m`` [1] (the bush
field's is 1): grass patches are larger than bush stands."""
LOW_GRASS_HEIGHT_WAVELENGTH_M = 6.0
"""Corner wavelength of the field over the low grass's height range [m]."""
TALL_GRASS_HEIGHT_WAVELENGTHS_M = (10.0, 2.0)
"""Corner wavelengths of the tall grass height's coarse and fine fields [m]."""
TALL_GRASS_HEIGHT_WEIGHTS = (0.8, 0.6)
"""Weights of those two fields in the tall grass height's field [1] (coarse, fine)."""
TALL_GRASS_FINE_ORDER = 2.0
"""Spectral order of the tall grass height's fine field [1] (rougher than the coarse one's 3)."""
BUSH_HEIGHT_WAVELENGTH_M = 4.0
"""Corner wavelength of the field over the bushes' height range [m]."""
DENSITY_WAVELENGTH_M = 6.0
"""Corner wavelength of the tall grass density's own field [m]."""
DENSITY_WEIGHTS = (0.6, 0.8)
"""Weights of the tall grass height's field and the density's own field in the density's [1]."""
RISK_WAVELENGTH_M = 15.0
"""Corner wavelength of the field of tall grass's risk that the lidar never sees [m]."""
RISK_WEIGHTS = (0.45, 0.3, 0.84)
"""Weights [1] of the tall grass height's field, the density's own field and the unseen field in
the risk's field (risk = normal CDF of the sum): the lidar shows about a quarter of its variance."""
FOREST_WAVELENGTH_M = 50.0
"""Corner wavelength of the field whose highest ``FOREST_SHARE`` is forest patch [m]."""
TREE_CANDIDATES_PER_TREE = 3
"""Candidate positions drawn per wanted tree [1]; candidates too near a kept trunk are dropped."""
HIDDEN_ROCK_TOP_MARGIN_M = 0.05
"""A hidden rock's tallest allowed top stands at least this much above
``HIDDEN_ROCK_MIN_PROTRUSION_M`` [m] (so short grass still leaves a range to draw from)."""


@dataclass(frozen=True, eq=False)
class Trees:
    """M trees: a trunk cylinder and a canopy ellipsoid each. All lengths and heights in metres."""

    xy: np.ndarray
    """float64 [M, 2] trunk axis positions [m]."""
    trunk_radius: np.ndarray
    """float64 [M] trunk radii [m]."""
    trunk_bottom: np.ndarray
    """float64 [M] world z of the trunk's bottom [m] (underground)."""
    trunk_top: np.ndarray
    """float64 [M] world z of the trunk's top [m] (inside the canopy)."""
    canopy_bottom: np.ndarray
    """float64 [M] world z of the canopy's lowest point [m]."""
    canopy_top: np.ndarray
    """float64 [M] world z of the canopy's highest point [m]."""
    canopy_radius: np.ndarray
    """float64 [M] horizontal radius of the canopy [m]."""

    def __len__(self) -> int:
        return len(self.xy)


@dataclass(frozen=True, eq=False)
class Rocks:
    """M rocks: solid ellipsoids with a vertical axis, partly buried. Lengths in metres."""

    xy: np.ndarray
    """float64 [M, 2] centres [m]."""
    center_z: np.ndarray
    """float64 [M] world z of the centre [m] (below the ground)."""
    radius_h: np.ndarray
    """float64 [M] horizontal radius [m]."""
    radius_v: np.ndarray
    """float64 [M] vertical radius [m]."""
    ground: np.ndarray
    """float64 [M] terrain height at the centre [m]."""
    hidden: np.ndarray
    """bool [M]: placed in tall grass and lower than the grass around it."""

    def __len__(self) -> int:
        return len(self.xy)

    @property
    def protrusion(self) -> np.ndarray:
        """float64 [M]: height of the rock's top above the ground at its centre [m]."""
        return self.center_z + self.radius_v - self.ground

    @property
    def lethal_radius(self) -> np.ndarray:
        """float64 [M]: radius [m] of the rock's section at ground + ROCK_CLEARANCE_M: inside it the
        rock stands taller than the vehicle's clearance."""
        z = (self.ground + cfg.ROCK_CLEARANCE_M - self.center_z) / self.radius_v
        return np.asarray(self.radius_h * np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0)))


@dataclass(frozen=True, eq=False)
class World:
    """A generated (or hand-built) test site. Arrays over cells are indexed [ix, iy]."""

    config: WorldConfig
    """The config it was generated from."""
    seed: int
    """The seed it was generated from (also keys the lidar's random draws)."""
    grid: GridSpec
    """The world's cells: n x n at ``config.resolution``, centred on the origin."""
    heights: np.ndarray
    """float64 [n + 1, n + 1] terrain height [m] at the cell corners (``riskmap.sim.terrain``)."""
    classes: np.ndarray
    """int8 [n, n] terrain class id per cell (``riskmap.sim.config.CLASS_NAMES``)."""
    veg_height: np.ndarray
    """float32 [n, n] vegetation height above the ground [m]; 0 on dirt and trails."""
    veg_density: np.ndarray
    """float32 [n, n] lidar hit rate inside the vegetation [1/m]; 0 where there is none."""
    risk: np.ndarray
    """float32 [n, n] hidden risk of tall grass in [0, 1] (used on tall grass)."""
    trees: Trees
    """The trees (trunk + canopy)."""
    rocks: Rocks
    """The rocks."""
    trails: tuple[np.ndarray, ...]
    """Trail centre lines, each float64 [P, 2] world xy [m] about 0.1 m apart."""

    @classmethod
    def generate(cls, seed: int, config: WorldConfig | None = None) -> World:
        """Generate the site for ``seed`` (an integer >= 0) and ``config`` (default: default())."""
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        config = WorldConfig.default() if config is None else config
        if not isinstance(config, WorldConfig):
            raise ValueError(f"config must be a WorldConfig, got {type(config)}")
        return _generate(int(seed), config)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) [m]."""
        return self.grid.extent

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """bool [...]: world points xy [..., 2] [m] inside the site (max edges included)."""
        xy = np.asarray(xy, dtype=np.float64)
        x0, x1, y0, y1 = self.extent
        return (xy[..., 0] >= x0) & (xy[..., 0] <= x1) & (xy[..., 1] >= y0) & (xy[..., 1] <= y1)

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Terrain height [m] at world points xy [..., 2] [m]; float64 [...].

        Raises ValueError if a point lies outside the site.
        """
        xy = _check_xy(xy, "xy")
        if not np.all(self.contains(xy)):
            raise ValueError(f"xy must lie inside the world {self.extent} [m]; some points do not")
        return terrain.height_at(self.heights, self.grid.origin, self.grid.resolution, xy)

    def cells_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World cell indices (ix, iy) of points xy [..., 2] [m], clamped into the site."""
        ij = self.grid.world_to_cell(_check_xy(xy, "xy"))
        n = self.grid.shape[0]
        return np.clip(ij[..., 0], 0, n - 1), np.clip(ij[..., 1], 0, n - 1)

    def vegetation_top_at(self, xy: np.ndarray) -> np.ndarray:
        """Height [m] of the vegetation volume's top at points xy [..., 2]: ground + veg height."""
        ix, iy = self.cells_of(xy)
        return self.height_at(xy) + self.veg_height[ix, iy]

    def classes_on(self, grid: GridSpec) -> np.ndarray:
        """int8 [nx, ny]: the class of the world cell under each centre of ``grid``;
        ``OUTSIDE`` (-1) where the centre lies outside the site."""
        centres = self._centres(grid)
        ix, iy = self.cells_of(centres)
        return np.where(self.contains(centres), self.classes[ix, iy], OUTSIDE).astype(np.int8)

    def truth(self, grid: GridSpec) -> tuple[np.ndarray, np.ndarray]:
        """The hidden true cost and lethal mask on ``grid``'s cells (see ``riskmap.sim.truth``).

        Returns (cost float32 [nx, ny], lethal bool [nx, ny]). Cells whose centre lies outside
        the site are lethal (its fence).
        """
        from riskmap.sim.truth import true_cost

        return true_cost(self, grid)

    def _centres(self, grid: GridSpec) -> np.ndarray:
        if not isinstance(grid, GridSpec):
            raise ValueError(f"grid must be a GridSpec, got {type(grid)}")
        return grid.cell_centers()


def _check_xy(xy: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(xy, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != 2:
        raise ValueError(f"{name} must have shape [..., 2], got {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def world_grid(config: WorldConfig) -> GridSpec:
    """The world's cells: ``config.cells`` per side at ``config.resolution``, centred on 0."""
    n = config.cells
    half = n * config.resolution / 2.0
    return GridSpec(origin=(-half, -half), resolution=config.resolution, shape=(n, n))


def _generate(seed: int, config: WorldConfig) -> World:
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(6)]
    rng_terrain, rng_trails, rng_veg, rng_trees, rng_rocks, rng_risk = streams
    grid = world_grid(config)
    n, res = config.cells, config.resolution

    # 1. Terrain on cell corners: periodic fields on n x n, wrapped to n + 1.
    h = terrain.hills(
        rng_terrain, n, res, config.hill_wavelength_m, config.max_slope_deg, config.flat_share
    )
    if config.roughness_m > 0:
        h = h + config.roughness_m * terrain.smooth_field(
            rng_terrain, n, res, ROUGHNESS_WAVELENGTH_M, order=ROUGHNESS_ORDER
        )
    heights = np.pad(h, ((0, 1), (0, 1)), mode="wrap")

    # 2. Trails: centre lines, distance to them, levelling.
    trails = trail_lines(rng_trails, config)
    heights, dist_c = level_along_trails(heights, trails, grid, config)  # dist_c [n, n] [m]
    hw = config.trail_half_width_m
    trail = dist_c <= hw

    # 3. Classes and vegetation.
    patch = config.patch_size_m
    bush_field = brush_along_trails(
        terrain.smooth_field(rng_veg, n, res, patch, order=PATCH_ORDER), dist_c
    )
    veg_field = terrain.smooth_field(rng_veg, n, res, GRASS_FIELD_SCALE * patch, order=PATCH_ORDER)
    classes = np.full((n, n), cfg.DIRT, dtype=np.int8)
    off = ~trail
    dirt_share, low_share, tall_share, bush_share = config.class_shares
    bush = off & (bush_field > np.quantile(bush_field[off], 1.0 - bush_share))
    rest = off & ~bush
    rest_total = max(dirt_share + low_share + tall_share, 1e-12)
    q_dirt = np.quantile(veg_field[rest], dirt_share / rest_total)
    q_low = np.quantile(veg_field[rest], (dirt_share + low_share) / rest_total)
    classes[rest & (veg_field > q_dirt)] = cfg.LOW_GRASS
    classes[rest & (veg_field > q_low)] = cfg.TALL_GRASS
    classes[bush] = cfg.BUSH
    classes[trail] = cfg.TRAIL

    z_low = terrain.smooth_field(rng_veg, n, res, LOW_GRASS_HEIGHT_WAVELENGTH_M)
    coarse_m, fine_m = TALL_GRASS_HEIGHT_WAVELENGTHS_M
    z_coarse = terrain.smooth_field(rng_veg, n, res, coarse_m)  # drawn first, then the fine one
    z_fine = terrain.smooth_field(rng_veg, n, res, fine_m, order=TALL_GRASS_FINE_ORDER)
    z_tall = TALL_GRASS_HEIGHT_WEIGHTS[0] * z_coarse + TALL_GRASS_HEIGHT_WEIGHTS[1] * z_fine
    z_bush = terrain.smooth_field(rng_veg, n, res, BUSH_HEIGHT_WAVELENGTH_M)
    z_dens_own = terrain.smooth_field(rng_veg, n, res, DENSITY_WAVELENGTH_M)
    z_dens = DENSITY_WEIGHTS[0] * z_tall + DENSITY_WEIGHTS[1] * z_dens_own
    u = terrain.uniform_from_normal

    def span(r: tuple[float, float], z: np.ndarray) -> np.ndarray:
        return np.asarray(r[0] + (r[1] - r[0]) * u(z))

    veg_height = np.zeros((n, n))
    veg_density = np.zeros((n, n))
    for cid, height, density in (
        (cfg.LOW_GRASS, span(config.low_grass_height_m, z_low), config.low_grass_density),
        (cfg.TALL_GRASS, span(config.tall_grass_height_m, z_tall), None),
        (cfg.BUSH, span(config.bush_height_m, z_bush), config.bush_density),
    ):
        where = classes == cid
        veg_height[where] = height[where]
        if density is None:
            veg_density[where] = span(config.tall_grass_density, z_dens)[where]
        else:
            veg_density[where] = density

    # 4. Hidden risk of tall grass.
    z_hidden = terrain.smooth_field(rng_risk, n, res, RISK_WAVELENGTH_M)
    w_height, w_density, w_hidden = RISK_WEIGHTS
    risk = u(w_height * z_tall + w_density * z_dens_own + w_hidden * z_hidden)

    def ground(xy: np.ndarray) -> np.ndarray:
        return terrain.height_at(heights, grid.origin, res, xy)

    # 5. Trees.
    forest_field = terrain.smooth_field(rng_trees, n, res, FOREST_WAVELENGTH_M)
    forest = forest_field > np.quantile(forest_field, 1.0 - FOREST_SHARE)
    far_from_trail = dist_c > hw + TRAIL_OBJECT_MARGIN_M + config.trunk_radius_m[1]
    area_ha = config.extent_m**2 / M2_PER_HECTARE
    n_trees = int(rng_trees.poisson(config.tree_density_per_ha * FOREST_SHARE * area_ha))
    trees = _place_trees(
        rng_trees, config, grid, forest & far_from_trail, far_from_trail, n_trees, ground
    )

    # 6. Rocks.
    n_rocks = int(rng_rocks.poisson(config.rock_density_per_ha * area_ha))
    rocks = _place_rocks(
        rng_rocks, config, grid, classes, veg_height, far_from_trail, n_rocks, ground
    )

    return World(
        config=config,
        seed=seed,
        grid=grid,
        heights=heights,
        classes=classes,
        veg_height=veg_height.astype(np.float32),
        veg_density=veg_density.astype(np.float32),
        risk=risk.astype(np.float32),
        trees=trees,
        rocks=rocks,
        trails=tuple(trails),
    )


def _sample_cells(
    rng: np.random.Generator, grid: GridSpec, allowed: np.ndarray, count: int
) -> np.ndarray:
    """``count`` uniform random points [count, 2] [m] inside cells where ``allowed``."""
    flat = np.flatnonzero(allowed)
    if flat.size == 0 or count <= 0:
        return np.empty((0, 2))
    pick = flat[rng.integers(0, flat.size, count)]
    ij = np.column_stack(np.unravel_index(pick, allowed.shape)).astype(np.float64)
    ij += rng.uniform(0.0, 1.0, size=ij.shape)
    return np.asarray(grid.origin) + ij * grid.resolution


def _place_trees(
    rng: np.random.Generator,
    config: WorldConfig,
    grid: GridSpec,
    forest: np.ndarray,
    anywhere: np.ndarray,
    count: int,
    ground: Callable[[np.ndarray], np.ndarray],
) -> Trees:
    n_stray = round(STRAY_TREE_SHARE * count)
    candidates = np.concatenate(
        [
            _sample_cells(rng, grid, forest, TREE_CANDIDATES_PER_TREE * (count - n_stray)),
            _sample_cells(rng, grid, anywhere, TREE_CANDIDATES_PER_TREE * n_stray),
        ]
    )
    candidates = candidates[rng.permutation(len(candidates))]
    kept: list[np.ndarray] = []
    for p in candidates:
        if len(kept) >= count:
            break
        if kept and np.min(np.hypot(*(np.asarray(kept) - p).T)) < MIN_TREE_SPACING_M:
            continue
        kept.append(p)
    xy = np.asarray(kept).reshape(-1, 2)
    m = len(xy)
    g = ground(xy)
    bottom = g + rng.uniform(*config.canopy_bottom_m, m)
    top = g + rng.uniform(*config.canopy_top_m, m)
    return Trees(
        xy=xy,
        trunk_radius=rng.uniform(*config.trunk_radius_m, m),
        trunk_bottom=g - TRUNK_DEPTH_M,
        trunk_top=0.5 * (bottom + top),  # the trunk ends at the canopy's mid-height
        canopy_bottom=bottom,
        canopy_top=top,
        canopy_radius=rng.uniform(*config.canopy_radius_m, m),
    )


def _place_rocks(
    rng: np.random.Generator,
    config: WorldConfig,
    grid: GridSpec,
    classes: np.ndarray,
    veg_height: np.ndarray,
    off_trail: np.ndarray,
    count: int,
    ground: Callable[[np.ndarray], np.ndarray],
) -> Rocks:
    n_hidden = int(rng.binomial(count, config.hidden_rock_share))
    tall = off_trail & (classes == cfg.TALL_GRASS)
    open_ground = off_trail & ((classes == cfg.DIRT) | (classes == cfg.LOW_GRASS))
    xy_hidden = _sample_cells(rng, grid, tall, n_hidden)
    xy_open = _sample_cells(rng, grid, open_ground, count - n_hidden)
    xy = np.concatenate([xy_hidden, xy_open])
    hidden = np.arange(len(xy)) < len(xy_hidden)
    m = len(xy)
    radius_h = rng.uniform(*config.rock_radius_m, m)
    ij = grid.world_to_cell(xy)
    grass = veg_height[ij[:, 0], ij[:, 1]] if m else np.empty(0)
    hidden_top = np.maximum(
        HIDDEN_ROCK_GRASS_FRACTION * grass, HIDDEN_ROCK_MIN_PROTRUSION_M + HIDDEN_ROCK_TOP_MARGIN_M
    )
    u = rng.uniform(0.0, 1.0, m)
    p_hidden = HIDDEN_ROCK_MIN_PROTRUSION_M + u * (hidden_top - HIDDEN_ROCK_MIN_PROTRUSION_M)
    lo, hi = config.rock_protrusion_m
    p_open = lo + u * (hi - lo)
    protrusion = np.minimum(np.where(hidden, p_hidden, p_open), radius_h)
    protrusion = np.maximum(protrusion, HIDDEN_ROCK_MIN_PROTRUSION_M)
    g = ground(xy) if m else np.empty(0)
    radius_v = (1.0 + ROCK_BURIAL) * protrusion
    return Rocks(
        xy=xy.reshape(-1, 2),
        center_z=g - ROCK_BURIAL * protrusion,
        radius_h=radius_h,
        radius_v=radius_v,
        ground=g,
        hidden=hidden,
    )
