"""Per-cell statistics of a point cloud: the two passes over points and the 3 x 3 eigenvalues.

Pure functions, no configuration. The two point passes are numba kernels, one sweep each over
the N points with per-cell accumulators (no sort, no Python loop); everything per cell afterwards
is vectorized NumPy in float64.

Cell ids mirror ``GridSpec.world_to_cell`` / ``GridSpec.flat_index`` from the scalars of
``GridSpec.params`` (a compiled kernel cannot call its methods): a point is in cell
``(ix, iy) = floor(((x, y) - origin) / resolution)`` and its flat id is ``ix * ny + iy``. The
bounds are tested on the float quotient before any integer conversion, so a point at 1e300 m is
simply outside, never an integer overflow. ``tests/mapping/test_cells.py`` checks the mirror
against ``GridSpec.flat_index``.

Glossary: N points, M = nx * ny cells.
"""

from __future__ import annotations

import math

import numba
import numpy as np

N_MOMENTS = 10
"""Columns of the band-moment array: count, sum(dx, dy, dz), sum(dx dx, dx dy, dx dz, dy dy,
dy dz, dz dz), with (dx, dy, dz) [m] a point's offset from its cell's centre (xy) and from the
cell's lowest point (z); offsets keep the closed-form covariance free of cancellation."""

