"""A drive on the compiled selections and the points-only lidar is the old drive bit for bit."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
import torch

from riskmap.bench.drive import trajectory_digest
from riskmap.costmaps import inference
from riskmap.costmaps.costmapper import LearnedCostmapper
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.data.normalization import NormalizationStats
from riskmap.eval.navigation import NavigationResult, navigate
from riskmap.mapping.features import FEATURE_NAMES
from riskmap.sim.lidar import Lidar

from .conftest import TinyCourse

cvar_module = importlib.import_module("riskmap.costmaps.cvar")  # the package exports cvar()


def _resnet() -> LearnedCostmapper:
    """An untrained resnet_sigmoid E 4 with the median anchor (the demo's kind, smaller)."""
    torch.manual_seed(3)
    model = CostmapNetConfig(kind="resnet_sigmoid", members=4, hidden=8, anchor="median")
    net = build_costmap_net(model, in_channels=len(FEATURE_NAMES))
    stats = NormalizationStats(
        feature_names=FEATURE_NAMES, mean=(0.0,) * 12, std=(1.0,) * 12, num_samples=1
    )
    return LearnedCostmapper(net, stats, name="resnet_sigmoid")


def _drive(tiny: TinyCourse, nu: float) -> NavigationResult:
    config = tiny.config
    return navigate(tiny.world, tiny.course, _resnet(), nu, config, 0, tiny.hazards, tiny.routes)


@pytest.mark.parametrize("nu", [0.0, 0.9])
def test_the_fast_paths_drive_the_old_drive(
    tiny_course: TinyCourse, nu: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"tail": 0, "median": 0, "points": 0}

    def counted(name: str, function):  # the fast paths run in the fast drive
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)

        return wrapper

    with monkeypatch.context() as m:
        m.setattr(cvar_module, "tail_sorted", counted("tail", cvar_module.tail_sorted))
        m.setattr(inference, "lower_medians", counted("median", inference.lower_medians))
        m.setattr(Lidar, "scan_points", counted("points", Lidar.scan_points))
        fast = _drive(tiny_course, nu)
    assert min(calls.values()) > 10
    with monkeypatch.context() as m:  # the paths before: torch's selections, the full scan
        m.setattr(cvar_module, "can_select", lambda tensor: False)
        m.setattr(inference, "can_select", lambda tensor: False)
        m.setattr(
            Lidar,
            "scan_points",
            lambda self, world, pose, index=0, crop=None: (
                self.scan(world, pose, index, crop).points
            ),
        )
        old = _drive(tiny_course, nu)
    assert trajectory_digest(fast) == trajectory_digest(old)
    assert np.array_equal(fast.states, old.states) and fast.interventions == old.interventions
    assert fast.autonomous_distance_m == old.autonomous_distance_m
