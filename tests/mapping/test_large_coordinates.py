"""Maps at UTM-sized coordinates: identical to the same scene near 0, in float64 and in float32
stored relative to a local origin; float32 world coordinates warn, and riskmap adds no error."""

import warnings

import numpy as np
import pytest

from riskmap.mapping import MapConfig, build_features

CONFIG = MapConfig(size_m=(20.0, 16.0), resolution=0.5, k_overhang=1.5)
POSE = (0.3, -0.2, 1.0, 0.4)
OFFSET = np.array([5e5, 4e6, 0.0])
"""UTM-sized (easting, northing) [m]; the 0.5 m lattice is kept, so the grids line up."""


def _scene(n: int = 20_000) -> np.ndarray:
    """Seeded ground, a wall and canopy around POSE: float64 [n, 3] [m]."""
    rng = np.random.default_rng(0)
    xy = rng.uniform(-12.0, 12.0, size=(n, 2))
    z = 0.1 * xy[:, 0] + 0.3 * np.sin(xy[:, 1]) + rng.normal(0.0, 0.05, n)
    wall = np.abs(xy[:, 0] - 3.0) < 0.3
    z[wall] += rng.uniform(0.0, 2.5, int(wall.sum()))
    canopy = rng.random(n) < 0.1
    z[canopy] += 4.0
    return np.column_stack([xy, z])


def _shifted(pose: tuple[float, ...], offset: np.ndarray) -> tuple[float, float, float, float]:
    return (pose[0] + offset[0], pose[1] + offset[1], pose[2] + offset[2], pose[3])


def test_float64_map_is_the_same_at_a_utm_offset() -> None:
    points = _scene()
    near = build_features(points, POSE, CONFIG)
    far = build_features(points + OFFSET, _shifted(POSE, OFFSET), CONFIG)
    np.testing.assert_array_equal(np.subtract(far.grid.origin, near.grid.origin), OFFSET[:2])
    assert far.n_points == near.n_points > 10_000
    np.testing.assert_allclose(far.data, near.data, rtol=0, atol=1e-6)


def test_float32_relative_to_a_local_origin_is_exact() -> None:
    """A float32 cloud stored relative to a nearby origin loses nothing: the map equals the
    float64 world one (to float32 rounding of the offsets from the origin, ~1e-6 m)."""
    points = _scene()
    world = build_features(points + OFFSET, _shifted(POSE, OFFSET), CONFIG)
    origin = OFFSET + np.array([3.0, -2.0, 100.0])
    local32 = (points + OFFSET - origin).astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no precision warning: the points are near their origin
        f = build_features(local32, _shifted(POSE, OFFSET), CONFIG, origin=origin)
    assert f.grid == world.grid
    np.testing.assert_allclose(f.data, world.data, rtol=0, atol=1e-4)  # max 3e-5 seen


def test_float32_world_points_far_out_warn_and_riskmap_adds_no_error() -> None:
    """float32 at 4e6 m are 0.25 m apart: the loss is the input's (a warning says so); the map
    is exactly the map of the same float32 values taken to float64."""
    points32 = (_scene() + OFFSET).astype(np.float32)
    pose = _shifted(POSE, OFFSET)
    with pytest.warns(RuntimeWarning, match=r"points are float32 at 4e\+06 m.*0\.25 m apart"):
        f32 = build_features(points32, pose, CONFIG)
    f64 = build_features(points32.astype(np.float64), pose, CONFIG)
    np.testing.assert_array_equal(f32.data, f64.data)


@pytest.mark.parametrize("origin", [(0.0, 0.0), (1.0, 2.0, np.nan), "x"])
def test_a_bad_origin_is_refused(origin: object) -> None:
    with pytest.raises(ValueError, match="origin must be 3"):
        build_features(_scene(10), POSE, CONFIG, origin=origin)
