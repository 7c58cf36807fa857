"""Runs of `riskmap simulate`: trail rides start and end on a trail."""

import numpy as np
import pytest

from riskmap.experiments.generate import SimulationConfig, _trail_start_and_goal, world_and_plan
from riskmap.sim import World


def test_trail_rides_start_and_end_on_one_trail() -> None:
    config = SimulationConfig.tiny()
    world, grid, _, lethal = world_and_plan(1, config.world)
    points = np.concatenate(world.trails)  # [P, 2], 0.1 m apart
    _, hi = config.goal_distance_m
    for seed in range(5):
        pair = _trail_start_and_goal(world, grid, lethal, config, np.random.default_rng(seed))
        assert pair is not None
        start, goal = pair
        for p in (start, goal):
            assert np.min(np.linalg.norm(points - p, axis=1)) < 0.1
        assert np.linalg.norm(goal - start) <= hi + 1e-9  # the chord is no longer than the arc


def test_trail_run_share_outside_0_1_is_refused(tiny_world: World) -> None:
    with pytest.raises(ValueError, match="trail_run_share"):
        SimulationConfig(trail_run_share=1.5)


def test_the_heldout_preset_is_the_demo_on_a_new_world_every_run() -> None:
    demo, heldout = SimulationConfig.demo(), SimulationConfig.from_preset("heldout")
    # a demo-trained run reads its features and meets its expert and worlds
    for name in ("world", "lidar", "map", "expert", "horizon_steps", "goal_distance_m"):
        assert getattr(heldout, name) == getattr(demo, name), name
    assert heldout.runs_per_world == 1  # every run its own world: runs are independent
    assert heldout.sample_every_s * 2 <= heldout.horizon_steps * heldout.expert.dt  # less overlap
    assert heldout.driving_s["test"] >= 8 * demo.driving_s["test"]