MIN_POINTS_PER_CHUNK = 50_000
"""Points per thread below which a pass runs on fewer threads (thread start-up is not free)."""


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _first_pass(
    points: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    nx: int,
    ny: int,
    z_ref: float,
    z_range: float,
    cell_of: np.ndarray,
    count: np.ndarray,
    z_min: np.ndarray,
    z_max: np.ndarray,
    n_nonfinite: np.ndarray,
) -> None:
    N = points.shape[0]
    n_chunks = count.shape[0]
    for t in numba.prange(n_chunks):  # one contiguous chunk of points per thread
        for i in range(t * N // n_chunks, (t + 1) * N // n_chunks):
            x = np.float64(points[i, 0])
            y = np.float64(points[i, 1])
            z = np.float64(points[i, 2])
            cell_of[i] = -1
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                n_nonfinite[t] += 1
                continue
            fx = (x - ox) / res
            fy = (y - oy) / res
            zr = z - z_ref
            if not (fx >= 0.0 and fx < nx and fy >= 0.0 and fy < ny and abs(zr) <= z_range):
                continue
            c = int(fx) * ny + int(fy)  # floor == truncation for fx, fy >= 0
            cell_of[i] = c
            count[t, c] += 1
            if zr < z_min[t, c]:
                z_min[t, c] = zr
            if zr > z_max[t, c]:
                z_max[t, c] = zr


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _band_pass(
    points: np.ndarray,
    cell_of: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    ny: int,
    z_ref: float,
    z_base: np.ndarray,
    z_limit: np.ndarray,
    moments: np.ndarray,
    z_max: np.ndarray,
) -> None:
    N = points.shape[0]
    n_chunks = moments.shape[0]
    for t in numba.prange(n_chunks):
        for i in range(t * N // n_chunks, (t + 1) * N // n_chunks):
            c = cell_of[i]
            if c < 0:
                continue
            zr = np.float64(points[i, 2]) - z_ref
            if not zr < z_limit[c]:
                continue
            ix = c // ny
            iy = c - ix * ny
            dx = np.float64(points[i, 0]) - (ox + (ix + 0.5) * res)
            dy = np.float64(points[i, 1]) - (oy + (iy + 0.5) * res)
            dz = zr - z_base[c]
            moments[t, c, 0] += 1.0
            moments[t, c, 1] += dx
            moments[t, c, 2] += dy
            moments[t, c, 3] += dz
            moments[t, c, 4] += dx * dx
            moments[t, c, 5] += dx * dy
            moments[t, c, 6] += dx * dz
            moments[t, c, 7] += dy * dy
            moments[t, c, 8] += dy * dz
            moments[t, c, 9] += dz * dz
            if zr > z_max[t, c]:
                z_max[t, c] = zr


def _n_chunks(n_points: int) -> int:
    """Point chunks, one per numba thread (a single chunk for small clouds)."""
    return max(1, min(numba.get_num_threads(), n_points // MIN_POINTS_PER_CHUNK))


def column_min_max(
    points: np.ndarray,
    params: tuple[float, float, float, int, int],
    z_ref: float,
    z_range: float = np.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """First pass: which cell each point falls in, and every cell's count, min and max height.

    points: [N, C >= 3] world xyz [m] (float32 or float64; columns past z are ignored).
    params: ``GridSpec.params``, (ox [m], oy [m], resolution [m/cell], nx, ny).
    z_ref: height [m] subtracted from every z (the vehicle's z).
    z_range: [m]; a point with |z - z_ref| > z_range is outside the map.
    Returns ``(cell_of, count, z_min, z_max, n_nonfinite)``: cell_of int64 [N] flat cell id
    (-1 for a non-finite point or one outside the grid or the height range); count int64 [M];
    z_min, z_max float64 [M] [m above z_ref] (+inf / -inf in an empty cell); n_nonfinite, the
    points with a NaN or inf in x, y or z. Exact (no rounding-order dependence).
    """
    ox, oy, res, nx, ny = params
    M = nx * ny
    T = _n_chunks(points.shape[0])
    cell_of = np.empty(points.shape[0], dtype=np.int64)
    count = np.zeros((T, M), dtype=np.int64)
    z_min = np.full((T, M), np.inf)
    z_max = np.full((T, M), -np.inf)
    n_nonfinite = np.zeros(T, dtype=np.int64)
    _first_pass(
        points,
        float(ox),
        float(oy),
        float(res),
        int(nx),
        int(ny),
        float(z_ref),
        float(z_range),
        cell_of,
        count,
        z_min,
        z_max,
        n_nonfinite,
    )
    return cell_of, count.sum(0), z_min.min(0), z_max.max(0), int(n_nonfinite.sum())


def band_moments(
    points: np.ndarray,
    cell_of: np.ndarray,
    params: tuple[float, float, float, int, int],
    z_ref: float,
    z_base: np.ndarray,
    z_limit: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Second pass: moments and max height of the points below each cell's height limit.

    points: [N, C >= 3] as in ``column_min_max``; cell_of: int64 [N] from it.
    z_base: float64 [M] [m above z_ref], the z each cell's offsets are taken from (its lowest
    point; any finite value where the cell is empty).
    z_limit: float64 [M] [m above z_ref]; a point is kept where ``z - z_ref < z_limit`` (strict).
    Returns ``(moments, z_max)``: moments float64 [M, N_MOMENTS] (see ``N_MOMENTS``), z_max
    float64 [M] [m above z_ref] of the kept points (-inf where none was kept). The sums are
    accumulated per thread chunk, so their last bits depend on the numba thread count (fixed
    thread count: bitwise reproducible).
    """
    ox, oy, res, nx, ny = params
    M = nx * ny
    T = _n_chunks(points.shape[0])
    moments = np.zeros((T, M, N_MOMENTS))
    z_max = np.full((T, M), -np.inf)
    _band_pass(
        points,
        cell_of,
        float(ox),
        float(oy),
        float(res),
        int(ny),
        float(z_ref),
        np.ascontiguousarray(z_base, dtype=np.float64),
        np.ascontiguousarray(z_limit, dtype=np.float64),
        moments,
        z_max,
    )
    return moments.sum(0) if T > 1 else moments[0], z_max.max(0)


def covariance_from_moments(moments: np.ndarray) -> np.ndarray:
    """Population covariance [m^2] of each cell's kept points, as its six entries, float64 [6, M].

    moments: [M, N_MOMENTS] from ``band_moments``. Rows are (xx, yy, zz, xy, xz, yz) of
    ``cov = E[d d^T] - E[d] E[d]^T`` (divided by the count, not count - 1). Cells with no point get
    zeros.
    """
    m = moments.T  # [N_MOMENTS, M]
    inv_n = 1.0 / np.maximum(m[0], 1.0)
    mx, my, mz = m[1] * inv_n, m[2] * inv_n, m[3] * inv_n
    return np.stack(
        [
            m[4] * inv_n - mx * mx,
            m[7] * inv_n - my * my,
            m[9] * inv_n - mz * mz,
            m[5] * inv_n - mx * my,
            m[6] * inv_n - mx * mz,
            m[8] * inv_n - my * mz,
        ]
    )


def sym3_eigvalsh(cov: np.ndarray) -> np.ndarray:
    """Eigenvalues of symmetric 3 x 3 matrices in closed form, descending, float64 [..., 3].

    cov: [..., 3, 3] symmetric. See ``sym3_eigvalsh_entries``.
    """
    entries = np.stack(
        [
            cov[..., 0, 0],
            cov[..., 1, 1],
            cov[..., 2, 2],
            cov[..., 0, 1],
            cov[..., 0, 2],
            cov[..., 1, 2],
        ]
    )
    return np.moveaxis(sym3_eigvalsh_entries(entries), 0, -1)


def sym3_eigvalsh_entries(entries: np.ndarray) -> np.ndarray:
    """Eigenvalues of symmetric 3 x 3 matrices given as six entries, descending, float64 [3, ...].

    entries: [6, ...] rows (a00, a11, a22, a01, a02, a12). The trigonometric method (Smith 1961):
    with q = tr(A) / 3, p = sqrt(tr((A - qI)^2) / 6) and B = (A - qI) / p, the eigenvalues are
    ``q + 2 p cos(acos(det(B) / 2) / 3 + 2 pi k / 3)``, k = 0, 1, 2. Where p = 0 (A = qI) all three
    are q. Absolute error about eps * |lambda_1|, so the small eigenvalue of a flat or thin cloud
    is zero to about 1e-16 relative. Results are clipped to >= 0 (a covariance's are).
    """
    a00, a11, a22, a01, a02, a12 = np.asarray(entries, dtype=np.float64)
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    off = a01 * a01 + a02 * a02 + a12 * a12
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    safe_p = np.where(p > 0.0, p, 1.0)
    det = (
        b00 * (b11 * b22 - a12 * a12)
        - a01 * (a01 * b22 - a12 * a02)
        + a02 * (a01 * a12 - b11 * a02)
    )  # det(A - qI)
    r = np.clip(det / (2.0 * safe_p**3), -1.0, 1.0)
    phi = (
        np.arccos(r) / 3.0
    )  # in [0, pi / 3]: cos(phi) >= cos(phi - 2 pi / 3) >= cos(phi + 2 pi / 3)
    lam1 = q + 2.0 * p * np.cos(phi)
    lam3 = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    lam2 = np.clip(3.0 * q - lam1 - lam3, lam3, lam1)  # guard the order against rounding
    return np.maximum(np.stack([lam1, lam2, lam3]), 0.0)


def shape_features(lam: np.ndarray, valid: np.ndarray, fill: float) -> np.ndarray:
    """Table I's eigenvalue features, float64 [4, M]: svd1, svd2, svd3, roughness.

    lam: [3, M] covariance eigenvalues [m^2], lambda_1 >= lambda_2 >= lambda_3 >= 0.
    valid: bool [M], where the features are defined; elsewhere (and where lambda_1 == 0, all
    points coincident) every feature is ``fill``.
    svd1 = (l1 - l2) / l1 (linearity), svd2 = (l2 - l3) / l1 (planarity), svd3 = l3 / l1
    (scattering), roughness = l3 / (l1 + l2 + l3) (change of curvature); all in [0, 1].
    """
    l1, l2, l3 = lam
    ok = valid & (l1 > 0.0)
    d1 = np.where(ok, l1, 1.0)
    total = np.where(ok, l1 + l2 + l3, 1.0)
    out = np.stack([(l1 - l2) / d1, (l2 - l3) / d1, l3 / d1, l3 / total])
    return np.where(ok[None, :], out, fill)
