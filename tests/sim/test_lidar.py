"""The simulated lidar: exact returns, vegetation volumes, overhang, determinism, bad input."""

from dataclasses import replace

import numpy as np
import pytest

from riskmap.mapping import MapConfig, RollingMapper, build_features
from riskmap.sim import LidarConfig, World, raycast
from riskmap.sim import config as cfg
from riskmap.sim.lidar import Lidar, Scene
from riskmap.sim.world import Trees, world_grid
from tests.sim.conftest import flat_world, geometry_error

EXACT = LidarConfig(azimuth_steps=360, range_noise_m=0.0)
"""A noise-free lidar with 1-degree columns."""


def drive_poses(world: World, n: int, start: int = 0, step: int = 20) -> list[tuple]:
    """``n`` poses along the first trail, facing along it (z on the ground)."""
    line = world.trails[0]
    mid = len(line) // 2 + start
    poses = []
    for i in range(n):
        p, q = line[mid + i * step], line[mid + i * step + 5]
        poses.append((p[0], p[1], None, float(np.arctan2(q[1] - p[1], q[0] - p[0]))))
    return poses


def test_scan_is_deterministic_by_seed_and_index(tiny_world: World) -> None:
    lidar = Lidar(LidarConfig.tiny())
    pose = drive_poses(tiny_world, 1)[0]
    a, b = lidar.scan(tiny_world, pose, 3), Lidar(LidarConfig.tiny()).scan(tiny_world, pose, 3)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.intensity, b.intensity)
    c = lidar.scan(tiny_world, pose, 4)
    assert not np.array_equal(a.points, c.points)  # new draws in the grass, new noise
    assert a.points.dtype == np.float64 and a.points.shape[1] == 3
    assert a.intensity.dtype == np.float32 and a.intensity.shape == (len(a),)
    assert np.all((a.intensity >= 0) & (a.intensity <= 1))


@pytest.mark.parametrize("seed", [0, 5])
def test_every_return_lies_on_geometry_or_in_vegetation(seed: int) -> None:
    world = World.generate(seed, cfg.WorldConfig.tiny())
    lidar = Lidar(EXACT)
    for pose in drive_poses(world, 2, step=60):
        scan = lidar.scan(world, pose, 0)
        assert len(scan) > 5_000
        err = geometry_error(world, scan.points, scan.surface)
        assert np.all(err < 1e-6), (np.max(err), np.bincount(scan.surface[err >= 1e-6]))
        assert {raycast.TERRAIN, raycast.VEGETATION} <= set(np.unique(scan.surface))
        r = np.linalg.norm(scan.points - scan.origin, axis=1)
        assert np.all((r >= EXACT.min_range_m) & (r <= EXACT.max_range_m))


def test_noisy_returns_stay_within_the_range_noise(tiny_world: World) -> None:
    sigma = 0.03
    pose = drive_poses(tiny_world, 1)[0]
    exact = Lidar(EXACT).scan(tiny_world, pose, 2)
    noisy = Lidar(LidarConfig(azimuth_steps=360, range_noise_m=sigma)).scan(tiny_world, pose, 2)
    common, ie, i_n = np.intersect1d(exact.ray, noisy.ray, return_indices=True)
    assert len(common) > 0.99 * len(exact)
    shift = np.linalg.norm(noisy.points[i_n] - exact.points[ie], axis=1)
    assert np.all(shift < 6 * sigma)
    assert 0.5 * sigma < np.std(shift) * np.sqrt(np.pi / (np.pi - 2)) < 2 * sigma  # half-normal


