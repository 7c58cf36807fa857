"""Uncertainty end to end: a novel-terrain test split (rubble in truth and manifest), and the
``uncertainty`` block of an ensemble's evaluation JSON."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from riskmap.cli import main
from riskmap.data.dataset import DrivingDataset
from riskmap.data.format import read_manifest
from riskmap.sim.config import NOVEL_CLASS

from .conftest import TinyWorld

FAST = ["--samples", "256", "--iterations", "3"]
KEYS = ("spread_novel_over_familiar", "spread_error_spearman", "cvar_reshape")


@pytest.fixture(scope="module")
def novel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("novel") / "test"
    argv = ["simulate", "--preset", "tiny", "--split", "test", "--world", "novel", "--out"]
    assert main([*argv, str(out)]) == 0
    return out


def test_a_novel_split_has_rubble_in_its_truth_and_names_its_classes(novel: Path) -> None:
    settings = read_manifest(novel).settings
    assert settings["world"] == "novel"
    assert settings["terrain_classes"][str(NOVEL_CLASS)] == "rubble"
    assert "tall_grass" in settings["terrain_classes"].values()
    data = DrivingDataset(novel, normalize=False, with_truth=True)
    terrain = np.stack([np.asarray(data[i]["truth_terrain"]) for i in range(len(data))])
    assert terrain.dtype == np.uint8 and terrain.shape[1:] == tuple(data[0]["grid"].shape)
    assert (terrain == NOVEL_CLASS).any()
    cost = np.stack([np.asarray(data[i]["truth_cost"]) for i in range(len(data))])
    assert cost[terrain == NOVEL_CLASS].min() >= 1.8  # rubble's cost, plus its bumps' slope


def test_a_standard_split_never_holds_rubble(tiny: TinyWorld) -> None:
    data = DrivingDataset(tiny.train, normalize=False, with_truth=True)
    assert "world" not in read_manifest(tiny.train).settings
    for i in range(len(data)):
        assert not (np.asarray(data[i]["truth_terrain"]) == NOVEL_CLASS).any()


def test_novel_worlds_are_for_test_splits_only(tmp_path: Path, capsys) -> None:
    argv = ["simulate", "--preset", "tiny", "--world", "novel", "--out", str(tmp_path / "t")]
    assert main(argv) != 0
    assert "test splits only" in capsys.readouterr().err


def test_evaluating_an_ensemble_reports_its_uncertainty(
    tiny: TinyWorld, novel: Path, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny.run, run)
    for data, name in ((tiny.test, "familiar"), (novel, "novel")):
        out = tmp_path / name
        argv = ["evaluate", "--run", str(run), "--data", str(data), "--out", str(out), *FAST]
        assert main(argv) == 0
        block = json.loads((out / "eval_learned_nu0.json").read_text())["uncertainty"]
        assert set(KEYS) <= set(block) and block["members"] == 2 and block["border_cells"] == 10
        assert block["n"] == len(DrivingDataset(data, normalize=False))
        if name == "familiar":
            assert block["spread_novel_over_familiar"] is None and block["novel_cells"] == 0
        else:
            assert block["novel_cells"] > 0 and block["spread_novel_over_familiar"] > 0


def test_train_flags_set_the_ensemble_options_and_resume_checks_them(
    tiny: TinyWorld, tmp_path: Path, capsys
) -> None:
    from riskmap.costmaps.checkpoint import load_checkpoint

    run = tmp_path / "run"
    base = ["train", "--data", str(tiny.train), "--model", "linear", "--ensemble", "2"]
    flags = ["--prior-scale", "0.5", "--bootstrap", "0.75", "--anchor", "reference"]
    assert main([*base, *flags, "--epochs", "1", "--out", str(run)]) == 0
    state = load_checkpoint(run / "checkpoint.pt")
    model = state["config"]["model"]
    assert (model["prior_scale"], model["bootstrap"], model["anchor"]) == (0.5, 0.75, "reference")
    assert state["bootstrap"] is not None and state["bootstrap"].shape[1] == 2
    other = ["--prior-scale", "0.5", "--bootstrap", "0.25", "--anchor", "reference"]
    assert main([*base, *other, "--epochs", "2", "--out", str(run), "--resume"]) != 0
    assert "model.bootstrap: saved 0.75, now 0.25" in capsys.readouterr().err
    assert main([*base, "--prior-scale", "-1", "--epochs", "1", "--out", str(tmp_path / "b")]) != 0
    assert "prior_scale must be a finite number >= 0, got -1.0" in capsys.readouterr().err
