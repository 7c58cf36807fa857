"""The procedural world and its hidden ground truth."""

import math

import numpy as np
import pytest

from riskmap.grid import GridSpec
from riskmap.sim import World, WorldConfig
from riskmap.sim import config as cfg
from riskmap.sim.truth import LETHAL_COST, terrain_slope


def test_generation_is_deterministic_by_seed(tiny_world: World) -> None:
    again = World.generate(0, WorldConfig.tiny())
    for name in ("heights", "classes", "veg_height", "veg_density", "risk"):
        np.testing.assert_array_equal(getattr(tiny_world, name), getattr(again, name))
    np.testing.assert_array_equal(tiny_world.trees.xy, again.trees.xy)
    np.testing.assert_array_equal(tiny_world.rocks.xy, again.rocks.xy)
    other = World.generate(1, WorldConfig.tiny())
    assert not np.array_equal(tiny_world.heights, other.heights)
    assert not np.array_equal(tiny_world.classes, other.classes)


def test_shapes_and_every_class_present(tiny_world: World) -> None:
    n = tiny_world.config.cells
    assert tiny_world.heights.shape == (n + 1, n + 1)
    assert tiny_world.classes.shape == tiny_world.veg_height.shape == (n, n)
    share = np.bincount(tiny_world.classes.ravel(), minlength=cfg.NUM_CLASSES) / n**2
    assert np.all(share > 0.03), share
    assert len(tiny_world.trees) > 5 and len(tiny_world.rocks) > 3
    assert tiny_world.rocks.hidden.any() and not tiny_world.rocks.hidden.all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_slopes_span_flat_to_about_30_degrees(seed: int) -> None:
    world = World.generate(seed, WorldConfig.tiny())
    centres = world.grid.cell_centers()[::2, ::2]
    slope = np.degrees(terrain_slope(world, centres))
    assert np.quantile(slope, 0.1) < 3.0
    assert 22.0 < np.quantile(slope, 0.995) < 40.0


def test_vegetation_heights_follow_their_classes(tiny_world: World) -> None:
    c, h = tiny_world.classes, tiny_world.veg_height
    config = tiny_world.config
    for cid, (lo, hi) in (
        (cfg.LOW_GRASS, config.low_grass_height_m),
        (cfg.TALL_GRASS, config.tall_grass_height_m),
        (cfg.BUSH, config.bush_height_m),
    ):
        assert lo - 1e-6 <= h[c == cid].min() and h[c == cid].max() <= hi + 1e-6
        assert h[c == cid].std() > 0.05 * (hi - lo)  # varies per cell
    assert np.all(h[(c == cfg.DIRT) | (c == cfg.TRAIL)] == 0)
    assert np.all(tiny_world.veg_density[h > 0] > 0)


def test_trails_are_clear_and_level(tiny_world: World) -> None:
    half = tiny_world.config.trail_half_width_m
    line = np.concatenate(tiny_world.trails)
    for xy in (tiny_world.trees.xy, tiny_world.rocks.xy):
        d = np.min(np.hypot(*(xy[:, None, :] - line[None, ::10, :]).transpose(2, 0, 1)), axis=1)
        assert np.all(d > half)
    # on the centre line the ground is smooth: slope well below the site's steepest
    slope = np.degrees(terrain_slope(tiny_world, line[::20]))
    assert np.quantile(slope, 0.95) < 15.0


def test_hidden_rocks_lie_in_tall_grass_below_its_top(tiny_world: World) -> None:
    rocks = tiny_world.rocks
    ix, iy = tiny_world.cells_of(rocks.xy)
    hidden = rocks.hidden
    assert np.all(tiny_world.classes[ix, iy][hidden] == cfg.TALL_GRASS)
    assert np.all(rocks.protrusion[hidden] < tiny_world.veg_height[ix, iy][hidden])
    assert np.all(rocks.protrusion > cfg.ROCK_CLEARANCE_M)
    assert np.all(rocks.lethal_radius > 0)


def test_truth_is_finite_and_lethal_exactly_on_the_mask(tiny_world: World) -> None:
    grid = GridSpec.centered(center=(3.0, -2.0), size_m=(80.0, 80.0), resolution=0.5)
    cost, lethal = tiny_world.truth(grid)
    assert cost.shape == lethal.shape == grid.shape
    assert cost.dtype == np.float32 and lethal.dtype == bool
    assert np.all(np.isfinite(cost))
    np.testing.assert_array_equal(cost == LETHAL_COST, lethal)
    assert np.all(cost[~lethal] < LETHAL_COST) and np.all(cost >= 0)
    assert 0 < lethal.mean() < 0.2


def test_truth_marks_trunks_rocks_and_steep_slopes(tiny_world: World) -> None:
    grid = tiny_world.grid
    _, lethal = tiny_world.truth(grid)
    ij = grid.world_to_cell(tiny_world.trees.xy)
    assert np.all(lethal[ij[:, 0], ij[:, 1]])
    ij = grid.world_to_cell(tiny_world.rocks.xy)
    assert np.all(lethal[ij[:, 0], ij[:, 1]])
    slope = terrain_slope(tiny_world, grid.cell_centers())
    assert np.all(lethal[slope > cfg.SLOPE_LIMIT_RAD])


