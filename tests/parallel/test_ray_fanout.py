"""The Ray path gives what the sequential path gives: simulate's files byte for byte, the same
evaluation JSON, the same ingested samples; a worker's ValueError comes back as itself. One
local runtime serves every test (``ray_runtime``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from riskmap.experiments.generate import simulate_split
from riskmap.parallel import Fanout, FanoutConfig
from tests.fault.test_sigkill import assert_same_files

TWO = FanoutConfig(workers=2)

TIMING_KEYS = ("seconds", "ms_per_sample", "torch_threads")
"""Keys of an evaluation JSON that measure the machine, not the result."""


def _square(x: int) -> int:
    return x * x


def _refuse(x: int) -> int:
    raise ValueError(f"--thing {x} is not allowed")


def test_ray_map_keeps_the_order_and_a_workers_value_error_is_itself(ray_runtime: Any) -> None:
    with Fanout(TWO) as pool:
        assert list(pool.map(_square, range(7))) == [0, 1, 4, 9, 16, 25, 36]
        task = pool.submit(_refuse, 3)
        with pytest.raises(ValueError, match=r"^--thing 3 is not allowed$"):
            pool.result(task)
    assert ray_runtime.is_initialized()  # a runtime it did not start is left running


@pytest.fixture(scope="module")
def sequential_train(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sequential") / "train"
    simulate_split(root, "tiny", "train")
    return root


def test_simulate_with_two_workers_writes_the_same_files(
    ray_runtime: Any, sequential_train: Path, tmp_path: Path
) -> None:
    out = tmp_path / "train"
    report = simulate_split(out, "tiny", "train", fanout=TWO)
    assert report.samples_written > 3
    assert_same_files(sequential_train, out, "normalization.json", "simulate_report.json")
    assert not list(out.rglob(".tmp-*"))
    again = simulate_split(out, "tiny", "train", fanout=TWO)  # resumed: nothing left to write
    assert (again.samples_written, again.samples_skipped_existing) == (0, report.samples_written)
    assert_same_files(sequential_train, out, "normalization.json")


@pytest.fixture(scope="module")
def tiny_test(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("tiny") / "test"
    simulate_split(root, "tiny", "test")
    return root


def _without_timing(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_timing(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_without_timing(v) for v in value]
    return value


def test_evaluate_with_two_workers_writes_the_same_json(
    ray_runtime: Any, tiny_test: Path, tmp_path: Path
) -> None:
    from riskmap.experiments.evaluation import EvaluateRequest, evaluate_method
    from riskmap.mppi.config import MPPIConfig

    mppi = MPPIConfig.irl().with_(num_samples=64, iterations=2)
    written = []
    for workers in (1, 2):
        request = EvaluateRequest(
            data=tiny_test, method="oracle", out=tmp_path / f"w{workers}", mppi=mppi,
            batch_size=3, workers=workers,
        )  # fmt: skip
        written.append(json.loads(evaluate_method(request).path.read_text()))
    one, two = written
    assert one["n"] == two["n"] >= 4  # several batches, so the workers share them
    assert _without_timing(one) == _without_timing(two)


@pytest.fixture(scope="module")
def kitti_logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Path], list[str]]:
    """Two KITTI folders of simulated expert runs, and the ingest flags for them."""
    from riskmap.experiments.generate import SimulationConfig
    from riskmap.experiments.simlog import simulate_log, write_sim_kitti

    root = tmp_path_factory.mktemp("kitti")
    logs = []
    for seed in (0, 1):
        log = simulate_log(SimulationConfig.tiny(), seed=seed, max_steps=80)
        logs.append(write_sim_kitti(root / f"0{seed}", log))
    mount = SimulationConfig.tiny().lidar.mount_height_m
    return logs, ["--map-size", "40", "--horizon", "10", "--sensor-to-base", f"0,0,{mount},0,0,0"]


def test_ingest_with_two_workers_writes_the_same_files(
    ray_runtime: Any, kitti_logs: tuple[list[Path], list[str]], tmp_path: Path
) -> None:
    from riskmap.cli import main

    logs, flags = kitti_logs
    for workers in ("1", "2"):
        argv = ["ingest", *map(str, logs), "--out", str(tmp_path / workers), *flags]
        assert main([*argv, "--workers", workers]) == 0
    assert_same_files(tmp_path / "1", tmp_path / "2", "normalization.json")
    names = {p.name.split("-")[0] for p in (tmp_path / "2" / "samples").iterdir()}
    assert names == {"00", "01"}  # both logs' samples, one task each


def _pid_then_sleep(folder: str, index: int) -> int:
    """Write this worker's pid to ``folder/<index>.pid``, then sleep (until cancelled)."""
    import os
    import time

    pid = os.getpid()
    (Path(folder) / f"{index}.pid").write_text(str(pid))
    time.sleep(60.0)
    return pid


def test_tasks_cancelled_at_a_normal_exit_leave_their_workers_alive(
    ray_runtime: Any, tmp_path: Path
) -> None:
    import os
    import time

    with Fanout(TWO) as pool:
        for index in range(2):
            pool.submit(_pid_then_sleep, str(tmp_path), index)
        deadline = time.monotonic() + 60.0
        while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        pids = [int(p.read_text()) for p in sorted(tmp_path.glob("*.pid"))]
        assert len(pids) == 2  # both running
    time.sleep(1.0)  # a killed worker would be gone (or a zombie) by now
    for pid in pids:  # interrupted, not killed: a fresh worker would import riskmap again
        if not Path("/proc").is_dir():
            os.kill(pid, 0)  # raises ProcessLookupError for a killed worker
            continue
        stat = Path(f"/proc/{pid}/stat")
        assert stat.is_file() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
