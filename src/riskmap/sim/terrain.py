"""Random fields and heightfield geometry of the procedural world. Pure functions.

- ``smooth_field``: a periodic Gaussian random field by spectral synthesis (white noise shaped in
  the Fourier domain), zero mean and unit standard deviation, of a chosen corner wavelength.
- ``hills``: the fractal hill heightfield, scaled so its slopes span flat to ``max_slope_deg``.
- ``height_at``: the world's terrain surface, the triangulated heightfield (see below). The lidar
  kernel (``riskmap.sim.raycast``) intersects rays with exactly this surface.

Heightfield convention: ``heights[i, j]`` is the terrain height [m] at the vertex
``origin + (i, j) * resolution`` (the corners of the world's cells; [n + 1, n + 1] for n x n cells).
Inside cell (i, j), with local coordinates u, v in [0, 1] along x and y, the surface is two planar
triangles split along the diagonal from vertex (i, j) to (i + 1, j + 1):

- u >= v: h = h00 + (h10 - h00) u + (h11 - h10) v
- u < v:  h = h00 + (h11 - h01) u + (h01 - h00) v

(h10 = heights[i + 1, j], h01 = heights[i, j + 1]); continuous across every edge.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import ndimage

COARSE_SAMPLES_PER_WAVELENGTH = 12.0
"""A smooth field of corner wavelength lambda is synthesised at about lambda / 12 spacing and then
interpolated (bilinear) to the world's cells: its spectrum is negligible past that sampling."""
MIN_SPECTRAL_CELLS = 8
"""Fewest lattice points per side a smooth field is synthesised on [cells]."""
HILL_ORDER = 3.0
"""Spectral order of the hill relief and its mask [1]: amplitude falling as k^-3 (gentle flanks)."""
HILL_MASK_SCALE = 2.0
"""The plains mask's corner wavelength in hill wavelengths [1]: plains larger than single hills."""
HILL_RAMP_SHARE = 0.3
"""Share of the area over which the mask rises from 0 (plains) to 1 (full hills) [1]."""
SLOPE_QUANTILE = 0.995
"""The quantile of the slope that ``hills`` scales to ``max_slope_deg`` [1]."""


def smooth_field(
    rng: np.random.Generator, n: int, resolution: float, wavelength_m: float, order: float = 3.0
) -> np.ndarray:
    """A periodic, isotropic Gaussian random field on n x n cells, float64 [n, n].

    rng: the generator it draws from. n: cells per side. resolution: [m/cell].
    wavelength_m: corner wavelength lambda_c [m]; the amplitude spectrum is
    ``(1 + (k lambda_c)^2)^(-order / 2)`` with k the wavenumber [1/m], so features much smaller
    than lambda_c fade. Normalised to mean 0 and standard deviation 1. Synthesised on a coarser
    lattice when lambda_c spans many cells, then bilinearly interpolated (periodic).
    """
    step = max(1, int(wavelength_m / resolution / COARSE_SAMPLES_PER_WAVELENGTH))
    m = max(MIN_SPECTRAL_CELLS, math.ceil(n / step))
    field = _spectral(rng, m, resolution * n / m, wavelength_m, order)
    if m != n:
        field = ndimage.zoom(field, n / m, order=1, mode="grid-wrap", grid_mode=True)
        field = field[:n, :n]
    return (field - field.mean()) / max(float(field.std()), 1e-12)


def _spectral(
    rng: np.random.Generator, m: int, spacing: float, wavelength_m: float, order: float
) -> np.ndarray:
    kx = np.fft.fftfreq(m, d=spacing)  # [1/m]
    ky = np.fft.rfftfreq(m, d=spacing)
    k2 = kx[:, None] ** 2 + ky[None, :] ** 2
    amplitude = (1.0 + k2 * wavelength_m**2) ** (-order / 2.0)
    amplitude[0, 0] = 0.0
    noise = rng.standard_normal((m, ky.size)) + 1j * rng.standard_normal((m, ky.size))
    return np.fft.irfft2(noise * amplitude, s=(m, m))


def uniform_from_normal(field: np.ndarray) -> np.ndarray:
    """Map a standard-normal field to [0, 1] by the normal CDF (uniform in distribution)."""
    from scipy.special import ndtr

    return np.asarray(ndtr(field))


def slope_deg(heights: np.ndarray, resolution: float) -> np.ndarray:
    """Slope [deg] of a vertex heightfield [n, n] by central differences (one-sided at edges)."""
    gx, gy = np.gradient(heights, resolution)
    return np.degrees(np.arctan(np.hypot(gx, gy)))