def test_tall_grass_is_passable_but_risky_and_its_risk_varies(tiny_world: World) -> None:
    grid = tiny_world.grid
    cost, lethal = tiny_world.truth(grid)
    classes = tiny_world.classes_on(grid)
    tall = classes == cfg.TALL_GRASS
    assert lethal[tall].mean() < 0.1  # passable, except hidden rocks and steep slopes
    free = tall & ~lethal
    low = (classes == cfg.LOW_GRASS) & ~lethal
    assert cost[free].mean() > 1.5 * cost[low].mean()  # risky on average
    assert cost[free].std() > 0.15  # and its risk varies
    # the lidar-visible grass height explains only part of the hidden risk
    r = np.corrcoef(tiny_world.veg_height[tall], tiny_world.risk[tall])[0, 1]
    assert 0.1 < r < 0.8


def test_truth_on_a_coarser_grid_keeps_every_trunk(tiny_world: World) -> None:
    grid = GridSpec.centered(center=(0.0, 0.0), size_m=(90.0, 90.0), resolution=2.0)
    _, lethal = tiny_world.truth(grid)
    ij = grid.world_to_cell(tiny_world.trees.xy)
    inside = grid.cell_in_bounds(ij)
    assert np.all(lethal[ij[inside, 0], ij[inside, 1]])


def test_grid_partly_outside_the_world_is_lethal_there(tiny_world: World) -> None:
    grid = GridSpec.centered(center=(40.0, 0.0), size_m=(20.0, 20.0), resolution=0.5)
    cost, lethal = tiny_world.truth(grid)
    outside = grid.cell_centers()[..., 0] > tiny_world.extent[1]
    assert outside.any() and np.all(lethal[outside])
    assert np.all(tiny_world.classes_on(grid)[outside] == -1)
    assert np.all(np.isfinite(cost))


def test_height_at_matches_the_vertices_and_refuses_outside_points(tiny_world: World) -> None:
    origin = np.asarray(tiny_world.grid.origin)
    res = tiny_world.grid.resolution
    ij = np.array([[0, 0], [10, 7], [384, 384], [100, 200]])
    h = tiny_world.height_at(origin + ij * res)
    np.testing.assert_allclose(h, tiny_world.heights[ij[:, 0], ij[:, 1]], atol=1e-12)
    # a plane through one triangle: the midpoint of the diagonal is the mean of its ends
    mid = tiny_world.height_at(origin + (np.array([10, 7]) + 0.5) * res)
    ends = tiny_world.heights[10, 7], tiny_world.heights[11, 8]
    assert mid == pytest.approx(0.5 * sum(ends), abs=1e-12)
    with pytest.raises(ValueError, match="xy must lie inside the world"):
        tiny_world.height_at(np.array([100.0, 0.0]))
    assert math.isfinite(float(tiny_world.height_at(np.array([48.0, 48.0]))))


def test_trails_bend_within_a_window_and_brush_lines_them(tiny_world: World) -> None:
    from riskmap.sim.trails import trail_bends as _trail_bends

    fine = np.linspace(0.0, 1.0, 961)
    flat = _trail_bends(np.random.default_rng(0), fine, WorldConfig.tiny().replace(trail_bend_m=0))
    assert np.all(flat == 0.0)
    bends = _trail_bends(np.random.default_rng(0), fine, WorldConfig.tiny())
    assert abs(bends[0]) < 1e-9 and abs(bends[-1]) < 1e-9 and np.abs(bends).max() > 1.0
    # bushes crowd the trails: more bush within 8 m of a trail than far from every trail
    centres = tiny_world.grid.cell_centers()
    points = np.concatenate(tiny_world.trails)[::10]
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(points).query(centres.reshape(-1, 2))
    dist = dist.reshape(tiny_world.classes.shape)
    bush = tiny_world.classes == cfg.BUSH
    near, far = (dist > 2.5) & (dist < 8.0), dist > 25.0
    assert bush[near].mean() > 1.5 * bush[far].mean()


def test_compiled_height_at_equals_numpy_bit_for_bit() -> None:
    """The compiled surface pass does the NumPy arithmetic in the same order: the same bits."""
    from riskmap.sim.terrain import height_at, height_at_numpy

    rng = np.random.default_rng(7)
    heights = rng.normal(size=(41, 41)) * 3.0
    origin, res = (-5.0, 2.5), 0.25
    xy = rng.uniform([-5.0, 2.5], [5.0, 12.5], size=(30, 40, 2))
    xy[0, 0] = (5.0, 12.5)  # the far corner: the last cell
    xy[0, 1] = (-5.0, 2.5)
    xy[0, 2] = origin[0] + 3 * res, origin[1] + 7 * res  # a vertex: u = v = 0
    xy[0, 3] = origin[0] + 3.5 * res, origin[1] + 6.5 * res  # on a diagonal: u = v
    fast = height_at(heights, origin, res, xy)
    assert fast.shape == (30, 40)
    assert np.array_equal(fast, height_at_numpy(heights, origin, res, xy))
    strided = xy.transpose(1, 0, 2)  # non-contiguous points
    assert np.array_equal(
        height_at(heights, origin, res, strided), height_at_numpy(heights, origin, res, strided)
    )
    low = xy.astype(np.float32)  # other dtypes take the NumPy path itself
    assert np.array_equal(
        height_at(heights, origin, res, low), height_at_numpy(heights, origin, res, low)
    )
