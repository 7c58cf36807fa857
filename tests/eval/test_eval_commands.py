"""`riskmap evaluate` and `riskmap table` end to end on the tiny world, and their bad input.

The commands are driven through a parser of their own (``add_eval_commands``) with the same
ValueError handling as ``riskmap.cli.main``, so these tests do not depend on cli.py's wiring.
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from riskmap.cli.evaluate import add_eval_commands

from .conftest import TinyWorld

FAST = ["--samples", "256", "--iterations", "3"]
"""Cheap MPPI settings for the command tests."""


def run(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="riskmap")
    add_eval_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(list(argv))
    try:
        return int(args.handler(args))
    except ValueError as error:
        print(f"riskmap: error: {error}")
        return 2


def _error(argv: Sequence[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert run(argv) == 2
    return capsys.readouterr().out


@pytest.fixture(scope="module")
def evaluated(tiny: TinyWorld, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each method's JSON: learned into a copy of the run, occupancy and oracle into one folder."""
    root = tmp_path_factory.mktemp("evaluated")
    run_dir = root / "run_linear"
    shutil.copytree(tiny.run, run_dir)
    evals = root / "baselines"
    test = str(tiny.test)
    assert run(["evaluate", "--run", str(run_dir), "--data", test, *FAST]) == 0
    assert (
        run(["evaluate", "--method", "occupancy", "--data", test, "--out", str(evals), *FAST]) == 0
    )
    fixed = ["evaluate", "--method", "occupancy_fixed", "--data", test, "--out", str(evals)]
    assert run([*fixed, *FAST]) == 0
    assert run(["evaluate", "--method", "oracle", "--data", test, "--out", str(evals), *FAST]) == 0
    return {
        "run": run_dir,
        "baselines": evals,
        "learned": run_dir / "eval_learned_nu0.json",
        "occupancy": evals / "eval_occupancy_nu0.json",
        "occupancy_fixed": evals / "eval_occupancy_fixed_nu0.json",
        "oracle": evals / "eval_oracle_nu0.json",
    }


@pytest.mark.parametrize("method", ["learned", "occupancy", "occupancy_fixed", "oracle"])
def test_evaluate_writes_per_sample_values_whose_mean_is_the_summary(
    evaluated: dict[str, Path], tiny: TinyWorld, method: str
) -> None:
    data = json.loads(evaluated[method].read_text())
    values = np.array([row["mhd_m"] for row in data["per_sample"]])
    samples = sorted(p.name for p in (tiny.test / "samples").iterdir())
    assert data["method"] == method and data["nu"] == 0.0
    assert data["n"] == len(values) == len(samples) > 0
    assert data["mean"] == pytest.approx(values.mean(), rel=1e-12)
    assert data["std"] == pytest.approx(values.std(ddof=1), rel=1e-12)
    assert data["settings"]["mppi"]["num_samples"] == 256


def test_occupancy_records_its_threshold_fit_on_the_training_split(
    evaluated: dict[str, Path], tiny: TinyWorld
) -> None:
    from riskmap.data.dataset import DrivingDataset
    from riskmap.eval.offline import fit_occupancy_config

    settings = json.loads(evaluated["occupancy"].read_text())["settings"]
    assert settings["threshold_fit_on"] == str(tiny.train)
    expected = fit_occupancy_config(DrivingDataset(tiny.train, normalize=False))
    assert settings["height_threshold_m"] == expected.height_threshold_m
    assert settings["occupancy"]["height_threshold_m"] == expected.height_threshold_m


def test_the_fixed_baseline_is_the_authors_half_metre(evaluated: dict[str, Path]) -> None:
    settings = json.loads(evaluated["occupancy_fixed"].read_text())["settings"]
    assert settings["height_threshold_m"] == 0.5
    assert settings["threshold_fit_on"].startswith("fixed")


def test_learned_evaluation_names_its_run_and_model(evaluated: dict[str, Path]) -> None:
    settings = json.loads(evaluated["learned"].read_text())["settings"]
    assert settings["model"] == "linear"
    assert settings["run"] == str(evaluated["run"])
    assert settings["train_seed"] == 0


