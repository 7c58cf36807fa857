"""Scans are bit-identical to the ray caster's output before its speed-ups (issue 18).

The hashes below were computed with ``riskmap.sim.lidar`` / ``riskmap.sim.raycast`` at commit
f040d22 (before the per-sector sky bound of ``scan_bounds.sector_tops``), numpy 2.4.6 and numba
0.68.1 (constraints.txt). Every speed-up of the caster must leave every bit of every scan array
as it was: a change here is a change of the simulated sensor, which must update these hashes and
say so in the CHANGELOG. The scans cover the tiny and the default world (hills, forest, grass),
the UltraPuck and the tiny lidar, with range noise on.
"""

import hashlib

import numpy as np
import pytest

from riskmap.sim import LidarConfig, World, WorldConfig, raycast
from riskmap.sim.lidar import Lidar, Scan


def scan_sha256(scan: Scan) -> str:
    """SHA-256 over a scan's arrays (dtype, shape and bytes, in a fixed order)."""
    digest = hashlib.sha256()
    for array in (scan.points, scan.intensity, scan.ring, scan.ray, scan.surface, scan.origin):
        a = np.ascontiguousarray(array)
        digest.update(str(a.dtype).encode())
        digest.update(str(a.shape).encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def reference_poses(world: World, n: int) -> list[tuple[float, float, None, float]]:
    """n seeded poses (x, y, on the ground, yaw) in the inner 70% of the world."""
    rng = np.random.default_rng(world.seed)
    x0, x1, y0, y1 = world.extent
    m = 0.15 * (x1 - x0)
    return [
        (
            float(rng.uniform(x0 + m, x1 - m)),
            float(rng.uniform(y0 + m, y1 - m)),
            None,
            float(rng.uniform(-np.pi, np.pi)),
        )
        for _ in range(n)
    ]


GOLDEN: dict[tuple[str, int, str], tuple[str, ...]] = {
    ("tiny", 0, "ultrapuck"): (
        "5eae8d8ffcf29cebbeb70f39a069c1fcfbd6fa21e747deeea92edbd0413232de",
        "41b4a9d9ecf0d0470bc35eb74241965d27b67d3c506aa8f4fe9484d1b4746fc3",
        "6c63eadbd3fd7825564acb06d50365c0d8603138c396a78198dfa172d911d2b2",
    ),
    ("tiny", 3, "ultrapuck"): (
        "a7ecac317b53ef227c8d1a77cb19b232bda245946b054cf01166adbbef4d2d95",
        "907efdd2bf61a95065d7f714e7c27d530b956e06f0a33e819462dde08ea9b679",
        "bda2be0eff3df1d9274d60984a671d2a4a50b9e45daa3ce83fbc6c992ca64e58",
    ),
    ("tiny", 0, "tiny"): (
        "8f1530ea728068fd54a66c4b3e6736ff36dd8de6fbd098cfec14cda2c47106d3",
        "8ea99b928f758c4bef932db2792c36fed1abd0e48e71ec9ae9709fb480838fb3",
        "f4471b423cc6c6c827b4fe70f0e0d7cffcb8bf7fdadbe1c55d18c39c7e45a636",
    ),
    ("default", 0, "ultrapuck"): (
        "dc4e4d2a8bc1542df5e3296b8c26d50f026cf8a6bbbb2779cc055bb94671788a",
        "6e35332aa08e1dfbab32a27dfabf58802f7be6fe09efe335997222563c3858b3",
        "890f8bcb92f9c27e9c6fa7ab10d14edb1bfb1eec45c529dc482c650bc55d7330",
    ),
}
"""(world preset, world seed, lidar preset) -> scan_sha256 of scan k at reference_poses[k]."""


@pytest.mark.parametrize("key", list(GOLDEN))
def test_scans_equal_the_reference_caster_bit_for_bit(key: tuple[str, int, str]) -> None:
    preset, seed, sensor = key
    world = World.generate(seed, WorldConfig.from_preset(preset))
    lidar = Lidar(getattr(LidarConfig, sensor)())
    got = tuple(
        scan_sha256(lidar.scan(world, pose, k))
        for k, pose in enumerate(reference_poses(world, len(GOLDEN[key])))
    )
    assert got == GOLDEN[key]


@pytest.mark.parametrize("sensor", ["ultrapuck", "tiny"])
def test_a_cropped_scan_is_the_full_scan_inside_the_box(sensor: str) -> None:
    world = World.generate(0, WorldConfig.tiny())
    lidar = Lidar(getattr(LidarConfig, sensor)())
    for k, pose in enumerate(reference_poses(world, 3)):
        x, y = pose[0], pose[1]
        box = (x - 12.0, x + 20.0, y - 15.0, y + 9.0)
        full = lidar.scan(world, pose, k)
        cropped = lidar.scan(world, pose, k, crop=box)
        p = full.points
        inside = (p[:, 0] >= box[0]) & (p[:, 0] <= box[1]) & (p[:, 1] >= box[2])
        inside &= p[:, 1] <= box[3]
        assert 0 < inside.sum() < len(full)
        for name in ("points", "ring", "ray", "surface"):
            assert np.array_equal(getattr(cropped, name), getattr(full, name)[inside]), name
        assert cropped.pose == full.pose
        # leaves' intensities are drawn per return in order (fewer returns, other draws);
        # every solid's is the full scan's
        solid = cropped.surface != raycast.VEGETATION
        assert np.array_equal(cropped.intensity[solid], full.intensity[inside][solid])
        assert not solid.all()


@pytest.mark.parametrize(
    "crop",
    [(0.0, 1.0, 0.0), (5.0, -5.0, -5.0, 5.0), (-5.0, 5.0, 0.0, np.inf), (10.0, 20.0, -5.0, 5.0)],
)
def test_a_bad_crop_is_a_value_error(crop: tuple) -> None:
    world = World.generate(0, WorldConfig.tiny())
    with pytest.raises(ValueError, match="crop"):
        Lidar(LidarConfig.tiny()).scan(world, (0.0, 0.0, None, 0.0), 0, crop=crop)
