"""Registered point clouds to the paper's 12-layer bird's-eye-view feature map.

Implements Table I and Algorithm 4 (appendix) of Triest et al., ICRA 2023: an 80 m x 80 m map at
0.5 m/cell (160 x 160 cells) with 12 layers, in the order ``FEATURE_NAMES``. This module is the one
place the layer names are defined; every other module refers to them through ``FEATURE_NAMES`` /
``FEATURE_INDEX``.

Conventions
-----------
- **Grid.** The map is axis-aligned in the world frame (it does not turn with the vehicle's yaw)
  and centred on the vehicle's xy *snapped to the cell lattice*: its centre is
  ``resolution * floor(xy / resolution + 0.5)``, so cell boundaries sit on a fixed world lattice and
  a cell means the same patch of ground from one frame to the next (grid_map's convention). The
  vehicle lies within half a cell of the centre. The cell count is GridSpec's
  ``round(size_m / resolution)``; all world <-> cell conversion is ``GridSpec``'s (``map_grid``).
- **Heights** (height_low, height_mean, height_high, height_max, terrain) are metres above the
  vehicle's z (``pose[2]``), as the authors do, so a map does not change when the whole scene and
  the pose are lifted together. Points more than ``MapConfig.max_height`` above or below it are
  outside the map, like points outside its xy extent.
- **Coordinates.** Every point coordinate is taken to float64 and measured from the map's grid
  in float64 (``cells``), so the same scene gives the same map at any offset (UTM-sized
  coordinates included) for float64 points, and for float32 points stored relative to a nearby
  ``origin`` (``build_features(..., origin=)``). float32 world coordinates far from zero were
  rounded before they reached riskmap (0.25 m at 4e6 m); that is not recoverable, and they warn.
- **Overhang band.** A point is *in the band* of its cell when ``z < terrain + k_overhang``
  (Table I's ``p_z < t_z + k_overhang``; Algorithm 4 writes ``X[i, j, 2]``, which is not yet
  computed there, so we read it as the terrain).

Where Table I and Algorithm 4 disagree, or are silent, we chose:

- height_low = min z of *all* the cell's points (Algorithm 4: the terrain is built from it before
  the band is known, so it cannot depend on the band). height_mean and height_high use the band's
  points only (both sources agree there); height_max uses all points.
- A known cell with no point in the band (only overhang, e.g. canopy with no return below it) gets
  height_mean = height_high = terrain (diff = 0: nothing in the vehicle's way) and the shape fill.
- slope = |grad terrain| = sqrt((dT/dx)^2 + (dT/dy)^2) as rise over run [m/m], i.e. the tangent of
  the inclination; not Table I's 0.5 (|dT/dx| + |dT/dy|), which depends on the map's heading (a
  45-degree-rotated ramp reads sqrt(2) times steeper) and has no clean unit. On a ramp along x
  both agree up to the factor 0.5.
- lambda_1 >= lambda_2 >= lambda_3 are the eigenvalues of the band points' population covariance
  [m^2] (the standard eigenvalue shape features), not the singular values of the centred points
  (which are sqrt(n lambda_i) and would change every ratio except at the extremes: a line and an
  isotropic blob read the same both ways).
- The shape features (svd1, svd2, svd3, roughness) are defined for cells with at least
  ``min_shape_points`` (>= 3) band points whose covariance is not zero; other cells get
  ``shape_fill``.
- terrain = the min-height layer inflated into unknown cells within ``inflate_cells`` cells (window
  mean of known cells), then low-passed by a normalized Gaussian of ``smooth_sigma`` cells; cells
  out of the inflation's reach get ``unknown_fill``. Terrain and slope are the only layers defined
  in unknown cells; the other height layers, diff and shape are ``unknown_fill`` / ``shape_fill``
  there, and unknown = 1 exactly where a cell has no (finite, in-map) point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from riskmap.grid import MAX_WORLD_COORDINATE_M, GridSpec, warn_if_float32_far
from riskmap.mapping import cells, terrain

FEATURE_NAMES: tuple[str, ...] = (
    "height_low",
    "height_mean",
    "height_high",
    "height_max",
    "terrain",
    "slope",
    "diff",
    "svd1",
    "svd2",
    "svd3",
    "roughness",
    "unknown",
)
"""The 12 map layers, in the order of ``Features.data``'s first axis (Table I)."""