def test_rays_do_not_pass_through_solids_before_their_hit(tiny_world: World) -> None:
    lidar = Lidar(EXACT)
    pose = drive_poses(tiny_world, 1)[0]
    scan = lidar.scan(tiny_world, pose, 0)
    dirs = lidar.ray_directions(scan.pose[3])[scan.ray]
    r = np.linalg.norm(scan.points - scan.origin, axis=1)
    frac = np.linspace(0.0, 0.999, 200)
    samples = scan.origin + (r[:, None, None] * frac[None, :, None]) * dirs[:, None, :]
    samples = samples.reshape(-1, 3)
    inside = tiny_world.contains(samples[:, :2])
    ground = tiny_world.height_at(samples[inside, :2])
    assert np.all(samples[inside, 2] >= ground - 1e-9)
    scene = Scene.from_world(tiny_world)
    for (cx, cy, z0, z1, rad), shape in zip(scene.objects, scene.shapes, strict=True):
        q = samples
        rho2 = (q[:, 0] - cx) ** 2 + (q[:, 1] - cy) ** 2
        if shape == raycast.CYLINDER:
            solid = (rho2 < rad**2 * (1 - 1e-9)) & (q[:, 2] > z0) & (q[:, 2] < z1)
        else:
            zc, rv = 0.5 * (z0 + z1), 0.5 * (z1 - z0)
            solid = rho2 / rad**2 + ((q[:, 2] - zc) / rv) ** 2 < 1 - 1e-9
        assert not solid.any()


def test_tall_grass_returns_above_the_ground_and_some_from_beneath() -> None:
    world = flat_world()
    n = world.grid.shape[0]
    classes = np.full((n, n), cfg.DIRT, dtype=np.int8)
    centres = world.grid.cell_centers()
    patch = (np.abs(centres[..., 0] - 12.0) < 6.0) & (np.abs(centres[..., 1]) < 6.0)
    classes[patch] = cfg.TALL_GRASS
    world = flat_world(classes, veg_height=1.0, veg_density=1.2)
    scan = Lidar(EXACT.__class__(range_noise_m=0.0)).scan(world, (0.0, 0.0, 0.0, 0.0), 0)
    ix, iy = world.cells_of(scan.points[:, :2])
    in_patch = patch[ix, iy]
    z = scan.points[in_patch, 2]
    assert np.mean(z > 0.3) > 0.3  # grass shows as tall points
    assert np.all((z >= -1e-9) & (z <= 1.0 + 1e-9))
    ground_hits = np.sum(np.abs(z) < 1e-9)
    assert ground_hits > 20  # some rays still reach the ground beneath
    assert np.std(z) > 0.2  # scattered, rough


def one_tree_world() -> tuple[World, Trees]:
    trees = Trees(
        xy=np.array([[10.0, 0.0]]),
        trunk_radius=np.array([0.3]),
        trunk_bottom=np.array([-1.0]),
        trunk_top=np.array([5.0]),
        canopy_bottom=np.array([3.0]),
        canopy_top=np.array([7.0]),
        canopy_radius=np.array([3.0]),
    )
    return flat_world(trees=trees), trees


def test_canopies_overhang_with_empty_space_beneath() -> None:
    world, _ = one_tree_world()
    lidar = Lidar(LidarConfig(range_noise_m=0.0))
    scan = lidar.scan(world, (0.0, 0.0, 0.0, 0.0), 0)
    assert raycast.CANOPY in scan.surface and raycast.TRUNK in scan.surface
    p = scan.points
    rho = np.hypot(p[:, 0] - 10.0, p[:, 1])
    under = (rho < 2.5) & (rho > 0.3 + 0.5)  # below the canopy, off the trunk
    z = p[under, 2]
    assert np.any(z > 3.0) and np.any(np.abs(z) < 1e-9)
    assert not np.any((z > 1e-6) & (z < 3.0 - 1e-6))  # empty between ground and canopy
    # the mapper's overhang filter matters: height_max far above height_high under the canopy
    features = build_features(p, (0.0, 0.0, 0.0, 0.0), MapConfig.paper())
    c = features.grid.cell_centers()
    rho_c = np.hypot(c[..., 0] - 10.0, c[..., 1])
    # cells under the canopy whose ground is seen (a cell that sees only the canopy's underside
    # takes it for its terrain: a limit of the min-height terrain, not of the lidar)
    seen = features.layer("height_low") < 0.1
    under_c = (rho_c > 0.3 + 0.8) & (rho_c < 2.5) & features.known & seen
    hmax, hhigh = features.layer("height_max"), features.layer("height_high")
    # where the filter drops the canopy, height_max stands metres above height_high
    assert np.sum((hmax - hhigh)[under_c] > 2.5) >= 3


