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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import torch

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)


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
        if len(origin) != 2 or not all(math.isfinite(v) for v in origin):
            raise ValueError(f"origin must be two finite numbers [m], got {self.origin!r}")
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
            origin_t = torch.tensor(self.origin, dtype=xy.dtype, device=xy.device)
            return torch.floor((xy - origin_t) / self.resolution).to(torch.int64)
        origin_np = np.asarray(self.origin)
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