FEATURE_INDEX: dict[str, int] = {name: i for i, name in enumerate(FEATURE_NAMES)}
"""Layer name -> index along ``Features.data``'s first axis."""

HEIGHT_LAYERS: tuple[str, ...] = FEATURE_NAMES[:5]
"""The layers holding heights [m above the vehicle's z]: height_low ... height_max, terrain."""

MIN_SHAPE_POINTS = 3
"""The fewest points for which a 3 x 3 covariance can have three non-zero eigenvalues."""


@dataclass(frozen=True)
class MapConfig:
    """Size, resolution and filter parameters of the lidar feature map (defaults: the paper's)."""

    size_m: tuple[float, float] = (80.0, 80.0)
    """Map extent (along world x, along world y) [m]; at least one cell each way."""
    resolution: float = 0.5
    """Cell edge [m/cell]; finite and > 0."""
    k_overhang: float = 2.0
    """Overhang limit [m]: points at or above terrain + k_overhang are left out of height_mean,
    height_high, diff and the shape features (a canopy does not make its cell a wall). > 0. The
    paper gives no value; 2 m is about the clearance of its ATV."""
    inflate_cells: int = 2
    """Reach of the terrain inflation into unknown cells [cells, Chebyshev distance]; >= 1."""
    smooth_sigma: float = 1.0
    """Standard deviation of the terrain's Gaussian low-pass [cells]; >= 0 (0: no smoothing)."""
    max_height: float = 100.0
    """Vertical half-extent of the map [m]: points with |z - vehicle z| > max_height are ignored."""
    min_shape_points: int = MIN_SHAPE_POINTS
    """Fewest band points in a cell for the shape features to be computed; >= 3."""
    shape_fill: float = 0.0
    """Value of svd1, svd2, svd3 and roughness where they are undefined."""
    unknown_fill: float = 0.0
    """Value of the height layers and diff in unknown cells [m above the vehicle's z] (and of
    terrain beyond the inflation's reach); the authors turn such values into 0."""

    def __post_init__(self) -> None:
        size = tuple(float(v) for v in self.size_m)
        if len(size) != 2 or not all(math.isfinite(v) and v > 0 for v in size):
            raise ValueError(f"size_m must be two finite lengths > 0 [m], got {self.size_m!r}")
        res = float(self.resolution)
        if not (math.isfinite(res) and res > 0):
            raise ValueError(f"resolution must be a finite number > 0 [m/cell], got {res}")
        if min(round(s / res) for s in size) < 1:
            raise ValueError(
                f"size_m {size} at resolution {res} m/cell is smaller than one cell; "
                "expected each side >= resolution"
            )
        _check_positive("k_overhang", self.k_overhang)
        _check_positive("max_height", self.max_height)
        if int(self.inflate_cells) != self.inflate_cells or self.inflate_cells < 1:
            raise ValueError(f"inflate_cells must be an integer >= 1, got {self.inflate_cells!r}")
        if not (math.isfinite(self.smooth_sigma) and self.smooth_sigma >= 0):
            raise ValueError(
                f"smooth_sigma must be finite and >= 0 [cells], got {self.smooth_sigma}"
            )
        if int(self.min_shape_points) != self.min_shape_points or self.min_shape_points < 3:
            raise ValueError(
                f"min_shape_points must be an integer >= 3, got {self.min_shape_points!r}"
            )
        for name in ("shape_fill", "unknown_fill"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        object.__setattr__(self, "size_m", size)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "inflate_cells", int(self.inflate_cells))
        object.__setattr__(self, "min_shape_points", int(self.min_shape_points))

    @classmethod
    def paper(cls) -> MapConfig:
        """The paper's map: 80 m x 80 m at 0.5 m/cell (160 x 160 cells)."""
        return cls()

    @property
    def shape(self) -> tuple[int, int]:
        """Cells (nx, ny), by GridSpec's rule round(size_m / resolution)."""
        return (round(self.size_m[0] / self.resolution), round(self.size_m[1] / self.resolution))


