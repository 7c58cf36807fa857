"""The safety driver on hand-made hazards and hand-made trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.eval.course import FENCE, HIDDEN_ROCK, NONE, ROCK, TRUNK, HazardMap, RouteMap
from riskmap.eval.navigation import (
    SafetyConfig,
    SafetyDriver,
    first_hazard,
    passed_waypoint,
    within_reach,
)
from riskmap.eval.safety import route_distance, route_graph
from riskmap.grid import GridSpec

GRID = GridSpec(origin=(-50.0, -50.0), resolution=0.25, shape=(400, 400))


def _planted(xy: tuple[float, float], kind: int = ROCK, footprint_m: float = 0.5) -> HazardMap:
    kinds = np.zeros(GRID.shape, dtype=np.int8)
    ij = GRID.world_to_cell(np.array(xy))
    kinds[ij[0], ij[1]] = kind
    return HazardMap.from_kinds(GRID, kinds, footprint_m)


def _line(a: tuple[float, float], b: tuple[float, float], step_m: float = 0.45) -> np.ndarray:
    a_, b_ = np.array(a), np.array(b)
    n = int(np.ceil(np.linalg.norm(b_ - a_) / step_m)) + 1
    return a_ + np.linspace(0.0, 1.0, n)[:, None] * (b_ - a_)


def test_footprint_grows_a_cell_by_its_radius() -> None:
    hazards = _planted((0.1, 0.1), kind=TRUNK, footprint_m=1.0)
    # The cell centre is (0.125, 0.125); centres within 1 m are in danger, farther ones are not.
    assert hazards.danger_at(np.array([0.125 + 0.75, 0.125])) == TRUNK
    assert hazards.danger_at(np.array([0.125 + 1.25, 0.125])) == NONE
    assert hazards.danger_at(np.array([60.0, 0.0])) == FENCE  # off the grid: the fence


def test_first_hazard_is_the_first_point_touching_one() -> None:
    hazards = _planted((5.0, 0.0))
    path = _line((0.0, 0.0), (10.0, 0.0), step_m=1.0)  # points at x = 0, 1, ..., 10
    hit = first_hazard(hazards, path)
    assert hit is not None and hit[1] == ROCK
    assert path[hit[0], 0] == pytest.approx(5.0)  # 4 m is 1.0 m from the cell: clear
    assert first_hazard(hazards, _line((0.0, 3.0), (10.0, 3.0))) is None


@pytest.mark.parametrize(
    ("xy", "expected"),
    [((0.0, 1.0), True), ((0.0, -1.0), False), ((19.0, 1.0), True), ((25.0, 1.0), False)],
)
def test_passed_waypoint_is_beyond_the_line_square_to_the_approach(
    xy: tuple[float, float], expected: bool
) -> None:
    # Approach from (0, -20) to the waypoint (0, 0): "past" is y > 0 within 20 m of it.
    got = passed_waypoint(np.zeros(2), np.array([0.0, -20.0]), np.array(xy), pass_zone_m=20.0)
    assert got is expected


@pytest.mark.parametrize(
    ("previous", "xy", "expected"),
    [
        ((6.0, -0.2), (6.0, 0.3), True),  # crosses 6 m beside the waypoint
        ((15.0, -0.2), (15.0, 0.3), False),  # crosses 15 m out: a detour
        ((8.0, -1.0), (12.0, 1.0), True),  # meets the line at x = 10: on the zone's edge
        ((9.0, -1.0), (13.0, 1.0), False),  # meets it at x = 11
        ((2.0, 0.5), (2.0, 1.0), False),  # already beyond: no crossing in this step
        ((2.0, 1.0), (2.0, -1.0), False),  # crossing back toward the approach
    ],
)
def test_passed_waypoint_counts_a_forward_crossing_within_the_zone(
    previous: tuple[float, float], xy: tuple[float, float], expected: bool
) -> None:
    # Approach from (0, -20) to the waypoint (0, 0): the line is y = 0, zone 10 m.
    got = passed_waypoint(
        np.zeros(2), np.array([0.0, -20.0]), np.array(xy), 10.0, previous=np.array(previous)
    )
    assert got is expected


def test_a_detour_crossing_the_line_far_out_is_not_a_missed_waypoint() -> None:
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    driver = SafetyDriver(hazards, np.array([[20.0, 0.0]]), np.zeros(2), SafetyConfig())
    # Around something: out to (10, 15), across the line x = 20 at y = 15 (15 m from the
    # waypoint, past the 10 m zone), then back in to 2 m of the waypoint.
    path = np.vstack(
        [
            _line((0.0, 0.0), (10.0, 15.0)),
            _line((10.0, 15.0), (25.0, 15.0)),
            _line((25.0, 15.0), (20.0, 2.0)),
        ]
    )
    assert _drive(driver, path, lookahead=0) == []
    assert driver.done and driver.reached[0][2]  # reached autonomously
    # The same detour with the crossing 8 m out is a miss.
    driver = SafetyDriver(hazards, np.array([[20.0, 0.0]]), np.zeros(2), SafetyConfig())
    path = np.vstack([_line((0.0, 0.0), (10.0, 8.0)), _line((10.0, 8.0), (25.0, 8.0))])
    fired = _drive(driver, path, lookahead=0)
    assert [(i.cause, i.waypoint) for i in fired] == [("missed_waypoint", 0)]


def _drive(driver: SafetyDriver, path: np.ndarray, lookahead: int = 3) -> list:
    """Observe along path (0.15 s apart), the prediction = the next `lookahead` points."""
    fired = []
    for k, xy in enumerate(path):
        got = driver.observe(0.15 * k, xy, path[k + 1 : k + 1 + lookahead])
        if got is not None:
            fired.append(got)
    return fired


def test_a_planted_obstacle_fires_once_before_the_vehicle_reaches_it() -> None:
    hazards = _planted((10.0, 0.0))
    waypoints = np.array([[30.0, 0.0]])
    driver = SafetyDriver(hazards, waypoints, np.zeros(2), SafetyConfig(footprint_m=0.5))
    path = _line((0.0, 0.0), (30.0, 0.0))  # straight through the rock, no teleport
    fired = _drive(driver, path)
    counted = [i for i in fired if i.counted]
    assert len(counted) == 1
    first = counted[0]
    assert first.cause == "obstacle" and first.hazard == "rock"
    assert np.hypot(first.xy[0] - 10.0, first.xy[1]) <= 1.0  # the trouble spot is the rock
    assert first.vehicle_xy[0] < 10.0 - 0.5  # the driver took over before the footprint hit it
    assert all(not i.counted for i in fired[1:])  # the same spot is handled, not counted again
    assert driver.done and driver.reached == [(0, pytest.approx(driver.reached[0][1]), True)]


def test_a_skipped_waypoint_fires_once() -> None:
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    waypoints = np.array([[20.0, 0.0], [40.0, 0.0]])
    driver = SafetyDriver(hazards, waypoints, np.zeros(2), SafetyConfig())
    # Pass 6 m beside waypoint 0 (outside its 4 m), then drive through waypoint 1.
    path = np.vstack([_line((0.0, 6.0), (30.0, 6.0)), _line((30.0, 6.0), (40.0, 0.0))])
    fired = _drive(driver, path)
    assert [(i.cause, i.waypoint, i.counted) for i in fired] == [("missed_waypoint", 0, True)]
    assert fired[0].xy == (20.0, 0.0)
    assert fired[0].vehicle_xy[0] == pytest.approx(20.0, abs=0.5)  # as it crosses the line
    assert driver.done
    assert [(w, auto) for w, _, auto in driver.reached] == [(0, False), (1, True)]


def test_a_waypoint_reached_within_4_m_does_not_fire() -> None:
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    driver = SafetyDriver(hazards, np.array([[20.0, 0.0]]), np.zeros(2), SafetyConfig())
    assert _drive(driver, _line((0.0, 3.5), (30.0, 3.5))) == []
    assert driver.done


def test_a_vehicle_making_no_progress_is_stuck() -> None:
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    config = SafetyConfig(stuck_s=10.0)
    driver = SafetyDriver(hazards, np.array([[30.0, 0.0]]), np.zeros(2), config)
    angle = np.linspace(0.0, 6 * np.pi, 200)  # circling 5 m around the start for 30 s
    circle = np.column_stack([-5.0 + 5.0 * np.cos(angle), 5.0 * np.sin(angle)])
    fired = _drive(driver, circle, lookahead=0)
    assert fired and fired[0].cause == "stuck"
    # Never 1 m closer than the start's 30 m. At 10 s (one loop: 9.95 s) the vehicle is back at
    # its closest point, 6.8 m closer than 3 s before (closing in, not yet stuck); it is stuck
    # from the first look after that at which it is not 1 m closer than 3 s before, which by
    # the loop's symmetry about 9.95 s comes before 9.95 + 3 / 2 = 11.45 s.
    assert 10.0 < fired[0].time_s < 11.45


def test_a_vehicle_driving_away_is_stuck_after_stuck_s() -> None:
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    driver = SafetyDriver(hazards, np.array([[30.0, 0.0]]), np.zeros(2), SafetyConfig(stuck_s=10.0))
    fired = _drive(driver, _line((0.0, 0.0), (-40.0, 0.0)), lookahead=0)  # 3 m/s away
    assert [i.cause for i in fired][:1] == ["stuck"]
    assert fired[0].time_s == pytest.approx(10.05, abs=0.1)  # the first look past 10 s


def test_a_vehicle_looping_back_to_the_waypoint_is_not_stuck() -> None:
    # The demo's course 1: past the waypoint 6-7 m off (its best), a loop away, then straight
    # back at it. At 3 m/s: best near 8.5 s, 10 s later the vehicle is 2.6 s into the way
    # back, 20 m out and 7 m closer than 3 s before: a human lets it come in.
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    path = np.vstack(
        [
            _line((0.0, 0.0), (25.0, 5.0)),
            _line((25.0, 5.0), (10.0, 20.0)),
            _line((10.0, 20.0), (30.0, 0.0)),
        ]
    )
    config = SafetyConfig(stuck_s=10.0)
    driver = SafetyDriver(hazards, np.array([[30.0, 0.0]]), np.zeros(2), config)
    assert _drive(driver, path, lookahead=0) == []
    assert driver.done and driver.reached[0][2]  # reached autonomously
    # Without the closing-in wait (a window no drive fills) the old rule took over on the way.
    driver = SafetyDriver(
        hazards, np.array([[30.0, 0.0]]), np.zeros(2), SafetyConfig(stuck_s=10.0, closing_s=1e6)
    )
    fired = _drive(driver, path, lookahead=0)
    assert fired[0].cause == "stuck" and 15.6 < fired[0].time_s < 19.0  # on the way back


def _walled_routes(wall_top_m: float) -> RouteMap:
    """A 1 m route grid over [-50, 50]^2 with a lethal wall along x in [10, 11) from the grid's
    edge y = -50 up to wall_top_m."""
    grid = GridSpec(origin=(-50.0, -50.0), resolution=1.0, shape=(100, 100))
    lethal = np.zeros(grid.shape, dtype=bool)
    lethal[60, : 50 + int(wall_top_m)] = True
    return RouteMap(grid, np.zeros(grid.shape, np.float32), lethal, lethal.copy())


def test_route_distance_goes_round_a_wall() -> None:
    routes = _walled_routes(40.0)
    graph = route_graph(routes.lethal, 1.0)
    field = route_distance(graph, routes.grid, np.array([20.5, 0.5]))  # the cell (70, 50)
    assert field[70, 50] == 0.0 and field[75, 50] == pytest.approx(5.0)
    assert np.isinf(field[60, 50])  # on the wall
    # From cell (58, 50), west of the wall (cells x = 60, y = 0..89), round its end cell
    # (60, 90) on the 8-neighbourhood: 2 diagonal + 38 straight steps up, 10 diagonal + 30 down.
    assert field[58, 50] == pytest.approx(38.0 + 2 * np.sqrt(2) + 30.0 + 10 * np.sqrt(2))


def test_a_vehicle_going_round_a_wall_makes_progress_along_the_way() -> None:
    # Waypoint behind a wall 40 m long; the vehicle goes up its side (3 m/s) and round: the
    # crow-flies distance grows for 14 s (stuck at 10 s), the way round shrinks all along.
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    path = np.vstack(
        [
            _line((0.0, 0.0), (8.5, 0.5)),
            _line((8.5, 0.5), (8.5, 42.0)),
            _line((8.5, 42.0), (12.5, 42.0)),
            _line((12.5, 42.0), (20.5, 0.5)),
        ]
    )
    waypoint = np.array([[20.5, 0.5]])
    config = SafetyConfig(stuck_s=10.0)
    straight = SafetyDriver(hazards, waypoint, np.zeros(2), config)
    assert [i.cause for i in _drive(straight, path, lookahead=0)][:1] == ["stuck"]
    around = SafetyDriver(hazards, waypoint, np.zeros(2), config, routes=_walled_routes(40.0))
    assert _drive(around, path, lookahead=0) == []
    assert around.done and around.reached[0][2]


def test_resume_within_reach_counts_the_waypoint_as_not_autonomous() -> None:
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    driver = SafetyDriver(
        hazards, np.array([[20.0, 0.0], [40.0, 0.0]]), np.zeros(2), SafetyConfig()
    )
    driver.resume(1.0, np.array([19.0, 0.0]))
    assert driver.target == 1 and driver.reached == [(0, 1.0, False)]


def test_bad_configs_and_waypoints_are_refused() -> None:
    with pytest.raises(ValueError, match="reach_m"):
        SafetyConfig(reach_m=0.0)
    with pytest.raises(ValueError, match="pass_zone_m"):
        SafetyConfig(pass_zone_m=2.0)
    for bad in (0.0, -3.0, float("nan")):
        with pytest.raises(ValueError, match=r"closing_s must be a finite number > 0"):
            SafetyConfig(closing_s=bad)
    hazards = HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), 0.5)
    with pytest.raises(ValueError, match="waypoints"):
        SafetyDriver(hazards, np.zeros((0, 2)), np.zeros(2), SafetyConfig())
    with pytest.raises(ValueError, match="footprint_m"):
        HazardMap.from_kinds(GRID, np.zeros(GRID.shape, np.int8), -1.0)


def test_a_hidden_rock_the_vehicle_never_reaches_is_not_an_intervention() -> None:
    # The plan runs over a hidden rock at x = 10, but the vehicle stops short at x = 8: a human
    # could not have seen it, and the vehicle never touched it.
    hazards = _planted((10.0, 0.0), kind=HIDDEN_ROCK)
    driver = SafetyDriver(hazards, np.array([[30.0, 0.0]]), np.zeros(2), SafetyConfig())
    assert _drive(driver, _line((0.0, 0.0), (8.0, 0.0)), lookahead=20) == []


def test_a_hidden_rock_under_the_footprint_is_one_intervention_of_its_own_kind() -> None:
    hazards = _planted((10.0, 0.0), kind=HIDDEN_ROCK, footprint_m=0.6)
    driver = SafetyDriver(hazards, np.array([[30.0, 0.0]]), np.zeros(2), SafetyConfig())
    fired = _drive(driver, _line((0.0, 0.0), (30.0, 0.0)), lookahead=20)
    counted = [i for i in fired if i.counted]
    assert [(i.cause, i.hazard) for i in counted] == [("hidden_rock", "hidden_rock")]
    # On contact, not before: the first path point (0.45 m apart) whose cell centre is within
    # 0.6 m of the rock cell's centre 10.125, i.e. in the cell from x = 9.5 on.
    assert 9.5 <= counted[0].vehicle_xy[0] <= 9.5 + 0.45


def test_a_visible_rock_beyond_the_reaction_distance_waits() -> None:
    hazards = _planted((10.0, 0.0), kind=ROCK, footprint_m=0.6)
    config = SafetyConfig(reaction_m=3.0)
    driver = SafetyDriver(hazards, np.array([[30.0, 0.0]]), np.zeros(2), config)
    path = _line((0.0, 0.0), (30.0, 0.0))
    # The vehicle at x = 5 with a plan reaching x = 14: the rock is 4.4 m off, beyond 3 m.
    assert driver.observe(0.0, np.array([5.0, 0.0]), path[12:32]) is None
    got = driver.observe(0.15, np.array([7.0, 0.0]), path[16:36])
    assert got is not None and got.cause == "obstacle" and got.hazard == "rock"


def test_within_reach_keeps_the_path_up_to_the_distance() -> None:
    path = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    kept = within_reach(np.zeros(2), path, reach_m=2.5)
    assert kept.tolist() == [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    assert within_reach(np.zeros(2), path, reach_m=0.0).tolist() == [[0.0, 0.0]]


def test_lethal_on_a_coarse_grid_keeps_a_single_fine_lethal_cell() -> None:
    kinds = np.zeros(GRID.shape, dtype=np.int8)
    kinds[200, 200] = 3  # one 0.25 m cell of slope, centre (0.125, 0.125)
    hazards = HazardMap.from_kinds(GRID, kinds, 0.6)
    aligned = GridSpec(origin=(-1.0, -1.0), resolution=0.5, shape=(4, 4))
    expected = np.zeros((4, 4), dtype=bool)
    expected[2, 2] = True  # the cell [0, 0.5] x [0, 0.5]; its centre (0.25, 0.25) is not on it
    assert np.array_equal(hazards.lethal_on(aligned), expected)
    shifted = GridSpec(origin=(-0.9, -0.9), resolution=0.5, shape=(4, 4))
    expected = np.zeros((4, 4), dtype=bool)
    expected[2, 2] = True  # [0.1, 0.6]^2 holds the centre 0.125; [-0.4, 0.1]^2 does not
    assert np.array_equal(hazards.lethal_on(shifted), expected)
    outside = GridSpec(origin=(49.0, 0.0), resolution=0.5, shape=(4, 1))  # x 49 .. 51
    assert hazards.lethal_on(outside)[:, 0].tolist() == [False, False, True, True]  # fence


@pytest.mark.parametrize("origin", [(-20.0, -17.5), (-20.1, -17.37), (30.2, 41.0)])
def test_lethal_on_per_axis_equals_the_four_point_samples(origin) -> None:
    # lethal_on samples each coarse cell at its centre +- a quarter cell, per axis; it must be
    # the [nx, ny, 2] point-by-point lookup cell for cell (random kinds, grids on and off the
    # fine lattice, one reaching past the fence).
    rng = np.random.default_rng(7)
    kinds = (rng.uniform(size=GRID.shape) < 0.05).astype(np.int8) * 3
    hazards = HazardMap.from_kinds(GRID, kinds, 0.6)
    grid = GridSpec(origin=origin, resolution=0.5, shape=(60, 70))
    centres = grid.cell_centers()
    expected = np.zeros(grid.shape, dtype=bool)
    nx, ny = GRID.shape
    for dx in (-0.125, 0.125):
        for dy in (-0.125, 0.125):
            ij = GRID.world_to_cell(centres + np.array([dx, dy]))
            inside = GRID.cell_in_bounds(ij)
            kind = kinds[np.clip(ij[..., 0], 0, nx - 1), np.clip(ij[..., 1], 0, ny - 1)]
            expected |= ~inside | (kind != NONE)
    assert expected.any() and not expected.all()
    assert np.array_equal(hazards.lethal_on(grid), expected)
