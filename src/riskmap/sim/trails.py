"""Trails of the procedural world: centre lines, the levelled ground along them, the brush
beside them. Pure functions of a generator and a ``WorldConfig`` (``riskmap.sim.world`` calls them).

A trail is a smooth edge-to-edge curve: a cubic spline through jittered control points (one every
``TRAIL_CONTROL_SPACING_M``) plus local bends of ``trail_bend_m`` every
``TRAIL_BEND_SPACING_M``, sampled every ``TRAIL_POINT_SPACING_M``. Trails alternate west-east
and south-north; each runs one way or the other with equal chance. Lengths are in metres; the
shares (``TRAIL_*_SHARE``) are fractions of the world's side ``extent_m``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.interpolate import CubicSpline

from riskmap.grid import GridSpec
from riskmap.sim.config import WorldConfig

TRAIL_CONTROL_SPACING_M = 40.0
"""Spacing of a trail's coarse control points along it [m] (its large-scale course)."""
TRAIL_MIN_CONTROL_POINTS = 4
"""Fewest coarse control points of a trail (on a small site)."""
TRAIL_ACROSS_SHARE = 0.35
"""A trail's mean cross position is uniform in +-this share of the side [1] (off the edges)."""
TRAIL_END_JITTER_SHARE = 0.08
"""Standard deviation of each end's cross offset from that mean [share of the side]."""
TRAIL_CONTROL_JITTER_SHARE = 0.05
"""Standard deviation of each control point's cross offset from the end-to-end line [share]."""
TRAIL_MAX_CROSS_SHARE = 0.45
"""Control points are clipped to +-this share of the side from the centre [1]."""
TRAIL_EDGE_INSET_SHARE = 1e-6
"""A trail's ends lie this share of the side inside the site's edge [1] (so they are inside)."""
TRAIL_POINT_SPACING_M = 0.1
"""Spacing of the points of a trail's centre line [m] (before and after densifying)."""
TRAIL_REVERSE_PROBABILITY = 0.5
"""Chance that a trail's points run from its far end [1] (trails have no preferred direction)."""
TRAIL_BEND_SPACING_M = 30.0
"""Spacing of a trail's local bends along it [m] (``WorldConfig.trail_bend_m``): a bend every
30 m turns the trail within a 7.5 s window at trail speed (8-9 m/s, 60-70 m)."""
TRAIL_SMOOTHING_SHARE = 0.5
"""The terrain a trail is levelled to is smoothed by a Gaussian of standard deviation this share
of ``WorldConfig.trail_flatten_m`` [1]."""
TRAIL_LEVELLING = 0.6
"""Share of the terrain's cross-slope a trail removes: its ground is this blend of the nearest
centre-line height and the smoothed terrain (1 would cut level shelves with steep banks)."""
TRAIL_BRUSH_WEIGHT = 1.5
"""Rise of the bush field at a trail [its standard deviations] (``brush_along_trails``)."""
TRAIL_BRUSH_M = 12.0
"""Distance over which that rise fades [m] (e-folding): brush lines a trail for a few tens of
metres on each side, so leaving a trail costs and its bends are worth following."""


def trail_lines(rng: np.random.Generator, config: WorldConfig) -> list[np.ndarray]:
    """``config.n_trails`` edge-to-edge centre lines, alternately west-east and south-north;
    each float64 [P, 2] world xy [m], points at most ``TRAIL_POINT_SPACING_M`` apart."""
    length = config.extent_m
    half = 0.5 * length - TRAIL_EDGE_INSET_SHARE * length
    n_ctrl = max(TRAIL_MIN_CONTROL_POINTS, round(length / TRAIL_CONTROL_SPACING_M))
    lines = []
    for k in range(config.n_trails):
        across = rng.uniform(-TRAIL_ACROSS_SHARE, TRAIL_ACROSS_SHARE) * length
        ends = across + rng.normal(0.0, TRAIL_END_JITTER_SHARE * length, size=2)
        s = np.linspace(0.0, 1.0, n_ctrl)
        lateral = (
            ends[0]
            + (ends[1] - ends[0]) * s
            + rng.normal(0.0, TRAIL_CONTROL_JITTER_SHARE * length, n_ctrl)
        )
        lateral = np.clip(lateral, -TRAIL_MAX_CROSS_SHARE * length, TRAIL_MAX_CROSS_SHARE * length)
        spline = CubicSpline(s, lateral)
        fine = np.linspace(0.0, 1.0, max(2, round(length / TRAIL_POINT_SPACING_M)))
        bends = trail_bends(rng, fine, config)
        a, b = -half + 2.0 * half * fine, np.clip(spline(fine) + bends, -half, half)
        line = np.column_stack([a, b]) if k % 2 == 0 else np.column_stack([b, a])
        if rng.uniform() < TRAIL_REVERSE_PROBABILITY:
            line = line[::-1]
        lines.append(densify(line, TRAIL_POINT_SPACING_M))
    return lines


