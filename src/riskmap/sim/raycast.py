"""Exact ray casting against the world's geometry, with vegetation as a random volume (numba).

Pure kernels over plain arrays; ``riskmap.sim.lidar`` packs a world into them (``Scene``).

- **Terrain**: the triangulated heightfield of ``riskmap.sim.terrain``. A ray is marched over
  square tiles of ``TILE_CELLS`` x ``TILE_CELLS`` cells (2-D DDA), skipping a tile when the ray
  stays above the tile's highest vertex + vegetation; inside a tile, over its cells (DDA again),
  skipping a cell the same way. In a cell the ray's path is split where it crosses the diagonal;
  on each piece the height of the ray above the triangle's plane, g(t), is linear in t, so the hit
  (g = 0) is solved exactly.
- **Vegetation**: on the same pieces the ray is inside the cell's volume where 0 <= g(t) <= the
  cell's vegetation height (an exact interval); the optical depth ``sum(rate * length)`` is
  accumulated along the ray, and the ray returns from the vegetation where it passes a threshold
  E ~ Exp(1) drawn per ray: an exponential free path at the cells' hit rates [1/m].
- **Objects** (trunk cylinders with caps, canopy and rock ellipsoids with a vertical axis): exact
  ray-quadric intersections, tested only for the objects binned to the ray's azimuth column
  (``bin_objects``): an object of horizontal radius R at horizontal distance d can only be hit by
  rays whose azimuth is within asin(R / d) of its bearing.
- The nearest hit wins; the march stops at the nearest object hit or the maximum range.
- **Sky**: a rising ray stops marching once it is above every tile it could still cross: per
  scan, ``riskmap.sim.scan_bounds.sector_tops`` bounds the tiles' tops per azimuth sector
  (about half of the rays point at the sky, and one bound for the whole world kept them
  marching over its highest hill). Stopping there changes no result: every tile it skips would
  have been skipped anyway.
- **Crop** (optional): a ray stops marching a margin past a given box (a map's extent), so the
  hits inside it are exactly the uncropped ones.

Randomness is counter-based (splitmix64 of a scan key and the ray index): no generator state, the
same rays give the same draws on any thread count.
"""

from __future__ import annotations

import math

import numba
import numpy as np

TILE_CELLS = 8
"""Cells per side of the coarse tiles the march skips over."""

NONE, TERRAIN, VEGETATION, TRUNK, CANOPY, ROCK = range(6)
"""Surface codes of a ray's hit (``Scan.surface``); NONE: no return."""
SURFACE_NAMES: tuple[str, ...] = ("none", "terrain", "vegetation", "trunk", "canopy", "rock")
"""Surface code -> name."""

CYLINDER, ELLIPSOID = 0, 1
"""Object shape codes."""

_GOLDEN64 = np.uint64(0x9E3779B97F4A7C15)
_INF = 1e300


