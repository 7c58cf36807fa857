"""What a split's maps can show (issue 12): the expert's path on unknown cells, and the
observable oracle, the ceiling of any costmap computed from the features.

The lidar leaves most of a map unknown (no return in the cell: the ground behind vegetation,
trees and terrain, and between the far rings). A costmap made from the features can at best know
the truth where the map holds points; the **observable oracle** (``ObservableOracleCostmapper``)
is that costmap: the true cost on the cells the map holds, ``unknown_cost`` on the others (by
default the sighted expert's prior, ``riskmap.sim.expert.ExpertConfig.unknown_cost``). Its MHD
against the zero costmap's is the headroom a feature-based learner can hope for;
``path_unknown_share`` says how much of the expert's path it decides on ground the map never saw.
"""

from __future__ import annotations

import numpy as np
import torch

from riskmap.costmaps.costmapper import OracleCostmapper
from riskmap.grid import GridSpec
from riskmap.mapping.features import FEATURE_INDEX
from riskmap.sim.expert import ExpertConfig

PATH_POINT_M = 0.1
"""Spacing of the points at which ``path_unknown_share`` reads the map [m] (finer than a cell)."""
UNKNOWN_COST = ExpertConfig().unknown_cost
"""The observable oracle's price of an unknown cell: the sighted expert's prior [true cost]."""


def path_unknown_share(path: np.ndarray, unknown: np.ndarray, grid: GridSpec) -> float:
    """Share of a path's length, within the map, over unknown cells; NaN if none of it is on the
    map. path: [T, 2+] positions [m]; unknown: [nx, ny] the map's unknown layer (1 = no point);
    the path is read every ``PATH_POINT_M`` along its arc length."""
    xy = np.asarray(path, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] < 2 or len(xy) < 1 or not np.all(np.isfinite(xy[:, :2])):
        raise ValueError(f"path must be finite [T, 2+] with T >= 1, got shape {list(xy.shape)}")
    grid.check_array(unknown, "unknown")
    xy = xy[:, :2]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    if s[-1] > 0:
        t = np.arange(PATH_POINT_M / 2, s[-1], PATH_POINT_M)  # [P] midpoints of equal pieces
        xy = np.column_stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])])
    ij = grid.world_to_cell(xy)
    inside = grid.cell_in_bounds(ij)
    if not inside.any():
        return float("nan")
    ij = ij[inside]
    return float((np.asarray(unknown)[ij[:, 0], ij[:, 1]] > 0.5).mean())


class ObservableOracleCostmapper(OracleCostmapper):
    """The true cost where the map holds points, ``unknown_cost`` on its unknown cells.

    truth: the true cost [B, nx, ny] of the maps it will be asked for; None makes a template
    that ``with_truth`` turns into a costmapper (as ``OracleCostmapper``).
    """

    name = "observable_oracle"

    def __init__(
        self, unknown_cost: float = UNKNOWN_COST, truth: torch.Tensor | None = None
    ) -> None:
        if not (np.isfinite(unknown_cost) and unknown_cost >= 0):
            raise ValueError(f"unknown_cost must be a finite number >= 0, got {unknown_cost}")
        super().__init__(truth)
        self.unknown_cost = float(unknown_cost)

    def with_truth(self, truth: torch.Tensor) -> ObservableOracleCostmapper:
        return ObservableOracleCostmapper(self.unknown_cost, truth)

    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        truth = super().costmap(features, nu)  # [B, nx, ny], shapes checked
        unknown = features[:, FEATURE_INDEX["unknown"]] > 0.5  # [B, nx, ny]
        fill = torch.full_like(truth, self.unknown_cost)
        return torch.where(unknown.to(truth.device), fill, truth)