def test_far_range_is_sparse_and_occlusion_casts_shadows() -> None:
    world, _ = one_tree_world()
    scan = Lidar(LidarConfig(range_noise_m=0.0)).scan(world, (0.0, 0.0, 0.0, 0.0), 0)
    ground = scan.points[scan.surface == raycast.TERRAIN]
    r = np.hypot(ground[:, 0], ground[:, 1])
    near = np.sum((r > 5) & (r < 10)) / (np.pi * (10**2 - 5**2))
    far = np.sum((r > 40) & (r < 45)) / (np.pi * (45**2 - 40**2))
    assert near > 10 * far
    # behind the trunk (x > 10.3, |y| small) the ground is in its shadow up to the canopy's
    behind = (ground[:, 0] > 10.5) & (ground[:, 0] < 14.0) & (np.abs(ground[:, 1]) < 0.1)
    beside = (ground[:, 0] > 10.5) & (ground[:, 0] < 14.0) & (np.abs(ground[:, 1] - 5) < 0.1)
    assert behind.sum() == 0 and beside.sum() > 0


def _grassiest_offset(world: World, reach_m: float = 15.0) -> int:
    """The ``start`` of ``drive_poses`` (steps of 20 points from the first trail's middle) with
    the most tall grass within reach_m of its first pose (brush crowds the trails in places)."""
    line = world.trails[0]
    mid = len(line) // 2
    centres = world.grid.cell_centers()
    tall = world.classes == cfg.TALL_GRASS
    best, best_count = 0, -1
    for start in range(-mid + 20, len(line) - mid - 200, 20):
        p = line[mid + start]
        count = int((tall & (np.hypot(*(centres - p).transpose(2, 0, 1)) < reach_m)).sum())
        if count > best_count:
            best, best_count = start, count
    return best


def test_mapper_diff_fools_on_tall_grass_while_truth_says_passable(tiny_world: World) -> None:
    lidar = Lidar()
    mapper = RollingMapper(MapConfig.paper(), n_scans=5)
    for i, pose in enumerate(drive_poses(tiny_world, 5, start=_grassiest_offset(tiny_world))):
        scan = lidar.scan(tiny_world, pose, i)
        mapper.add(scan.points, scan.pose)
    features = mapper.features()
    cost, lethal = tiny_world.truth(features.grid)
    classes = tiny_world.classes_on(features.grid)
    centres = features.grid.cell_centers()
    dist = np.hypot(*(centres - np.asarray(features.pose[:2])).transpose(2, 0, 1))
    diff = features.layer("diff")
    tall = (classes == cfg.TALL_GRASS) & features.known & (dist < 15.0)
    bare = np.isin(classes, (cfg.DIRT, cfg.TRAIL)) & features.known & (dist < 15.0)
    assert tall.sum() > 100
    tall_high = tall & (diff > 0.5)
    assert tall_high.sum() > 0.5 * tall.sum()  # often looks like an obstacle
    assert bare.sum() > 100 and np.mean(diff[bare] > 0.5) < 0.2
    assert np.mean(~lethal[tall_high]) > 0.9  # yet the truth calls it passable
    assert np.all(cost[tall_high & ~lethal] < 5.0)


@pytest.mark.parametrize(
    "pose",
    [(200.0, 0.0, None, 0.0), (0.0, -48.5, None, 0.0), (np.nan, 0.0, None, 0.0)],
)
def test_pose_outside_the_world_is_a_value_error(tiny_world: World, pose: tuple) -> None:
    with pytest.raises(ValueError, match="pose"):
        Lidar(LidarConfig.tiny()).scan(tiny_world, pose)


