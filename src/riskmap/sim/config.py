"""Configs of the procedural off-road world and of the simulated spinning lidar.

Terrain classes, their vegetation and their hidden true cost are tabulated here, once; the world
generator (``riskmap.sim.world``), the ground truth (``riskmap.sim.truth``) and the lidar
(``riskmap.sim.lidar``) read them from these configs.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields
from typing import Any

DIRT, TRAIL, LOW_GRASS, TALL_GRASS, BUSH = range(5)
"""Terrain class ids of a world cell (``World.classes``)."""

CLASS_NAMES: tuple[str, ...] = ("dirt", "trail", "low_grass", "tall_grass", "bush")
"""Class id -> name."""

NUM_CLASSES = len(CLASS_NAMES)

MIN_WORLD_EXTENT_M = 80.0
"""Smallest world side [m]: the paper's 80 m x 80 m feature map must fit inside the world."""

SLOPE_LIMIT_RAD = math.radians(25.0)
"""Steepest slope the vehicle may drive [rad]; steeper cells are lethal in the true cost. An ATV's
rollover-safe side slope is about 25 degrees (the mppi bicycle model has no attitude limit)."""

SLOPE_BASELINE_M = 1.0
"""Length over which the true slope is measured [m] (central differences at +-0.5 m): about a
wheel's footprint, so the tiny triangles of the heightfield do not count as slopes."""

ROCK_CLEARANCE_M = 0.2
"""Ground clearance of the vehicle [m]: the part of a rock more than this above the ground at its
centre is lethal (every generated rock stands taller than this)."""


def _check(condition: bool, name: str, value: Any, allowed: str) -> None:
    if not condition:
        raise ValueError(f"{name} must be {allowed}, got {value!r}")


def _finite(*values: float) -> bool:
    return all(isinstance(v, int | float) and math.isfinite(v) for v in values)


def _check_range(name: str, value: tuple[float, float], lo: float = 0.0) -> None:
    ok = len(value) == 2 and _finite(*value) and lo <= value[0] <= value[1]
    _check(ok, name, value, f"a (min, max) pair of finite numbers with {lo} <= min <= max")


