"""``--device`` on evaluate, navigate, costmap and demo: refused without CUDA before anything is
written, and passed on to the ensemble and the MPPI solver."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from riskmap.cli import main
from riskmap.costmaps.costmapper import LearnedCostmapper, ZeroCostmapper
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.data.dataset import DrivingDataset
from riskmap.data.normalization import NormalizationStats
from riskmap.eval import offline
from riskmap.mppi import MPPI, MPPIConfig
from tests.data._synthetic import write_split

no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")


@no_cuda
@pytest.mark.parametrize(
    "command",
    [
        ["evaluate", "--method", "zero", "--data", "{tmp}/test", "--out", "{tmp}/out"],
        ["navigate", "--method", "zero", "--preset", "tiny", "--out", "{tmp}/out"],
        ["costmap", "--run", "{tmp}/run", "--bag", "{tmp}/in.bag", "--out", "{tmp}/out.bag"],
        ["demo", "--preset", "tiny", "--out", "{tmp}/out"],
    ],
)
def test_cuda_is_refused_without_cuda_and_nothing_is_written(
    command: list[str], tmp_path: Path, capsys
) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in command]
    assert main([*argv, "--device", "cuda:0"]) == 2
    err = capsys.readouterr().err
    assert "--device 'cuda:0' needs CUDA" in err and "pass --device cpu" in err
    assert list(tmp_path.iterdir()) == []


def test_evaluate_solves_with_the_torch_backend_on_a_device_that_is_not_the_cpu(
    tmp_path: Path, monkeypatch
) -> None:
    write_split(tmp_path / "test", 2, split="test")
    test = DrivingDataset(tmp_path / "test", normalize=False)
    seen: list[tuple[str, object]] = []

    class Spy(MPPI):  # records what evaluate asks for, then solves on the CPU
        def __init__(self, config, backend="numba", device=None, seed=0) -> None:
            seen.append((backend, device))
            super().__init__(config, seed=seed)

    monkeypatch.setattr(offline, "MPPI", Spy)
    small = MPPIConfig.tiny().with_(num_samples=32, iterations=1)
    offline.evaluate(ZeroCostmapper(), test, mppi_config=small, device="cuda:1")
    offline.evaluate(ZeroCostmapper(), test, mppi_config=small, device="cpu")
    assert seen == [("torch", torch.device("cuda", 1)), ("numba", None)]


def test_a_learned_costmapper_runs_on_its_device_and_returns_cpu_costmaps() -> None:
    net = build_costmap_net(CostmapNetConfig(kind="linear", members=3), in_channels=2)
    stats = NormalizationStats(feature_names=("a", "b"), mean=(0.0, 0.0), std=(1.0, 1.0))
    mapper = LearnedCostmapper(net, stats, "linear", device="cpu")
    assert mapper.device == torch.device("cpu")
    costmap = mapper.costmap(torch.ones(1, 2, 4, 5), nu=0.5)
    assert costmap.shape == (1, 4, 5) and costmap.device.type == "cpu"