@dataclass(frozen=True)
class Features:
    """One feature map: 12 layers over a grid, plus what the builder dropped."""

    data: np.ndarray
    """float32 [12, nx, ny], layers in ``names`` order, indexed [layer, ix, iy]."""
    grid: GridSpec
    """The map's cells (origin, resolution, shape)."""
    pose: tuple[float, float, float, float]
    """Vehicle pose (x [m], y [m], z [m], yaw [rad]) the map was built around; heights are
    relative to its z."""
    n_points: int = 0
    """Points that fell in the map (finite, inside its xy extent and height range)."""
    n_nonfinite: int = 0
    """Points dropped because x, y or z was NaN or inf."""
    names: tuple[str, ...] = field(default=FEATURE_NAMES)
    """Layer names, always ``FEATURE_NAMES``."""

    def __post_init__(self) -> None:
        if self.names != FEATURE_NAMES:
            raise ValueError(f"names must be FEATURE_NAMES {FEATURE_NAMES}, got {self.names!r}")
        expected = (len(FEATURE_NAMES), *self.grid.shape)
        if self.data.shape != expected or self.data.dtype != np.float32:
            raise ValueError(
                f"data must be float32 {list(expected)} (layers, nx, ny), got "
                f"{self.data.dtype} {list(self.data.shape)}"
            )

    def layer(self, name: str) -> np.ndarray:
        """The [nx, ny] layer called ``name`` (a view into ``data``)."""
        if name not in FEATURE_INDEX:
            raise ValueError(f"name must be one of {FEATURE_NAMES}, got {name!r}")
        return self.data[FEATURE_INDEX[name]]

    @property
    def known(self) -> np.ndarray:
        """bool [nx, ny]: cells that hold at least one point (unknown == 0)."""
        return self.layer("unknown") == 0


def map_grid(config: MapConfig, pose: Any) -> GridSpec:
    """The grid of the map around ``pose``: centred on its xy snapped to the cell lattice.

    pose: [4] (x [m], y [m], z [m], yaw [rad]). Centre = ``res * floor(xy / res + 0.5)`` [m].
    """
    p = check_pose(pose)
    res = config.resolution
    center = (res * math.floor(p[0] / res + 0.5), res * math.floor(p[1] / res + 0.5))
    return GridSpec.centered(center=center, size_m=config.size_m, resolution=res)


