"""Each layer of the feature map on hand-made clouds, against values worked out by hand."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from riskmap.grid import GridSpec
from riskmap.mapping import FEATURE_INDEX, FEATURE_NAMES, MapConfig, build_features, map_grid

# 15 m x 15 m at 0.5 m/cell: 30 x 30 cells; a large overhang limit unless a test is about it.
SMALL = MapConfig(size_m=(15.0, 15.0), resolution=0.5, k_overhang=5.0)
POSE = (100.2, -40.1, 3.0, 0.4)
# Cells farther than the Gaussian's reach (4 sigma) plus the Sobel stencil from the map edge.
INTERIOR = np.s_[6:-6, 6:-6]


def lattice_offsets(per_side: int, resolution: float) -> np.ndarray:
    """Offsets [m] of a per_side x per_side point lattice from a cell's centre, float64 [P, 2].

    The lattice is symmetric about the centre with spacing resolution / per_side.
    """
    s = resolution / per_side
    u = (np.arange(per_side) - (per_side - 1) / 2.0) * s
    return np.stack(np.meshgrid(u, u, indexing="ij"), axis=-1).reshape(-1, 2)


def lattice_cloud(
    grid: GridSpec,
    per_side: int,
    z_of_xy: Callable[[np.ndarray], np.ndarray],
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """per_side^2 points in every cell of ``grid`` (or of ``mask`` [nx, ny]), z = z_of_xy(xy).

    Returns float64 [N, 3] world points [m].
    """
    centers = grid.cell_centers()  # [nx, ny, 2]
    if mask is not None:
        centers = centers[mask]
    centers = centers.reshape(-1, 1, 2)
    xy = (centers + lattice_offsets(per_side, grid.resolution)[None]).reshape(-1, 2)
    return np.column_stack([xy, z_of_xy(xy)])


def test_names_and_shape() -> None:
    assert len(FEATURE_NAMES) == 12
    assert FEATURE_NAMES[0] == "height_low" and FEATURE_NAMES[-1] == "unknown"
    features = build_features(np.zeros((0, 3)), (0.0, 0.0, 0.0, 0.0), MapConfig.paper())
    assert features.names == FEATURE_NAMES
    assert features.data.shape == (12, 160, 160) and features.data.dtype == np.float32
    assert features.grid.shape == (160, 160) and features.grid.resolution == 0.5


def test_grid_centred_on_vehicle_snapped_to_lattice() -> None:
    grid = map_grid(SMALL, POSE)
    # Centre = 0.5 * floor(xy / 0.5 + 0.5) = (100.0, -40.0); 30 cells of 0.5 m.
    assert grid.origin == (100.0 - 7.5, -40.0 - 7.5)
    assert map_grid(SMALL, (100.24, -39.76, 0.0, 0.0)) == grid  # same cells within half a cell
    assert map_grid(SMALL, (100.26, -40.0, 0.0, 0.0)).origin == (100.5 - 7.5, -47.5)


def test_flat_plane() -> None:
    grid = map_grid(SMALL, POSE)
    ground = 1.8  # world z [m]; the vehicle's z is 3.0, so heights read -1.2
    cloud = lattice_cloud(grid, 4, lambda xy: np.full(len(xy), ground))
    f = build_features(cloud, POSE, SMALL)
    for name in ("height_low", "height_mean", "height_high", "height_max", "terrain"):
        np.testing.assert_allclose(f.layer(name), -1.2, atol=1e-6, err_msg=name)
    for name in ("slope", "diff", "svd1", "svd3", "roughness", "unknown"):
        np.testing.assert_allclose(f.layer(name), 0.0, atol=1e-6, err_msg=name)
    # A square lattice: lambda_1 = lambda_2 = s^2 (n^2 - 1) / 12, lambda_3 = 0, so svd2 = 1.
    np.testing.assert_allclose(f.layer("svd2"), 1.0, atol=1e-6)
    assert f.n_points == 16 * 30 * 30 and f.n_nonfinite == 0


def test_inclined_plane_slope_is_the_analytic_gradient() -> None:
    theta, heading = math.radians(12.0), math.radians(30.0)  # inclination, downhill-to-uphill dir
    a, b = math.tan(theta) * math.cos(heading), math.tan(theta) * math.sin(heading)
    grid = map_grid(SMALL, POSE)
    per_side = 4
    cloud = lattice_cloud(grid, per_side, lambda xy: 2.0 + a * (xy[:, 0] - 100) + b * xy[:, 1])
    f = build_features(cloud, POSE, SMALL)
    # slope is |grad T| as rise over run = tan(inclination), exact for a plane away from edges.
    np.testing.assert_allclose(f.layer("slope")[INTERIOR], math.tan(theta), rtol=1e-5)
    # Each cell's lowest point is its lattice corner at offset -(n - 1) s / 2 in x and y; in the
    # interior the Gaussian of a linear field is the field, so terrain = height_low there.
    centers = grid.cell_centers()
    o = -(per_side - 1) / 2 * grid.resolution / per_side
    low = 2.0 + a * (centers[..., 0] + o - 100) + b * (centers[..., 1] + o) - POSE[2]
    np.testing.assert_allclose(f.layer("height_low"), low, atol=1e-5)
    np.testing.assert_allclose(f.layer("terrain")[INTERIOR], low[INTERIOR], atol=1e-5)
    # diff = height_high - terrain = the plane's rise across the lattice: (a + b) (n - 1) s.
    rise = (a + b) * (per_side - 1) * grid.resolution / per_side
    np.testing.assert_allclose(f.layer("diff")[INTERIOR], rise, atol=1e-5)
    np.testing.assert_allclose(f.layer("height_mean"), low + rise / 2, atol=1e-5)
    np.testing.assert_allclose(f.layer("svd3"), 0.0, atol=1e-6)
    np.testing.assert_allclose(f.layer("roughness"), 0.0, atol=1e-6)


def test_ramp_along_x() -> None:
    # z = 0.5 x: slope 0.5 rise over run (Table I's 0.5 (|Tx| + |Ty|) would read 0.25).
    config = MapConfig(size_m=(15.0, 15.0), resolution=0.5, k_overhang=20.0, smooth_sigma=0.0)
    grid = map_grid(config, (0.0, 0.0, 0.0, 0.0))
    cloud = lattice_cloud(grid, 2, lambda xy: 0.5 * xy[:, 0])
    f = build_features(cloud, (0.0, 0.0, 0.0, 0.0), config)
    np.testing.assert_allclose(f.layer("slope")[1:-1, 1:-1], 0.5, rtol=1e-6)


def _single_cell(xyz_offsets: np.ndarray, config: MapConfig = SMALL) -> np.ndarray:
    """Points at cell (10, 12) of the map around POSE: its centre plus xyz_offsets [P, 3] [m]."""
    center = map_grid(config, POSE).cell_to_world(np.array([10, 12]))
    return np.column_stack([center + xyz_offsets[:, :2], xyz_offsets[:, 2]])


def test_vertical_pole() -> None:
    z = np.linspace(0.0, 3.0, 31)
    pole = _single_cell(np.column_stack([np.full(31, 0.1), np.full(31, -0.05), z]))
    f = build_features(pole, POSE, SMALL)
    cell = (slice(None), 10, 12)
    v = dict(zip(FEATURE_NAMES, f.data[cell], strict=True))
    assert v["svd1"] == pytest.approx(1.0, abs=1e-6)  # lambda_2 = lambda_3 = 0
    assert v["svd2"] == pytest.approx(0.0, abs=1e-6) and v["roughness"] == pytest.approx(0.0)
    assert v["height_low"] == pytest.approx(-3.0) and v["height_max"] == pytest.approx(0.0)
    assert v["height_mean"] == pytest.approx(-1.5, abs=1e-6)
    assert v["terrain"] == pytest.approx(-3.0, abs=1e-6)  # the only known cell: its own min
    assert v["diff"] == pytest.approx(3.0, abs=1e-6) and v["unknown"] == 0.0
    assert f.layer("unknown").sum() == 30 * 30 - 1
    # A slightly jittered pole (1 cm) is still almost a line.
    rng = np.random.default_rng(3)
    jitter = np.column_stack([rng.normal(0, 0.01, (31, 2)), z])
    assert build_features(_single_cell(jitter), POSE, SMALL).layer("svd1")[10, 12] > 0.99


def test_isotropic_blob() -> None:
    # Octahedron: points at +-r on each axis; covariance (r^2 / 3) I exactly, roughness 1/3.
    r = 0.2
    octahedron = np.concatenate([np.eye(3) * r, -np.eye(3) * r])
    f = build_features(_single_cell(octahedron), POSE, SMALL)
    np.testing.assert_allclose(f.data[7:11, 10, 12], [0.0, 0.0, 1.0, 1 / 3], atol=1e-6)
    assert f.layer("height_mean")[10, 12] == pytest.approx(-POSE[2], abs=1e-6)
    # A seeded Gaussian blob of 4000 points: about 1/3.
    rng = np.random.default_rng(4)
    blob = rng.normal(0.0, 0.05, size=(4000, 3))
    f = build_features(_single_cell(blob), POSE, SMALL)
    assert f.layer("roughness")[10, 12] == pytest.approx(1 / 3, abs=0.02)
    assert f.layer("svd3")[10, 12] == pytest.approx(1.0, abs=0.1)


def test_canopy_above_trunk() -> None:
    config = MapConfig(size_m=(15.0, 15.0), resolution=0.5, k_overhang=2.0)
    grid = map_grid(config, POSE)
    ground = lattice_cloud(grid, 2, lambda xy: np.full(len(xy), POSE[2]))  # heights 0
    center = grid.cell_to_world(np.array([15, 15]))
    z_trunk = np.arange(0.0, 5.01, 0.25)  # 0 ... 5 m above ground
    trunk = np.column_stack([np.tile(center, (len(z_trunk), 1)), POSE[2] + z_trunk])
    crown = np.stack(np.meshgrid(np.arange(13, 18), np.arange(13, 18), indexing="ij"), -1)
    crown_xy = grid.cell_to_world(crown.reshape(-1, 2))[:, None] + lattice_offsets(2, 0.5)[None]
    crown_xy = crown_xy.reshape(-1, 2)
    canopy = np.column_stack([crown_xy, np.full(len(crown_xy), POSE[2] + 6.0)])
    f = build_features(np.concatenate([ground, trunk, canopy]), POSE, config)
    np.testing.assert_allclose(f.layer("terrain"), 0.0, atol=1e-6)
    # Trunk cell: height_high stops below terrain + k_overhang = 2 (the last trunk point, 1.75);
    # height_max sees the crown.
    assert f.layer("height_high")[15, 15] == pytest.approx(1.75)
    assert f.layer("diff")[15, 15] == pytest.approx(1.75)
    assert f.layer("height_max")[15, 15] == pytest.approx(6.0)
    assert f.layer("height_low")[15, 15] == pytest.approx(0.0)
    # Ground under the crown: nothing in the band above the ground, height_max is the crown.
    np.testing.assert_allclose(f.layer("height_high")[13:18, 13:18][crown_ring()], 0.0, atol=1e-6)
    np.testing.assert_allclose(f.layer("height_max")[13:18, 13:18], 6.0, atol=1e-6)
    np.testing.assert_allclose(f.layer("height_mean")[13:18, 13:18][crown_ring()], 0.0, atol=1e-6)
    assert np.all(f.layer("height_high") <= f.layer("terrain") + config.k_overhang)


def crown_ring() -> np.ndarray:
    """bool [5, 5]: the crown's cells except the trunk's (the centre)."""
    ring = np.ones((5, 5), dtype=bool)
    ring[2, 2] = False
    return ring


def test_overhang_only_cell() -> None:
    # A cell holding only points 5 m up, amid ground at 0: known, but nothing in the band:
    # height_mean = height_high = terrain, diff 0, shape features the fill.
    config = MapConfig(size_m=(15.0, 15.0), k_overhang=2.0, shape_fill=-1.0)
    grid = map_grid(config, POSE)
    hole = np.zeros(grid.shape, dtype=bool)
    hole[10, 12] = True
    ground = lattice_cloud(grid, 2, lambda xy: np.full(len(xy), POSE[2]), mask=~hole)
    high = lattice_cloud(grid, 2, lambda xy: np.full(len(xy), POSE[2] + 5.0), mask=hole)
    f = build_features(np.concatenate([ground, high]), POSE, config)
    v = dict(zip(FEATURE_NAMES, f.data[:, 10, 12], strict=True))
    t = v["terrain"]
    assert 0.0 < t < 5.0 - config.k_overhang  # smoothed with the ground around it
    assert (v["height_mean"], v["height_high"], v["diff"]) == (t, t, 0.0)
    assert (v["height_low"], v["height_max"], v["unknown"]) == (5.0, 5.0, 0.0)
    assert (v["svd1"], v["svd2"], v["svd3"], v["roughness"]) == (-1.0, -1.0, -1.0, -1.0)


def test_empty_cell_is_unknown_and_terrain_fills_it() -> None:
    grid = map_grid(SMALL, POSE)
    hole = np.zeros(grid.shape, dtype=bool)
    hole[10, 12] = True
    f = build_features(lattice_cloud(grid, 3, lambda xy: np.full(len(xy), 2.5), ~hole), POSE, SMALL)
    assert f.layer("unknown")[10, 12] == 1.0 and f.layer("unknown").sum() == 1.0
    assert not f.known[10, 12]
    for name in ("height_low", "height_mean", "height_high", "height_max", "diff", "svd1"):
        assert f.layer(name)[10, 12] == 0.0, name  # unknown_fill / shape_fill
    assert f.layer("terrain")[10, 12] == pytest.approx(-0.5, abs=1e-6)  # inflated from neighbours
    assert f.layer("slope")[10, 12] == pytest.approx(0.0, abs=1e-6)


def test_fewer_than_three_points_get_the_fill() -> None:
    config = MapConfig(size_m=(15.0, 15.0), shape_fill=-2.0, k_overhang=5.0)
    two = _single_cell(np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.3]]), config)
    f = build_features(two, POSE, config)
    np.testing.assert_array_equal(f.data[7:11, 10, 12], -2.0)
    same = _single_cell(np.zeros((5, 3)), config)  # five coincident points: covariance 0
    np.testing.assert_array_equal(build_features(same, POSE, config).data[7:11, 10, 12], -2.0)
    three = _single_cell(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]), config)
    assert np.all(build_features(three, POSE, config).data[7:11, 10, 12] >= 0.0)


def _scene(rng: np.random.Generator, pose: tuple[float, float, float, float]) -> np.ndarray:
    """A seeded rough ground with poles and a blob, around pose, spilling past a 15 m map."""
    n = 20_000
    xy = np.asarray(pose[:2]) + rng.uniform(-9.0, 9.0, size=(n, 2))
    z = pose[2] - 1.0 + 0.3 * np.sin(0.4 * xy[:, 0]) + rng.normal(0.0, 0.03, n)
    poles = (
        np.asarray(pose[:2])
        + rng.uniform(-6, 6, size=(10, 1, 2))
        + rng.normal(0, 0.02, size=(10, 300, 2))
    )
    pole_z = pose[2] - 1.0 + rng.uniform(0.0, 4.0, size=(10, 300))
    blob = np.asarray([*pose[:2], pose[2]]) + rng.normal(0.0, 0.3, size=(500, 3))
    return np.concatenate(
        [np.column_stack([xy, z]), np.column_stack([poles.reshape(-1, 2), pole_z.ravel()]), blob]
    )


@pytest.mark.parametrize(
    "shift",
    [(3.5, 0.0, 0.0), (0.0, -12.0, 0.0), (0.0, 0.0, 7.3), (-0.5, 250.0, -40.25)],
    ids=["x", "y", "z", "xyz"],
)
def test_every_layer_unchanged_when_cloud_and_pose_shift_together(
    shift: tuple[float, float, float],
) -> None:
    # xy shifts are whole cells (the grid is snapped to the lattice); z shifts are any amount.
    config = MapConfig(size_m=(15.0, 15.0), resolution=0.5, k_overhang=1.5)
    pose = (10.3, -4.1, 1.0, 0.2)
    cloud = _scene(np.random.default_rng(5), pose)
    moved_pose = (pose[0] + shift[0], pose[1] + shift[1], pose[2] + shift[2], pose[3])
    base = build_features(cloud, pose, config)
    moved = build_features(cloud + np.asarray(shift), moved_pose, config)
    assert moved.grid.origin == pytest.approx(
        (base.grid.origin[0] + shift[0], base.grid.origin[1] + shift[1]), abs=1e-9
    )
    assert base.known.sum() > 800 and base.layer("diff").max() > 1.0  # a non-trivial scene
    for name, i in FEATURE_INDEX.items():
        np.testing.assert_allclose(moved.data[i], base.data[i], atol=2e-5, err_msg=name)


def test_extra_columns_and_float32_input() -> None:
    cloud = _scene(np.random.default_rng(6), POSE).astype(np.float32)
    with_intensity = np.column_stack([cloud, np.full(len(cloud), np.nan, dtype=np.float32)])
    a = build_features(cloud, POSE, SMALL)
    b = build_features(with_intensity, POSE, SMALL)
    c = build_features(cloud.astype(np.float64), POSE, SMALL)
    np.testing.assert_array_equal(a.data, b.data)
    np.testing.assert_array_equal(a.data, c.data)
    assert b.n_nonfinite == 0  # NaN intensity is not a NaN point
