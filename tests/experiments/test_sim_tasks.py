"""simulate's tasks (``sim_runs``): where a run's samples lie, chunks of them give the same
bytes as the whole run, the lidar scene is packed once per world, and a pool that runs every
task it is given (as Ray's workers do) scans only the runs the split needs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from riskmap.data.writer import DatasetWriter, encode_sample
from riskmap.experiments.generate import SimulationConfig, simulate
from riskmap.experiments.sim_runs import (
    SimulationReport,
    chunks,
    expert_task,
    run_samples,
    sample_steps,
    scan_task,
    sim_world,
)
from riskmap.mapping.features import FEATURE_NAMES
from riskmap.parallel import Fanout, FanoutConfig, Task
from riskmap.sim.lidar import Lidar, Scene
from tests.fault.test_sigkill import assert_same_files


def test_sample_steps_start_once_the_maps_scans_are_there_and_leave_the_horizon() -> None:
    config = replace(SimulationConfig.demo(), horizon_steps=75)  # 10 scans, every 2nd: 5 used
    # first = (5 - 1) * 2 = 8, one per 10 steps, the last t with t + 75 <= 100: 8, 18
    assert sample_steps(100, config) == [8, 18]
    assert sample_steps(82, config) == []  # 82 - 75 + 1 = 7 < 8
    odd = replace(config, n_scans=5, scan_skip=2)  # scans 0, 2, 4 of the last 5: 3 used
    assert sample_steps(100, odd) == [4, 14, 24]


def test_chunks_keep_the_order_and_the_last_is_shorter() -> None:
    assert chunks([3, 1, 4, 1, 5, 9, 2, 6, 5], 4) == [(3, 1, 4, 1), (5, 9, 2, 6), (5,)]
    assert chunks([], 4) == []
    with pytest.raises(ValueError, match="size must be an integer >= 1, got 0"):
        chunks([1], 0)


@pytest.fixture(scope="module")
def kept_run() -> tuple[SimulationConfig, Any, Any]:
    """The tiny world and its first kept run's expert outcome."""
    config = SimulationConfig.tiny()
    world = sim_world(0, config.world)
    for index in range(10):
        outcome = expert_task(world, config, 0, 0, index)
        if outcome.states is not None and len(outcome.steps) >= 3:
            return config, world, outcome
    raise AssertionError("no kept run of 3+ samples in 10 tries")


def test_any_chunking_of_a_run_gives_the_bytes_of_the_whole_run(
    kept_run: tuple[SimulationConfig, Any, Any], tmp_path: Path
) -> None:
    config, world, outcome = kept_run
    manifest = DatasetWriter(
        tmp_path, "train", {"x": 1}, dt_s=config.expert.dt,
        horizon_steps=config.horizon_steps, feature_names=FEATURE_NAMES,
    ).manifest  # fmt: skip
    whole = scan_task(world, outcome, config, outcome.steps, manifest)
    ones = [e for s in outcome.steps for e in scan_task(world, outcome, config, (s,), manifest)]
    assert len(whole) == len(outcome.steps) and whole == tuple(ones)
    expert = SimpleNamespace(states=outcome.states)  # what run_samples reads of an ExpertRun
    lidar = Lidar(config.lidar)
    report = SimulationReport()
    direct = run_samples(world.world, lidar, expert, outcome.run_index, config, (), report)  # type: ignore[arg-type]
    assert whole == tuple(encode_sample(manifest, s, t) for s, t in direct)


def test_a_primed_lidar_scans_with_the_given_scene_and_packs_none(
    kept_run: tuple[SimulationConfig, Any, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    config, world, outcome = kept_run
    state = outcome.states[outcome.steps[0]]
    pose = (state[0], state[1], None, state[2])
    own = Lidar(config.lidar).scan(world.world, pose, index=7)

    def refuse(*args: object) -> None:
        raise AssertionError("the scene was packed again")

    monkeypatch.setattr(Scene, "from_world", refuse)
    primed = Lidar(config.lidar)
    primed.prime(world.world, world.scene)
    again = primed.scan(world.world, pose, index=7)
    assert np.array_equal(own.points, again.points) and np.array_equal(own.ring, again.ring)


def test_a_rejected_run_has_nothing_to_scan(kept_run: tuple[SimulationConfig, Any, Any]) -> None:
    config, world, outcome = kept_run
    rejected = replace(outcome, states=None, steps=())
    with pytest.raises(ValueError, match=r"run \d+ was not kept"):
        scan_task(world, rejected, config, (), None)  # type: ignore[arg-type]


class EagerPool(Fanout):
    """A 2-worker pool that runs every task when it is submitted, as Ray's workers would, and
    records the calls."""

    def __init__(self) -> None:
        super().__init__(FanoutConfig(workers=2))
        self.calls: list[tuple[str, tuple[Any, ...]]] = []

    def submit(self, fn: Any, *args: Any) -> Task:
        task = super().submit(fn, *args)
        self.calls.append((fn.__name__, args))
        self.result(task)
        return task


def test_a_pool_running_ahead_scans_only_the_runs_the_split_needs(tmp_path: Path) -> None:
    config = replace(SimulationConfig.tiny(), driving_s={"train": 15.0, "test": 12.0})
    sequential = simulate(tmp_path / "seq", config, "train")
    pool = EagerPool()
    report = simulate(tmp_path / "eager", config, "train", pool=pool)
    assert report == sequential
    assert_same_files(tmp_path / "seq", tmp_path / "eager", "normalization.json")
    experts = [args[4] for name, args in pool.calls if name == "expert_task"]
    scanned = {pool.result(args[1]).run_index for name, args in pool.calls if name == "scan_task"}
    kept = report.runs_accepted
    assert len(experts) > kept  # drives went ahead of the runs used (4 in flight) ...
    assert len(scanned) == kept  # ... but only the kept runs up to the driving time were scanned
    assert max(scanned) < max(experts)
