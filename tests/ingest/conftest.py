"""Shared fixtures: one short simulated drive, its scans, and the simulator's own samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskmap.data.format import Sample, list_sample_ids, load_sample, sample_path
from riskmap.data.writer import DatasetWriter
from riskmap.experiments.generate import SimulationConfig, SimulationReport, _write_run
from riskmap.experiments.simlog import (
    ODOM_TOPIC,
    POINTS_TOPIC,
    STEER_TOPIC,
    SimLog,
    simulate_log,
)
from riskmap.ingest.config import IngestConfig
from riskmap.sim.lidar import Lidar

STEPS = 60
"""States of the test drive (6 s at 10 Hz): samples at steps 2 and 12 with T = 40."""


@pytest.fixture(scope="session")
def sim_log() -> SimLog:
    return simulate_log(SimulationConfig.tiny(), seed=0, max_steps=STEPS)


@pytest.fixture(scope="session")
def reference(sim_log: SimLog, tmp_path_factory: pytest.TempPathFactory) -> dict[int, Sample]:
    """The simulator's own samples of the drive (``generate._write_run``), keyed by step."""
    root = tmp_path_factory.mktemp("reference")
    config = sim_log.config
    writer = DatasetWriter(
        root, "train", {}, dt_s=config.expert.dt, horizon_steps=config.horizon_steps,
        features_dtype="float32",
    )  # fmt: skip
    _write_run(
        writer, set(), sim_log.world, Lidar(config.lidar), sim_log.run, sim_log.run_index, config,
        SimulationReport(),
    )  # fmt: skip
    samples = [load_sample(sample_path(root, i)) for i in list_sample_ids(root)]
    assert len(samples) >= 2
    return {round(s.time_s / config.expert.dt): s for s in samples}


def ingest_config(sim_log: SimLog, **changes: object) -> IngestConfig:
    config = IngestConfig.from_simulation(
        sim_log.config, points_topic=POINTS_TOPIC, odom_topic=ODOM_TOPIC, steer_topic=STEER_TOPIC
    )
    return config.with_(**changes)


def new_writer(root: Path, config: IngestConfig) -> DatasetWriter:
    return DatasetWriter(
        root, config.split, config.settings(), dt_s=config.dt_s,
        horizon_steps=config.horizon_steps, features_dtype="float32",
    )  # fmt: skip


def read_split(root: Path) -> list[Sample]:
    return [load_sample(sample_path(root, i)) for i in list_sample_ids(root)]


def assert_same_as_sim(samples: list[Sample], reference: dict[int, Sample], dt: float) -> None:
    """Features, expert states, pose and expert_z equal the simulator's, to float tolerance."""
    assert sorted(round(s.time_s / dt) for s in samples) == sorted(reference)
    for s in samples:
        r = reference[round(s.time_s / dt)]
        assert s.grid == r.grid
        np.testing.assert_allclose(s.features, r.features, atol=1e-5, rtol=0)
        np.testing.assert_allclose(s.expert, r.expert, atol=1e-9, rtol=0)
        np.testing.assert_allclose(s.pose, r.pose, atol=1e-9, rtol=0)
        np.testing.assert_allclose(s.expert_z, r.expert_z, atol=1e-9, rtol=0)