@numba.njit(cache=True, inline="always")
def _mix64(z: np.uint64) -> np.uint64:
    """splitmix64 finaliser: a bijection of 64-bit words with full avalanche."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True, inline="always")
def _uniform(key: np.uint64, counter: np.uint64) -> float:
    """A uniform draw in (0, 1) from (key, counter)."""
    h = _mix64(key + counter * _GOLDEN64)
    return (float(h >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True)
def bin_objects(
    ox: float,
    oy: float,
    yaw: float,
    n_columns: int,
    max_range: float,
    objects: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Objects each azimuth column can hit, as CSR: (start int64 [n_columns + 1], items int64).

    ox, oy: sensor xy [m]; yaw: azimuth of column 0 [rad]; column c looks along
    yaw + 2 pi c / n_columns. objects: [M, 5] (cx, cy, z0, z1, radius_h). Objects farther than
    max_range + radius are left out. Columns within asin(R / d) of the bearing (plus a rounding
    margin) get the object; a sensor inside an object's horizontal disc gives it every column.
    """
    m = objects.shape[0]
    step = 2.0 * math.pi / n_columns
    lo = np.zeros(m, dtype=np.int64)
    hi = np.full(m, -1, dtype=np.int64)
    for k in range(m):
        ddx = objects[k, 0] - ox
        ddy = objects[k, 1] - oy
        r = objects[k, 4]
        d = math.sqrt(ddx * ddx + ddy * ddy)
        if d - r > max_range:
            continue
        if d <= r * (1.0 + 1e-9):
            lo[k] = 0
            hi[k] = n_columns - 1
            continue
        half = math.asin(r / d) + 1e-9
        bearing = math.atan2(ddy, ddx) - yaw
        c0 = math.ceil((bearing - half) / step)
        c1 = math.floor((bearing + half) / step)
        if c1 - c0 + 1 >= n_columns:
            c0 = 0
            c1 = n_columns - 1
        lo[k] = c0
        hi[k] = c1
    counts = np.zeros(n_columns + 1, dtype=np.int64)
    for k in range(m):
        for c in range(lo[k], hi[k] + 1):
            counts[c % n_columns + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    items = np.empty(start[-1], dtype=np.int64)
    for k in range(m):
        for c in range(lo[k], hi[k] + 1):
            cc = c % n_columns
            items[fill[cc]] = k
            fill[cc] += 1
    return start, items


@numba.njit(cache=True, inline="always")
def _hit_object(
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    obj: np.ndarray,
    shape: int,
) -> tuple[float, float]:
    """Nearest t > 0 [m] where the unit ray meets the object, and |cos| of the incidence; inf."""
    cx, cy, z0, z1, r = obj[0], obj[1], obj[2], obj[3], obj[4]
    px, py = ox - cx, oy - cy
    if shape == CYLINDER:
        best, cos = _INF, 0.0
        a = dx * dx + dy * dy
        if a > 0.0:
            b = px * dx + py * dy
            c = px * px + py * py - r * r
            disc = b * b - a * c
            if disc >= 0.0:
                t = (-b - math.sqrt(disc)) / a
                if t > 0.0:
                    z = oz + t * dz
                    if z0 <= z <= z1:
                        best = t
                        nx, ny = px + t * dx, py + t * dy
                        cos = abs(nx * dx + ny * dy) / r
        if dz != 0.0:
            for zc in (z0, z1):
                t = (zc - oz) / dz
                if 0.0 < t < best:
                    qx, qy = px + t * dx, py + t * dy
                    if qx * qx + qy * qy <= r * r:
                        best = t
                        cos = abs(dz)
        return best, cos
    # ellipsoid, vertical axis: scale z by r / rv to a sphere of radius r
    zc = 0.5 * (z0 + z1)
    s = r / (0.5 * (z1 - z0))
    pz = (oz - zc) * s
    ez = dz * s
    a = dx * dx + dy * dy + ez * ez
    b = px * dx + py * dy + pz * ez
    c = px * px + py * py + pz * pz - r * r
    disc = b * b - a * c
    if disc < 0.0:
        return _INF, 0.0
    t = (-b - math.sqrt(disc)) / a
    if t <= 0.0:
        return _INF, 0.0
    # gradient of the implicit function at the hit: (x, y, z s^2) up to a factor
    nx, ny, nz = px + t * dx, py + t * dy, (pz + t * ez) * s
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    return t, abs(nx * dx + ny * dy + nz * dz) / max(norm, 1e-300)


@numba.njit(cache=True, inline="always")
def _cell(
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    ta: float,
    tb: float,
    ix: int,
    iy: int,
    x0: float,
    y0: float,
    res: float,
    heights: np.ndarray,
    veg_h: float,
    rate: float,
    tau: float,
    threshold: float,
) -> tuple[int, float, float, float]:
    """The ray's segment [ta, tb] in cell (ix, iy): (surface code or NONE, t, |cos|, new tau)."""
    h00 = heights[ix, iy]
    h10 = heights[ix + 1, iy]
    h01 = heights[ix, iy + 1]
    h11 = heights[ix + 1, iy + 1]
    cx0 = x0 + ix * res
    cy0 = y0 + iy * res
    inv = 1.0 / res
    ua = (ox + ta * dx - cx0) * inv
    va = (oy + ta * dy - cy0) * inv
    ub = (ox + tb * dx - cx0) * inv
    vb = (oy + tb * dy - cy0) * inv
    wa = ua - va
    wb = ub - vb
    ts = tb
    if (wa < 0.0 < wb) or (wb < 0.0 < wa):
        ts = ta + (tb - ta) * wa / (wa - wb)
    p0 = ta
    for piece in range(2):
        p1 = ts if piece == 0 else tb
        if piece == 1 and ts >= tb:
            break
        if p1 <= p0:
            p0 = p1
            continue
        tm = 0.5 * (p0 + p1)
        um = (ox + tm * dx - cx0) * inv
        vm = (oy + tm * dy - cy0) * inv
        if um >= vm:
            gu, gv = h10 - h00, h11 - h10
        else:
            gu, gv = h11 - h01, h01 - h00
        u0 = (ox + p0 * dx - cx0) * inv
        v0 = (oy + p0 * dy - cy0) * inv
        u1 = (ox + p1 * dx - cx0) * inv
        v1 = (oy + p1 * dy - cy0) * inv
        g0 = oz + p0 * dz - (h00 + gu * u0 + gv * v0)
        g1 = oz + p1 * dz - (h00 + gu * u1 + gv * v1)
        if rate > 0.0:
            if g0 == g1:
                lo, hi = (p0, p1) if 0.0 <= g0 <= veg_h else (p1, p1)
            else:
                sa = p0 + (p1 - p0) * (0.0 - g0) / (g1 - g0)
                sb = p0 + (p1 - p0) * (veg_h - g0) / (g1 - g0)
                lo = max(min(sa, sb), p0)
                hi = min(max(sa, sb), p1)
            if hi > lo:
                depth = rate * (hi - lo)
                if tau + depth >= threshold:
                    return VEGETATION, lo + (threshold - tau) / rate, 1.0, tau
                tau += depth
        if g1 < 0.0 or g0 < 0.0:
            t = p0 if g0 <= 0.0 else p0 + (p1 - p0) * g0 / (g0 - g1)
            # unit normal of the plane h = h00 + gu u + gv v: (-gu / res, -gv / res, 1)
            nx, ny = -gu * inv, -gv * inv
            cos = abs(nx * dx + ny * dy + dz) / math.sqrt(nx * nx + ny * ny + 1.0)
            return TERRAIN, t, cos, tau
        p0 = p1
    return NONE, tb, 0.0, tau


@numba.njit(cache=True, inline="always")  # a call per ray passed ~60 words of arguments
def _march(
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    t_end: float,
    t_stop: float,
    key: np.uint64,
    counter: np.uint64,
    heights: np.ndarray,
    cell_top: np.ndarray,
    tile_top: np.ndarray,
    top: float,
    veg_height: np.ndarray,
    veg_rate: np.ndarray,
    x0: float,
    y0: float,
    res: float,
) -> tuple[int, float, float]:
    """March one unit ray from t = 0 to t_end over the heightfield: (surface code, t, |cos|).

    The march gives up (NONE) at the first tile it enters at t >= t_stop [m] (``cast_scan``'s
    crop; inf: never): every hit before t_stop is the one a full march finds, bit for bit.

    The ray's vegetation threshold E ~ Exp(1) is drawn from (key, counter) at the first
    vegetated cell it meets (most rays meet none: the draw, a logarithm, is skipped for them).
    """
    n = heights.shape[0] - 1
    threshold = -1.0  # not drawn yet
    nt = tile_top.shape[0]
    size = res * TILE_CELLS
    cx = min(max(math.floor((ox - x0) / size), 0), nt - 1)
    cy = min(max(math.floor((oy - y0) / size), 0), nt - 1)
    sx, tnx, tdx = _dda_axis(ox, dx, x0, size, cx)
    sy, tny, tdy = _dda_axis(oy, dy, y0, size, cy)
    t = 0.0
    tau = 0.0
    while True:
        t_out = min(tnx, tny, t_end)
        z_in, z_out = oz + dz * t, oz + dz * t_out
        if (dz > 0.0 and z_in > top) or t >= t_stop:
            return NONE, t_end, 0.0
        if min(z_in, z_out) <= tile_top[cx, cy]:
            # fine march over the tile's cells
            i_lo, j_lo = cx * TILE_CELLS, cy * TILE_CELLS
            i_hi, j_hi = min(i_lo + TILE_CELLS, n) - 1, min(j_lo + TILE_CELLS, n) - 1
            ix = min(max(math.floor((ox + t * dx - x0) / res), i_lo), i_hi)
            iy = min(max(math.floor((oy + t * dy - y0) / res), j_lo), j_hi)
            fsx, fnx, fdx = _dda_axis(ox, dx, x0, res, ix)
            fsy, fny, fdy = _dda_axis(oy, dy, y0, res, iy)
            ta = t
            while True:
                tb = min(fnx, fny, t_out)
                if tb > ta and min(oz + dz * ta, oz + dz * tb) <= cell_top[ix, iy]:
                    rate = veg_rate[ix, iy]
                    if rate > 0.0 and threshold < 0.0:
                        threshold = -math.log(_uniform(key, counter))
                    kind, th, cos, tau = _cell(
                        ox, oy, oz, dx, dy, dz, ta, tb, ix, iy, x0, y0, res, heights,
                        veg_height[ix, iy], rate, tau, threshold,
                    )  # fmt: skip
                    if kind != NONE:
                        return kind, th, cos
                if tb >= t_out:
                    break
                ta = max(ta, tb)
                if fnx < fny:
                    ix += fsx
                    fnx += fdx
                    if ix < i_lo or ix > i_hi:
                        break
                else:
                    iy += fsy
                    fny += fdy
                    if iy < j_lo or iy > j_hi:
                        break
        if t_out >= t_end:
            return NONE, t_end, 0.0
        t = t_out
        if tnx < tny:
            cx += sx
            tnx += tdx
            if cx < 0 or cx >= nt:
                return NONE, t_end, 0.0
        else:
            cy += sy
            tny += tdy
            if cy < 0 or cy >= nt:
                return NONE, t_end, 0.0


@numba.njit(cache=True, inline="always")
def _exit(o: float, d: float, lo: float, hi: float) -> float:
    """The t at which o + t d leaves [lo, hi] (o inside), inf if never or the bounds are inf."""
    if d > 0.0:
        return (hi - o) / d if hi < _INF else _INF
    if d < 0.0:
        return (lo - o) / d if lo > -_INF else _INF
    return _INF


@numba.njit(cache=True, inline="always")
def _dda_axis(o: float, d: float, lo: float, size: float, i: int) -> tuple[int, float, float]:
    """(step, t of the next boundary, t between boundaries) along one axis of a DDA."""
    if d > 0.0:
        return 1, (lo + (i + 1) * size - o) / d, size / d
    if d < 0.0:
        return -1, (lo + i * size - o) / d, -size / d
    return 0, _INF, _INF


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def cast_scan(
    origin: np.ndarray,
    dirs: np.ndarray,
    n_beams: int,
    heights: np.ndarray,
    cell_top: np.ndarray,
    tile_top: np.ndarray,
    top: float,
    veg_height: np.ndarray,
    veg_rate: np.ndarray,
    x0: float,
    y0: float,
    res: float,
    objects: np.ndarray,
    shapes: np.ndarray,
    kinds: np.ndarray,
    col_start: np.ndarray,
    col_items: np.ndarray,
    max_range: float,
    noise_sigma: float,
    key: np.uint64,
    out_range: np.ndarray,
    out_surface: np.ndarray,
    out_cos: np.ndarray,
    sky: np.ndarray,
    crop: np.ndarray,
    crop_margin: float,
) -> None:
    """Cast every ray of one scan; fills out_range [R] [m], out_surface int8 [R], out_cos [R].

    origin: [3] sensor position [m]. dirs: [R, 3] unit directions, R = n_columns * n_beams, ray
    r = c * n_beams + b (column-major). The range is the exact hit distance plus Gaussian noise of
    ``noise_sigma`` [m]; out_surface is NONE where nothing is hit within ``max_range``.
    sky: [S] ``sector_tops`` of this origin (a rising ray above its azimuth's sector value
    stops marching; ``top`` bounds it too). crop: [4] (x_min, x_max, y_min, y_max) [m] holding
    the origin (or all inf: no crop): a ray stops marching crop_margin [m] after it leaves that
    box, so every hit inside it is the uncropped one; rays with no hit by then read NONE.
    """
    ox, oy, oz = origin[0], origin[1], origin[2]
    n_columns = col_start.shape[0] - 1
    n_sectors = sky.shape[0]
    sector = 2.0 * math.pi / n_sectors
    for c in numba.prange(n_columns):
        r0 = c * n_beams
        bearing = math.atan2(dirs[r0, 1], dirs[r0, 0])
        s = min(max(math.floor((bearing + math.pi) / sector), 0), n_sectors - 1)
        top_c = min(top, sky[s])
        for b in range(n_beams):
            r = c * n_beams + b
            dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
            t_obj, cos_obj, k_obj = max_range, 0.0, -1
            for q in range(col_start[c], col_start[c + 1]):
                k = col_items[q]
                t, cos = _hit_object(ox, oy, oz, dx, dy, dz, objects[k], shapes[k])
                if t < t_obj:
                    t_obj, cos_obj, k_obj = t, cos, k
            counter = np.uint64(3 * r)
            t_stop = min(_exit(ox, dx, crop[0], crop[1]), _exit(oy, dy, crop[2], crop[3]))
            t_stop += crop_margin
            kind, t, cos = _march(
                ox, oy, oz, dx, dy, dz, t_obj, t_stop, key, counter, heights, cell_top,
                tile_top, top_c, veg_height, veg_rate, x0, y0, res,
            )  # fmt: skip
            if kind == NONE and k_obj >= 0:
                kind, t, cos = kinds[k_obj], t_obj, cos_obj
            if kind != NONE and noise_sigma > 0.0:
                u1 = _uniform(key, counter + np.uint64(1))
                u2 = _uniform(key, counter + np.uint64(2))
                t += noise_sigma * math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
            out_range[r] = t
            out_surface[r] = kind
            out_cos[r] = cos
