"""Table I's controls on the tiny world: the zero floor, the supervised ceiling, the truth metrics
in the evaluation JSON, saved costmaps, and their bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from riskmap.costmaps.costmapper import ZeroCostmapper
from riskmap.costmaps.supervised import SupervisedConfig, fit_supervised, polynomial_terms
from riskmap.data.dataset import DrivingDataset
from riskmap.data.normalization import NormalizationStats
from riskmap.eval.offline import BATCH_SEED_STRIDE, evaluate
from riskmap.eval.tables import SUPERVISED_LABEL
from riskmap.irl.trainer import local_problems
from riskmap.metrics import modified_hausdorff
from riskmap.mppi import MPPI, MPPIConfig

from .conftest import TinyWorld
from .test_eval_commands import FAST, _error, run

SMALL = MPPIConfig.irl().with_(num_samples=256, iterations=3)
"""A cheap solve for tests; the horizon comes from the dataset."""
TRAIN_FAST = ["--mppi.num_samples", "256", "--mppi.iterations", "3"]
"""``riskmap train``'s inner solve as cheap (what a test of the run's plumbing needs)."""


def test_the_zero_costmap_is_all_zeros_and_its_mhd_is_an_mppi_solve_on_zeros(
    tiny: TinyWorld,
) -> None:
    test = DrivingDataset(tiny.test, normalize=False)
    features = torch.stack([test[i]["features"] for i in range(2)])  # [2, C, nx, ny]
    zero = ZeroCostmapper().costmap(features, nu=0.9)
    assert zero.shape == (2, *features.shape[2:]) and zero.dtype == torch.float32
    assert torch.count_nonzero(zero) == 0
    result = evaluate(ZeroCostmapper(), test, mppi_config=SMALL, batch_size=4, seed=2)
    assert result.method == "zero" and result.truth is None  # loaded without truth
    batch = [test[i] for i in range(min(4, len(test)))]
    grid, x0, goal, expert = local_problems(batch)
    zeros = torch.zeros((len(batch), *grid.shape))
    config = SMALL.with_(horizon=test.manifest.horizon_steps)
    solution = MPPI(config).solve(x0, goal, zeros, grid, seed=2 * BATCH_SEED_STRIDE)
    expected = [modified_hausdorff(solution.best_trajectory[b], expert[b]) for b in range(4)]
    assert [row["mhd_m"] for row in result.per_sample[:4]] == pytest.approx(expected, abs=0.0)
    low, high = result.ci95_m
    assert low is not None and high is not None and low <= result.mean <= high


def test_the_supervised_fit_recovers_a_cost_its_features_express() -> None:
    """True cost 1 + 2 z0 - z1 z2 of the standardized features: degree 2 recovers it exactly."""
    rng = np.random.default_rng(0)
    stats = NormalizationStats(("a", "b", "c"), mean=(1.0, 0.0, 2.0), std=(2.0, 1.0, 0.5))
    pairs = []
    for _ in range(3):
        raw = torch.from_numpy(rng.normal(0.0, 1.0, size=(3, 24, 24)).astype(np.float32))
        z = stats.apply(raw).double()
        pairs.append((raw, 1.0 + 2.0 * z[0] - z[1] * z[2]))
    config = SupervisedConfig(kind="ridge", ridge=0.0, border_cells=2, cell_stride=1)
    mapper = fit_supervised(pairs, stats, config)
    # terms: 1, z0, z1, z2, z0z0, z0z1, z0z2, z1z1, z1z2, z2z2
    expected = [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0]
    assert mapper.weights.numpy() == pytest.approx(expected, abs=1e-6)
    cost = mapper.costmap(pairs[0][0][None])  # [1, nx, ny], clamped at 0
    assert torch.allclose(cost[0], pairs[0][1].clamp_min(0.0).float(), atol=1e-4)
    assert polynomial_terms(torch.zeros(5, 3), 1).shape == (5, 4)
    with pytest.raises(ValueError, match="degree"):
        SupervisedConfig(degree=3)
    with pytest.raises(ValueError, match="kind"):
        SupervisedConfig(kind="forest")
    # the default per-cell MLP learns the same cost closely, and again from its seed
    mlp = SupervisedConfig(border_cells=2, cell_stride=1, steps=400, batch_cells=1024)
    first, again = fit_supervised(pairs, stats, mlp), fit_supervised(pairs, stats, mlp)
    target = pairs[1][1].clamp_min(0.0).float()[2:-2, 2:-2]
    fitted = first.costmap(pairs[1][0][None])[0][2:-2, 2:-2]
    assert float(((fitted - target) ** 2).mean()) < 0.05 * float(target.var())
    assert torch.equal(fitted, again.costmap(pairs[1][0][None])[0][2:-2, 2:-2])


@pytest.fixture(scope="module")
def controls(tiny: TinyWorld, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("controls")
    out, costmaps = root / "baselines", root / "costmaps"
    test = str(tiny.test)
    base = ["evaluate", "--data", test, "--out", str(out), *FAST]
    assert run([*base, "--method", "zero", "--save-costmaps", str(costmaps / "zero")]) == 0
    assert run([*base, "--method", "supervised", "--train", str(tiny.train)]) == 0
    learned = root / "learned"
    argv = ["evaluate", "--run", str(tiny.run), "--data", test, "--out", str(learned), *FAST]
    assert run([*argv, "--truth-metrics", "--save-costmaps", str(costmaps / "learned")]) == 0
    return {
        "zero": out / "eval_zero_nu0.json",
        "supervised": out / "eval_supervised_nu0.json",
        "learned": learned / "eval_learned_nu0.json",
        "costmaps": costmaps,
    }


def test_evaluations_carry_their_interval_and_truth_metrics(controls: dict[str, Path]) -> None:
    zero = json.loads(controls["zero"].read_text())
    low, high = zero["ci95_m"]
    assert zero["method"] == "zero" and low <= zero["mean"] <= high
    assert zero["truth"]["spearman"] is None  # a constant costmap ranks nothing
    assert zero["truth"]["spearman_samples"] == 0
    assert zero["truth"]["auroc_lethal"] in (None, pytest.approx(0.5))
    learned = json.loads(controls["learned"].read_text())
    truth = learned["truth"]
    assert truth["border_cells"] == 10
    rows = [r["spearman"] for r in learned["per_sample"] if r["spearman"] is not None]
    assert truth["spearman"] == pytest.approx(np.mean(rows)) and -1 <= truth["spearman"] <= 1
    supervised = json.loads(controls["supervised"].read_text())
    assert supervised["settings"]["label"] == SUPERVISED_LABEL
    assert supervised["settings"]["fit_samples"] > 0
    assert supervised["settings"]["supervised"]["kind"] == "mlp"


def test_saved_costmaps_are_the_evaluated_ones_with_members_for_ensembles(
    controls: dict[str, Path], tiny: TinyWorld
) -> None:
    from riskmap.costmaps.costmapper import load_learned

    test = DrivingDataset(tiny.test, normalize=False)
    names = sorted(p.name for p in (controls["costmaps"] / "learned").iterdir())
    assert names == sorted(f"{i}.npz" for i in test.sample_ids)
    sample = test[0]
    with np.load(controls["costmaps"] / "learned" / f"{sample['sample_id']}.npz") as saved:
        assert saved["cost"].dtype == np.float32 and saved["members"].dtype == np.float16
        nx, ny = sample["grid"].shape
        assert saved["cost"].shape == (nx, ny) and saved["members"].shape == (2, nx, ny)
        assert tuple(saved["grid_origin"]) == pytest.approx(sample["grid"].origin)
        assert float(saved["grid_resolution"]) == sample["grid"].resolution
        mapper = load_learned(tiny.run / "checkpoint.pt")
        expected = mapper.costmap(sample["features"][None], 0.0)[0].numpy()
        assert np.allclose(saved["cost"], expected, atol=1e-6)
        members = mapper.members(sample["features"][None])[0].numpy()
        assert np.allclose(saved["members"], members, rtol=1e-3, atol=1e-3)
    with np.load(controls["costmaps"] / "zero" / f"{sample['sample_id']}.npz") as saved:
        assert "members" not in saved and not saved["cost"].any()


def test_bad_control_input_is_refused_and_nothing_is_written(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    test = str(tiny.test)
    out = tmp_path / "out"
    zero = ["evaluate", "--method", "zero", "--data", test, "--out", str(out), *FAST]
    assert "takes no --run" in _error([*zero, "--run", str(tiny.run)], capsys)
    into_dataset = tiny.test / "costmaps"
    message = _error([*zero, "--save-costmaps", str(into_dataset)], capsys)
    assert "lies in the dataset folder" in message and not into_dataset.exists()
    a_file = tmp_path / "file.npz"
    a_file.write_bytes(b"keep")
    assert "is a file" in _error([*zero, "--save-costmaps", str(a_file)], capsys)
    assert a_file.read_bytes() == b"keep"
    taken = tmp_path / "taken"
    taken.mkdir()
    first = DrivingDataset(tiny.test, normalize=False).sample_ids[0]
    (taken / f"{first}.npz").write_bytes(b"earlier")
    assert "already holds costmaps" in _error([*zero, "--save-costmaps", str(taken)], capsys)
    assert (taken / f"{first}.npz").read_bytes() == b"earlier"
    no_truth = tmp_path / "data" / "test"
    shutil.copytree(tiny.test, no_truth)
    shutil.rmtree(no_truth / "truth")
    argv = ["evaluate", "--method", "zero", "--data", str(no_truth), "--out", str(out), *FAST]
    assert "has no truth files" in _error([*argv, "--truth-metrics"], capsys)
    argv = ["evaluate", "--method", "oracle", "--data", str(no_truth), "--out", str(out)]
    assert "needs the true cost" in _error(argv, capsys)
    argv = ["evaluate", "--method", "supervised", "--data", test, "--out", str(out)]
    assert "fit on the training split only" in _error([*argv, "--train", test], capsys)
    assert not out.exists()


@pytest.mark.slow
def test_simulate_train_with_a_validation_split_and_evaluate_saving_costmaps(
    tiny: TinyWorld, tmp_path: Path
) -> None:
    """The tiny pipeline through the CLI: a validation split of other worlds, a run whose log
    names it, and an evaluation that saves one costmap per test sample."""
    from riskmap.cli import main

    val, run_dir, costmaps = tmp_path / "val", tmp_path / "run", tmp_path / "costmaps"
    simulate = ["simulate", "--preset", "tiny", "--split", "test", "--seed", "1"]
    assert main([*simulate, "--driving-s", "6", "--out", str(val)]) == 0
    train = ["train", "--data", str(tiny.train), "--model", "linear", "--ensemble", "2"]
    train += TRAIN_FAST
    assert main([*train, "--epochs", "1", "--val-data", str(val), "--out", str(run_dir)]) == 0
    (entry,) = [json.loads(line) for line in (run_dir / "log.jsonl").read_text().splitlines()]
    assert entry["validation_on"].startswith(f"{val} (") and "held out" in entry["validation_on"]
    assert entry["validation_mhd_m"] > 0
    evaluate = ["evaluate", "--run", str(run_dir), "--data", str(tiny.test), *FAST]
    assert main([*evaluate, "--save-costmaps", str(costmaps)]) == 0
    saved = sorted(p.stem for p in costmaps.glob("*.npz"))
    assert saved == DrivingDataset(tiny.test, normalize=False).sample_ids
    data = json.loads((run_dir / "eval_learned_nu0.json").read_text())
    assert data["settings"]["costmaps_saved_to"] == str(costmaps) and "truth" in data


def test_a_validation_split_must_hold_other_worlds(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from riskmap.cli import main

    copy = tmp_path / "copy"
    shutil.copytree(tiny.train, copy)
    base = ["train", "--data", str(tiny.train), "--model", "linear", "--ensemble", "2"]
    for val, expected in ((tiny.train, "is the training folder"), (copy, "shares worlds")):
        out = tmp_path / f"run_{val.name}"
        assert main([*base, "--val-data", str(val), "--out", str(out)]) == 2
        assert expected in capsys.readouterr().err and not out.exists()


def test_without_a_validation_split_the_log_says_it_validates_on_training_samples(
    tiny: TinyWorld,
) -> None:
    entries = [json.loads(line) for line in (tiny.run / "log.jsonl").read_text().splitlines()]
    assert entries and all("not held out" in e["validation_on"] for e in entries)
