"""A simulated spinning lidar (Velodyne UltraPuck-like) that scans a ``World``.

``Lidar(config).scan(world, pose, index)`` casts ``n_beams x azimuth_steps`` rays from a sensor
``mount_height_m`` above the vehicle, level, its column 0 looking along the vehicle's yaw, and
returns the hits registered in the world frame, as the paper's odometry stack gives them. Rays are
cast exactly against the world's solid geometry (``riskmap.sim.raycast``); vegetation returns
points from inside its volume with an exponential free path. Occlusion and the thinning of points
with range come from the geometry alone. A scan is instantaneous (no motion during a revolution).

Intensity (a unitless return strength in [0, 1]): the surface's ``REFLECTIVITY`` times
(0.3 + 0.7 |cos incidence|) on solids; on vegetation, its reflectivity times a uniform draw in
[0.5, 1] (leaves at random angles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from riskmap.sim import raycast, scan_bounds
from riskmap.sim.config import LidarConfig
from riskmap.sim.world import World

REFLECTIVITY = np.array([0.0, 0.30, 0.55, 0.40, 0.60, 0.25], dtype=np.float32)
"""Reflectivity per surface code (none, terrain, vegetation, trunk, canopy, rock)."""
_MASK64 = (1 << 64) - 1
CROP_MARGIN_M = 1.0
"""How far past a crop box a ray still marches [m] (plus 10 range-noise sigmas), so a hit just
outside it whose noise pulls it back inside is not lost."""
NO_CROP = np.full(4, np.inf) * np.array([-1.0, 1.0, -1.0, 1.0])
"""The crop box of an uncropped scan: (x_min, x_max, y_min, y_max) = (-inf, inf, -inf, inf)."""


@dataclass(frozen=True, eq=False)
class Scan:
    """One revolution's returns, registered in the world frame."""

    points: np.ndarray
    """float64 [N, 3] world-frame x, y, z [m]."""
    intensity: np.ndarray
    """float32 [N] return strength in [0, 1]."""
    ring: np.ndarray
    """int16 [N] beam index, 0 = lowest."""
    ray: np.ndarray
    """int32 [N] flat ray index column * n_beams + ring (matches ``Lidar.ray_directions``)."""
    surface: np.ndarray
    """int8 [N] what each point came from (``raycast.SURFACE_NAMES``): simulator truth for tests
    and pictures, not a sensor output; learners must not read it."""
    origin: np.ndarray
    """float64 [3] sensor position [m]."""
    pose: tuple[float, float, float, float]
    """Vehicle pose (x [m], y [m], z [m], yaw [rad]) of the scan."""
    index: int
    """Scan index (keys the random draws with the world's seed)."""

    def __len__(self) -> int:
        return len(self.points)


