"""The navigation course: waypoints through a held-out world, its hazards and its safe routes.

- ``HazardMap``: what the safety driver watches for, on the world's own cells (0.25 m): the
  lethal cells of the true cost by kind (trunk, rock, slope past ``SLOPE_LIMIT_RAD``; outside the
  site is the fence), grown by the vehicle's footprint radius.
- ``RouteMap``: the true cost on a 1 m grid over the whole site and ``route(start, goal)``, the
  expert's Dijkstra (``riskmap.sim.expert.plan_route``, lethal cells grown by 2 m, no taste noise):
  the route a tele-operating safety driver would take, and the proof that a course can be driven.
- ``make_course(world, config, rng)``: a random walk of waypoints ``spacing_m`` apart (the paper:
  50 m, 1.6 km in all). Each next waypoint is the best of ``candidates`` drawn at a random bearing
  within ``max_turn_deg`` of the last leg's, ``spacing_m`` (+- ``spacing_jitter``) away, inside the
  site by ``edge_margin_m``, on unblocked ground off the bushes, not within ``revisit_m`` of the
  last few waypoints, and routable (a route at most ``max_detour`` times the straight distance).
  "Best" steers the course toward a mix of terrain (``COURSE_MIX``): the straight leg is sampled
  every metre, each sample counted as trail, open (dirt or low grass), tall grass, bush or slope
  (steeper than ``SLOPE_MIX_DEG`` on any class but trail), and the candidate whose leg brings the
  course's shares closest to the mix (L1), plus Gumbel noise of scale ``mix_noise``, wins. So the
  course crosses trails, open ground, slopes and grass patches, as the paper's did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from riskmap.grid import GridSpec
from riskmap.sim import config as cfg
from riskmap.sim.config import WORLD_PRESETS, WorldConfig
from riskmap.sim.expert import ExpertConfig, plan_route
from riskmap.sim.truth import discs_on_grid, terrain_slope
from riskmap.sim.world import World

NONE, TRUNK, ROCK, SLOPE, FENCE, HIDDEN_ROCK = range(6)
"""Hazard kinds of a cell (``HazardMap``): none, a trunk, a rock above the clearance standing clear
of the grass, a slope past the limit, outside the site, a rock hidden in tall grass."""
HAZARD_NAMES: tuple[str, ...] = ("none", "trunk", "rock", "slope", "fence", "hidden_rock")
"""Hazard kind -> name."""
ROUTE_RESOLUTION_M = 1.0
"""Cell of the route grid over the whole site [m] (as ``riskmap simulate``'s expert)."""
MIX_NAMES: tuple[str, ...] = ("trail", "open", "tall_grass", "bush", "slope")
"""Terrain categories of a course's legs."""
COURSE_MIX: tuple[float, ...] = (0.2, 0.3, 0.3, 0.05, 0.15)
"""Target share of each ``MIX_NAMES`` category along the course's straight legs."""
SLOPE_MIX_DEG = 10.0
"""Off-trail ground steeper than this counts as "slope" in the course mix [deg]."""
START_ATTEMPTS = 200
"""Tries to draw a start on unblocked ground."""
WAYPOINT_EXCLUDED_CLASSES: tuple[int, ...] = (cfg.BUSH,)
"""Terrain a waypoint never lies on: inside a bush patch (passable at a cost of 2.5) a planner
rightly skirts the patch and passes the waypoint more than ``reach_m`` away, as a human course
setter would not ask."""
RECENT_WAYPOINTS = 4
"""A new waypoint keeps ``revisit_m`` from this many of the latest waypoints (and the start)."""


@dataclass(frozen=True)
class CourseConfig:
    """The shape of a navigation course and the world it is laid in."""

    world_preset: str = "default"
    """World preset (``WorldConfig.from_preset``): default (400 m) or tiny (96 m)."""
    spacing_m: float = 50.0
    """Distance between consecutive waypoints [m] (the paper: 50 m, its sensing horizon 40 m)."""
    total_length_m: float = 1600.0
    """Sum of the straight legs [m]; waypoints = round(total / spacing) (the paper: 1.6 km)."""
    spacing_jitter: float = 0.1
    """Each leg's length is spacing_m times a uniform factor in [1 - jitter, 1 + jitter]."""
    edge_margin_m: float = 45.0
    """Waypoints and start stay this far inside the site [m] (so the map mostly lies on it)."""
    max_turn_deg: float = 120.0
    """Largest change of bearing between consecutive legs [deg] (wider if nothing fits)."""
    revisit_m: float = 30.0
    """A waypoint keeps at least this far from the latest waypoints [m]."""
    candidates: int = 16
    """Candidate waypoints drawn per leg."""
    max_detour: float = 2.0
    """A leg's safe route may be at most this many times its straight length."""
    mix_noise: float = 0.05
    """Scale of the Gumbel noise added to the (negative L1) mix score of a candidate."""

    def __post_init__(self) -> None:
        if self.world_preset not in WORLD_PRESETS:
            raise ValueError(
                f"world_preset must be one of {WORLD_PRESETS}, got {self.world_preset!r}"
            )
        for name in ("spacing_m", "total_length_m", "max_turn_deg", "max_detour"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"CourseConfig.{name} must be a finite number > 0, got {value}")
        for name in ("edge_margin_m", "revisit_m", "mix_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"CourseConfig.{name} must be a finite number >= 0, got {value}")
        if not 0.0 <= self.spacing_jitter < 1.0:
            raise ValueError(f"spacing_jitter must be in [0, 1), got {self.spacing_jitter}")
        if self.total_length_m < self.spacing_m:
            raise ValueError(
                f"total_length_m ({self.total_length_m}) must be >= spacing_m ({self.spacing_m})"
            )
        if self.max_detour < 1.0:
            raise ValueError(f"max_detour must be >= 1, got {self.max_detour}")
        if self.candidates < 1:
            raise ValueError(f"candidates must be >= 1, got {self.candidates}")
        inner = WorldConfig.from_preset(self.world_preset).extent_m - 2.0 * self.edge_margin_m
        if inner < self.spacing_m:
            raise ValueError(
                f"a {self.world_preset} world with {self.edge_margin_m} m margins leaves "
                f"{max(inner, 0.0):.0f} m, less than one leg of {self.spacing_m} m"
            )

    @property
    def n_waypoints(self) -> int:
        """W, the waypoints of the course (the start is not one)."""
        return max(1, round(self.total_length_m / self.spacing_m))

    @classmethod
    def default(cls) -> CourseConfig:
        """The paper's course: 32 waypoints 50 m apart (1.6 km) in the default 400 m world."""
        return cls()

    @classmethod
    def tiny(cls) -> CourseConfig:
        """For tests: 3 waypoints 20 m apart in the tiny 96 m world, 20 m from its edges."""
        return cls(
            world_preset="tiny",
            spacing_m=20.0,
            total_length_m=60.0,
            edge_margin_m=20.0,
            revisit_m=12.0,
        )


@dataclass(frozen=True, eq=False)
class HazardMap:
    """Lethal cells by kind on a grid, and the cells within the footprint of one."""

    grid: GridSpec
    """The cells (the world's own, 0.25 m)."""
    kind: np.ndarray
    """int8 [nx, ny]: the hazard kind of each cell (``HAZARD_NAMES``); NONE where passable."""
    danger: np.ndarray
    """int8 [nx, ny]: the kind of the nearest lethal cell if within ``footprint_m``, else NONE."""
    footprint_m: float
    """Radius of the vehicle's footprint around its reference point [m]."""
    distance: np.ndarray
    """float32 [nx, ny]: distance [m] from each cell centre to the nearest lethal cell centre
    (inf when there is none)."""

    @classmethod
    def from_kinds(cls, grid: GridSpec, kind: np.ndarray, footprint_m: float) -> HazardMap:
        """From hazard kinds [nx, ny] on ``grid`` (e.g. a hand-made mask), grown by footprint_m."""
        grid.check_array(kind, "kind")
        if not (math.isfinite(footprint_m) and footprint_m >= 0):
            raise ValueError(f"footprint_m must be a finite number >= 0 [m], got {footprint_m}")
        kind = np.asarray(kind, dtype=np.int8)
        lethal = kind != NONE
        if not lethal.any():
            far = np.full(grid.shape, np.inf, dtype=np.float32)
            return cls(grid, kind, kind.copy(), float(footprint_m), far)
        # Distance [cells] from each cell centre to the nearest lethal cell centre, and which.
        dist, (ni, nj) = ndimage.distance_transform_edt(~lethal, return_indices=True)
        distance = (dist * grid.resolution).astype(np.float32)  # [m]
        near = distance <= footprint_m
        danger = np.where(near, kind[ni, nj], NONE).astype(np.int8)
        return cls(grid, kind, danger, float(footprint_m), distance)

    def danger_at(self, xy: np.ndarray) -> np.ndarray:
        """int8 [...]: the hazard a vehicle at points xy [..., 2] [m] touches (FENCE off-grid)."""
        ij = self.grid.world_to_cell(np.asarray(xy, dtype=np.float64))
        inside = self.grid.cell_in_bounds(ij)
        nx, ny = self.grid.shape
        ix, iy = np.clip(ij[..., 0], 0, nx - 1), np.clip(ij[..., 1], 0, ny - 1)
        return np.where(inside, self.danger[ix, iy], FENCE).astype(np.int8)

    def lethal_on(self, grid: GridSpec) -> np.ndarray:
        """bool [nx, ny]: the cells of a coarser ``grid`` (e.g. a 0.5 m map) holding a lethal
        cell of this map's: the kind sampled at four points per cell, its centre +- a quarter
        cell on each axis (the four fine cells' centres when the grids align); off this grid is
        the fence. Sampling the truth at the coarse cells' centres misses a lethal fine cell
        between them (a 0.25 m patch of slope past the limit), which the safety driver counts."""
        q = grid.resolution / 4.0
        lethal = np.zeros(grid.shape, dtype=bool)
        nx, ny = self.grid.shape
        # Every conversion is per axis, so the [nx, ny] sample points are the outer product of
        # their x and y columns: the same floats as GridSpec's on [nx, ny, 2] arrays.
        ox, oy = (np.asarray(grid.origin[k], np.float64) for k in (0, 1))
        fx, fy = (np.asarray(self.grid.origin[k], np.float64) for k in (0, 1))
        x = ox + (np.arange(grid.shape[0], dtype=np.float64) + 0.5) * grid.resolution  # [nx]
        y = oy + (np.arange(grid.shape[1], dtype=np.float64) + 0.5) * grid.resolution  # [ny]
        fine = self.grid.resolution
        for dx in (-q, q):
            ix = np.floor((x + dx - fx) / fine).astype(np.int64)  # [nx] fine cells
            for dy in (-q, q):
                iy = np.floor((y + dy - fy) / fine).astype(np.int64)  # [ny]
                inside = ((ix >= 0) & (ix < nx))[:, None] & ((iy >= 0) & (iy < ny))[None, :]
                kind = self.kind[np.ix_(np.clip(ix, 0, nx - 1), np.clip(iy, 0, ny - 1))]
                lethal |= ~inside | (kind != NONE)
        return lethal


def hazard_map(world: World, footprint_m: float) -> HazardMap:
    """The world's lethal cells by kind on its own grid (equal to ``world.truth``'s lethal mask
    there), grown by ``footprint_m`` [m]. Rocks hidden in tall grass (``World.rocks.hidden``) are
    HIDDEN_ROCK, the others ROCK. A hidden rock wins over a visible one, a rock over a trunk, a
    slope over all where they meet."""
    grid = world.grid
    kind = np.zeros(grid.shape, dtype=np.int8)
    kind[discs_on_grid(grid, world.trees.xy, world.trees.trunk_radius)] = TRUNK
    rocks = world.rocks
    kind[discs_on_grid(grid, rocks.xy[~rocks.hidden], rocks.lethal_radius[~rocks.hidden])] = ROCK
    kind[discs_on_grid(grid, rocks.xy[rocks.hidden], rocks.lethal_radius[rocks.hidden])] = (
        HIDDEN_ROCK
    )
    kind[terrain_slope(world, grid.cell_centers()) > cfg.SLOPE_LIMIT_RAD] = SLOPE
    return HazardMap.from_kinds(grid, kind, footprint_m)


@dataclass(frozen=True, eq=False)
class RouteMap:
    """The true cost of a whole site on a 1 m grid, for safe routes (``route``)."""

    grid: GridSpec
    """The route grid (``ROUTE_RESOLUTION_M`` cells over the site)."""
    cost: np.ndarray
    """float32 [nx, ny] true cost."""
    lethal: np.ndarray
    """bool [nx, ny] lethal mask."""
    blocked: np.ndarray
    """bool [nx, ny]: lethal grown by the router's margin (where no route or waypoint goes)."""

    @classmethod
    def of(cls, world: World) -> RouteMap:
        x0, x1, y0, _ = world.extent
        n = round((x1 - x0) / ROUTE_RESOLUTION_M)
        grid = GridSpec(origin=(x0, y0), resolution=ROUTE_RESOLUTION_M, shape=(n, n))
        cost, lethal = world.truth(grid)
        margin = _ROUTER.lethal_margin_m / ROUTE_RESOLUTION_M
        r = math.ceil(margin)
        yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
        blocked = ndimage.binary_dilation(lethal, structure=(xx * xx + yy * yy) <= margin * margin)
        return cls(grid, cost, lethal, blocked)

    def route(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """The cheapest safe route [M, 2] [m] (points about 1 m apart) from start [2] to goal
        [2] on the true cost, or None if the goal is blocked or cut off."""
        rng = np.random.default_rng(0)  # the router's taste noise is switched off
        return plan_route(
            self.grid,
            self.cost,
            self.lethal,
            np.asarray(start, np.float64),
            np.asarray(goal, np.float64),
            _ROUTER,
            rng,
        )

    def is_blocked(self, xy: np.ndarray) -> np.ndarray:
        """bool [...]: points xy [..., 2] [m] on a blocked cell or outside the grid."""
        ij = self.grid.world_to_cell(np.asarray(xy, dtype=np.float64))
        inside = self.grid.cell_in_bounds(ij)
        nx, ny = self.grid.shape
        ix, iy = np.clip(ij[..., 0], 0, nx - 1), np.clip(ij[..., 1], 0, ny - 1)
        return np.asarray(~inside | self.blocked[ix, iy])


_ROUTER = ExpertConfig(taste_sigma=0.0)
"""The expert's router with its per-run taste noise off (lethal cells grown by 2 m)."""


@dataclass(frozen=True, eq=False)
class Course:
    """Waypoints through one world, from a start, with the safe route of every leg."""

    world_seed: int
    """The world's seed."""
    start: np.ndarray
    """float64 [2] start xy [m]."""
    start_yaw: float
    """Start heading [rad]: along the first leg's route."""
    waypoints: np.ndarray
    """float64 [W, 2] waypoints xy [m], in order."""
    routes: tuple[np.ndarray, ...]
    """W safe routes [M_i, 2] [m]: start -> waypoint 0, then waypoint i-1 -> waypoint i."""
    mix: dict[str, float]
    """Share of each ``MIX_NAMES`` category along the straight legs."""

    @property
    def length_m(self) -> float:
        """Sum of the straight legs [m]."""
        points = np.vstack([self.start[None], self.waypoints])
        return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())

    @property
    def route_length_m(self) -> float:
        """Sum of the safe routes' lengths [m]."""
        return float(sum(_length(r) for r in self.routes))

    def to_json(self) -> dict[str, object]:
        return {
            "world_seed": self.world_seed,
            "start": self.start.tolist(),
            "start_yaw": self.start_yaw,
            "waypoints": self.waypoints.tolist(),
            "length_m": self.length_m,
            "route_length_m": self.route_length_m,
            "mix": self.mix,
        }


def make_course(
    world: World,
    config: CourseConfig,
    rng: np.random.Generator,
    routes: RouteMap | None = None,
) -> Course:
    """Waypoints [W, 2] through ``world`` by the random walk in the module docstring.

    routes: the world's ``RouteMap`` if already built. ValueError if no course fits.
    """
    routes = RouteMap.of(world) if routes is None else routes
    x0, x1, y0, y1 = world.extent
    m = config.edge_margin_m
    lo, hi = np.array([x0 + m, y0 + m]), np.array([x1 - m, y1 - m])
    start = _draw_start(routes, lo, hi, rng)
    heading = float(rng.uniform(-math.pi, math.pi))
    points = [start]
    legs: list[np.ndarray] = []
    counts = np.zeros(len(MIX_NAMES))
    for leg in range(config.n_waypoints):
        found = None
        for turn in (math.radians(config.max_turn_deg), math.pi):
            found = _next_waypoint(
                world, routes, config, rng, points, heading, turn, counts, lo, hi
            )
            if found is not None:
                break
        if found is None:
            raise ValueError(
                f"could not lay waypoint {leg + 1} of {config.n_waypoints} in world "
                f"{world.seed}: no candidate {config.spacing_m} m away is routable; try another "
                f"seed or a shorter course"
            )
        point, route, leg_counts = found
        counts += leg_counts
        heading = math.atan2(point[1] - points[-1][1], point[0] - points[-1][0])
        points.append(point)
        legs.append(route)
    first = legs[0]
    ahead = first[min(len(first) - 1, 5)] - first[0]
    return Course(
        world_seed=world.seed,
        start=start,
        start_yaw=float(math.atan2(ahead[1], ahead[0])),
        waypoints=np.array(points[1:]),
        routes=tuple(legs),
        mix={
            name: float(c / max(counts.sum(), 1.0))
            for name, c in zip(MIX_NAMES, counts, strict=True)
        },
    )


def leg_mix(world: World, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Counts [len(MIX_NAMES)] of the ``MIX_NAMES`` categories along the segment a -> b [m],
    sampled every metre."""
    n = max(2, math.ceil(float(np.linalg.norm(b - a))) + 1)
    xy = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)  # [n, 2]
    ix, iy = world.cells_of(xy)
    classes = world.classes[ix, iy]
    steep = terrain_slope(world, xy) > math.radians(SLOPE_MIX_DEG)
    category = np.full(n, MIX_NAMES.index("open"))
    category[classes == cfg.TALL_GRASS] = MIX_NAMES.index("tall_grass")
    category[classes == cfg.BUSH] = MIX_NAMES.index("bush")
    category[steep] = MIX_NAMES.index("slope")
    category[classes == cfg.TRAIL] = MIX_NAMES.index("trail")
    return np.bincount(category, minlength=len(MIX_NAMES)).astype(np.float64)


def _draw_start(
    routes: RouteMap, lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    for _ in range(START_ATTEMPTS):
        p = rng.uniform(lo, hi)
        if not routes.is_blocked(p):
            return np.asarray(p)
    raise ValueError("could not find an unblocked start inside the margins")


def _next_waypoint(
    world: World,
    routes: RouteMap,
    config: CourseConfig,
    rng: np.random.Generator,
    points: list[np.ndarray],
    heading: float,
    max_turn: float,
    counts: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The best routable candidate: (waypoint [2], route [M, 2], mix counts), or None."""
    here = points[-1]
    recent = np.array(points[-(RECENT_WAYPOINTS + 1) :])
    k = config.candidates
    bearing = heading + rng.uniform(-max_turn, max_turn, k)
    distance = config.spacing_m * rng.uniform(
        1 - config.spacing_jitter, 1 + config.spacing_jitter, k
    )
    cand = here + distance[:, None] * np.column_stack([np.cos(bearing), np.sin(bearing)])  # [k, 2]
    inside = np.all((cand >= lo) & (cand <= hi), axis=1)
    far = np.min(np.linalg.norm(cand[:, None] - recent[None], axis=2), axis=1) >= config.revisit_m
    ix, iy = world.cells_of(np.clip(cand, lo, hi))
    open_ground = ~np.isin(world.classes[ix, iy], WAYPOINT_EXCLUDED_CLASSES)
    ok = inside & far & open_ground & ~routes.is_blocked(cand)
    target = np.asarray(COURSE_MIX)
    scored = []
    for c in np.flatnonzero(ok):
        leg = leg_mix(world, here, cand[c])
        total = counts + leg
        score = -np.abs(total / total.sum() - target).sum() + config.mix_noise * rng.gumbel()
        scored.append((score, c, leg))
    for _, c, leg in sorted(scored, key=lambda s: -s[0]):
        route = routes.route(here, cand[c])
        if route is not None and _length(route) <= config.max_detour * distance[c]:
            return cand[c], route, leg
    return None


def _length(route: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
