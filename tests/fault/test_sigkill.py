"""Fault injection: SIGKILL at seeded random points of simulate, train, ingest and a reduced
pipeline, then rerun: the result is identical to an uninterrupted run's.

Every run is a subprocess with one numba and torch thread (the map's moment sums are bitwise
reproducible at a fixed thread count), so the reference and the killed-then-resumed run differ
only by the kill. A kill point is a trigger (a file the command writes appears) plus a seeded
random delay; the test asserts the process was really killed before it finished.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

import riskmap
from riskmap.costmaps.checkpoint import load_checkpoint

SEED = 19
"""Seed of the kill points (issue 19)."""
CLI = [
    sys.executable,
    "-c",
    "import sys; from riskmap.cli import main; sys.exit(main(sys.argv[1:]))",
]
SRC = str(Path(riskmap.__file__).resolve().parents[1])
ENV = os.environ | {
    "PYTHONPATH": os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")]),
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
TIMEOUT_S = 300


def riskmap_run(args: list[str]) -> None:
    """Run `riskmap ARGS` to completion (exit 0 required)."""
    done = subprocess.run(
        [*CLI, *args], env=ENV, capture_output=True, text=True, timeout=TIMEOUT_S, check=False
    )
    assert done.returncode == 0, f"riskmap {' '.join(args)} failed:\n{done.stderr[-3000:]}"


def riskmap_killed(args: list[str], trigger: Callable[[], bool], delay_s: float) -> None:
    """Start `riskmap ARGS`, SIGKILL it ``delay_s`` after ``trigger()`` first holds."""
    proc = subprocess.Popen(
        [*CLI, *args], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + TIMEOUT_S
    try:
        while proc.poll() is None and not trigger() and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(delay_s)
        finished = proc.poll() is not None
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert not finished, f"riskmap {' '.join(args)} finished before the kill: move the kill point"


def n_files(folder: Path, suffix: str = ".npz") -> int:
    return sum(1 for p in folder.glob(f"*{suffix}") if not p.name.startswith("."))


def assert_same_files(a: Path, b: Path, *names: str) -> None:
    """The split folders a and b hold byte-identical samples, truth and named files."""
    for sub in ("samples", "truth"):
        files_a = sorted(p.name for p in (a / sub).glob("*") if p.is_file())
        files_b = sorted(p.name for p in (b / sub).glob("*") if p.is_file())
        if sub == "samples" or files_a:
            assert files_a and files_a == files_b, f"{sub}: {files_a} vs {files_b}"
        for name in files_a:
            assert (a / sub / name).read_bytes() == (b / sub / name).read_bytes(), name
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def assert_same_weights(a: Path, b: Path) -> None:
    net_a, net_b = load_checkpoint(a)["net"], load_checkpoint(b)["net"]
    assert net_a.keys() == net_b.keys()
    for key in net_a:
        torch.testing.assert_close(net_a[key], net_b[key], rtol=0, atol=0, msg=key)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted `simulate --preset tiny` training split."""
    root = tmp_path_factory.mktemp("reference") / "train"
    riskmap_run(["simulate", "--out", str(root), "--preset", "tiny"])
    return root


@pytest.mark.slow
def test_simulate_killed_and_rerun_writes_the_same_bytes(reference: Path, tmp_path: Path) -> None:
    rng = random.Random(SEED)
    total = n_files(reference / "samples")
    out = tmp_path / "train"
    args = ["simulate", "--out", str(out), "--preset", "tiny"]
    k = rng.randint(1, total - 4)  # a seeded point: k samples written, then 0-0.1 s more
    riskmap_killed(args, lambda: n_files(out / "samples") >= k, rng.uniform(0.0, 0.1))
    riskmap_run(args)
    assert_same_files(reference, out, "normalization.json")
    assert not list(out.rglob(".tmp-*"))


