"""The pipeline's stretch on two Ray workers: a step waits for what it needs; a reduced tiny plan
gives the same results as in one process (wall-clock fields aside); a pipeline killed in the
middle of its stretch resumes, keeping the steps it finished."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest

import riskmap
from riskmap.experiments.pipeline import ModelTraining, PipelinePlan, run_pipeline
from riskmap.experiments.steps import Step, printed, run_steps
from riskmap.parallel import Fanout, FanoutConfig
from tests.experiments.test_pipeline_fanout import RecordingEdge
from tests.fault.test_sigkill import assert_same_files, assert_same_weights

TWO = FanoutConfig(workers=2)

CLOCK_KEYS = (
    "seconds", "ms_per_sample", "seconds_per_sample", "std_s", "torch_threads", "real_time_factor",
)  # fmt: skip
"""Keys that measure the machine, not the result (``stage_wall_s`` too: any key with "wall")."""


def _write_after(path: Path, text: str, delay_s: float) -> None:
    time.sleep(delay_s)
    path.write_text(text)


def _copy_of(source: Path, target: Path) -> None:
    target.write_text(source.read_text() + " seen")


def test_a_step_of_a_stretch_starts_only_once_what_it_needs_is_made(
    ray_runtime: Any, tmp_path: Path
) -> None:
    made, copy, other = tmp_path / "made.txt", tmp_path / "copy.txt", tmp_path / "other.txt"
    steps = [
        Step(("make",), lambda: _write_after(made, "run", 1.5), independent=True, makes=made),
        # without ``needs`` it would start at once on the second worker and find no file
        Step(("read",), lambda: _copy_of(made, copy), independent=True, needs=(made,)),
        Step(("other",), lambda: _write_after(other, "x", 0.0), independent=True),
        Step(("say",), lambda: printed(print, "in a worker"), independent=True, shows=True),
    ]
    edge = RecordingEdge()
    with Fanout(TWO) as pool:
        run_steps(steps, pool, edge)
    assert copy.read_text() == "run seen" and other.read_text() == "x"
    assert [name for name, _ in edge.announced] == ["make", "read", "other", "say"]
    assert edge.shown == ["in a worker\n"]  # printed there, shown here


REDUCED = PipelinePlan(
    data_preset="tiny",
    val_driving_s=8.0,
    models=("linear",),
    train_seeds=(0,),
    training={"linear": ModelTraining(epochs=1, ensemble=2, learning_rate=1e-2)},
    vi_model="linear",
    vi_epochs=1,
    vi_samples=4,
    nav_preset="tiny",
    nav_model="linear",
    course_seeds=(1,),
    nav_nus=(0.0,),
    sighted_expert=True,
    cost_per_metre=True,
)
"""The tiny plan cut down: one approximator (linear, E 2, 1 epoch), value iteration on 4
samples, one course driven by the four controls and the learned run at nu 0."""


def _results(value: Any, root: Path) -> Any:
    """value without its clock fields, the experiment folder ``root`` in its paths as ROOT."""
    if isinstance(value, dict):
        kept = {k: v for k, v in value.items() if k not in CLOCK_KEYS and "wall" not in k}
        return {k: _results(v, root) for k, v in kept.items()}
    if isinstance(value, list):
        return [_results(v, root) for v in value]
    return value.replace(str(root), "ROOT") if isinstance(value, str) else value


def _json(root: Path, name: Path) -> Any:
    return _results(json.loads((root / name).read_text()), root)


def _result_files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*.json") if "data" not in p.parts)


@pytest.mark.slow
def test_a_reduced_plan_on_two_workers_gives_what_one_process_gives(
    ray_runtime: Any, tmp_path: Path
) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    run_pipeline(REDUCED, one, RecordingEdge())
    shutil.copytree(one / "data", two / "data")  # simulate is tested apart; here it resumes
    run_pipeline(REDUCED, two, RecordingEdge(), TWO)
    for split in ("train", "test", "val"):
        assert_same_files(one / "data" / split, two / "data" / split)
    for run in ("linear", "linear_vi"):
        checkpoint = Path("runs") / run / "checkpoint.pt"
        assert_same_weights(one / checkpoint, two / checkpoint)
    logs = [
        [_results(json.loads(line), p) for line in (p / "runs/linear/log.jsonl").open()]
        for p in (one, two)
    ]
    assert logs[0] == logs[1] and len(logs[0]) == 1
    names = _result_files(one)
    assert names == _result_files(two)
    assert len([p for p in names if p.name.startswith("nav_") and "tables" not in p.parts]) == 5
    assert len([p for p in names if p.name.startswith("eval_")]) == 6  # 5 baselines, linear
    assert Path("tables/nav_table.json") in names and Path("tables/table.json") in names
    for name in names:
        assert _json(one, name) == _json(two, name), name


KILLED = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from riskmap.experiments.steps import Step, printed, run_steps
    from riskmap.io import write_text_atomic
    from riskmap.parallel import Fanout, FanoutConfig

    out = Path(sys.argv[1])

    def work(name, needs=()):
        def call():
            for need in needs:  # what it reads was made
                assert (out / f"{need}.done").exists(), need
            with (out / "calls.log").open("a") as log:
                log.write(name + "\\n")
            time.sleep(0.6)
            write_text_atomic(out / f"{name}.done", name)
        return call

    class Edge:
        def announce(self, step, kept):
            pass

    steps = [Step(("first",), lambda: None)]
    for i in range(8):
        needs = ("s0",) if i in (5, 7) else ()
        steps.append(Step(
            (f"s{i}",), work(f"s{i}", needs), out / f"s{i}.done", independent=True,
            makes=out / f"s{i}.done", needs=tuple(out / f"{n}.done" for n in needs),
        ))
    steps.append(Step(("last",), lambda: write_text_atomic(out / "last.done", "last")))
    with Fanout(FanoutConfig(workers=2)) as pool:
        run_steps(steps, pool, Edge())
    """
)
"""A pipeline of one stretch of 8 steps (two of them needing the first), each writing its
result atomically after a short computation; run as ``run_pipeline`` runs a plan."""


def _killed_run(out: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(Path(riskmap.__file__).parents[1])}
    return subprocess.Popen(
        [sys.executable, "-c", KILLED, str(out)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


@pytest.mark.slow
def test_a_pipeline_killed_in_its_stretch_resumes_keeping_the_finished_steps(
    tmp_path: Path,
) -> None:
    proc = _killed_run(tmp_path)
    deadline = time.monotonic() + 120.0
    while len(list(tmp_path.glob("s*.done"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and the workers it started
    proc.wait()
    finished = {p.stem for p in tmp_path.glob("s*.done")}
    assert 3 <= len(finished) < 8, finished
    assert not (tmp_path / "last.done").exists()
    assert _killed_run(tmp_path).wait(timeout=180) == 0
    assert {p.stem for p in tmp_path.glob("*.done")} == {f"s{i}" for i in range(8)} | {"last"}
    calls = (tmp_path / "calls.log").read_text().split()
    for name in finished:
        assert calls.count(name) == 1, name  # kept, not run again
    assert set(calls) == {f"s{i}" for i in range(8)}
