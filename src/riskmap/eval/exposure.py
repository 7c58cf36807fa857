"""Risk exposure of a drive: what the vehicle actually drove over, on the hidden ground truth.

Interventions count the moments a safety driver had to act; exposure measures the risk taken in
between, which a costmap that drives through tall grass but never hits anything still shows.
Per drive (``Exposure``, accumulated along the autonomous path by ``ExposureMap.segment``):

- ``true_cost_integral``: the integral of the true cost (``riskmap.sim.truth``) along the driven
  path [cost m], sampled at the end point of each step (0.05 s, at most 0.18 m at 3.5 m/s, finer
  than the 0.25 m world cell); per km of autonomous distance it is the mean true cost x 1000.
- ``tall_grass_m``: distance with the reference point over a tall-grass cell [m].
- ``hidden_risk_m``: distance over hidden-risk cells [m]: tall grass whose hidden risk (the part
  of its cost the lidar sees little of) is at least ``HIDDEN_RISK_LEVEL``, or the near zone of a
  rock hidden in tall grass (within ``ROCK_NEAR_M`` of its lethal footprint).
- ``min_lethal_m``: the closest approach of the reference point to a lethal cell's centre [m] (the
  footprint touches one below ``SafetyConfig.footprint_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskmap.grid import GridSpec
from riskmap.sim import config as cfg
from riskmap.sim.truth import ROCK_NEAR_M, discs_on_grid
from riskmap.sim.world import World

HIDDEN_RISK_LEVEL = 0.5
"""Tall grass at least this hidden risk (in [0, 1]; true cost 0.9 and more on the default
world's 0.3-1.5 scale) is a hidden-risk cell."""


@dataclass
class Exposure:
    """Risk exposure accumulated along a path (see the module docstring)."""

    distance_m: float = 0.0
    """Path length [m]."""
    true_cost_integral: float = 0.0
    """Integral of the true cost along the path [cost m]."""
    tall_grass_m: float = 0.0
    """Distance over tall grass [m]."""
    hidden_risk_m: float = 0.0
    """Distance over hidden-risk cells [m]."""
    min_lethal_m: float = float("inf")
    """Closest approach of the reference point to a lethal cell centre [m]."""

    @property
    def true_cost_per_km(self) -> float:
        """true_cost_integral per km of path [cost] (0 for an empty path)."""
        return 1000.0 * self.true_cost_integral / self.distance_m if self.distance_m > 0 else 0.0


@dataclass(frozen=True, eq=False)
class ExposureMap:
    """The per-cell layers exposure is read from, on one grid (a world's own cells)."""

    grid: GridSpec
    """The cells."""
    cost: np.ndarray
    """float32 [nx, ny] true cost."""
    tall_grass: np.ndarray
    """bool [nx, ny] tall-grass cells."""
    hidden_risk: np.ndarray
    """bool [nx, ny] hidden-risk cells."""
    lethal_distance: np.ndarray
    """float32 [nx, ny] distance [m] of each cell centre to the nearest lethal cell centre."""

    def __post_init__(self) -> None:
        for name in ("cost", "tall_grass", "hidden_risk", "lethal_distance"):
            self.grid.check_array(getattr(self, name), name)

    @classmethod
    def of(cls, world: World, lethal_distance: np.ndarray) -> ExposureMap:
        """A world's layers on its own grid; lethal_distance [nx, ny] [m] from its hazard map
        (``HazardMap.distance``)."""
        grid = world.grid
        cost, _ = world.truth(grid)
        tall = world.classes == cfg.TALL_GRASS
        rocks = world.rocks
        hidden = rocks.hidden
        near_hidden = discs_on_grid(
            grid, rocks.xy[hidden], rocks.lethal_radius[hidden] + ROCK_NEAR_M
        )
        risky = (tall & (world.risk >= HIDDEN_RISK_LEVEL)) | near_hidden
        return cls(grid, cost.astype(np.float32), tall, risky, lethal_distance)

    def segment(self, exposure: Exposure, xy: np.ndarray) -> None:
        """Add the path xy [P, 2] [m] (P >= 2, consecutive points joined by straight steps) to
        ``exposure``: each step's length counts with the cell under its end point."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
            raise ValueError(f"xy must have shape [P >= 2, 2], got {list(xy.shape)}")
        steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)  # [P - 1] [m]
        ij = self.grid.world_to_cell(xy)
        nx, ny = self.grid.shape
        ix, iy = np.clip(ij[:, 0], 0, nx - 1), np.clip(ij[:, 1], 0, ny - 1)
        exposure.distance_m += float(steps.sum())
        exposure.true_cost_integral += float(np.dot(self.cost[ix[1:], iy[1:]], steps))
        exposure.tall_grass_m += float(steps[self.tall_grass[ix[1:], iy[1:]]].sum())
        exposure.hidden_risk_m += float(steps[self.hidden_risk[ix[1:], iy[1:]]].sum())
        exposure.min_lethal_m = min(
            exposure.min_lethal_m, float(self.lethal_distance[ix, iy].min())
        )
