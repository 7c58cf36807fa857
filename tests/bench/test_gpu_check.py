"""benchmarks/gpu_check.py: runs on the CPU at tiny sizes, writes JSON, refuses CUDA without it."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

import pytest
import torch

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "gpu_check.py"
TINY = ["--samples", "32", "--horizon", "8", "--iterations", "2", "--batch", "2", "--repeats", "2"]


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("gpu_check", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_solves_on_the_cpu_and_writes_json(tmp_path: Path) -> None:
    out = tmp_path / "check.json"
    assert _script().main(["--device", "cpu", *TINY, "--skip-train", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    b1, b2 = report["results"]["irl_b1"], report["results"]["irl_b2"]
    assert (b1["B"], b1["K"], b1["T"], b1["iterations"], b1["repeats"]) == (1, 32, 8, 2, 2)
    assert b2["B"] == 2 and b2["repeats"] == 2
    for entry in (b1, b2):
        assert entry["min_ms"] <= entry["median_ms"] <= entry["max_ms"]
        assert entry["median_ms_per_problem"] == pytest.approx(entry["median_ms"] / entry["B"])
    # Same seed and noise as the numba backend: the plans end at about the same place.
    assert b1["final_distance_m"] == pytest.approx(b1["numba_cpu_final_distance_m"], abs=0.5)
    assert report["device"]["requested"] == "cpu"
    assert report["device"]["torch"] == torch.__version__
    assert set(report["targets"]) == {"irl_b1_ms", "irl_b2_ms_per_problem"}
    assert "train_epoch" not in report["results"]


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_exits_with_a_clear_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "check.json"
    assert _script().main(["--device", "cuda", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--device cuda needs CUDA" in err and "--device cpu" in err
    assert not out.exists()


def test_bad_device_and_sizes_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert _script().main(["--device", "gpu7"]) == 2
    assert "'gpu7' is not a torch device" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _script().main(["--device", "cpu", "--repeats", "0"])
    assert "--repeats must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_trains_one_epoch_on_tiny_data(tmp_path: Path) -> None:
    out = tmp_path / "check.json"
    train = "--model linear --ensemble 2 --mppi.num_samples 32 --mppi.horizon 8 --mppi.iterations 2"
    argv = ["--device", "cpu", *TINY, "--data-preset", "tiny", "--driving-s", "8"]
    assert _script().main([*argv, "--train-args", train, "--out", str(out)]) == 0
    epoch = json.loads(out.read_text())["results"]["train_epoch"]
    assert epoch["ms_per_sample"] > 0
    assert epoch["samples_per_s"] == pytest.approx(1e3 / epoch["ms_per_sample"])
    assert epoch["argv"][:2] == ["--epochs", "1"] and "--device" not in epoch["argv"]
