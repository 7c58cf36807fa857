"""Shared worlds for the simulator tests: the tiny preset and hand-built scenes."""

import numpy as np
import pytest

from riskmap.sim import World, WorldConfig
from riskmap.sim import config as cfg
from riskmap.sim.lidar import Scene
from riskmap.sim.world import Rocks, Trees, world_grid


@pytest.fixture(scope="session")
def tiny_world() -> World:
    return World.generate(0, WorldConfig.tiny())


def empty_trees() -> Trees:
    e = np.empty(0)
    return Trees(np.empty((0, 2)), e, e, e, e, e, e)


def empty_rocks() -> Rocks:
    e = np.empty(0)
    return Rocks(np.empty((0, 2)), e, e, e, e, np.empty(0, dtype=bool))


def flat_world(
    classes: np.ndarray | None = None,
    veg_height: float = 0.0,
    veg_density: float = 0.0,
    trees: Trees | None = None,
    ground_z: float = 0.0,
) -> World:
    """A flat 96 m site at 0.25 m/cell; ``classes`` [n, n] (default dirt) get the vegetation."""
    config = WorldConfig.tiny()
    grid = world_grid(config)
    n = grid.shape[0]
    cls = np.full((n, n), cfg.DIRT, dtype=np.int8) if classes is None else classes
    veg = cls != cfg.DIRT
    return World(
        config=config,
        seed=0,
        grid=grid,
        heights=np.full((n + 1, n + 1), ground_z),
        classes=cls,
        veg_height=np.where(veg, veg_height, 0.0).astype(np.float32),
        veg_density=np.where(veg, veg_density, 0.0).astype(np.float32),
        risk=np.zeros((n, n), dtype=np.float32),
        trees=empty_trees() if trees is None else trees,
        rocks=empty_rocks(),
        trails=(),
    )


def geometry_error(world: World, points: np.ndarray, surface: np.ndarray) -> np.ndarray:
    """Distance [m] from each point to the geometry its surface code claims (0 inside vegetation).

    Terrain: vertical distance to the surface. Vegetation: how far the point lies outside the
    cell's volume [ground, ground + veg height]. Objects: the distance to the nearest object
    surface of that kind (radial for ellipsoids after scaling, which is exact at 0).
    """
    from riskmap.sim import raycast

    ground = world.height_at(points[:, :2])
    top = world.vegetation_top_at(points[:, :2])
    err = np.full(len(points), np.inf)
    on_t = surface == raycast.TERRAIN
    err[on_t] = np.abs(points[on_t, 2] - ground[on_t])
    on_v = surface == raycast.VEGETATION
    err[on_v] = np.maximum(
        np.maximum(ground[on_v] - points[on_v, 2], points[on_v, 2] - top[on_v]), 0.0
    )
    scene = Scene.from_world(world)
    for obj, shape, kind in zip(scene.objects, scene.shapes, scene.kinds, strict=True):
        sel = surface == kind
        if not sel.any():
            continue
        q = points[sel]
        cx, cy, z0, z1, r = obj
        rho = np.hypot(q[:, 0] - cx, q[:, 1] - cy)
        if shape == raycast.CYLINDER:
            in_z = (q[:, 2] >= z0 - 1e-9) & (q[:, 2] <= z1 + 1e-9)
            side = np.where(in_z, np.abs(rho - r), np.inf)
            cap_d = np.minimum(np.abs(q[:, 2] - z0), np.abs(q[:, 2] - z1))
            cap = np.where(rho <= r + 1e-9, cap_d, np.inf)
            d = np.minimum(side, cap)
        else:
            zc, rv = 0.5 * (z0 + z1), 0.5 * (z1 - z0)
            d = np.abs(np.sqrt(rho**2 + ((q[:, 2] - zc) * r / rv) ** 2) - r) * min(1.0, rv / r)
        err[sel] = np.minimum(err[sel], d)
    return err
