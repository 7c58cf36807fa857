"""What an obstacle intervention ran into: the lethal patch behind each event (issue 14).

The safety driver (``riskmap.eval.safety``) records an obstacle event's kind and the point of the
vehicle's predicted path whose footprint touched a lethal cell, not how large that lethal thing is.
A trunk, a rock and a slope bank are all "obstacles", and so is one 0.25 m cell of ground at
25.5 degrees (a slope past ``SLOPE_LIMIT_RAD`` by a fraction of a degree): on the demo's courses
about a third of the feature-based costmaps' obstacle events are such slivers, which no 0.5 m
lidar map resolves (README, Table III: "Where the obstacle interventions come from").

``hazard_patches`` names, for points near lethal cells, the patch (the 8-connected component of
lethal cells of one ``HazardMap``) nearest each point: its kind, its size in cells and square
metres, and how far its nearest cell's centre lies from the point. A diagnostic only: nothing in
the closed loop calls it, so drives and their result files are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from riskmap.eval.course import HAZARD_NAMES, NONE, HazardMap

__all__ = ["HazardPatch", "hazard_patches"]


@dataclass(frozen=True)
class HazardPatch:
    """The lethal patch nearest a point (``hazard_patches``)."""

    kind: str
    """The hazard kind of the patch's cell nearest the point (``HAZARD_NAMES``)."""
    cells: int
    """Cells in the patch (8-connected lethal cells of any kind) [cells of the hazard grid]."""
    area_m2: float
    """The patch's area [m^2]: ``cells`` times the cell's area."""
    distance_m: float
    """From the point to the centre of the patch's nearest cell [m]."""


def hazard_patches(hazards: HazardMap, points: np.ndarray) -> list[HazardPatch | None]:
    """The lethal patch nearest each of points [P, 2] [m] (world frame), or None for a point
    when ``hazards`` holds no lethal cell. Patches are 8-connected components of the cells whose
    kind is not NONE (a slope bank touching a rock is one patch, named by the nearer cell)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must have shape [P, 2] [m], got {list(points.shape)}")
    lethal = hazards.kind != NONE
    if not lethal.any():
        return [None] * len(points)
    labels, _ = ndimage.label(lethal, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel())  # [components + 1] cells
    ii, jj = np.nonzero(lethal)
    grid = hazards.grid
    centres = grid.cell_to_world(np.stack([ii, jj], 1))  # [L, 2] m
    out: list[HazardPatch | None] = []
    for p in points:
        d = np.linalg.norm(centres - p, axis=1)  # [L] m
        k = int(np.argmin(d))
        cells = int(sizes[labels[ii[k], jj[k]]])
        out.append(
            HazardPatch(
                kind=HAZARD_NAMES[int(hazards.kind[ii[k], jj[k]])],
                cells=cells,
                area_m2=cells * grid.resolution**2,
                distance_m=float(d[k]),
            )
        )
    return out
