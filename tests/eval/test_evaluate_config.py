"""`riskmap evaluate`'s config: ``EvaluateRequest`` with the whole ``MPPIConfig`` as flags."""

from __future__ import annotations

from pathlib import Path

import pytest

import riskmap.experiments.evaluation as evaluation
from riskmap.cli import main
from riskmap.cli.evaluate import parse_evaluate
from riskmap.experiments.evaluation import EvaluateRequest, EvaluationRun
from riskmap.mppi.config import BicycleConfig, MPPIConfig, NoiseConfig

from .conftest import TinyWorld


def test_evaluate_help_lists_the_request_and_mppi_fields_with_defaults(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["evaluate", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--mppi.num_samples NUM_SAMPLES" in text and "default: 2048)" in text
    assert "--mppi.noise.alpha ALPHA" in text and "default: 0.9)" in text
    assert "--mppi.model.v_max V_MAX" in text and "default: 15.0)" in text
    assert "--batch_size BATCH_SIZE Problems B per MPPI call. (type: int, default: 8)" in text
    assert "--method {zero,occupancy," in text and "--config CONFIG" in text


def test_the_old_flags_are_aliases_of_the_fields() -> None:
    argv = ["--data", "d", "--method", "zero", "--out", "o", "--samples", "256"]
    argv += ["--iterations", "3", "--batch-size", "4", "--truth-metrics", "--save-costmaps", "c"]
    assert parse_evaluate(argv) == EvaluateRequest(
        data=Path("d"),
        method="zero",
        out=Path("o"),
        save_costmaps=Path("c"),
        truth_metrics=True,
        mppi=MPPIConfig.irl().with_(num_samples=256, iterations=3),
        batch_size=4,
    )
    assert parse_evaluate(["--data", "d"]) == EvaluateRequest(data=Path("d"))  # irl preset


def test_a_config_file_sets_the_fields_and_later_flags_override_it(tmp_path: Path) -> None:
    config = tmp_path / "ev.yaml"
    config.write_text(
        "data: d\nmethod: oracle\nnu: 0.5\nmppi:\n  num_samples: 300\n  noise:\n    alpha: 0.5\n"
    )
    request = parse_evaluate(["--config", str(config), "--samples", "100", "--out", "o"])
    irl = MPPIConfig.irl()
    expected = irl.with_(num_samples=100, noise=NoiseConfig(alpha=0.5))
    assert (request.data, request.method, request.nu, request.out) == (
        Path("d"),
        "oracle",
        0.5,
        Path("o"),
    )
    assert request.mppi == expected


def test_a_dotted_override_reaches_evaluate_method(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: list[EvaluateRequest] = []

    def fake(request: EvaluateRequest) -> EvaluationRun:
        seen.append(request)
        data = {"method": request.method, "nu": request.nu, "mean": 1.0, "std": 0.0, "n": 1}
        return EvaluationRun(Path("o/x.json"), data | {"per_sample": []})

    monkeypatch.setattr(evaluation, "evaluate_method", fake)
    argv = ["evaluate", "--method", "zero", "--data", "d", "--out", "o"]
    assert main([*argv, "--mppi.temperature", "5", "--mppi.model.v_max", "9"]) == 0
    irl = MPPIConfig.irl()
    assert seen[0].mppi == irl.with_(temperature=5.0, model=BicycleConfig(v_max=9.0))
    assert '"written": "o/x.json"' in capsys.readouterr().out


def test_the_json_records_a_dotted_field_and_a_change_is_refused(
    tiny: TinyWorld, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    out = tmp_path / "ev"
    argv = ["evaluate", "--method", "zero", "--data", str(tiny.test), "--out", str(out)]
    argv += ["--samples", "64", "--iterations", "1"]
    assert main([*argv, "--mppi.goal_weight", "10"]) == 0
    capsys.readouterr()
    saved = json.loads((out / "eval_zero_nu0.json").read_text())["settings"]["mppi"]
    assert (saved["goal_weight"], saved["num_samples"], saved["iterations"]) == (10.0, 64, 1)
    assert (
        saved["horizon"] == json.loads((tiny.test / "manifest.json").read_text())["horizon_steps"]
    )
    assert main([*argv, "--mppi.goal_weight", "20"]) == 2
    assert "mppi.goal_weight: saved 10.0, now 20.0" in capsys.readouterr().err