@pytest.mark.slow
@pytest.mark.parametrize("phase", ["epoch 1", "epoch 2"])
def test_train_killed_and_resumed_gives_the_same_weights(
    reference: Path, tmp_path_factory: pytest.TempPathFactory, phase: str
) -> None:
    base = tmp_path_factory.getbasetemp()
    common = ["train", "--data", str(reference), "--model", "linear", "--ensemble", "2"]
    common += ["--epochs", "2"]
    straight = base / "train-straight"
    if not (straight / "checkpoint.pt").exists():
        riskmap_run([*common, "--out", str(straight)])
    rng = random.Random(f"{SEED}-{phase}")
    run = base / f"train-killed-{phase.replace(' ', '')}"
    if phase == "epoch 1":  # after the run folder is set up, within the first epoch (~3 s)
        trigger, delay = (lambda: (run / "config.yaml").exists()), rng.uniform(0.0, 2.0)
    else:  # after the first epoch's checkpoint and log line
        trigger, delay = (lambda: (run / "log.jsonl").exists()), rng.uniform(0.0, 1.0)
    riskmap_killed([*common, "--out", str(run)], trigger, delay)
    riskmap_run([*common, "--out", str(run), "--resume"])
    assert_same_weights(straight / "checkpoint.pt", run / "checkpoint.pt")
    epochs = [line.split(",")[0] for line in (run / "log.jsonl").read_text().splitlines()]
    assert epochs == ['{"epoch": 1', '{"epoch": 2']


@pytest.fixture(scope="module")
def kitti(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """A KITTI folder of one whole simulated expert run, and the ingest flags for it."""
    from riskmap.experiments.generate import SimulationConfig
    from riskmap.experiments.simlog import simulate_log, write_sim_kitti

    log = simulate_log(SimulationConfig.tiny(), seed=0)
    root = write_sim_kitti(tmp_path_factory.mktemp("kitti") / "00", log)
    mount = log.config.lidar.mount_height_m
    flags = ["--map-size", "40", "--horizon", "10"]  # short windows: more samples per run
    return root, [*flags, "--sensor-to-base", f"0,0,{mount},0,0,0"]


@pytest.mark.slow
def test_ingest_killed_and_rerun_writes_the_same_bytes(
    kitti: tuple[Path, list[str]], tmp_path: Path
) -> None:
    root, flags = kitti
    riskmap_run(["ingest", str(root), "--out", str(tmp_path / "straight"), *flags])
    total = n_files(tmp_path / "straight" / "samples")
    assert total >= 3
    rng = random.Random(SEED)
    out = tmp_path / "killed"
    args = ["ingest", str(root), "--out", str(out), *flags]
    k = rng.randint(1, total - 2)
    riskmap_killed(args, lambda: n_files(out / "samples") >= k, rng.uniform(0.0, 0.05))
    riskmap_run(args)
    assert_same_files(tmp_path / "straight", out, "normalization.json")


PIPELINE = """
import sys
from pathlib import Path

from riskmap.cli import main
from riskmap.experiments.pipeline import ModelTraining, PipelinePlan, pipeline_steps

plan = PipelinePlan(
    data_preset="tiny", val_driving_s=8.0, models=("linear",), train_seeds=(0,),
    training={"linear": ModelTraining(epochs=1, ensemble=2)},
    vi_model="linear", vi_epochs=1, nav_preset="tiny", nav_model="linear", course_seeds=(1,),
)
for step in pipeline_steps(plan, Path(sys.argv[1])):
    if step[0] in ("simulate", "train", "evaluate") and "vi" not in step and "--method" not in step:
        if main(step) != 0:
            sys.exit(1)
"""
"""The pipeline reduced to its resumable stages (``riskmap.experiments.pipeline``'s steps: both
simulate splits, train with --resume, evaluate), run as ``run_pipeline`` runs them: in one
process."""


def pipeline_run(out: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-c", PIPELINE, str(out)],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip


@pytest.mark.slow
def test_reduced_pipeline_killed_and_rerun_gives_the_same_results(tmp_path: Path) -> None:
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    start = time.monotonic()
    assert pipeline_run(straight).wait(timeout=TIMEOUT_S) == 0
    duration = time.monotonic() - start
    fraction = random.Random(SEED).uniform(0.3, 0.9)  # a seeded point of the whole pipeline
    proc = pipeline_run(killed)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=fraction * duration)
    assert proc.poll() is None, "the pipeline finished before the kill"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert pipeline_run(killed).wait(timeout=TIMEOUT_S) == 0
    for split in ("train", "test"):
        assert_same_files(straight / "data" / split, killed / "data" / split)
    assert_same_files(straight / "data" / "train", killed / "data" / "train", "normalization.json")
    run = Path("runs") / "linear"
    assert_same_weights(straight / run / "checkpoint.pt", killed / run / "checkpoint.pt")
    evaluations = [
        json.loads((p / run / "eval_learned_nu0.json").read_text()) for p in (straight, killed)
    ]
    assert evaluations[0]["per_sample"] == evaluations[1]["per_sample"]
    assert evaluations[0]["mean"] == evaluations[1]["mean"]
