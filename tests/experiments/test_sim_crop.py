"""`simulate` crops each sample's scans to its map (``sim_runs.map_crop``): the same samples."""

import numpy as np
import pytest

from riskmap.experiments import sim_runs
from riskmap.experiments.generate import SimulationConfig
from riskmap.experiments.sim_runs import SimulationReport, expert_run, run_samples, world_and_plan
from riskmap.sim.lidar import Lidar


def test_cropped_scans_give_the_samples_of_full_scans(monkeypatch: pytest.MonkeyPatch) -> None:
    config = SimulationConfig.tiny()
    world = world_and_plan(0, config.world)
    run = None
    for attempt in range(10):
        rng = np.random.default_rng([0, 0, attempt])
        run = expert_run(*world, config, rng, SimulationReport())
        if run is not None:
            break
    assert run is not None
    lidar = Lidar(config.lidar)
    cropped = list(run_samples(world[0], lidar, run, 0, config, (), SimulationReport()))
    monkeypatch.setattr(sim_runs, "map_crop", lambda *args: None)
    full = list(run_samples(world[0], lidar, run, 0, config, (), SimulationReport()))
    assert len(cropped) == len(full) >= 2
    for (a, ta), (b, tb) in zip(cropped, full, strict=True):
        assert np.array_equal(a.features, b.features)
        assert a.grid == b.grid and np.array_equal(a.pose, b.pose)
        assert np.array_equal(a.expert, b.expert) and np.array_equal(ta.cost, tb.cost)


def test_the_crop_is_the_map_grown_by_a_cell() -> None:
    config = SimulationConfig.tiny()  # a 40 m map at 0.5 m
    # centre snapped to the 0.5 m lattice: (10.0, -3.5); extent +-20 m, then a cell
    assert sim_runs.map_crop(config.map, np.array([10.1, -3.6, 0.3])) == (
        -10.5,
        30.5,
        -24.0,
        17.0,
    )
