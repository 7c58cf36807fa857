"""Data-parallel training (torchrun, gloo on the CPU), the loader, threads and the device flag."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from riskmap.cli import main
from riskmap.cli.train import parse_train
from riskmap.device import mppi_backend, resolve_device
from riskmap.irl import TrainConfig, train_run
from riskmap.irl.distributed import check_world_size, environment_threads, set_threads, share
from riskmap.irl.trainer import Trainer
from tests.data._synthetic import write_split

SAMPLES = 5
"""Training samples: with batches of 4, the last batch holds 1, so rank 1's share is empty."""
SMALL = [
    "--model.members",
    "3",
    "--batch_size",
    "4",
    "--mppi.num_samples",
    "64",
    "--mppi.iterations",
    "2",
    "--validation_samples",
    "2",
    "--threads",
    "1",
]


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ddp") / "train"
    write_split(root, SAMPLES)
    return root


def _argv(data: Path, out: Path, kind: str, epochs: int, *extra: str) -> list[str]:
    return [
        "--data",
        str(data),
        "--out",
        str(out),
        "--model.kind",
        kind,
        "--epochs",
        str(epochs),
        *SMALL,
        *extra,
    ]


def _one_process(argv: list[str], **options) -> None:
    config, out, resume = parse_train(argv)
    train_run(config.train, config.data, out, resume=resume, threads=1, **options)


def _torchrun(argv: list[str], processes: int = 2) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone"]
    command += [f"--nproc-per-node={processes}", "-m", "riskmap.cli", "train", *argv]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return torch.load(run / "checkpoint.pt", weights_only=True)["net"]


def test_shares_split_a_batch_contiguously_and_evenly() -> None:
    assert [share(5, r, 2) for r in range(2)] == [(0, 3), (3, 5)]
    assert [share(7, r, 3) for r in range(3)] == [(0, 3), (3, 5), (5, 7)]
    assert [share(1, r, 2) for r in range(2)] == [(0, 1), (1, 1)]  # rank 1 empty


@pytest.mark.slow
def test_two_processes_reach_the_one_process_weights_and_resume_in_one(
    data: Path, tmp_path: Path
) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    _one_process(_argv(data, one, "linear_sigmoid", 2))
    done = _torchrun(_argv(data, two, "linear_sigmoid", 2))
    assert done.stdout.count('"epoch": 2') == 1  # rank 0 alone prints and writes the log
    lines = (two / "log.jsonl").read_text().splitlines()
    assert len(lines) == 2
    a, b = _weights(one), _weights(two)
    for name in a:
        torch.testing.assert_close(b[name], a[name], rtol=0, atol=1e-5, msg=name)
    # the 2-process checkpoint resumes in 1 process, as the 1-process run resumes
    _one_process(_argv(data, one, "linear_sigmoid", 3, "--resume"))
    _one_process(_argv(data, two, "linear_sigmoid", 3, "--resume"))
    before, (a, b) = a, (_weights(one), _weights(two))
    assert (a["weight"] - before["weight"]).abs().max() > 1e-4  # epoch 3 trained
    for name in a:
        torch.testing.assert_close(b[name], a[name], rtol=0, atol=1e-5, msg=name)


GRADIENT_FREE = ("conv1.bias", "conv2.bias", "norm1.running_mean", "norm2.running_mean")
"""The resnet's convolution biases feed a BatchNorm, so their gradient is 0 up to float
rounding; Adam divides it by its own size and moves them by rounding noise (about lr per step)
that any other summation order changes, one process or two; the running means hold them."""


@pytest.mark.slow
def test_the_resnet_with_dropout_and_batchnorm_matches_by_replayed_forwards(
    data: Path, tmp_path: Path
) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    _one_process(_argv(data, one, "resnet_sigmoid", 2))
    _torchrun(_argv(data, two, "resnet_sigmoid", 2))
    a, b = _weights(one), _weights(two)
    compared = [n for n in a if n not in GRADIENT_FREE and not n.endswith("num_batches_tracked")]
    assert "norm1.running_var" in compared and "stem.weight" in compared
    for name in compared:
        torch.testing.assert_close(b[name].float(), a[name].float(), rtol=0, atol=1e-5, msg=name)


def test_loader_workers_load_the_same_batches(data: Path, tmp_path: Path) -> None:
    _one_process(_argv(data, tmp_path / "a", "linear", 1))
    _one_process(_argv(data, tmp_path / "b", "linear", 1), loader_workers=2)
    a, b = _weights(tmp_path / "a"), _weights(tmp_path / "b")
    for name in a:
        assert torch.equal(a[name], b[name]), name


