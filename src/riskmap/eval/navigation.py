"""Closed-loop navigation over a course (the paper's Table III), one stack for every method.

The pieces, one concept per module (this one re-exports their public names):

- ``riskmap.eval.course``: the course (waypoints through a held-out world), its hazards and routes.
- ``riskmap.eval.safety``: the safety driver, a documented proxy of a human one.
- ``riskmap.eval.exposure``: risk exposure along the driven path, on the hidden ground truth.
- ``riskmap.eval.nav_config``: ``NavigationConfig`` (course, sensor, map, planner, clock, safety
  driver), its presets and ``from_json``.
- ``riskmap.eval.closed_loop``: ``navigate``, the lidar -> mapper -> costmap -> MPPI -> vehicle
  loop.
- ``riskmap.eval.nav_scale``: which drives ``costmap_scale`` scales (``is_scaled``: trained
  methods) and a scale from a training split (``spread_scale``).
- ``riskmap.eval.nav_results``: ``NavigationResult``, its JSON and file name.
- ``riskmap.eval.nav_table``: Table III over courses, with paired statistics and the claims.
"""

from __future__ import annotations

from riskmap.eval.closed_loop import footprint_costmap, navigate, planner_goal, waypoint_gate
from riskmap.eval.exposure import HIDDEN_RISK_LEVEL, Exposure, ExposureMap
from riskmap.eval.nav_config import (
    LOG_EVERY_STEPS,
    NAVIGATION_PRESETS,
    SCAN_INDEX_STRIDE,
    NavigationConfig,
    Progress,
)
from riskmap.eval.nav_results import (
    NAVIGATION_FORMAT,
    NavigationResult,
    result_filename,
    write_result,
)
from riskmap.eval.nav_table import *  # noqa: F403
from riskmap.eval.nav_table import __all__ as _table_names
from riskmap.eval.safety import (
    CAUSES,
    VISIBLE_KINDS,
    Intervention,
    SafetyConfig,
    SafetyDriver,
    first_hazard,
    passed_waypoint,
    within_reach,
)

__all__ = [
    "CAUSES",
    "HIDDEN_RISK_LEVEL",
    "LOG_EVERY_STEPS",
    "NAVIGATION_FORMAT",
    "NAVIGATION_PRESETS",
    "SCAN_INDEX_STRIDE",
    "VISIBLE_KINDS",
    "Exposure",
    "ExposureMap",
    "Intervention",
    "NavigationConfig",
    "NavigationResult",
    "Progress",
    "SafetyConfig",
    "SafetyDriver",
    "first_hazard",
    "footprint_costmap",
    "navigate",
    "passed_waypoint",
    "planner_goal",
    "result_filename",
    "waypoint_gate",
    "within_reach",
    "write_result",
    *_table_names,
]
