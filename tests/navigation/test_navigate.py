"""End to end: the tiny course driven by every method on one stack."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from riskmap.costmaps.costmapper import (
    Costmapper,
    LearnedCostmapper,
    OccupancyCostmapper,
    OracleCostmapper,
    ZeroCostmapper,
)
from riskmap.eval.navigation import (
    CAUSES,
    NavigationConfig,
    NavigationResult,
    navigate,
    summarize,
    write_result,
)

from .conftest import TinyCourse

METHODS = [
    ("zero", 0.0),
    ("occupancy", 0.0),
    ("learned", -0.9),
    ("learned", 0.0),
    ("learned", 0.9),
    ("oracle", 0.0),
]


def _drive(tiny: TinyCourse, costmapper: Costmapper, nu: float) -> NavigationResult:
    return navigate(
        tiny.world,
        tiny.course,
        costmapper,
        nu,
        tiny.config,
        seed=0,
        hazards=tiny.hazards,
        routes=tiny.routes,
    )


@pytest.fixture(scope="module")
def results(tiny_course: TinyCourse, learned: LearnedCostmapper) -> dict:
    made: dict[tuple[str, float], NavigationResult] = {}
    for method, nu in METHODS:
        costmapper: Costmapper = {
            "occupancy": OccupancyCostmapper(),
            "oracle": OracleCostmapper(),
            "zero": ZeroCostmapper(),
            "learned": learned,
        }[method]
        made[(method, nu)] = _drive(tiny_course, costmapper, nu)
    return made


@pytest.mark.parametrize(("method", "nu"), METHODS)
def test_each_method_drives_the_tiny_course(
    results: dict, tiny_course: TinyCourse, method: str, nu: float
) -> None:
    r = results[(method, nu)]
    model = tiny_course.config.mppi.model
    assert r.completed  # every waypoint reached or handled by the safety driver
    assert r.waypoints_reached + sum(i.cause == "missed_waypoint" for i in r.interventions) <= 3
    assert r.states.ndim == 2 and r.states.shape[1] == 5 and np.isfinite(r.states).all()
    assert len(r.times) == len(r.states) == len(r.segments)
    assert np.all(np.diff(r.times) > 0)
    assert r.autonomous_distance_m > 0 and r.autonomous_time_s > 0
    assert model.v_min * 0.5 <= r.autonomous_speed_mps <= model.v_max + 1e-6
    assert 0.0 <= r.tall_grass_distance_m <= r.autonomous_distance_m
    assert 0.0 <= r.hidden_risk_distance_m <= r.autonomous_distance_m
    assert r.true_cost_integral > 0 and r.min_lethal_distance_m >= 0
    assert all(i.cause in CAUSES for i in r.interventions)
    assert r.segments[-1] == len(r.interventions)  # one autonomous stretch per take-over
    assert r.real_time_factor > 0


def test_the_oracle_drives_the_tiny_course_without_help(
    results: dict, tiny_course: TinyCourse
) -> None:
    # Waypoints are never placed in bush (eval.course), and the oracle plans on the true cost with
    # lethal cells as walls: it needs no help with obstacles or hidden rocks. Without the waypoint
    # gate and the cost-to-go goal (gate_cost 0, carrot_m 0) it passed the last waypoint of this
    # course outside the driver's 4 m (a missed waypoint); with them it reaches all three.
    oracle = results[("oracle", 0.0)]
    assert [i.cause for i in oracle.interventions if i.counted] == []
    assert oracle.waypoints_reached == 3


def test_a_drive_is_reproducible(results: dict, tiny_course: TinyCourse) -> None:
    again = _drive(tiny_course, OracleCostmapper(), 0.0)
    assert np.array_equal(again.states, results[("oracle", 0.0)].states)


def test_results_write_and_summarize(results: dict, tmp_path: Path) -> None:
    paths = [write_result(r, tmp_path / f"r{k}.json") for k, r in enumerate(results.values())]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)
    loaded = [json.loads(p.read_text()) for p in paths]
    assert loaded[0]["trajectory"]["columns"][:3] == ["t", "x", "y"]
    rows = summarize(loaded)
    assert len(rows) == len(METHODS)  # learned models differ by nu
    for row in rows:
        assert row["n"] == 1 and row["interventions"]["std"] == 0.0
        assert row["interventions"]["lo"] is None  # no interval from one course


def test_bad_navigation_configs_are_refused() -> None:
    with pytest.raises(ValueError, match="whole number of sim steps"):
        NavigationConfig(sim_dt=0.04)
    with pytest.raises(ValueError, match="lidar scan"):
        NavigationConfig(map_refresh_hz=3.0, sim_dt=1.0 / 60.0)
    with pytest.raises(ValueError, match="n_scans"):
        NavigationConfig(n_scans=0)
    with pytest.raises(ValueError, match="oracle_lethal_cost"):
        NavigationConfig(oracle_lethal_cost=0.0)
    with pytest.raises(ValueError, match="plan_footprint_m"):
        NavigationConfig(plan_footprint_m=-1.0)
    with pytest.raises(ValueError, match="gate_cost"):
        NavigationConfig(gate_cost=float("nan"))
    with pytest.raises(ValueError, match="reach_m"):
        NavigationConfig(gate_hole_m=4.5)  # wider than the driver's 4 m reach


def test_a_hazard_map_of_another_footprint_is_refused(tiny_course: TinyCourse) -> None:
    from riskmap.eval.course import hazard_map

    with pytest.raises(ValueError, match="footprint"):
        navigate(
            tiny_course.world,
            tiny_course.course,
            OracleCostmapper(),
            0.0,
            tiny_course.config,
            hazards=hazard_map(tiny_course.world, 0.1),
            routes=tiny_course.routes,
        )