def test_a_learned_evaluation_writes_the_run_s_scene_with_its_mppi(
    evaluated: dict[str, Path],
) -> None:
    from riskmap.eval.artifacts import OfflineScene

    scene = OfflineScene.load(evaluated["run"] / "scene")
    assert scene.run == "run_linear" and scene.nus == (-0.9, 0.0, 0.9)
    assert scene.costmaps.shape[0] == 3 and scene.plans.shape[0] == 3
    settings = json.loads(evaluated["learned"].read_text())["settings"]
    assert scene.config["mppi"]["num_samples"] == settings["mppi"]["num_samples"]


def test_table_renders_from_the_runs_and_json_files(
    evaluated: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "tables"
    argv = [
        "table",
        "--runs",
        str(evaluated["run"]),
        str(evaluated["baselines"]),
        "--out",
        str(out),
    ]
    assert run(argv) == 0
    printed = capsys.readouterr().out
    tables = json.loads((out / "table.json").read_text())
    assert (out / "table.md").read_text() in printed
    rows = {row["method"]: row for row in tables["table_1"]["rows"]}
    learned = json.loads(evaluated["learned"].read_text())
    assert rows["linear"]["mean_m"] == pytest.approx(learned["mean"])
    assert rows["linear"]["seeds"] == 1
    assert rows["occupancy"]["seeds"] == 1 and rows["oracle"]["seeds"] == 1
    fixed = json.loads(evaluated["occupancy_fixed"].read_text())
    assert rows["occupancy_fixed"]["mean_m"] == pytest.approx(fixed["mean"])
    expected_fixed = 1 - learned["mean"] / fixed["mean"]
    assert tables["results"]["reduction_vs_occupancy_fixed"] == pytest.approx(expected_fixed)
    assert tables["results"]["best_method"] == "linear"
    expected = 1 - learned["mean"] / rows["occupancy"]["mean_m"]
    assert tables["results"]["reduction_vs_occupancy"] == pytest.approx(expected)
    second = {row["algo"]: row for row in tables["table_2"]["rows"]}
    assert second["ours"]["seconds_per_sample"] > 0 and second["ours"]["runs"] == 1
    assert second["vi"]["seconds_per_sample"] is None
    assert "not measured" in printed and "MHD reduction" in printed
    # the JSON files alone give the same Table I
    files = [str(evaluated[m]) for m in ("learned", "occupancy", "oracle")]
    assert run(["table", "--runs", *files]) == 0
    assert "| occupancy |" in capsys.readouterr().out


def test_an_empty_test_folder_is_named(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "test"
    empty.mkdir()
    message = _error(["evaluate", "--run", str(tiny.run), "--data", str(empty), *FAST], capsys)
    assert f"test folder {empty} is empty" in message
    shutil.copy(tiny.test / "manifest.json", empty / "manifest.json")
    message = _error(["evaluate", "--run", str(tiny.run), "--data", str(empty), *FAST], capsys)
    assert f"test folder {empty} holds no samples" in message


@pytest.mark.parametrize("nu", ["1.5", "-2", "nan"])
def test_nu_outside_minus_one_one_is_named(
    tiny: TinyWorld, nu: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["evaluate", "--run", str(tiny.run), "--data", str(tiny.test), "--nu", nu]
    assert "--nu must be a CVaR risk level in [-1, 1]" in _error(argv, capsys)


def test_a_run_without_a_checkpoint_is_named(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = tmp_path / "untrained"
    run_dir.mkdir()
    message = _error(["evaluate", "--run", str(run_dir), "--data", str(tiny.test)], capsys)
    assert f"run folder {run_dir} holds no checkpoint.pt" in message
    missing = tmp_path / "nowhere"
    message = _error(["evaluate", "--run", str(missing), "--data", str(tiny.test)], capsys)
    assert "does not exist" in message


def test_test_features_other_than_the_runs_are_named(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "test"
    shutil.copytree(tiny.test, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["feature_names"] = [*manifest["feature_names"][:-1], "camera_rgb"]
    (other / "manifest.json").write_text(json.dumps(manifest))
    message = _error(["evaluate", "--run", str(tiny.run), "--data", str(other), *FAST], capsys)
    assert "camera_rgb" in message and "was trained on" in message


def test_method_and_folder_flags_are_checked(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    test = str(tiny.test)
    assert "needs --run" in _error(["evaluate", "--data", test], capsys)
    assert "needs --out" in _error(["evaluate", "--method", "oracle", "--data", test], capsys)
    argv = ["evaluate", "--method", "occupancy", "--data", test, "--run", str(tiny.run)]
    assert "takes no --run" in _error(argv, capsys)
    argv = ["evaluate", "--method", "occupancy", "--data", test, "--out", str(tmp_path)]
    assert "fit on the training split only" in _error([*argv, "--train", test], capsys)
    lonely = tmp_path / "alone" / "test"
    shutil.copytree(tiny.test, lonely)
    argv = ["evaluate", "--method", "occupancy", "--data", str(lonely), "--out", str(tmp_path)]
    assert "--train defaults to a 'train' folder beside --data" in _error(argv, capsys)


def test_table_refuses_paths_without_evaluations(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert "holds no evaluation" in _error(["table", "--runs", str(tmp_path)], capsys)
    missing = tmp_path / "nope.json"
    assert "does not exist" in _error(["table", "--runs", str(missing)], capsys)


def test_a_rerun_with_other_settings_is_refused_naming_them(
    evaluated: dict[str, Path], tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Rerunning with other --samples, --seed or --data never replaces the earlier file; the
    same settings rewrite it."""
    path = evaluated["oracle"]
    before = path.read_bytes()
    argv = ["evaluate", "--method", "oracle", "--out", str(evaluated["baselines"])]
    message = _error([*argv, "--data", str(tiny.test), "--samples", "128", "--iterations", "3"],
                     capsys)  # fmt: skip
    assert str(path) in message and "mppi.num_samples: saved 256, now 128" in message
    message = _error([*argv, "--data", str(tiny.test), *FAST, "--seed", "1"], capsys)
    assert "seed: saved 0, now 1" in message
    other = tmp_path / "test"
    shutil.copytree(tiny.test, other)
    sorted((other / "samples").iterdir())[0].unlink()  # one sample fewer: other test data
    message = _error([*argv, "--data", str(other), *FAST], capsys)
    assert "data_fingerprint" in message
    assert path.read_bytes() == before
    assert run([*argv, "--data", str(tiny.test), *FAST]) == 0  # same settings: rewritten
    assert json.loads(path.read_bytes())["per_sample"] == json.loads(before)["per_sample"]


def test_an_unreadable_earlier_evaluation_is_not_replaced(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "eval_oracle_nu0.json").write_text("{not json")
    argv = ["evaluate", "--method", "oracle", "--data", str(tiny.test), "--out", str(tmp_path)]
    message = _error([*argv, *FAST], capsys)
    assert "eval_oracle_nu0.json exists but is not an evaluation" in message
    assert (tmp_path / "eval_oracle_nu0.json").read_text() == "{not json"


def test_a_training_split_as_data_is_refused(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["evaluate", "--method", "oracle", "--data", str(tiny.train), "--out", str(tmp_path)]
    message = _error([*argv, *FAST], capsys)
    assert f"--data {tiny.train} is a 'train' split" in message
    assert list(tmp_path.iterdir()) == []


def test_table_refuses_an_evaluation_of_a_training_split(
    evaluated: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(evaluated["oracle"].read_text())
    data["settings"]["data_split"] = "train"  # as evaluate wrote it before it refused this
    old = tmp_path / "eval_oracle_nu0.json"
    old.write_text(json.dumps(data))
    message = _error(["table", "--runs", str(old)], capsys)
    assert f"evaluation {old} was measured on a 'train' split" in message
