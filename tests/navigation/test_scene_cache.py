"""A course's scene is built once per process and drives as a freshly built one."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from riskmap.costmaps.costmapper import OracleCostmapper
from riskmap.eval.closed_loop import navigate
from riskmap.eval.nav_config import NavigationConfig
from riskmap.experiments.navigation import course_scene


def test_a_course_scene_is_built_once_and_drives_as_a_fresh_one() -> None:
    config = replace(NavigationConfig.from_preset("tiny"), max_time_s=6.0, threads=1)
    key = (1, config.course, config.safety.footprint_m)
    cached = course_scene(*key)
    assert course_scene(*key) is cached  # the second drive of the course builds nothing
    fresh = course_scene.__wrapped__(*key)
    assert fresh[0] is not cached[0]
    np.testing.assert_array_equal(fresh[3].waypoints, cached[3].waypoints)
    drives = []
    for world, routes, hazards, course, _ in (cached, cached, fresh):  # used twice, then new
        result = navigate(world, course, OracleCostmapper(), 0.0, config, 0, hazards, routes)
        drives.append(result)
    for other in drives[1:]:
        np.testing.assert_array_equal(other.states, drives[0].states)  # every bit
        assert other.interventions == drives[0].interventions
