"""GridSpec: the one owner of world <-> cell conversion in riskmap.

Conventions (settled here, tested in ``tests/test_grid.py``, followed everywhere):

- ``origin`` is the world xy [m] of the grid's *low corner* (the outer corner of cell (0, 0)),
  ``resolution`` is the cell edge [m/cell], ``shape`` is (nx, ny) cells.
- Cell (ix, iy) covers the half-open square
  ``[ox + ix * res, ox + (ix + 1) * res) x [oy + iy * res, oy + (iy + 1) * res)``.
- World -> cell is ``floor((p - origin) / res)``: floor, never truncation toward zero, so a point
  half a cell below the low edge is cell -1 (outside), not cell 0.
- Arrays over a grid are indexed ``[..., ix, iy]``: the second-to-last axis runs along world x,
  the last along world y. A flat cell id is ``ix * ny + iy`` (C order of such an array).

Code that cannot call these methods (the fused numba MPPI kernel) mirrors ``world_to_cell`` from
the scalars of ``GridSpec.params`` and is tested against it.

Large coordinates. ``origin`` is kept in float64, and ``world_to_cell`` subtracts it in float64
whatever the dtype of the points (NumPy promotes; torch tensors of lower precision are raised to
float64 for the subtraction when the origin is not (0, 0)), so a cell is exact for world points at
UTM-sized coordinates (4e6 m: float64 spacing 4.7e-10 m). Points that were *stored* in float32 at
such coordinates are another matter: float32's spacing is 2^(e - 23) m for |x| in [2^e, 2^(e+1)),
0.25 m at 4e6 m, so they were rounded before riskmap saw them and no code can undo it. Below
``FLOAT32_EXACT_LIMIT_M`` from the frame's origin float32 positions are within 1 mm;
``warn_if_float32_far`` says so where float32 positions arrive farther out. The mapper and the
planner re-centre on a local origin in float64 at their boundary (``mapping.features``,
``mppi.solver``) and never round a world position to float32 themselves.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import cached_property
from typing import Any, TypeVar

import numpy as np
import torch

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)

MAX_WORLD_COORDINATE_M = 1e9
"""Largest |coordinate| [m] of a grid origin or a pose: float64 resolves 1.2e-7 m there (2.6
times the Earth-Moon distance: any map frame fits); farther out cells lose their edges."""

FLOAT32_EXACT_LIMIT_M = 16384.0
"""Distance from a frame's origin [m] (2^14) below which a float32 position is within 1 mm of the
true one (half float32's spacing there, 2^-9 m ~ 2 mm); beyond it float32 positions warn."""


_NARROW_FLOATS = (
    np.dtype(np.float32),
    np.dtype(np.float16),
    torch.float32,
    torch.float16,
    torch.bfloat16,
)
"""Floating dtypes narrower than float64 (float32 or less precise)."""


def float32_spacing_m(distance_m: float) -> float:
    """The spacing [m] of float32 numbers at ``distance_m`` from zero (0.25 m at 4e6 m)."""
    return float(np.spacing(np.float32(abs(distance_m))))


def warn_if_float32_far(name: str, dtype: Any, distance_m: float) -> None:
    """Warn (RuntimeWarning) when float32 (or narrower) positions lie beyond FLOAT32_EXACT_LIMIT_M.

    dtype: the positions' dtype (NumPy or torch); distance_m: how far [m] they lie from the frame's
    origin (e.g. a pose's |x|, |y|). Such positions were rounded to float32's spacing before they
    reached riskmap; the warning names the loss and the remedy (float64, or a local frame).
    """
    if dtype not in _NARROW_FLOATS:
        return
    if not abs(distance_m) > FLOAT32_EXACT_LIMIT_M:
        return
    warnings.warn(
        f"{name} are float32 at {abs(distance_m):.3g} m from their frame's origin, where float32 "
        f"positions are {float32_spacing_m(distance_m):.3g} m apart: they lost that precision "
        "before riskmap saw them. Pass float64, or positions relative to a local origin",
        RuntimeWarning,
        stacklevel=3,
    )


@dataclass(frozen=True)
class GridSpec:
    """A regular, axis-aligned 2-D grid in the world frame."""

    origin: tuple[float, float]
    """World xy [m] of the low corner of cell (0, 0)."""
    resolution: float
    """Cell edge length [m/cell]; > 0."""
    shape: tuple[int, int]
    """Number of cells (nx, ny) along world x and y; each >= 1."""

    def __post_init__(self) -> None:
        origin = tuple(float(v) for v in self.origin)
        if len(origin) != 2 or not all(abs(v) <= MAX_WORLD_COORDINATE_M for v in origin):
            raise ValueError(
                f"origin must be two finite numbers within +-{MAX_WORLD_COORDINATE_M:g} m, got "
                f"{self.origin!r}"
            )
        resolution = float(self.resolution)
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be a finite number > 0 [m/cell], got {resolution}")
        shape = tuple(int(v) for v in self.shape)
        whole = all(s == v for s, v in zip(shape, self.shape, strict=True))
        if len(shape) != 2 or min(shape) < 1 or not whole:
            raise ValueError(f"shape must be two integers >= 1 (nx, ny), got {self.shape!r}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "shape", shape)

    @classmethod
    def centered(
        cls, center: tuple[float, float], size_m: tuple[float, float], resolution: float
    ) -> GridSpec:
        """Grid of ``round(size_m / resolution)`` cells whose centre is at world ``center`` [m]."""
        if resolution <= 0:
            raise ValueError(f"resolution must be > 0 [m/cell], got {resolution}")
        nx, ny = (round(s / resolution) for s in size_m)
        if nx < 1 or ny < 1:
            raise ValueError(
                f"size_m {size_m} at resolution {resolution} m/cell is smaller than one cell"
            )
        origin = (center[0] - nx * resolution / 2.0, center[1] - ny * resolution / 2.0)
        return cls(origin=origin, resolution=resolution, shape=(nx, ny))

    def local(self) -> GridSpec:
        """The same cells in the grid's own frame: origin (0, 0) (world xy minus ``origin``)."""
        return self._local_grid

    @cached_property
    def _local_grid(self) -> GridSpec:  # built once per grid: planners ask for it every solve
        if self.origin == (0.0, 0.0):
            return self
        return GridSpec(origin=(0.0, 0.0), resolution=self.resolution, shape=self.shape)

    @property
    def size_m(self) -> tuple[float, float]:
        """Extent along x and y [m]."""
        return (self.shape[0] * self.resolution, self.shape[1] * self.resolution)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) [m]; the max edges are excluded from the grid."""
        (ox, oy), (sx, sy) = self.origin, self.size_m
        return (ox, ox + sx, oy, oy + sy)

    @property
    def num_cells(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def params(self) -> tuple[float, float, float, int, int]:
        """(ox [m], oy [m], resolution [m/cell], nx, ny): the scalars a compiled kernel needs."""
        return (*self.origin, self.resolution, *self.shape)

    def world_to_cell(self, xy: ArrayT) -> ArrayT:
        """Cell indices (ix, iy) of world points, by floor; may lie outside the grid.

        xy: [..., 2] world positions [m] (NumPy array or torch tensor).
        Returns int64 [..., 2] of the same library.
        """
        _check_last_dim(xy, "xy")
        if isinstance(xy, torch.Tensor):
            if self.origin == (0.0, 0.0):  # a grid's own frame: nothing to subtract
                return torch.floor(xy / self.resolution).to(torch.int64)
            origin_t = torch.tensor(self.origin, dtype=torch.float64, device=xy.device)
            local = xy.to(torch.float64) - origin_t  # float64: the origin is never rounded
            return torch.floor(local / self.resolution).to(torch.int64)
        origin_np = np.asarray(self.origin, dtype=np.float64)
        return np.floor((np.asarray(xy) - origin_np) / self.resolution).astype(np.int64)

    def cell_in_bounds(self, ij: ArrayT) -> ArrayT:
        """Boolean [...] mask of cell indices ij [..., 2] that lie inside the grid."""
        _check_last_dim(ij, "ij")
        nx, ny = self.shape
        ix, iy = ij[..., 0], ij[..., 1]
        return (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)

    def contains(self, xy: ArrayT) -> ArrayT:
        """Boolean [...] mask of world points xy [..., 2] [m] that fall in a grid cell."""
        return self.cell_in_bounds(self.world_to_cell(xy))

    def flat_index(self, xy: ArrayT) -> ArrayT:
        """Flat cell id ``ix * ny + iy`` of world points xy [..., 2] [m]; -1 outside the grid."""
        ij = self.world_to_cell(xy)
        flat = ij[..., 0] * self.shape[1] + ij[..., 1]
        outside = ~self.cell_in_bounds(ij)
        flat[outside] = -1
        return flat

    def cell_to_world(self, ij: Any) -> np.ndarray:
        """World xy [m] of the centres of cells ij [..., 2] (float64 [..., 2])."""
        ij_np = np.asarray(ij, dtype=np.float64)
        _check_last_dim(ij_np, "ij")
        return np.asarray(self.origin) + (ij_np + 0.5) * self.resolution

    def cell_centers(self) -> np.ndarray:
        """World xy [m] of every cell centre, float64 [nx, ny, 2], indexed [ix, iy]."""
        nx, ny = self.shape
        ij = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), axis=-1)
        return self.cell_to_world(ij)

    def check_array(self, array: Any, name: str) -> None:
        """Raise ValueError unless ``array``'s last two axes are this grid's (nx, ny)."""
        got = tuple(array.shape[-2:])
        if array.ndim < 2 or got != self.shape:
            raise ValueError(
                f"{name} has shape {tuple(array.shape)}; its last two axes must match the grid's "
                f"(nx, ny) = {self.shape}"
            )


def _check_last_dim(a: Any, name: str) -> None:
    if a.ndim < 1 or a.shape[-1] != 2:
        raise ValueError(f"{name} must have shape [..., 2], got {tuple(a.shape)}")