def build_features(
    points: Any, pose: Any, config: MapConfig, origin: Any = (0.0, 0.0, 0.0)
) -> Features:
    """Build the 12-layer feature map of registered ``points`` around ``pose``.

    points: [N, C] x, y, z [m] in world axes, relative to ``origin`` (C >= 3; further columns such
    as intensity are ignored), float32 or float64. Points with a NaN or inf coordinate are dropped
    and counted (``Features.n_nonfinite``); points outside the map are ignored; N = 0 gives an
    all-unknown map.
    pose: [4] vehicle (x [m], y [m], z [m], yaw [rad]) in the world frame; yaw is unused (the map
    is axis-aligned).
    config: the map's size, resolution and filters.
    origin: [3] world xyz [m] (float64) of the points' frame: a float32 cloud at UTM-sized
    coordinates keeps its precision when it is stored relative to a nearby origin and the
    origin is given here. The default (0, 0, 0): the points are world coordinates.
    Returns ``Features`` with data float32 [12, nx, ny] on a world-frame grid (identical for the
    same scene at any offset: every coordinate is taken to float64 and re-centred on the grid
    before any rounding). float32 points farther than ``grid.FLOAT32_EXACT_LIMIT_M`` from their
    frame's origin are already rounded to float32's spacing (0.25 m at 4e6 m) and warn. See the
    module docstring for the grid, height and layer conventions.
    """
    pts = check_points(points)
    p = check_pose(pose)
    o = _check_origin(origin)
    grid = map_grid(config, p)
    nx, ny = grid.shape
    warn_if_float32_far(
        "points", pts.dtype, max(abs(p[0] - o[0]), abs(p[1] - o[1]), abs(p[2] - o[2]))
    )
    # The grid and the vehicle's z in the points' frame, in float64 (exact for a nearby origin).
    params = (grid.origin[0] - o[0], grid.origin[1] - o[1], grid.resolution, nx, ny)
    z_ref = p[2] - o[2]

    # Pass 1 over points: cell ids, counts, min/max height.
    cell_of, count, z_min, z_max, n_nonfinite = cells.column_min_max(
        pts, params, z_ref, config.max_height
    )
    known = count > 0  # [M]

    # Terrain: inflate min height into unknown cells, low-pass, fill beyond reach.
    filled, reached = terrain.inflate(
        z_min.reshape(nx, ny), known.reshape(nx, ny), config.inflate_cells
    )
    terr = terrain.low_pass(filled, reached, config.smooth_sigma)
    terr = np.where(reached, terr, config.unknown_fill)  # [nx, ny]
    slope = terrain.slope(terr, reached, config.resolution)
    terr_flat = terr.ravel()

    # Pass 2 over points: band moments and band max, below terrain + k_overhang.
    z_base = np.where(known, z_min, 0.0)
    moments, band_max = cells.band_moments(
        pts, cell_of, params, z_ref, z_base, terr_flat + config.k_overhang
    )
    n_band = moments[:, 0]
    in_band = n_band > 0
    fill = config.unknown_fill
    on_terrain = np.where(known, terr_flat, fill)  # a known cell with an empty band
    height_mean = np.where(in_band, z_base + moments[:, 3] / np.maximum(n_band, 1.0), on_terrain)
    height_high = np.where(in_band, band_max, on_terrain)
    height_low = np.where(known, z_min, fill)
    height_max = np.where(known, z_max, fill)
    diff = np.where(known, height_high - terr_flat, fill)

    # The shape features of the cells that can have them (min_shape_points band points; most
    # of a map's cells hold fewer or none): every step is per cell, so the values are the
    # whole map's there, and the other cells get shape_fill either way.
    valid = n_band >= config.min_shape_points  # [M]
    shape = np.full((4, nx * ny), config.shape_fill, dtype=np.float64)
    lam = cells.sym3_eigvalsh_entries(cells.covariance_from_moments(moments[valid]))  # [3, V]
    shape[:, valid] = cells.shape_features(lam, np.ones(lam.shape[1], bool), config.shape_fill)

    flat_layers = np.stack([height_low, height_mean, height_high, height_max])  # [4, M]
    data = np.empty((len(FEATURE_NAMES), nx, ny), dtype=np.float32)
    data[FEATURE_INDEX["height_low"] : FEATURE_INDEX["height_max"] + 1] = flat_layers.reshape(
        4, nx, ny
    )
    data[FEATURE_INDEX["terrain"]] = terr
    data[FEATURE_INDEX["slope"]] = slope
    data[FEATURE_INDEX["diff"]] = diff.reshape(nx, ny)
    data[FEATURE_INDEX["svd1"] : FEATURE_INDEX["roughness"] + 1] = shape.reshape(4, nx, ny)
    data[FEATURE_INDEX["unknown"]] = (~known).reshape(nx, ny)
    return Features(
        data=data,
        grid=grid,
        pose=(p[0], p[1], p[2], p[3]),
        n_points=int(count.sum()),
        n_nonfinite=n_nonfinite,
    )


def check_points(points: Any) -> np.ndarray:
    """Validate a point array; returns it as float32 or float64 [N, C >= 3] (no copy if it is).

    Raises ValueError naming ``points`` for a non-array, a shape other than [N, C >= 3], or a
    non-floating dtype (integers, booleans, complex, objects).
    """
    if not isinstance(points, np.ndarray):
        raise ValueError(f"points must be a NumPy array [N, 3+] of floats, got {type(points)}")
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points must have shape [N, 3] or [N, 4+], got {list(points.shape)}")
    if not np.issubdtype(points.dtype, np.floating):
        raise ValueError(f"points must have a float dtype (float32/float64), got {points.dtype}")
    if points.dtype not in (np.float32, np.float64):
        return points.astype(np.float64)
    return points


def check_pose(pose: Any) -> tuple[float, float, float, float]:
    """Validate a pose [4] (x [m], y [m], z [m], yaw [rad]); returns it as four Python floats."""
    try:
        arr = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"pose must be 4 numbers (x, y, z, yaw), got {pose!r}") from error
    if arr.shape != (4,):
        raise ValueError(f"pose must have shape [4] (x, y, z, yaw), got {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"pose must be finite, got {arr.tolist()}")
    if np.any(np.abs(arr[:3]) > MAX_WORLD_COORDINATE_M):
        raise ValueError(
            f"pose x, y, z must lie within +-{MAX_WORLD_COORDINATE_M:g} m, got {arr[:3].tolist()}"
        )
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def _check_origin(origin: Any) -> tuple[float, float, float]:
    """Validate the points' frame origin [3] (x [m], y [m], z [m]); three Python floats."""
    try:
        arr = np.asarray(origin, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"origin must be 3 numbers (x, y, z) [m], got {origin!r}") from error
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"origin must be 3 finite numbers (x, y, z) [m], got {origin!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value}")