def hills(
    rng: np.random.Generator,
    n: int,
    resolution: float,
    wavelength_m: float,
    max_slope_deg: float,
    flat_share: float,
) -> np.ndarray:
    """Periodic hill heights [m] on an n x n lattice, float64 [n, n].

    A smooth field of corner ``wavelength_m`` (its spectrum falling as k^-3, so hills have gentle
    flanks and few small bumps) is multiplied by a mask, smooth in [0, 1], that is 0 over about
    ``flat_share`` of the area (plains) and 1 over the hilliest part (rising over a further
    ``HILL_RAMP_SHARE``); the product is scaled so its 99.5th-percentile slope
    (``SLOPE_QUANTILE``) is ``max_slope_deg``.
    """
    relief = smooth_field(rng, n, resolution, wavelength_m, order=HILL_ORDER)
    mask_field = smooth_field(rng, n, resolution, HILL_MASK_SCALE * wavelength_m, order=HILL_ORDER)
    lo = float(np.quantile(mask_field, flat_share))
    hi = float(np.quantile(mask_field, min(1.0, flat_share + HILL_RAMP_SHARE)))
    s = np.clip((mask_field - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
    height = relief * s * s * (3.0 - 2.0 * s)  # smoothstep: no crease at the plain's edge
    slopes = slope_deg(height, resolution)
    current = math.tan(math.radians(float(np.quantile(slopes, SLOPE_QUANTILE))))
    wanted = math.tan(math.radians(max_slope_deg))
    return np.asarray(height * (wanted / max(current, 1e-12)))


def height_at(
    heights: np.ndarray, origin: tuple[float, float], resolution: float, xy: np.ndarray
) -> np.ndarray:
    """Terrain height [m] of the triangulated heightfield at world points xy [..., 2] [m].

    heights: [n + 1, n + 1] vertex heights (module docstring). Points must lie inside the world
    (the caller checks); points on the far edge belong to the last cell. Returns float64 [...].
    float64 points on float64 heights (every caller's case) go through one compiled pass
    (``_height_kernel``: the same operations in the same order, so the same bits, tested);
    anything else, and any non-finite point, through ``height_at_numpy``.
    """
    points = np.asarray(xy)
    if (
        points.dtype == np.float64
        and heights.dtype == np.float64
        and points.ndim >= 1
        and points.shape[-1] == 2
        and points.size >= 2 * MIN_KERNEL_POINTS
    ):
        flat = points.reshape(-1, 2)
        out = np.empty(flat.shape[0])
        ox, oy = float(origin[0]), float(origin[1])
        if _height_kernel(heights, ox, oy, float(resolution), flat, out):
            return out.reshape(points.shape[:-1])
    return height_at_numpy(heights, origin, resolution, xy)


MIN_KERNEL_POINTS = 64
"""Points below which ``height_at`` stays in NumPy (a compiled call is not free)."""


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _height_kernel(
    heights: np.ndarray, ox: float, oy: float, res: float, xy: np.ndarray, out: np.ndarray
) -> bool:
    """out [N] = the surface at xy [N, 2] (``height_at_numpy``'s arithmetic, point by point);
    False, leaving out partly written, at the first non-finite cell coordinate."""
    n = heights.shape[0] - 1
    for p in range(xy.shape[0]):
        fx = (xy[p, 0] - ox) / res
        fy = (xy[p, 1] - oy) / res
        if not (math.isfinite(fx) and math.isfinite(fy)):
            return False
        i = int(min(max(np.floor(fx), 0.0), n - 1.0))
        j = int(min(max(np.floor(fy), 0.0), n - 1.0))
        u, v = fx - i, fy - j
        h00 = heights[i, j]
        h10 = heights[i + 1, j]
        h01 = heights[i, j + 1]
        h11 = heights[i + 1, j + 1]
        if u >= v:
            out[p] = h00 + (h10 - h00) * u + (h11 - h10) * v
        else:
            out[p] = h00 + (h11 - h01) * u + (h01 - h00) * v
    return True


def height_at_numpy(
    heights: np.ndarray, origin: tuple[float, float], resolution: float, xy: np.ndarray
) -> np.ndarray:
    """``height_at`` in NumPy operations (any dtype; the compiled pass's reference).

    heights: [n + 1, n + 1] vertex heights (module docstring). Points must lie inside the world
    (the caller checks); points on the far edge belong to the last cell. Returns float64 [...].
    """
    n = heights.shape[0] - 1
    fx = (xy[..., 0] - origin[0]) / resolution
    fy = (xy[..., 1] - origin[1]) / resolution
    i = np.clip(np.floor(fx), 0, n - 1).astype(np.int64)
    j = np.clip(np.floor(fy), 0, n - 1).astype(np.int64)
    u, v = fx - i, fy - j
    h00 = heights[i, j]
    h10 = heights[i + 1, j]
    h01 = heights[i, j + 1]
    h11 = heights[i + 1, j + 1]
    lower = h00 + (h10 - h00) * u + (h11 - h10) * v
    upper = h00 + (h11 - h01) * u + (h01 - h00) * v
    return np.where(u >= v, lower, upper)
