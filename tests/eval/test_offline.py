"""``evaluate`` on the tiny world for every method, its reproducibility and bad input, and the
occupancy threshold fit on the training split."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.costmaps.costmapper import (
    OccupancyCostmapper,
    OracleCostmapper,
    load_learned,
)
from riskmap.costmaps.occupancy import fit_height_threshold
from riskmap.data.dataset import DrivingDataset
from riskmap.eval.offline import (
    BATCH_SEED_STRIDE,
    EvaluationResult,
    evaluate,
    expert_cell_diffs,
    fit_occupancy_config,
)
from riskmap.irl.trainer import local_problems
from riskmap.metrics import modified_hausdorff
from riskmap.mppi import MPPI, MPPIConfig

from .conftest import TinyWorld

SMALL = MPPIConfig.irl().with_(num_samples=256, iterations=3)
"""A cheap solve for tests (K 256, 3 iterations); the horizon comes from the dataset."""


def _test_split(tiny: TinyWorld, with_truth: bool = True) -> DrivingDataset:
    return DrivingDataset(tiny.test, normalize=False, with_truth=with_truth)


@pytest.mark.parametrize("method", ["learned", "occupancy", "oracle"])
def test_every_method_gives_one_mhd_per_sample_whose_mean_is_the_summary(
    tiny: TinyWorld, method: str
) -> None:
    test = _test_split(tiny)
    costmapper = {
        "learned": lambda: load_learned(tiny.run / "checkpoint.pt"),
        "occupancy": lambda: OccupancyCostmapper(
            fit_occupancy_config(DrivingDataset(tiny.train, normalize=False))
        ),
        "oracle": OracleCostmapper,
    }[method]()
    result = evaluate(costmapper, test, nu=0.0, mppi_config=SMALL, batch_size=4)
    values = np.array([row["mhd_m"] for row in result.per_sample])
    assert result.method == method
    assert [row["sample_id"] for row in result.per_sample] == test.sample_ids
    assert result.n == len(test) == len(values)
    assert np.all(np.isfinite(values)) and np.all(values >= 0)
    assert result.mean == pytest.approx(values.mean(), rel=1e-12)
    assert result.std == pytest.approx(values.std(ddof=1), rel=1e-12)
    assert result.settings["mppi"]["horizon"] == test.manifest.horizon_steps
    assert result.settings["mppi"]["num_samples"] == 256
    again = EvaluationResult.from_json(json.loads(json.dumps(result.to_json())))
    assert again == result


def test_per_sample_mhd_is_that_of_the_seeded_solve_it_describes(tiny: TinyWorld) -> None:
    """Batch j is solved with seed * BATCH_SEED_STRIDE + j; redo batch 1 of seed 3 by hand."""
    test = _test_split(tiny)
    costmapper = OracleCostmapper()
    result = evaluate(costmapper, test, mppi_config=SMALL, batch_size=4, seed=3)
    batch = [test[i] for i in range(4, min(8, len(test)))]
    grid, x0, goal, expert = local_problems(batch)
    truth = torch.stack([s["truth_cost"] for s in batch])
    config = SMALL.with_(horizon=test.manifest.horizon_steps)
    solution = MPPI(config).solve(x0, goal, truth, grid, seed=3 * BATCH_SEED_STRIDE + 1)
    expected = [modified_hausdorff(solution.best_trajectory[b], expert[b]) for b in range(4)]
    got = [row["mhd_m"] for row in result.per_sample[4:8]]
    assert got == pytest.approx(expected, abs=0.0)


def test_evaluation_is_reproducible_and_depends_on_its_seed(tiny: TinyWorld) -> None:
    test = _test_split(tiny)
    mapper = load_learned(tiny.run / "checkpoint.pt")
    first = evaluate(mapper, test, mppi_config=SMALL, seed=0)
    second = evaluate(mapper, test, mppi_config=SMALL, seed=0)
    other = evaluate(mapper, test, mppi_config=SMALL, seed=1)
    assert first.per_sample == second.per_sample
    assert first.per_sample != other.per_sample


def test_risk_level_reaches_the_learned_costmap(tiny: TinyWorld) -> None:
    test = _test_split(tiny, with_truth=False)
    mapper = load_learned(tiny.run / "checkpoint.pt")
    averse = evaluate(mapper, test, nu=0.9, mppi_config=SMALL)
    assert averse.nu == 0.9 and averse.n == len(test)


@pytest.mark.parametrize("nu", [1.5, -1.01, math.nan, math.inf])
def test_nu_outside_minus_one_one_is_refused(tiny: TinyWorld, nu: float) -> None:
    with pytest.raises(ValueError, match=r"nu .* must be a number in \[-1, 1\]"):
        evaluate(OracleCostmapper(), _test_split(tiny), nu=nu, mppi_config=SMALL)


def test_an_empty_test_folder_is_refused(tiny: TinyWorld, tmp_path: Path) -> None:
    empty = tmp_path / "empty_test"
    empty.mkdir()
    shutil.copy(tiny.test / "manifest.json", empty / "manifest.json")
    with pytest.raises(ValueError, match="holds no samples"):
        evaluate(OracleCostmapper(), DrivingDataset(empty, normalize=False), mppi_config=SMALL)


def test_standardized_features_and_a_missing_truth_are_refused(tiny: TinyWorld) -> None:
    from riskmap.data.normalization import NormalizationStats

    stats = NormalizationStats.load(tiny.train / "normalization.json")
    standardized = DrivingDataset(tiny.test, stats=stats)
    with pytest.raises(ValueError, match="raw features"):
        evaluate(OccupancyCostmapper(), standardized, mppi_config=SMALL)
    with pytest.raises(ValueError, match="oracle needs the true cost"):
        evaluate(OracleCostmapper(), _test_split(tiny, with_truth=False), mppi_config=SMALL)


def test_features_other_than_the_runs_are_refused(tiny: TinyWorld) -> None:
    from riskmap.costmaps.costmapper import LearnedCostmapper

    mapper = load_learned(tiny.run / "checkpoint.pt")
    names = tuple(reversed(mapper.stats.feature_names))
    stats = type(mapper.stats)(names, mean=mapper.stats.mean, std=mapper.stats.std)
    other = LearnedCostmapper(mapper.net, stats, name="linear")
    with pytest.raises(ValueError, match="the run was trained on"):
        evaluate(other, _test_split(tiny), mppi_config=SMALL)


def test_expert_cell_diffs_reads_the_diff_layer_at_each_distinct_expert_cell(
    tiny: TinyWorld,
) -> None:
    train = DrivingDataset(tiny.train, normalize=False)
    diffs = expert_cell_diffs(train)
    channel = train.manifest.feature_names.index("diff")
    expected = []
    for i in range(len(train)):
        sample = train[i]
        grid, diff = sample["grid"], sample["features"][channel].numpy()
        cells = set()
        for x, y in sample["expert"][:, :2].tolist():
            ix = math.floor((x - grid.origin[0]) / grid.resolution)
            iy = math.floor((y - grid.origin[1]) / grid.resolution)
            if 0 <= ix < grid.shape[0] and 0 <= iy < grid.shape[1]:
                cells.add((ix, iy))
        expected += [float(diff[ix, iy]) for ix, iy in sorted(cells)]
    np.testing.assert_allclose(np.sort(diffs), np.sort(expected))
    config = fit_occupancy_config(train)
    assert config.height_threshold_m == fit_height_threshold(diffs)


def test_the_occupancy_threshold_is_never_fit_on_a_test_split(tiny: TinyWorld) -> None:
    with pytest.raises(ValueError, match="fit on a training split"):
        fit_occupancy_config(_test_split(tiny, with_truth=False))