@dataclass(frozen=True, eq=False)
class Scene:
    """A world packed for the ray caster (built once per world by ``Lidar``)."""

    cell_top: np.ndarray
    """float64 [n, n]: highest corner + vegetation height per cell [m]."""
    tile_top: np.ndarray
    """float64 [ceil(n / TILE_CELLS)] x 2: highest cell_top per tile [m]."""
    top: float
    """Highest point of the terrain and vegetation [m]."""
    objects: np.ndarray
    """float64 [M, 5] (cx, cy, z0, z1, horizontal radius) of trunks, canopies and rocks."""
    shapes: np.ndarray
    """int8 [M] raycast.CYLINDER or raycast.ELLIPSOID."""
    kinds: np.ndarray
    """int8 [M] surface code: TRUNK, CANOPY or ROCK."""

    @classmethod
    def from_world(cls, world: World) -> Scene:
        h = world.heights
        corners = np.maximum(np.maximum(h[:-1, :-1], h[1:, :-1]), np.maximum(h[:-1, 1:], h[1:, 1:]))
        cell_top = corners + world.veg_height
        n, k = cell_top.shape[0], raycast.TILE_CELLS
        nt = -(-n // k)
        padded = np.full((nt * k, nt * k), -np.inf)
        padded[:n, :n] = cell_top
        tile_top = padded.reshape(nt, k, nt, k).max(axis=(1, 3))
        trees, rocks = world.trees, world.rocks
        trunks = np.column_stack(
            [trees.xy, trees.trunk_bottom, trees.trunk_top, trees.trunk_radius]
        )
        canopies = np.column_stack(
            [trees.xy, trees.canopy_bottom, trees.canopy_top, trees.canopy_radius]
        )
        stones = np.column_stack(
            [
                rocks.xy,
                rocks.center_z - rocks.radius_v,
                rocks.center_z + rocks.radius_v,
                rocks.radius_h,
            ]
        )
        objects = np.concatenate([trunks, canopies, stones]).reshape(-1, 5)
        counts = (len(trees), len(trees), len(rocks))
        shapes = np.repeat(
            np.array([raycast.CYLINDER, raycast.ELLIPSOID, raycast.ELLIPSOID], np.int8), counts
        )
        kinds = np.repeat(np.array([raycast.TRUNK, raycast.CANOPY, raycast.ROCK], np.int8), counts)
        top = float(cell_top.max())
        return cls(cell_top, tile_top, top, np.ascontiguousarray(objects), shapes, kinds)


class Lidar:
    """A spinning lidar; holds its beam table and the packed scene of the last world scanned."""

    def __init__(self, config: LidarConfig | None = None) -> None:
        config = LidarConfig.ultrapuck() if config is None else config
        if not isinstance(config, LidarConfig):
            raise ValueError(f"config must be a LidarConfig, got {type(config)}")
        self.config = config
        table = config.beam_elevations_deg
        if table is None:
            lo, hi = (math.radians(v) for v in config.elevation_deg)
            self.elevation = np.linspace(lo, hi, config.n_beams)  # [B] rad
        else:
            self.elevation = np.radians(np.array(table, dtype=np.float64))
        """float64 [B] beam elevations [rad], lowest first."""
        self.azimuth = 2.0 * np.pi * np.arange(config.azimuth_steps) / config.azimuth_steps
        """float64 [C] column azimuths relative to the vehicle's yaw [rad]."""
        self._scene: tuple[World, Scene] | None = None

    def scene(self, world: World) -> Scene:
        """The packed scene of ``world`` (cached for the last world)."""
        if self._scene is None or self._scene[0] is not world:
            self._scene = (world, Scene.from_world(world))
        return self._scene[1]

    def prime(self, world: World, scene: Scene) -> None:
        """Scan ``world`` with ``scene``, its ``Scene.from_world`` packed once elsewhere (a
        simulate task gets it beside the world instead of packing it again)."""
        self._scene = (world, scene)

    def sensor_origin(self, world: World, pose: Any) -> tuple[np.ndarray, tuple[float, ...]]:
        """Sensor position [3] [m] and the resolved pose (x, y, z, yaw) for a vehicle pose."""
        p = _check_pose(pose)
        xy = np.array(p[:2])
        if not bool(world.contains(xy)):
            raise ValueError(
                f"pose xy {p[:2]} must lie inside the world, extent {world.extent} [m]"
            )
        z = float(world.height_at(xy)) if p[2] is None else p[2]
        resolved = (p[0], p[1], z, p[3])
        return np.array([p[0], p[1], z + self.config.mount_height_m]), resolved

    def ray_directions(self, yaw: float) -> np.ndarray:
        """float64 [C * B, 3] unit ray directions in the world frame, ray c * B + b."""
        az = self.azimuth[:, None] + yaw  # [C, 1]
        el = self.elevation[None, :]  # [1, B]
        ce = np.cos(el)
        dirs = np.stack(
            np.broadcast_arrays(ce * np.cos(az), ce * np.sin(az), np.sin(el)), axis=-1
        )  # [C, B, 3]
        return np.ascontiguousarray(dirs.reshape(-1, 3))

    def scan(self, world: World, pose: Any, index: int = 0, crop: Any = None) -> Scan:
        """One scan of ``world`` from a vehicle at ``pose``.

        pose: [4] (x [m], y [m], z [m] or None, yaw [rad]); z None puts the vehicle on the ground
        at xy. The sensor sits ``mount_height_m`` above z. index: scan number >= 0; the random
        draws (vegetation, noise) are keyed by (world.seed, index), so a scan is reproducible.
        crop: None, or [4] world box (x_min, x_max, y_min, y_max) [m] holding the sensor: only
        the returns inside it (closed), their points, rings, rays and surfaces bit-identical to
        the uncropped scan's, and rays stop marching ``CROP_MARGIN_M`` (+ 10 noise sigmas) past
        it (a map's extent: the mapper drops every point outside it anyway). Vegetation
        intensities are drawn per return in order, so a cropped scan's differ from the full
        scan's (solids' do not). Raises ValueError for a pose outside the world or
        a crop box that is not 4 ordered finite values around the sensor.
        """
        origin, resolved, dirs, key, cast = self._cast(world, pose, index, crop)
        ray, points, ring, kind, shade = scan_bounds.gather_returns(origin, dirs, *cast)
        veg = np.flatnonzero(kind == raycast.VEGETATION)
        shade[veg] = 0.5 + 0.5 * _leaf_draws(key, ray)[veg]
        return Scan(
            points=points,
            intensity=(REFLECTIVITY[kind] * shade).astype(np.float32),
            ring=ring,
            ray=ray,
            surface=kind,
            origin=origin,
            pose=(resolved[0], resolved[1], float(resolved[2]), resolved[3]),
            index=int(index),
        )

    def scan_points(self, world: World, pose: Any, index: int = 0, crop: Any = None) -> np.ndarray:
        """``scan(world, pose, index, crop).points`` (float64 [N, 3] world-frame returns [m]),
        the same bits, without the rest of the scan: no intensities (their vegetation draws
        were about a tenth of a closed-loop scan's time), rings or surfaces. What a mapper
        reads; the same checks and errors as ``scan``."""
        origin, _, dirs, _, cast = self._cast(world, pose, index, crop)
        return scan_bounds.gather_returns(origin, dirs, *cast)[1]

    def _cast(
        self, world: World, pose: Any, index: int, crop: Any
    ) -> tuple[np.ndarray, tuple[float, ...], np.ndarray, int, tuple[Any, ...]]:
        """Cast one scan: (sensor origin [3], resolved pose, ray directions [R, 3], the scan's
        key, the rest of ``gather_returns``'s arguments)."""
        if isinstance(index, bool) or not isinstance(index, int | np.integer) or index < 0:
            raise ValueError(f"index must be an integer >= 0, got {index!r}")
        origin, resolved = self.sensor_origin(world, pose)
        box = NO_CROP if crop is None else _check_crop(crop, origin)
        scene = self.scene(world)
        cfg = self.config
        yaw = resolved[3]
        dirs = self.ray_directions(yaw)
        col_start, col_items = raycast.bin_objects(
            origin[0], origin[1], yaw, cfg.azimuth_steps, cfg.max_range_m, scene.objects
        )
        n_rays = cfg.n_rays
        rng_range = np.empty(n_rays)
        surface = np.empty(n_rays, dtype=np.int8)
        cos = np.empty(n_rays)
        key = scan_key(world.seed, int(index))
        (x0, _, y0, _) = world.extent
        sky = scan_bounds.sector_tops(
            origin[0], origin[1], origin[2], scene.tile_top, x0, y0,
            world.grid.resolution * raycast.TILE_CELLS, cfg.max_range_m, scan_bounds.SKY_SECTORS,
        )  # fmt: skip
        raycast.cast_scan(
            origin, dirs, cfg.n_beams, world.heights, scene.cell_top, scene.tile_top, scene.top,
            world.veg_height, world.veg_density, x0, y0, world.grid.resolution, scene.objects,
            scene.shapes, scene.kinds, col_start, col_items, cfg.max_range_m, cfg.range_noise_m,
            np.uint64(key), rng_range, surface, cos, sky, box,
            CROP_MARGIN_M + 10.0 * cfg.range_noise_m,
        )  # fmt: skip
        rest = (cfg.n_beams, rng_range, surface, cos, cfg.min_range_m, cfg.max_range_m, box)
        return origin, resolved, dirs, key, rest


def scan_key(seed: int, index: int) -> int:
    """The 64-bit key of scan ``index`` of the world with ``seed`` (splitmix64 of both)."""
    z = (int(seed) * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019) & _MASK64
    z = _splitmix(z ^ _splitmix((int(index) + 1) * 0xD1B54A32D192ED03 & _MASK64))
    return z


def _splitmix(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def _leaf_draws(key: int, rays: np.ndarray) -> np.ndarray:
    """Uniform [0, 1) draws per ray for vegetation intensity, from the scan key (NumPy)."""
    rng = np.random.default_rng([key & 0xFFFFFFFF, key >> 32])
    return np.asarray(rng.uniform(0.0, 1.0, len(rays)))


def _check_crop(crop: Any, origin: np.ndarray) -> np.ndarray:
    """crop as float64 [4] (x_min, x_max, y_min, y_max) [m]; ValueError unless it is 4 finite,
    ordered values whose box holds the sensor's xy."""
    try:
        box = np.array(crop, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"crop must be 4 numbers (x_min, x_max, y_min, y_max), got {crop!r}"
        ) from error
    if box.shape != (4,) or not np.all(np.isfinite(box)) or box[0] >= box[1] or box[2] >= box[3]:
        raise ValueError(
            f"crop must be 4 finite values x_min < x_max, y_min < y_max [m], got {crop!r}"
        )
    if not (box[0] <= origin[0] <= box[1] and box[2] <= origin[1] <= box[3]):
        raise ValueError(f"crop {box.tolist()} must hold the sensor's xy {origin[:2].tolist()}")
    return box


def _check_pose(pose: Any) -> tuple[float, float, float | None, float]:
    try:
        values = list(pose)
    except TypeError as error:
        raise ValueError(f"pose must be 4 values (x, y, z or None, yaw), got {pose!r}") from error
    if len(values) != 4:
        raise ValueError(f"pose must be 4 values (x, y, z or None, yaw), got {len(values)}")
    out: list[float | None] = []
    for i, v in enumerate(values):
        if v is None and i == 2:
            out.append(None)
            continue
        try:
            f = float(v)
        except (TypeError, ValueError) as error:
            raise ValueError(f"pose[{i}] must be a number, got {v!r}") from error
        if not math.isfinite(f):
            raise ValueError(f"pose[{i}] must be finite, got {f}")
        out.append(f)
    x, y, z, yaw = out
    assert x is not None and y is not None and yaw is not None
    return x, y, z, yaw
