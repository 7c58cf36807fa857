"""Terrain estimate and slope from the per-cell min height (Algorithm 4, lines "inflate" and "S").

Pure functions over [nx, ny] arrays, indexed [ix, iy] (ix along world x).

- ``inflate``: fills each unknown cell with the mean of the known cells' heights in the
  (2R + 1) x (2R + 1) window around it (R = ``radius`` cells, Chebyshev distance); known cells keep
  their own value. A cell with no known cell in its window stays unreached.
- ``low_pass``: a normalized Gaussian convolution over the reached cells (sigma in cells,
  truncated at 4 sigma): ``G * (h m) / G * m`` with m the reached mask, so unreached cells never
  leak a fill value in and the map edge does not pull the terrain toward zero.
- ``slope``: the norm of the terrain gradient from Sobel derivative filters, as rise over run
  [m/m] = tan(inclination); see ``riskmap.mapping.features`` for why not Table I's
  0.5 (|dT/dx| + |dT/dy|).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

GAUSSIAN_TRUNCATE = 4.0
"""The Gaussian kernel is cut at this many sigmas (scipy's default)."""

SOBEL_GAIN = 8.0
"""Sobel's response to a unit-per-cell ramp: 2 (central difference) x 4 (the [1, 2, 1] smoother)."""

_SQUARE = np.ones((3, 3), dtype=bool)


def inflate(height: np.ndarray, known: np.ndarray, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Fill unknown cells within ``radius`` cells of a known one; float64 [nx, ny], bool [nx, ny].

    height: [nx, ny] [m], read only where ``known``; known: bool [nx, ny]; radius: cells >= 1.
    Returns ``(filled, reached)``: filled holds ``height`` in known cells, the window mean of known
    heights in other reached cells, and 0 elsewhere; reached marks the cells that got a value.
    """
    size = 2 * radius + 1
    mask = known.astype(np.float64)
    values = np.where(known, height, 0.0)
    num = ndimage.uniform_filter(values, size=size, mode="constant", cval=0.0)
    den = ndimage.uniform_filter(mask, size=size, mode="constant", cval=0.0)
    # A reached cell has den >= 1 / size^2; the running-sum filter leaves ~1e-17 where it is 0.
    reached = den > 0.5 / size**2
    filled = np.where(known, values, np.where(reached, num / np.where(reached, den, 1.0), 0.0))
    return filled, reached


def low_pass(height: np.ndarray, reached: np.ndarray, sigma: float) -> np.ndarray:
    """Normalized Gaussian smoothing of ``height`` over the ``reached`` cells, float64 [nx, ny].

    height: [nx, ny] [m]; reached: bool [nx, ny]; sigma: [cells] >= 0 (0 returns ``height``).
    Unreached cells are returned as 0 (the caller fills them).
    """
    mask = reached.astype(np.float64)
    num = ndimage.gaussian_filter(
        np.where(reached, height, 0.0), sigma, mode="constant", cval=0.0, truncate=GAUSSIAN_TRUNCATE
    )
    den = ndimage.gaussian_filter(
        mask, sigma, mode="constant", cval=0.0, truncate=GAUSSIAN_TRUNCATE
    )
    # Where reached, den >= the kernel's centre weight, far above rounding.
    return np.where(reached, num / np.where(reached, den, 1.0), 0.0)


def slope(terrain: np.ndarray, reached: np.ndarray, resolution: float) -> np.ndarray:
    """Terrain slope as ``|grad T|`` [m/m] (rise over run), float64 [nx, ny].

    terrain: [nx, ny] [m]; reached: bool [nx, ny], where terrain is defined; resolution [m/cell].
    dT/dx and dT/dy come from 3 x 3 Sobel filters divided by ``SOBEL_GAIN * resolution``; exact for
    a plane. At the map edge the terrain is repeated outward (one-sided there). A cell whose 3 x 3
    neighbourhood holds an unreached cell gets slope 0, so the fill value never makes a cliff.
    """
    scale = SOBEL_GAIN * resolution
    dx = ndimage.sobel(terrain, axis=0, mode="nearest") / scale
    dy = ndimage.sobel(terrain, axis=1, mode="nearest") / scale
    defined = ndimage.binary_erosion(reached, structure=_SQUARE, border_value=1)
    return np.where(defined, np.hypot(dx, dy), 0.0)
