"""The course: waypoints, their routes, the hazard map."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from riskmap.eval.course import MIX_NAMES, NONE, CourseConfig, HazardMap, make_course

from .conftest import TinyCourse


def test_tiny_course_has_its_waypoints_spacing_and_routes(tiny_course: TinyCourse) -> None:
    config, course = tiny_course.config.course, tiny_course.course
    assert course.waypoints.shape == (config.n_waypoints, 2) == (3, 2)
    points = np.vstack([course.start[None], course.waypoints])
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
    jitter = config.spacing_jitter
    assert np.all(legs >= config.spacing_m * (1 - jitter) - 1e-9)
    assert np.all(legs <= config.spacing_m * (1 + jitter) + 1e-9)
    x0, x1, y0, y1 = tiny_course.world.extent
    m = config.edge_margin_m
    assert np.all((points[:, 0] >= x0 + m) & (points[:, 0] <= x1 - m))
    assert np.all((points[:, 1] >= y0 + m) & (points[:, 1] <= y1 - m))
    assert not tiny_course.routes.is_blocked(points).any()
    assert len(course.routes) == len(course.waypoints)
    for route, (a, b) in zip(course.routes, itertools.pairwise(points), strict=True):
        assert np.allclose(route[0], a) and np.allclose(route[-1], b)
    assert set(course.mix) == set(MIX_NAMES)
    assert sum(course.mix.values()) == pytest.approx(1.0)


def test_same_rng_same_course(tiny_course: TinyCourse) -> None:
    again = make_course(
        tiny_course.world,
        tiny_course.config.course,
        np.random.default_rng(1),
        tiny_course.routes,
    )
    assert np.array_equal(again.waypoints, tiny_course.course.waypoints)


def test_hazard_kinds_are_the_true_lethal_mask(tiny_course: TinyCourse) -> None:
    world = tiny_course.world
    _, lethal = world.truth(world.grid)
    assert np.array_equal(tiny_course.hazards.kind != NONE, lethal)
    # The footprint only grows the hazards.
    assert np.all(tiny_course.hazards.danger[lethal] != NONE)
    assert (tiny_course.hazards.danger != NONE).sum() > lethal.sum()


def test_hazard_map_without_hazards_is_clear() -> None:
    from riskmap.grid import GridSpec

    grid = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(4, 4))
    hazards = HazardMap.from_kinds(grid, np.zeros((4, 4), np.int8), 1.0)
    assert not hazards.danger.any()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"spacing_m": 0.0}, "spacing_m"),
        ({"world_preset": "huge"}, "world_preset"),
        ({"total_length_m": 10.0}, "total_length_m"),
        ({"world_preset": "tiny", "edge_margin_m": 45.0}, "margins"),
        ({"spacing_jitter": 1.0}, "spacing_jitter"),
    ],
)
def test_bad_course_configs_are_refused(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CourseConfig(**changes)


def test_no_waypoint_lies_in_a_bush_and_hidden_rocks_are_their_own_kind(
    tiny_course: TinyCourse,
) -> None:
    from riskmap.eval.course import HIDDEN_ROCK, ROCK, WAYPOINT_EXCLUDED_CLASSES
    from riskmap.sim.config import WorldConfig
    from riskmap.sim.truth import discs_on_grid
    from riskmap.sim.world import World

    # World 5: in the informative simulator's bushier world 3 no tiny course fits (a clear error).
    world = World.generate(5, WorldConfig.from_preset("tiny"))
    course = make_course(world, CourseConfig.tiny(), np.random.default_rng(5))
    ix, iy = world.cells_of(course.waypoints)
    assert not np.isin(world.classes[ix, iy], WAYPOINT_EXCLUDED_CLASSES).any()
    rocks, hazards = tiny_course.world.rocks, tiny_course.hazards
    hidden = discs_on_grid(hazards.grid, rocks.xy[rocks.hidden], rocks.lethal_radius[rocks.hidden])
    assert rocks.hidden.any() and np.all(hazards.kind[hidden] == HIDDEN_ROCK)
    assert not np.any(hazards.kind[hidden] == ROCK)
    # The distance to the nearest lethal cell is 0 on one and grows off it.
    assert np.all(hazards.distance[hazards.kind != NONE] == 0.0)
    assert hazards.distance[hazards.kind == NONE].min() >= hazards.grid.resolution - 1e-6