def trail_bends(rng: np.random.Generator, fine: np.ndarray, config: WorldConfig) -> np.ndarray:
    """Local lateral bends [m] of a trail at the fractions ``fine`` [P] of its length: a cubic
    spline through offsets N(0, trail_bend_m^2) every ``TRAIL_BEND_SPACING_M`` (0 at both ends),
    so a trail turns within a sample's window, not only over the whole site."""
    n_ctrl = max(2, round(config.extent_m / TRAIL_BEND_SPACING_M) + 1)
    offsets = rng.normal(0.0, config.trail_bend_m, n_ctrl)
    offsets[[0, -1]] = 0.0
    return np.asarray(CubicSpline(np.linspace(0.0, 1.0, n_ctrl), offsets)(fine))


def densify(line: np.ndarray, step_m: float) -> np.ndarray:
    """Resample a polyline [P, 2] so consecutive points are at most ``step_m`` apart."""
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], max(2, math.ceil(s[-1] / step_m) + 1))
    return np.column_stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])])


def level_along_trails(
    heights: np.ndarray, lines: list[np.ndarray], grid: GridSpec, config: WorldConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The heightfield levelled along the trails, and each cell's distance to a trail.

    heights: float64 [n + 1, n + 1] vertex heights [m] of ``grid`` (n x n cells); lines: the
    centre lines (``trail_lines``). Within ``trail_half_width_m`` of a centre line the ground
    becomes the blend ``TRAIL_LEVELLING`` of the smoothed height at the nearest centre-line vertex
    and the smoothed terrain; a smoothstep fades this out by ``trail_flatten_m``. Returns
    (heights float64 [n + 1, n + 1] [m], distance float64 [n, n] [m] from each cell, the mean of
    its corners, to the nearest centre-line vertex).
    """
    n, res = config.cells, config.resolution
    on_line = np.zeros((n + 1, n + 1), dtype=bool)
    for line in lines:
        vij = np.rint((line - np.asarray(grid.origin)) / res).astype(np.int64)
        on_line[vij[:, 0], vij[:, 1]] = True
    dist_v, nearest = ndimage.distance_transform_edt(~on_line, return_indices=True)
    dist_v = dist_v * res  # [m] from each vertex to the nearest centre-line vertex
    sigma_cells = TRAIL_SMOOTHING_SHARE * config.trail_flatten_m / res
    smooth = ndimage.gaussian_filter(heights, sigma_cells, mode="nearest")
    level = smooth[nearest[0], nearest[1]]
    hw = config.trail_half_width_m
    s = np.clip((config.trail_flatten_m - dist_v) / max(config.trail_flatten_m - hw, 1e-9), 0, 1)
    weight = s * s * (3.0 - 2.0 * s)
    heights = heights + weight * (
        TRAIL_LEVELLING * level + (1 - TRAIL_LEVELLING) * smooth - heights
    )
    dist_c = 0.25 * (dist_v[:-1, :-1] + dist_v[1:, :-1] + dist_v[:-1, 1:] + dist_v[1:, 1:])
    return heights, dist_c


def brush_along_trails(bush_field: np.ndarray, dist_m: np.ndarray) -> np.ndarray:
    """The bush field [n, n] raised by ``TRAIL_BRUSH_WEIGHT`` (in its standard deviations) near
    the trails, fading as exp(-distance / TRAIL_BRUSH_M); dist_m [n, n] is each cell's distance
    to the nearest trail centre line [m]. The bush share is unchanged (it is a quantile of this
    field); bushes just crowd the trails, which are cut through the brush."""
    return np.asarray(bush_field + TRAIL_BRUSH_WEIGHT * np.exp(-dist_m / TRAIL_BRUSH_M))
