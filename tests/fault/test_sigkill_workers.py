"""Fault injection with workers: a `simulate --workers 2` killed (SIGKILL) at a seeded point,
rerun with 2 workers, ends with the files of an uninterrupted sequential run (samples, truth,
normalization). The kill machinery is ``test_sigkill``'s."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from riskmap.experiments.generate import simulate_split
from tests.fault.test_sigkill import SEED, assert_same_files, n_files, riskmap_killed, riskmap_run


@pytest.mark.slow
def test_a_killed_two_worker_simulate_resumes_to_the_same_files(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    reference = tmp_path / "reference"
    simulate_split(reference, "tiny", "train")
    total = n_files(reference / "samples")
    rng = random.Random(f"{SEED}-workers")
    out = tmp_path / "train"
    args = ["simulate", "--out", str(out), "--preset", "tiny", "--workers", "2"]
    k = rng.randint(1, total - 4)  # k samples written, then 0-0.1 s more
    riskmap_killed(args, lambda: n_files(out / "samples") >= k, rng.uniform(0.0, 0.1))
    assert n_files(out / "samples") < total
    riskmap_run(args)
    assert_same_files(reference, out, "normalization.json")
    assert not list(out.rglob(".tmp-*"))
