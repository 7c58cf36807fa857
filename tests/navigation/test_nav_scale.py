"""The learned costmap's scale in closed loop: the option, which drives it touches, the rule from
a training split, and a tiny drive whose plan it changes."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from riskmap.costmaps.costmapper import Costmapper, ZeroCostmapper
from riskmap.eval.nav_scale import goal_cost_per_step, is_scaled, spread_scale
from riskmap.eval.navigation import (
    NavigationConfig,
    NavigationResult,
    check_comparable,
    learned_costmap_scale,
    nav_table,
    navigate,
    render_markdown,
)
from riskmap.mapping.features import FEATURE_NAMES

from .conftest import TinyCourse


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_scale_that_is_not_finite_and_positive_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="costmap_scale"):
        NavigationConfig(costmap_scale=bad)


def test_a_config_saved_before_the_option_reads_as_scale_one() -> None:
    saved = dataclasses.asdict(NavigationConfig.tiny())
    del saved["costmap_scale"]
    assert NavigationConfig.from_json(saved).costmap_scale == 1.0


def test_only_trained_methods_are_scaled() -> None:
    assert is_scaled("learned")
    for method in ("zero", "occupancy", "occupancy_fixed", "oracle", "not_registered"):
        assert not is_scaled(method)


def test_the_goal_term_per_step_of_the_mpc_preset() -> None:
    assert goal_cost_per_step(10.0, 2.5, 0.15) == pytest.approx(3.75)  # 10 /m x 0.375 m
    with pytest.raises(ValueError, match="speed_mps"):
        goal_cost_per_step(10.0, 0.0, 0.15)


def test_the_spread_scale_by_hand() -> None:
    costmaps = np.arange(101, dtype=np.float32).reshape(1, 1, 101)  # 0, 1, ..., 100
    # 5% and 95% quantiles 5 and 95: a spread of 90 becomes one step's 3.75
    assert spread_scale(costmaps, 3.75) == pytest.approx(3.75 / 90.0)
    known = costmaps <= 10  # 0 ... 10: quantiles 0.5 and 9.5
    assert spread_scale(costmaps, 3.75, known) == pytest.approx(3.75 / 9.0)
    assert spread_scale(costmaps, 3.75, quantiles=(0.0, 1.0)) == pytest.approx(3.75 / 100.0)
    with pytest.raises(ValueError, match="constant"):
        spread_scale(np.ones((2, 3, 3)), 3.75)
    with pytest.raises(ValueError, match="non-finite"):
        spread_scale(np.array([[[0.0, np.nan]]]), 3.75)
    with pytest.raises(ValueError, match="no counted cell"):
        spread_scale(costmaps, 3.75, np.zeros_like(known))
    with pytest.raises(ValueError, match="quantiles"):
        spread_scale(costmaps, 3.75, quantiles=(0.9, 0.1))


class _SlopePriced(Costmapper):
    """A hand-made 'learned' costmap: 0.05 per step per unit of the slope feature (tan), small
    against the goal term's 3.75 per step, as the demo's learned maps are."""

    name = "slope_priced"

    def __init__(self, method: str) -> None:
        self.method = method
        self.slope = FEATURE_NAMES.index("slope")

    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        return 0.05 * features[:, self.slope].clamp(min=0.0)


def _drive(tiny: TinyCourse, costmapper: Costmapper, scale: float) -> NavigationResult:
    config = dataclasses.replace(tiny.config, costmap_scale=scale)
    return navigate(tiny.world, tiny.course, costmapper, 0.0, config, 0, tiny.hazards, tiny.routes)


def test_the_scale_changes_a_learned_plan_and_nothing_else(tiny_course: TinyCourse) -> None:
    learned = _drive(tiny_course, _SlopePriced("learned"), 1.0)
    # the same costmap under a method the scale does not touch, at scale 200: bit for bit the
    # learned drive at 1 (what scale 1 must be: no scaling at all)
    unscaled = _drive(tiny_course, _SlopePriced("not_registered"), 200.0)
    assert np.array_equal(unscaled.states, learned.states)
    # at 200 a slope of tan 0.2 costs 2 per step, half a step of goal progress: other plans
    scaled = _drive(tiny_course, _SlopePriced("learned"), 200.0)
    assert scaled.states.shape != learned.states.shape or not np.array_equal(
        scaled.states, learned.states
    )
    # the zero costmap is zero at any scale
    zero = _drive(tiny_course, ZeroCostmapper(), 1.0)
    assert np.array_equal(_drive(tiny_course, ZeroCostmapper(), 200.0).states, zero.states)


def _result(method: str, course: int, config: dict) -> dict:
    return {
        "method": method,
        "nu": 0.0,
        "course": {"world_seed": course, "waypoints": [[float(course), 0.0]]},
        "metrics": {
            "interventions": 0,
            "interventions_by_cause": {"obstacle": 0},
            "autonomous_distance_m": 800.0,
            "autonomous_speed_mps": 2.5,
            "true_cost_per_km": 500.0,
            "tall_grass_distance_m": 100.0,
            "hidden_risk_distance_m": 50.0,
            "min_lethal_distance_m": 1.0,
            "autonomous_time_s": 320.0,
            "real_time_factor": 5.0,
        },
        "settings": {"config": config},
    }


def test_a_table_compares_learned_drives_of_one_scale_beside_any_control() -> None:
    old = {"course": {"total_length_m": 800.0}}  # a drive of code before the option
    at = {1.0: old | {"costmap_scale": 1.0}, 10.0: old | {"costmap_scale": 10.0}}
    # zero, occupancy and the oracle of older code beside a learned row at 10
    controls = [_result(m, 1, copy.deepcopy(old)) for m in ("zero", "occupancy", "oracle")]
    check_comparable([*controls, _result("learned", 1, at[10.0])])
    # a learned drive of older code ran at 1
    check_comparable([_result("learned", 1, old), _result("zero", 3, at[10.0])])
    with pytest.raises(ValueError, match="costmap_scale 1 and 10"):
        check_comparable([_result("learned", 1, old), _result("learned", 3, at[10.0])])
    assert learned_costmap_scale(controls) is None
    assert learned_costmap_scale([*controls, _result("learned", 1, at[10.0])]) == 10.0
    assert learned_costmap_scale([_result("learned", 1, old)]) == 1.0


def test_the_table_names_the_learned_rows_scale() -> None:
    config = {"course": {"total_length_m": 800.0}}
    zero = [_result("zero", c, config) for c in (1, 3)]
    scaled = [_result("learned", c, config | {"costmap_scale": 14.1}) for c in (1, 3)]
    assert "scaled by 14.1 (costmap_scale)" in render_markdown(nav_table(zero + scaled))
    unscaled = [_result("learned", c, config | {"costmap_scale": 1.0}) for c in (1, 3)]
    assert "costmap_scale" not in render_markdown(nav_table(zero + unscaled))