def test_a_world_larger_than_the_batch_is_refused_before_anything_is_written(
    data: Path, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setenv("WORLD_SIZE", "5")
    monkeypatch.setenv("RANK", "0")
    config, out, _ = parse_train(_argv(data, tmp_path / "run", "linear", 1))
    with pytest.raises(ValueError, match=r"world size 5 .* larger than the batch of 4 samples"):
        train_run(config.train, config.data, out)
    assert not out.exists()
    with pytest.raises(ValueError, match="run at most 2 processes"):
        check_world_size(3, batch_size=4, samples=2)


def test_cuda_without_cuda_is_refused_naming_the_value(data: Path, tmp_path: Path, capsys) -> None:
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    out = tmp_path / "run"
    assert main(["train", *_argv(data, out, "linear", 1), "--device", "cuda"]) == 2
    err = capsys.readouterr().err
    assert "--device 'cuda' needs CUDA" in err and "pass --device cpu" in err
    assert not out.exists()
    with pytest.raises(ValueError, match=r"--device must be one of cpu, cuda, cuda:N .* 'gpu'"):
        resolve_device("gpu")
    with pytest.raises(ValueError, match="got 'cpu:1'"):
        resolve_device("cpu:1")


def test_a_gpu_index_beyond_the_count_is_refused(monkeypatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert resolve_device("cuda:1") == torch.device("cuda", 1)
    assert resolve_device("cuda") == torch.device("cuda", 0)
    with pytest.raises(ValueError, match=r"'cuda:2': this machine has 2 CUDA device\(s\), cuda:0"):
        resolve_device("cuda:2")


def test_threads_and_loader_workers_are_checked(data: Path, tmp_path: Path) -> None:
    config, out, _ = parse_train(_argv(data, tmp_path / "run", "linear", 1))
    with pytest.raises(ValueError, match="--threads must be an integer >= 1"):
        train_run(config.train, config.data, out, threads=0)
    with pytest.raises(ValueError, match="--loader-workers must be an integer >= 0"):
        train_run(config.train, config.data, out, loader_workers=-1)
    assert not out.exists()


def test_threads_follow_the_cores_shared_by_the_local_processes(monkeypatch) -> None:
    saved = torch.get_num_threads()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    try:
        assert set_threads(None, processes=2) == 4
        assert torch.get_num_threads() == 4
        assert set_threads(None, processes=16) == 1
        assert set_threads(3, processes=2) == 3
    finally:
        torch.set_num_threads(saved)


def test_omp_num_threads_sets_the_default_and_threads_overrides_it(monkeypatch) -> None:
    saved = torch.get_num_threads()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    try:
        monkeypatch.setenv("OMP_NUM_THREADS", "1")
        assert set_threads(None, processes=2) == 1  # not 8 // 2
        assert torch.get_num_threads() == 1
        assert set_threads(3) == 3
        monkeypatch.setenv("OMP_NUM_THREADS", " 2,1 ")  # OpenMP's per-level list: the first
        assert environment_threads() == 2
        monkeypatch.setenv("OMP_NUM_THREADS", "")
        assert environment_threads() is None
        assert set_threads(None, processes=2) == 4
    finally:
        torch.set_num_threads(saved)


@pytest.mark.parametrize("value", ["0", "two", "-1", "1.5"])
def test_a_bad_omp_num_threads_is_refused_before_the_run_folder(
    data: Path, tmp_path: Path, monkeypatch, value: str
) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", value)
    with pytest.raises(ValueError, match=f"OMP_NUM_THREADS={value!r}: must be an integer >= 1"):
        environment_threads()
    config, out, _ = parse_train(_argv(data, tmp_path / "run", "linear", 1))
    with pytest.raises(ValueError, match="OMP_NUM_THREADS"):
        train_run(config.train, config.data, out)
    assert not out.exists()


def test_torch_keeps_its_count_when_numba_has_fewer_threads(monkeypatch) -> None:
    import numba

    saved = torch.get_num_threads()
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 1)  # numba's pool: 1 thread
    try:
        assert set_threads(3) == 3
        assert torch.get_num_threads() == 3 and numba.get_num_threads() == 1
    finally:
        torch.set_num_threads(saved)


def test_the_device_reaches_the_networks_and_the_solver() -> None:
    cpu = Trainer(TrainConfig(), ["x"] * 3)
    assert cpu.solver.backend == "numba" and cpu.device == torch.device("cpu")
    elsewhere = Trainer(TrainConfig(), ["x"] * 3, device="meta")  # any non-CPU device
    assert elsewhere.solver.backend == "torch" and elsewhere.solver.device.type == "meta"
    assert all(p.device.type == "meta" for p in elsewhere.net.parameters())
    assert mppi_backend(torch.device("cuda", 1)) == "torch"
