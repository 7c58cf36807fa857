"""A tiny held-out world, its course and an untrained learned costmapper (navigation tests)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.costmaps.checkpoint import CHECKPOINT_FORMAT, save_checkpoint
from riskmap.costmaps.costmapper import LearnedCostmapper
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.data.normalization import NormalizationStats
from riskmap.eval.course import Course, HazardMap, RouteMap, hazard_map, make_course
from riskmap.eval.navigation import NavigationConfig
from riskmap.mapping.features import FEATURE_NAMES
from riskmap.sim.config import WorldConfig
from riskmap.sim.world import World

COURSE_SEED = 1
"""Odd: a test world."""


@dataclass(frozen=True)
class TinyCourse:
    world: World
    config: NavigationConfig
    routes: RouteMap
    hazards: HazardMap
    course: Course


@pytest.fixture(scope="session")
def tiny_course() -> TinyCourse:
    config = NavigationConfig.tiny()
    world = World.generate(COURSE_SEED, WorldConfig.tiny())
    routes = RouteMap.of(world)
    hazards = hazard_map(world, config.safety.footprint_m)
    course = make_course(world, config.course, np.random.default_rng(COURSE_SEED), routes)
    return TinyCourse(world, config, routes, hazards, course)


def _state() -> dict:
    torch.manual_seed(0)
    saved = {"kind": "linear", "members": 4, "hidden": 8, "dropout": 0.2}  # an older checkpoint's
    model = CostmapNetConfig.from_dict(saved)  # what it was trained with: no prior, raw levels
    net = build_costmap_net(model, in_channels=len(FEATURE_NAMES))
    stats = NormalizationStats(
        feature_names=FEATURE_NAMES, mean=(0.0,) * 12, std=(1.0,) * 12, num_samples=1
    )
    return {
        "format": CHECKPOINT_FORMAT,
        "config": {"model": saved},
        "feature_names": list(FEATURE_NAMES),
        "net": net.state_dict(),
        "normalization": stats.to_json(),
        "epoch": 0,
    }


@pytest.fixture(scope="session")
def learned() -> LearnedCostmapper:
    """An untrained 4-member linear ensemble (its members differ, so CVaR matters)."""
    return LearnedCostmapper.from_checkpoint(_state())


@pytest.fixture()
def run_dir(tmp_path: Path) -> Path:
    """A run folder with that checkpoint and a config.yaml naming a training split of world 0
    and world 3."""
    run, train = tmp_path / "run", tmp_path / "train"
    train.mkdir()
    (train / "simulate_report.json").write_text('{"worlds": [0, 3]}\n', encoding="utf-8")
    save_checkpoint(_state(), run / "checkpoint.pt")
    (run / "config.yaml").write_text(f"data: {train}\nseed: 0\n", encoding="utf-8")
    return run
