"""Generated worlds are bit-identical to the generator's output before its numbers were named.

The hashes below were computed with the world generator at commit 9236ae3 (before the wavelengths
and weights of ``riskmap.sim.world`` became named constants), numpy 2.4.6 and scipy 1.17.1 (the
pinned versions in constraints.txt). A refactor of the generator that changes any bit of any
array fails here; a deliberate change of the generated worlds must update these hashes and say
so in the CHANGELOG. Another numpy or scipy release may round the FFT differently: then these
hashes, not the generator, are what to check first.
"""

import hashlib

import numpy as np
import pytest

from riskmap.sim import World, WorldConfig


def world_sha256(world: World) -> str:
    """SHA-256 over every array of ``world`` (dtype, shape and bytes, in a fixed order)."""
    digest = hashlib.sha256()
    t, r = world.trees, world.rocks
    arrays = [
        world.heights,
        world.classes,
        world.veg_height,
        world.veg_density,
        world.risk,
        t.xy,
        t.trunk_radius,
        t.trunk_bottom,
        t.trunk_top,
        t.canopy_bottom,
        t.canopy_top,
        t.canopy_radius,
        r.xy,
        r.center_z,
        r.radius_h,
        r.radius_v,
        r.ground,
        r.hidden,
        *world.trails,
    ]
    for array in arrays:
        a = np.ascontiguousarray(array)
        digest.update(str(a.dtype).encode())
        digest.update(str(a.shape).encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


GOLDEN: dict[tuple[str, int], str] = {
    ("tiny", 0): "af50649129b026c46d97cb7a959ffdf96049580bb2e84153302ee971ca134d32",
    ("tiny", 7): "28e5940b9b67bf377b3cad99bef9673dde550e5ce34ac2db844635d24a3e0ac0",
    ("default", 0): "109ef29cabcb39953a913f5c781a62c3f07654cffd9600bdcbb6a1408447acd0",
    ("default", 7): "4d961d76562034eb9e6c68d1a3239d56816c661555d81d641281431778f24314",
}
"""(preset, seed) -> world_sha256 of World.generate(seed, WorldConfig.<preset>()) at 9236ae3."""


@pytest.mark.parametrize(("preset", "seed"), sorted(GOLDEN))
def test_generated_world_is_bit_identical_to_before(preset: str, seed: int) -> None:
    config = WorldConfig.tiny() if preset == "tiny" else WorldConfig.default()
    assert world_sha256(World.generate(seed, config)) == GOLDEN[(preset, seed)]


def test_the_hash_sees_a_one_bit_change() -> None:
    world = World.generate(0, WorldConfig.tiny())
    heights = world.heights.copy()
    heights.view(np.uint64)[3, 5] ^= np.uint64(1)  # flip the lowest mantissa bit of one vertex
    changed = World(**{**world.__dict__, "heights": heights})
    assert world_sha256(changed) != world_sha256(world)