@dataclass(frozen=True)
class WorldConfig:
    """Size and content of a procedural off-road test site (``World.generate``)."""

    extent_m: float = 400.0
    """Side of the square world [m], centred on the origin; >= MIN_WORLD_EXTENT_M (80 m)."""
    resolution: float = 0.25
    """Edge of a world cell [m/cell]: the heightfield's vertex spacing and the class map's cell."""
    hill_wavelength_m: float = 120.0
    """Typical horizontal size of the hills [m] (the spectrum's corner wavelength)."""
    max_slope_deg: float = 30.0
    """The 99.5th percentile of the terrain slope [deg] after scaling; slopes run from flat to about
    this value (and a little past it on the steepest flanks)."""
    flat_share: float = 0.35
    """Share of the area (roughly) that is plains: the hills are multiplied by a smooth mask that
    is zero over this share; in [0, 1)."""
    roughness_m: float = 0.03
    """Standard deviation of the fine ground roughness [m] (wavelengths of a few metres, less)."""
    class_shares: tuple[float, float, float, float] = (0.25, 0.25, 0.22, 0.28)
    """Target area shares of dirt, low grass, tall grass and bush off the trails; sum to 1. Bush
    (true cost 4, passable but worth a detour) is common, so most windows hold a choice."""
    patch_size_m: float = 35.0
    """Typical size of a vegetation patch [m] (the class fields' wavelength): bush stands and
    grass patches of 10-40 m, the scale of a 7.5 s window (25-60 m of driving)."""
    low_grass_height_m: tuple[float, float] = (0.1, 0.2)
    """Range of the low grass's height [m] (a smooth field over it)."""
    tall_grass_height_m: tuple[float, float] = (0.6, 1.5)
    """Range of the tall grass's height [m] (a smooth field over it)."""
    bush_height_m: tuple[float, float] = (0.5, 2.0)
    """Range of the bushes' height [m] (a smooth field over it)."""
    low_grass_density: float = 6.0
    """Low grass's lidar hit rate inside its volume [1/m] (exponential free path)."""
    tall_grass_density: tuple[float, float] = (0.6, 1.8)
    """Range of the tall grass's hit rate [1/m], varying per cell with a smooth field (denser grass
    hides more of the ground and, partly, more risk)."""
    bush_density: float = 5.0
    """Bushes' hit rate inside their volume [1/m] (dense)."""
    n_trails: int = 6
    """Trails crossing the site from edge to edge (smooth curves); >= 1."""
    trail_bend_m: float = 6.0
    """Standard deviation of a trail's local bends [m]: lateral offsets every 30 m along it
    (``riskmap.sim.trails.TRAIL_BEND_SPACING_M``), so trails turn within a window; >= 0."""
    trail_half_width_m: float = 1.75
    """Half of a trail's cleared, flattened width [m]."""
    trail_flatten_m: float = 10.0
    """Distance from a trail's centre line over which its flattening blends into the terrain [m]."""
    tree_density_per_ha: float = 40.0
    """Mean tree count per hectare inside forest patches (about a third of the site)."""
    trunk_radius_m: tuple[float, float] = (0.15, 0.4)
    """Range of trunk radii [m]."""
    canopy_bottom_m: tuple[float, float] = (2.0, 4.0)
    """Range of the canopy's lowest point above the ground at the trunk [m]."""
    canopy_top_m: tuple[float, float] = (5.0, 8.0)
    """Range of the canopy's top above the ground at the trunk [m]."""
    canopy_radius_m: tuple[float, float] = (1.5, 3.5)
    """Range of the canopy's horizontal radius [m] (canopies are ellipsoids)."""
    rock_density_per_ha: float = 6.0
    """Mean rock count per hectare over the site (off the trails)."""
    hidden_rock_share: float = 0.4
    """Share of the rocks placed inside tall grass and lower than the grass around them."""
    rock_radius_m: tuple[float, float] = (0.35, 1.0)
    """Range of a rock's horizontal radius [m] (rocks are ellipsoids, half buried)."""
    rock_protrusion_m: tuple[float, float] = (0.3, 0.9)
    """Range of a visible rock's height above the ground [m]; hidden rocks stand 0.25 m to 0.7x
    the grass height."""
    tall_grass_cost: tuple[float, float] = (0.3, 2.0)
    """True cost of tall grass at hidden risk 0 and 1 (see ``riskmap.sim.truth``)."""

    def __post_init__(self) -> None:
        _check(
            _finite(self.extent_m) and self.extent_m >= MIN_WORLD_EXTENT_M,
            "extent_m",
            self.extent_m,
            f">= {MIN_WORLD_EXTENT_M} m (an 80 m x 80 m map must fit in the world)",
        )
        _check(
            _finite(self.resolution) and 0 < self.resolution <= 0.5,
            "resolution",
            self.resolution,
            "in (0, 0.5] m/cell",
        )
        cells = self.extent_m / self.resolution
        _check(
            abs(cells - round(cells)) < 1e-9,
            "extent_m / resolution",
            cells,
            "a whole number of cells",
        )
        for name in ("hill_wavelength_m", "patch_size_m", "trail_half_width_m", "trail_flatten_m"):
            value = getattr(self, name)
            _check(_finite(value) and value > 0, name, value, "a finite number > 0 [m]")
        _check(
            _finite(self.max_slope_deg) and 0 < self.max_slope_deg < 60,
            "max_slope_deg",
            self.max_slope_deg,
            "in (0, 60) degrees",
        )
        _check(
            _finite(self.flat_share) and 0 <= self.flat_share < 1,
            "flat_share",
            self.flat_share,
            "in [0, 1)",
        )
        _check(
            _finite(self.roughness_m) and self.roughness_m >= 0,
            "roughness_m",
            self.roughness_m,
            ">= 0",
        )
        shares = self.class_shares
        _check(
            len(shares) == 4
            and _finite(*shares)
            and min(shares) >= 0
            and abs(sum(shares) - 1) < 1e-6,
            "class_shares",
            shares,
            "four shares >= 0 (dirt, low grass, tall grass, bush) summing to 1",
        )
        for name in (
            "low_grass_height_m",
            "tall_grass_height_m",
            "bush_height_m",
            "tall_grass_density",
            "trunk_radius_m",
            "canopy_bottom_m",
            "canopy_top_m",
            "canopy_radius_m",
            "rock_radius_m",
            "rock_protrusion_m",
            "tall_grass_cost",
        ):
            _check_range(name, getattr(self, name))
        _check(
            self.low_grass_height_m[0] > 0 and self.tall_grass_height_m[0] > 0,
            "grass heights",
            (self.low_grass_height_m, self.tall_grass_height_m),
            "> 0 m",
        )
        _check(
            self.canopy_bottom_m[1] < self.canopy_top_m[0],
            "canopy_bottom_m / canopy_top_m",
            (self.canopy_bottom_m, self.canopy_top_m),
            "ranges with the highest bottom below the lowest top",
        )
        _check(
            self.rock_protrusion_m[0] > ROCK_CLEARANCE_M,
            "rock_protrusion_m",
            self.rock_protrusion_m,
            f"a range above the vehicle's clearance {ROCK_CLEARANCE_M} m",
        )
        _check(
            _finite(self.trail_bend_m) and self.trail_bend_m >= 0,
            "trail_bend_m",
            self.trail_bend_m,
            "a finite length >= 0 [m]",
        )
        for name in ("low_grass_density", "bush_density"):
            value = getattr(self, name)
            _check(_finite(value) and value > 0, name, value, "a finite rate > 0 [1/m]")
        _check(self.tall_grass_density[0] > 0, "tall_grass_density", self.tall_grass_density, "> 0")
        _check(
            isinstance(self.n_trails, int) and self.n_trails >= 1,
            "n_trails",
            self.n_trails,
            "an integer >= 1",
        )
        for name in ("tree_density_per_ha", "rock_density_per_ha"):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, name, value, "a finite density >= 0 [1/ha]")
        _check(
            _finite(self.hidden_rock_share) and 0 <= self.hidden_rock_share <= 1,
            "hidden_rock_share",
            self.hidden_rock_share,
            "in [0, 1]",
        )

    @property
    def cells(self) -> int:
        """Cells per side of the world's class map (the heightfield has one vertex more)."""
        return round(self.extent_m / self.resolution)

    @classmethod
    def default(cls) -> WorldConfig:
        """The default site: 400 m x 400 m at 0.25 m/cell (1600 x 1600 cells)."""
        return cls()

    @classmethod
    def tiny(cls) -> WorldConfig:
        """A 96 m x 96 m site at 0.25 m/cell for tests (generated in a fraction of a second).

        Denser in trees and rocks than the default so that a small window holds some of each.
        """
        return cls(
            extent_m=96.0,
            hill_wavelength_m=60.0,
            n_trails=2,
            tree_density_per_ha=60.0,
            rock_density_per_ha=15.0,
        )

    @classmethod
    def from_preset(cls, name: str) -> WorldConfig:
        """The preset called ``name``: one of ``WORLD_PRESETS``."""
        if name not in WORLD_PRESETS:
            raise ValueError(f"preset must be one of {sorted(WORLD_PRESETS)}, got {name!r}")
        return getattr(cls, name)()

    def replace(self, **changes: Any) -> WorldConfig:
        """A copy with some fields changed (validated again)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown WorldConfig fields {unknown}; fields are {sorted(known)}")
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return WorldConfig(**values)


WORLD_PRESETS: tuple[str, ...] = ("default", "tiny")
"""Names accepted by ``WorldConfig.from_preset``."""


VLP32C_ELEVATIONS_DEG: tuple[float, ...] = (
    -25.0, -15.639, -11.31, -8.843, -7.254, -6.148, -5.333, -4.667,
    -4.0, -3.667, -3.333, -3.0, -2.667, -2.333, -2.0, -1.667,
    -1.333, -1.0, -0.667, -0.333, 0.0, 0.333, 0.667, 1.0,
    1.333, 1.667, 2.333, 3.333, 4.667, 7.0, 10.333, 15.0,
)  # fmt: skip
"""The Velodyne VLP-32C's 32 beam elevations [deg], lowest first (the datasheet's laser table):
0.33 deg apart from -4 to +1.7 deg, where a sensor 2 m up sees the ground 28-340 m out."""


@dataclass(frozen=True)
class LidarConfig:
    """A spinning multi-beam lidar (defaults: a Velodyne VLP-32C "UltraPuck", the paper's)."""

    n_beams: int = 32
    """Beams (rings) per column; >= 1."""
    elevation_deg: tuple[float, float] = (-25.0, 15.0)
    """Lowest and highest beam elevation [deg]; beams are spaced uniformly between them unless
    ``beam_elevations_deg`` gives a table (the real UltraPuck packs them near the horizon)."""
    azimuth_steps: int = 1800
    """Columns per revolution (0.2 deg at 1800); >= 1."""
    rate_hz: float = 10.0
    """Revolutions per second [Hz] (for the scan timestamps of a drive; a scan is instantaneous)."""
    max_range_m: float = 100.0
    """Farthest return [m]."""
    min_range_m: float = 1.0
    """Nearest return [m]; closer hits (the vehicle itself) are dropped."""
    mount_height_m: float = 2.0
    """Sensor height above the vehicle's z [m]; the sensor is kept level (no roll or pitch)."""
    range_noise_m: float = 0.03
    """Standard deviation of the Gaussian range noise [m] (along the beam); >= 0."""
    beam_elevations_deg: tuple[float, ...] | None = None
    """Each beam's elevation [deg], lowest first: None spaces ``n_beams`` uniformly over
    ``elevation_deg``; a table (``vlp32c()``: the real sensor's) has n_beams strictly rising
    values from elevation_deg[0] to elevation_deg[1]."""

    def __post_init__(self) -> None:
        for name in ("n_beams", "azimuth_steps"):
            value = getattr(self, name)
            _check(
                isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                name,
                value,
                "an integer >= 1",
            )
        lo, hi = self.elevation_deg
        _check(
            _finite(lo, hi) and -90 < lo <= hi < 90 and (lo < hi or self.n_beams == 1),
            "elevation_deg",
            self.elevation_deg,
            "(low, high) in (-90, 90) degrees with low < high (low == high for one beam)",
        )
        for name in ("rate_hz", "max_range_m", "mount_height_m"):
            value = getattr(self, name)
            _check(_finite(value) and value > 0, name, value, "a finite number > 0")
        _check(
            _finite(self.min_range_m) and 0 <= self.min_range_m < self.max_range_m,
            "min_range_m",
            self.min_range_m,
            f"in [0, max_range_m = {self.max_range_m}) m",
        )
        _check(
            _finite(self.range_noise_m) and self.range_noise_m >= 0,
            "range_noise_m",
            self.range_noise_m,
            ">= 0 m",
        )

        table = self.beam_elevations_deg
        if table is not None:
            t = tuple(table)
            _check(
                len(t) == self.n_beams
                and _finite(*t)
                and all(a < b for a, b in itertools.pairwise(t))
                and (t[0], t[-1]) == tuple(self.elevation_deg),
                "beam_elevations_deg",
                table,
                f"None or {self.n_beams} (n_beams) strictly rising elevations [deg] from "
                f"{self.elevation_deg[0]} to {self.elevation_deg[1]} (elevation_deg)",
            )

    @property
    def n_rays(self) -> int:
        """Rays per scan: n_beams x azimuth_steps."""
        return self.n_beams * self.azimuth_steps

    @classmethod
    def ultrapuck(cls) -> LidarConfig:
        """The paper's sensor: 32 beams, -25 to +15 deg, 1800 columns, 10 Hz, 100 m, 2 m up."""
        return cls()

    @classmethod
    def vlp32c(cls) -> LidarConfig:
        """The paper's sensor with its real beam table (``VLP32C_ELEVATIONS_DEG``): the same 32
        beams, packed near the horizon instead of 1.29 deg apart (``ultrapuck``)."""
        return cls(beam_elevations_deg=VLP32C_ELEVATIONS_DEG)

    @classmethod
    def tiny(cls) -> LidarConfig:
        """A coarse lidar for tests: 32 beams, 360 columns (1 deg), 60 m range."""
        return cls(azimuth_steps=360, max_range_m=60.0)


RUBBLE = 15
"""Class id of rubble, the novel terrain: no training preset contains it, only worlds made with
``--world novel`` (``riskmap.sim.novel``). Kept apart from the regular ids (0, 1, ...) so classes
added to ``CLASS_NAMES`` never collide with it."""
NOVEL_CLASS = RUBBLE
"""The class uncertainty metrics treat as unseen in training (``riskmap.eval.uncertainty``)."""


def terrain_class_names() -> dict[int, str]:
    """Class id -> name of every terrain class a truth file's ``terrain`` may hold, the novel one
    included."""
    return {**dict(enumerate(CLASS_NAMES)), RUBBLE: "rubble"}