@pytest.mark.parametrize("pose", [(0.0, 0.0), "abc", (0.0, 0.0, "z", 0.0)])
def test_malformed_pose_is_a_value_error(tiny_world: World, pose: object) -> None:
    with pytest.raises(ValueError, match="pose"):
        Lidar(LidarConfig.tiny()).scan(tiny_world, pose)


def test_bad_index_and_config_are_value_errors(tiny_world: World) -> None:
    with pytest.raises(ValueError, match="index"):
        Lidar(LidarConfig.tiny()).scan(tiny_world, (0.0, 0.0, None, 0.0), -1)
    with pytest.raises(ValueError, match="config"):
        Lidar("ultrapuck")  # type: ignore[arg-type]


def test_sensor_sits_mount_height_above_the_vehicle(tiny_world: World) -> None:
    lidar = Lidar(LidarConfig.tiny())
    scan = lidar.scan(tiny_world, (1.0, 2.0, None, 0.5))
    ground = float(tiny_world.height_at(np.array([1.0, 2.0])))
    assert scan.origin[2] == pytest.approx(ground + 2.0)
    scan = lidar.scan(tiny_world, (1.0, 2.0, 10.0, 0.5))
    assert scan.origin[2] == pytest.approx(12.0)
    assert world_grid(tiny_world.config) == tiny_world.grid


def test_the_vlp32c_table_sees_the_far_ground_in_more_rings() -> None:
    """On flat ground from 2 m up, beam b meets the ground 2 / tan(-elevation_b) m out. Between
    20 and 45 m the uniform 1.29-degree spacing puts 3 rings (20.2, 26.3, 37.4 m), the real
    VLP-32C table 7 (21.4, 24.5, 28.6, 31.2, 34.3, 38.2, 42.9 m)."""
    world = flat_world()
    for config, rings in ((LidarConfig(range_noise_m=0.0), 3), (LidarConfig.vlp32c(), 7)):
        lidar = Lidar(replace(config, range_noise_m=0.0))
        scan = lidar.scan(world, (0.0, 0.0, 0.0, 0.0), 0)
        ground = scan.surface == raycast.TERRAIN
        r = np.hypot(scan.points[:, 0], scan.points[:, 1])
        seen = set(np.unique(scan.ring[ground & (r > 20.0) & (r < 45.0)]).tolist())
        below = -lidar.elevation
        out = np.where(below > 0, 2.0 / np.tan(np.maximum(below, 1e-9)), np.inf)
        assert seen == set(np.flatnonzero((out > 20.0) & (out < 45.0)).tolist())
        assert len(seen) == rings
    np.testing.assert_allclose(
        np.degrees(Lidar(LidarConfig.vlp32c()).elevation)[[0, 20, -1]], [-25.0, 0.0, 15.0]
    )


@pytest.mark.parametrize(
    "table",
    [
        (-25.0, 15.0),  # 2 values for 32 beams
        tuple(np.linspace(-25.0, 15.0, 32)[::-1]),  # falling
        tuple(np.linspace(-20.0, 15.0, 32)),  # does not start at elevation_deg[0]
    ],
)
def test_a_bad_beam_table_names_the_field(table: tuple) -> None:
    with pytest.raises(ValueError, match="beam_elevations_deg must be None or 32"):
        LidarConfig(beam_elevations_deg=table)


@pytest.mark.parametrize("crop", [None, (-10.0, 30.0, -20.0, 20.0)])
def test_scan_points_are_the_scans_points_bit_for_bit(tiny_world: World, crop) -> None:
    lidar = Lidar(LidarConfig.tiny())
    for k, pose in enumerate(drive_poses(tiny_world, 3)):
        box = None
        if crop is not None:  # a box around the sensor
            box = (pose[0] + crop[0], pose[0] + crop[1], pose[1] + crop[2], pose[1] + crop[3])
        points = lidar.scan_points(tiny_world, pose, index=k, crop=box)
        assert np.array_equal(points, lidar.scan(tiny_world, pose, index=k, crop=box).points)
    with pytest.raises(ValueError, match="index"):
        lidar.scan_points(tiny_world, pose, index=-1)
