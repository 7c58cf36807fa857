"""Issue 18, training per sample: an in-process A/B of ``Trainer.train_step`` (resnet_sigmoid,
E 16, batch 12, ``riskmap bench train``'s samples). "before": ``F.dropout`` and the route guide's
whole-grid corridor (the tests' reference); "now": this tree. Steps alternate (ABBA), so load
drift on the shared machine hits both alike; CPU ms per sample (``time.process_time``).

Run from the repository root: ``PYTHONPATH=src python benchmarks/train_ab.py THREADS ROUNDS
[OUT.json]``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository: tests.mppi

from tests.mppi.test_guide import _corridor_price_over_every_cell

import riskmap.mppi.guide as guide
from riskmap.bench import machine
from riskmap.bench.train import STAGES, WITHIN_MPPI, _timed_stages, synthetic_samples
from riskmap.costmaps import networks
from riskmap.costmaps.dropout import dropout
from riskmap.costmaps.networks import CostmapNetConfig
from riskmap.irl.trainer import TrainConfig, Trainer

NEW_CORRIDOR = guide.corridor_price


def _old_corridor(per_metre: Any, grid: Any, a: Any, b: Any, limit: float = math.inf) -> float:
    price = _corridor_price_over_every_cell(per_metre, grid, a, b)
    return price if price <= limit else math.inf


def _mode(name: str) -> None:
    networks.dropout = F.dropout if name == "before" else dropout  # type: ignore[assignment]
    guide.corridor_price = _old_corridor if name == "before" else NEW_CORRIDOR


def main(threads: int, rounds: int) -> dict[str, Any]:
    numba.set_num_threads(threads)
    torch.set_num_threads(threads)
    samples = synthetic_samples(12)
    trainer = Trainer(
        TrainConfig(model=CostmapNetConfig(kind="resnet_sigmoid")), [str(i) for i in range(12)]
    )
    trainer.fit_novelty(samples)
    members = np.arange(12) % 16
    seeds = iter(range(1, 100_000))
    times: dict[str, list[tuple[float, float]]] = {"before": [], "now": []}
    stages: dict[str, list[dict[str, float]]] = {"before": [], "now": []}
    loads = []
    spent = {name: [0.0, 0.0] for name in STAGES + WITHIN_MPPI}
    with _timed_stages(trainer, spent):
        for name in ("before", "now"):  # warm-up
            _mode(name)
            trainer.train_step(samples, members, mppi_seed=next(seeds))
        for r in range(rounds):
            for name in ("before", "now") if r % 2 == 0 else ("now", "before"):
                _mode(name)
                for total in spent.values():
                    total[:] = [0.0, 0.0]
                cpu, wall = time.process_time(), time.perf_counter()
                trainer.train_step(samples, members, mppi_seed=next(seeds))
                cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
                times[name].append((cpu * 1e3 / 12, wall * 1e3 / 12))
                stages[name].append({k: v[1] * 1e3 / 12 for k, v in spent.items()})
                loads.append(os.getloadavg()[0])
    _mode("now")
    out: dict[str, Any] = {"benchmark": "train_ab", "threads": threads, "steps_each": rounds}
    for name, rows in times.items():
        cpu_ms = [c for c, _ in rows]
        out[name] = {
            "cpu_median_ms_per_sample": float(np.median(cpu_ms)),
            "cpu_min_ms_per_sample": min(cpu_ms),
            "cpu_max_ms_per_sample": max(cpu_ms),
            "wall_median_ms_per_sample": float(np.median([w for _, w in rows])),
            "stages_cpu_median_ms_per_sample": {
                k: float(np.median([s[k] for s in stages[name]])) for k in stages[name][0]
            },
        }
    out["machine"] = machine(threads)
    out["machine"]["load_average_1min"] = {"min": min(loads), "max": max(loads)}
    return out


if __name__ == "__main__":
    report = main(int(sys.argv[1]), int(sys.argv[2]))
    text = json.dumps(report, indent=1)
    print(text)
    if len(sys.argv) > 3:
        Path(sys.argv[3]).write_text(text + "\n")
