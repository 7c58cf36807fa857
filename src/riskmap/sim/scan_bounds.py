"""Per-scan helpers of the ray caster (``riskmap.sim.raycast``), compiled with numba.

- ``sector_tops``: the sky bound, per azimuth sector, above which a rising ray can hit nothing
  (``cast_scan``'s ``sky``).
- ``gather_returns``: the rays with a return, as the arrays of a ``Scan``, in one pass.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from riskmap.sim.raycast import NONE

SKY_SECTORS = 512
"""Azimuth sectors of a scan's sky bound (``sector_tops``): 0.7 deg each."""


@numba.njit(cache=True)
def sector_tops(
    ox: float,
    oy: float,
    oz: float,
    tile_top: np.ndarray,
    x0: float,
    y0: float,
    tile_size: float,
    max_range: float,
    n_sectors: int,
) -> np.ndarray:
    """float64 [n_sectors]: per azimuth sector, a height [m] no tile a rising ray can reach
    exceeds; sector s holds the world azimuths [-pi + 2 pi s / S, -pi + 2 pi (s + 1) / S).

    ox, oy, oz: sensor position [m]; tile_top: [nt, nt] highest point per tile [m] (tile (i, j)
    spans x0 + i tile_size ... + tile_size, likewise y); max_range [m]. A rising ray from the
    sensor is above every tile beneath oz, so only tiles reaching oz or higher, within
    max_range + a tile of the sensor, count: each raises the sectors its azimuth span covers
    (a bound asin(r / d) <= pi r / (2 d) of the tile's half diagonal r at centre distance d,
    plus a sector either side); tiles within two tiles of the sensor raise every sector. A
    rising ray above its sector's value can hit no terrain or vegetation within max_range.
    """
    out = np.full(n_sectors, oz)
    nt = tile_top.shape[0]
    step = 2.0 * math.pi / n_sectors
    reach = max_range + 2.0 * tile_size
    half_diag = tile_size * math.sqrt(0.5)
    i0 = max(math.floor((ox - reach - x0) / tile_size), 0)
    i1 = min(math.floor((ox + reach - x0) / tile_size), nt - 1)
    j0 = max(math.floor((oy - reach - y0) / tile_size), 0)
    j1 = min(math.floor((oy + reach - y0) / tile_size), nt - 1)
    near = oz
    for i in range(i0, i1 + 1):
        cx = x0 + (i + 0.5) * tile_size - ox
        for j in range(j0, j1 + 1):
            top = tile_top[i, j]
            if not top >= oz:
                continue
            cy = y0 + (j + 0.5) * tile_size - oy
            d = math.sqrt(cx * cx + cy * cy)
            if d > reach:
                continue
            if d <= 2.0 * tile_size:
                near = max(near, top)
                continue
            bearing = math.atan2(cy, cx)
            half = 0.5 * math.pi * half_diag / d
            s0 = math.floor((bearing - half + math.pi) / step) - 1
            s1 = math.floor((bearing + half + math.pi) / step) + 1
            for k in range(s0, s1 + 1):
                kk = k % n_sectors
                out[kk] = max(out[kk], top)
    for k in range(n_sectors):
        out[k] = max(out[k], near)
    return out


@numba.njit(cache=True, nogil=True)
def gather_returns(
    origin: np.ndarray,
    dirs: np.ndarray,
    n_beams: int,
    out_range: np.ndarray,
    out_surface: np.ndarray,
    out_cos: np.ndarray,
    min_range: float,
    max_range: float,
    crop: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rays with a return in [min_range, max_range] [m], in ray order, from ``cast_scan``'s
    outputs: (ray int32 [N], points float64 [N, 3] = origin + range * direction [m], ring int16
    [N] = ray % n_beams, surface int8 [N], solid shade float64 [N] = 0.3 + 0.7 |cos|).

    origin: [3] [m]; dirs: [R, 3] unit directions; out_range [R] [m], out_surface int8 [R] and
    out_cos [R] as ``cast_scan`` fills them. crop: [4] (x_min, x_max, y_min, y_max) [m]: only
    points inside this closed box are kept (all inf: every point). The NumPy expressions this
    replaced, element by element, so the same bits.
    """
    keep = np.zeros(out_range.shape[0], dtype=np.bool_)
    n = 0
    for r in range(out_range.shape[0]):
        t = out_range[r]
        if out_surface[r] != NONE and t >= min_range and t <= max_range:
            x = origin[0] + t * dirs[r, 0]
            y = origin[1] + t * dirs[r, 1]
            if crop[0] <= x <= crop[1] and crop[2] <= y <= crop[3]:
                keep[r] = True
                n += 1
    ray = np.empty(n, dtype=np.int32)
    points = np.empty((n, 3))
    ring = np.empty(n, dtype=np.int16)
    surface = np.empty(n, dtype=np.int8)
    shade = np.empty(n)
    k = 0
    for r in range(out_range.shape[0]):
        t = out_range[r]
        if keep[r]:
            ray[k] = r
            for a in range(3):
                points[k, a] = origin[a] + t * dirs[r, a]
            ring[k] = r % n_beams
            surface[k] = out_surface[r]
            shade[k] = 0.3 + 0.7 * out_cos[r]
            k += 1
    return ray, points, ring, surface, shade
