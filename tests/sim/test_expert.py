"""The expert: limits, lethal cells, and its taste for trails over tall grass."""

import numpy as np
import pytest

from riskmap.grid import GridSpec
from riskmap.sim.expert import ExpertConfig, drive, plan_route

GRID = GridSpec.centered(center=(0.0, 0.0), size_m=(100.0, 100.0), resolution=1.0)
CENTRES = GRID.cell_centers()
OPEN_COST = 0.1
GRASS_COST = 1.0


def _grass_patch(
    half_height_m: float, grass_cost: float = GRASS_COST
) -> tuple[np.ndarray, np.ndarray]:
    """Open ground with a grass patch x in [-10, 10], |y| < half_height_m; no lethal cell."""
    cost = np.full(GRID.shape, OPEN_COST)
    patch = (np.abs(CENTRES[..., 0]) < 10.0) & (np.abs(CENTRES[..., 1]) < half_height_m)
    cost[patch] = grass_cost
    return cost, patch


def _fraction_in(route: np.ndarray, mask: np.ndarray) -> float:
    ij = GRID.world_to_cell(route)
    return float(mask[ij[:, 0], ij[:, 1]].mean())


def test_avoids_grass_when_a_cheap_detour_exists() -> None:
    cost, patch = _grass_patch(half_height_m=10.0)
    config = ExpertConfig(taste_sigma=0.0)
    route = plan_route(
        GRID,
        cost,
        np.zeros(GRID.shape, bool),
        np.array([-40.0, 0.0]),
        np.array([40.0, 0.0]),
        config,
        np.random.default_rng(0),
    )
    assert route is not None
    assert _fraction_in(route, patch) <= 0.05  # smoothing may round the patch's corner


def test_crosses_grass_when_the_detour_is_long() -> None:
    # Per metre (default config, exposure weighting): open 0.3 + 0.1 * 8 / 6.91 = 0.42, grass
    # 0.3 + 0.4 * 8 / 4.70 = 0.98. Straight: 60 * 0.42 + 20 * 0.98 = 45; around the 90 m patch
    # (about 130 m of open ground): 54. Grass of cost 1 (2.8 per metre) would be worth the detour.
    cost, patch = _grass_patch(half_height_m=45.0, grass_cost=0.4)
    config = ExpertConfig(taste_sigma=0.0)
    route = plan_route(
        GRID,
        cost,
        np.zeros(GRID.shape, bool),
        np.array([-40.0, 0.0]),
        np.array([40.0, 0.0]),
        config,
        np.random.default_rng(0),
    )
    assert route is not None
    assert _fraction_in(route, patch) >= 0.2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_drives_within_limits_and_never_enters_lethal_cells(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = np.full(GRID.shape, OPEN_COST)
    lethal = np.zeros(GRID.shape, bool)
    for x, y in rng.uniform(-30, 30, size=(12, 2)):  # rocks and trunks, 2-4 m across
        lethal[np.hypot(CENTRES[..., 0] - x, CENTRES[..., 1] - y) < rng.uniform(1.0, 2.0)] = True
    start = np.array([-42.0, -5.0, 0.3, 3.0, 0.0])
    goal = np.array([42.0, 20.0])
    config = ExpertConfig()
    run = drive(GRID, cost, lethal, start, goal, config, rng)
    assert run is not None and run.reached and not run.entered_lethal
    states = run.states
    ij = GRID.world_to_cell(states[:, :2])
    assert not lethal[ij[:, 0], ij[:, 1]].any()
    model = config.model
    assert np.all(np.abs(states[:, 4]) <= model.steer_limit + 1e-9)
    assert np.all(np.abs(np.diff(states[:, 4])) <= model.steer_rate_limit * config.dt + 1e-9)
    assert states[:, 3].max() <= model.v_max + 0.5  # process noise on top of the setpoint
    assert states[:, 3].max() > 5.0, "open ground should be driven fast"


def test_unreachable_goal_gives_none() -> None:
    lethal = np.zeros(GRID.shape, bool)
    lethal[np.hypot(CENTRES[..., 0] - 30.0, CENTRES[..., 1]) < 8.0] = True
    lethal[np.hypot(CENTRES[..., 0] - 30.0, CENTRES[..., 1]) < 6.0] = False  # a walled pocket
    cost = np.full(GRID.shape, OPEN_COST)
    run = drive(
        GRID,
        cost,
        lethal,
        np.array([-30.0, 0, 0, 3.0, 0]),
        np.array([30.0, 0.0]),
        ExpertConfig(),
        np.random.default_rng(0),
    )
    assert run is None


def test_terrain_speed_and_exposure_weighted_route_cost() -> None:
    from riskmap.sim.expert import route_cost, terrain_speed

    config = ExpertConfig()  # v_min 2, cruise 8 m/s, speed_cost_scale 0.5
    v = terrain_speed(np.array([0.0, 0.5, 100.0]), config)
    np.testing.assert_allclose(v, [8.0, 2.0 + 6.0 * np.exp(-1.0), 2.0])
    # per second on the ground: cost * cruise / speed; per metre without the weighting
    np.testing.assert_allclose(
        route_cost(np.array([0.0, 0.5]), config), [0.0, 0.5 * 8.0 / (2.0 + 6.0 * np.exp(-1.0))]
    )
    plain = ExpertConfig(exposure_weighting=False)
    np.testing.assert_allclose(route_cost(np.array([0.0, 0.5]), plain), [0.0, 0.5])


def test_cruise_speed_outside_the_model_limits_is_refused() -> None:
    with pytest.raises(ValueError, match="cruise_speed"):
        ExpertConfig(cruise_speed=20.0)
