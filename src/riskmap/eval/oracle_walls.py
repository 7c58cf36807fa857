"""The oracle's costmap for a drive's maps, computed once on a world-wide lattice and sliced.

The closed loop's oracle plans on the true cost of each map's cells with every lethal cell
(``World.truth``'s and ``HazardMap.lethal_on``'s) raised to a wall cost. Both are per cell: a
cell's value is a function of its centre and its edges alone (the terrain sampled around the
centre, the class and risk under it, the discs that overlap its square). A drive's maps all lie
on one lattice (``map_grid`` snaps their centres to it), so ``OracleWalls`` computes the walls
once on a lattice grid covering the world and the maps' reach beyond it, and each map is a
slice of it: about 4 ms of truth per refresh becomes a copy.

The slice is used only where it is the same computation: the map's cell centres and cell edges,
per axis, equal the lattice's bit for bit (checked on each call, microseconds); otherwise (a
map off the lattice or past it) the map's walls are computed directly. One step is not checked:
which cells a disc's bounding box spans is rounded per grid, so a disc edge within one rounding
step (about 1e-13 m) of a cell edge could be tested on one grid and not the other
(``riskmap.sim.truth.discs_on_grid``); the tests compare whole drives' maps bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from riskmap.eval.course import HazardMap
from riskmap.grid import GridSpec
from riskmap.sim.world import World

__all__ = ["OracleWalls", "oracle_walls"]


def oracle_walls(
    world: World, hazards: HazardMap, grid: GridSpec, lethal_cost: float
) -> np.ndarray:
    """The oracle's costmap float32 [nx, ny] on ``grid``: the true cost, with every cell that
    is lethal in the truth or holds a lethal cell of ``hazards`` at ``lethal_cost``."""
    cost, lethal = world.truth(grid)
    lethal = lethal | hazards.lethal_on(grid)  # every lethal 0.25 m cell
    return np.asarray(np.where(lethal, np.float32(lethal_cost), cost), dtype=np.float32)


class OracleWalls:
    """``oracle_walls`` for many maps of one drive, sliced from one lattice (module docstring).

    world, hazards, lethal_cost: as ``oracle_walls``. reach_m: how far [m] past the world's
    edge a map may reach (half the map's side is enough for maps centred in the world); >= 0.
    The lattice is laid on the first map asked for, at its resolution.
    """

    def __init__(
        self, world: World, hazards: HazardMap, lethal_cost: float, reach_m: float
    ) -> None:
        if not (math.isfinite(reach_m) and reach_m >= 0):
            raise ValueError(f"reach_m must be a finite number >= 0 [m], got {reach_m}")
        self.world, self.hazards, self.lethal_cost = world, hazards, float(lethal_cost)
        self.reach_m = float(reach_m)
        self.lattice: GridSpec | None = None
        self._walls: np.ndarray | None = None  # float32 [NX, NY] on the lattice

    def on(self, grid: GridSpec) -> np.ndarray:
        """The oracle's costmap float32 [nx, ny] on ``grid`` (a copy; equal to
        ``oracle_walls(world, hazards, grid, lethal_cost)``)."""
        if self._walls is None:
            self._lay(grid)
        offset = self._offset(grid)
        if offset is None:
            return oracle_walls(self.world, self.hazards, grid, self.lethal_cost)
        (i, j), (nx, ny) = offset, grid.shape
        assert self._walls is not None
        return self._walls[i : i + nx, j : j + ny].copy()

    def _lay(self, grid: GridSpec) -> None:
        """The lattice through ``grid``'s cells covering the world plus ``reach_m``, and its
        walls."""
        x0, x1, y0, y1 = self.world.extent
        res, r = grid.resolution, self.reach_m
        below = (
            math.ceil((grid.origin[0] - (x0 - r)) / res),
            math.ceil((grid.origin[1] - (y0 - r)) / res),
        )  # [cells] from the lattice's origin to the grid's
        origin = (grid.origin[0] - below[0] * res, grid.origin[1] - below[1] * res)
        shape = (
            math.ceil((x1 + r - origin[0]) / res) + 1,
            math.ceil((y1 + r - origin[1]) / res) + 1,
        )
        self.lattice = GridSpec(origin=origin, resolution=res, shape=shape)
        self._walls = oracle_walls(self.world, self.hazards, self.lattice, self.lethal_cost)

    def _offset(self, grid: GridSpec) -> tuple[int, int] | None:
        """(i, j): the lattice cell of ``grid``'s cell (0, 0), where the grid's cells lie in
        the lattice and their centres and edges are the lattice's, bit for bit; else None."""
        lattice = self.lattice
        assert lattice is not None
        if grid.resolution != lattice.resolution:
            return None
        offset = []
        for axis in (0, 1):
            k = round((grid.origin[axis] - lattice.origin[axis]) / grid.resolution)
            n, total = grid.shape[axis], lattice.shape[axis]
            if k < 0 or k + n > total:
                return None
            if not (
                np.array_equal(_edges(grid, axis, 0, n), _edges(lattice, axis, k, n))
                and np.array_equal(_centres(grid, axis, 0, n), _centres(lattice, axis, k, n))
            ):
                return None
            offset.append(k)
        return offset[0], offset[1]


def _edges(grid: GridSpec, axis: int, first: int, n: int) -> np.ndarray:
    """Low cell edges [n] [m] along axis of cells first ... first + n - 1 (``discs_on_grid``)."""
    return grid.origin[axis] + np.arange(first, first + n) * grid.resolution


def _centres(grid: GridSpec, axis: int, first: int, n: int) -> np.ndarray:
    """Cell centres [n] [m] along axis, as ``GridSpec.cell_to_world`` computes them."""
    index = np.arange(first, first + n, dtype=np.float64)
    return np.asarray(grid.origin[axis], np.float64) + (index + 0.5) * grid.resolution
