"""A sighted expert's eyes (``sim_runs.sight``, ``seen_cells``): the cells it sees at a sample's
step are the cells the sample's map holds, and a sighted split drives off the plain one."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from riskmap.experiments.generate import SimulationConfig
from riskmap.experiments.sim_runs import expert_task, scan_samples, seen_cells, sight, sim_world
from riskmap.mapping.features import FEATURE_INDEX
from riskmap.sim.lidar import Lidar


@pytest.fixture(scope="module")
def sighted_run() -> tuple[SimulationConfig, Any, Any, Any]:
    """The tiny world, a sighted config, and a run kept both plainly and sighted."""
    plain = SimulationConfig.tiny()
    config = replace(plain, expert=replace(plain.expert, sighted=True))
    world = sim_world(0, config.world)
    for index in range(10):
        seen = expert_task(world, config, 0, 0, index)
        if seen.states is not None and len(seen.steps) >= 2:
            return config, world, seen, expert_task(world, plain, 0, 0, index)
    raise AssertionError("no sighted run of 2+ samples in 10 tries")


def test_the_expert_sees_at_a_sample_step_what_the_samples_map_holds(
    sighted_run: tuple[SimulationConfig, Any, Any, Any],
) -> None:
    config, world, outcome, _ = sighted_run
    t = outcome.steps[1]
    lidar = Lidar(config.lidar)
    lidar.prime(world.world, world.scene)
    known = seen_cells(world, lidar, list(outcome.states[: t + 1]), outcome.run_index, config)
    ((sample, _),) = scan_samples(
        world.world, lidar, outcome.states, outcome.run_index, config, [t]
    )
    held = sample.features[FEATURE_INDEX["unknown"]] == 0  # [nx, ny] cells with a point
    centres = sample.grid.cell_centers()[held]  # [N, 2] the known map cells (0.5 m)
    ij = world.plan_grid.world_to_cell(centres)  # the 1 m plan cells they lie in
    expected = np.zeros(world.plan_grid.shape, bool)
    expected[ij[:, 0], ij[:, 1]] = True
    assert held.any() and np.array_equal(known, expected)


def test_the_eyes_open_at_the_start_and_on_every_replan_from_the_first_sample_step(
    sighted_run: tuple[SimulationConfig, Any, Any, Any],
) -> None:
    config, world, outcome, _ = sighted_run
    observe = sight(world, config, outcome.run_index)
    states = list(outcome.states)
    # tiny: 4 scans, every 2nd: 2 used, first sample step (2 - 1) * 2 = 2; replan every 10 steps
    opened = [t for t in range(25) if observe(states[: t + 1]) is not None]
    assert opened == [0, 2, 12, 22]
    assert outcome.steps[0] == 2


def test_a_sighted_run_drives_off_the_plain_one(
    sighted_run: tuple[SimulationConfig, Any, Any, Any],
) -> None:
    _, _, seen, plain = sighted_run
    n = min(len(seen.states), len(plain.states))
    assert np.abs(seen.states[:n, :2] - plain.states[:n, :2]).max() > 1.0
