"""`riskmap bench ddp`: training per-sample time, one process against N under torchrun (gloo).

Each repeat trains the same run twice from scratch, alternating: ``riskmap train`` in one
process and ``torchrun --nproc-per-node N`` (``python -m riskmap.cli train``), every process
with ``--threads 1``, for ``--epochs`` epochs; the time is the last epoch's ``ms_per_sample``
from the run's log (wall time of the epoch's steps per global sample; epoch 1 holds the numba
compile). Per process, the N-process run costs N x its ms_per_sample; the target is that cost
within ``TARGET_RATIO`` of one process's (the gloo all-reduce and the replayed forwards cheap).

The data: ``--data`` (e.g. the demo's training split), else a synthetic split of the paper's
shapes (12 x 160 x 160 features at 0.5 m, 75 expert states) written to a temporary folder. The
machine's 1-minute load is recorded before and after: on a shared machine it decides how much
of N processes' parallelism is there to be had.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from riskmap.io import write_json_atomic

TARGET_RATIO = 1.3
"""N processes' per-sample time x N within this of one process's (issue 15)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/ddp.json", help="JSON result path")
    parser.add_argument("--data", default=None, help="a training split (default: synthetic)")
    parser.add_argument("--processes", type=int, default=2, help="N, torchrun processes")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each, alternating")
    parser.add_argument("--epochs", type=int, default=2, help="epochs per run (last one timed)")
    parser.add_argument("--samples", type=int, default=24, help="synthetic training samples")
    parser.add_argument("--model", default="resnet_sigmoid", help="--model.kind")
    parser.add_argument("--members", type=int, default=16, help="--model.members")


def run(args: argparse.Namespace) -> int:
    import torch

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="riskmap-bench-ddp-") as scratch:
        data = Path(args.data) if args.data else _synthetic_split(Path(scratch), args.samples)
        times: dict[int, list[float]] = {1: [], args.processes: []}
        for repeat in range(max(int(args.repeats), 1)):
            for processes in (1, args.processes):
                out = Path(scratch) / f"run-{processes}-{repeat}"
                times[processes].append(_train(data, out, processes, args))
    one = statistics.median(times[1])
    many = statistics.median(times[args.processes])
    ratio = many * args.processes / one
    report: dict[str, Any] = {
        "benchmark": "ddp",
        "results": {
            "ms_per_sample_1_process": times[1],
            f"ms_per_sample_{args.processes}_processes": times[args.processes],
            "median_1_process_ms": one,
            f"median_{args.processes}_processes_ms": many,
            "per_process_ratio": ratio,
            "speedup": one / many,
        },
        "targets": {
            "per_process_ratio": {
                "target": TARGET_RATIO,
                "got": ratio,
                "met": ratio <= TARGET_RATIO,
            }
        },
        "settings": {
            "data": str(args.data) if args.data else f"synthetic ({args.samples} samples)",
            "model": args.model,
            "members": args.members,
            "epochs": args.epochs,
            "batch_size": 12,
            "threads_per_process": 1,
            "backend": "gloo",
        },
        "machine": {
            "cpus": os.cpu_count(),
            "torch": torch.__version__,
            "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
        },
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    print(f"1 process: {one:.1f} ms/sample (runs {', '.join(f'{t:.1f}' for t in times[1])})")
    print(
        f"{args.processes} processes: {many:.1f} ms/sample, x{args.processes} = "
        f"{many * args.processes:.1f} ms per process ({ratio:.2f}x one process; target "
        f"<= {TARGET_RATIO}, met: {ratio <= TARGET_RATIO})"
    )
    print(f"load (1 min): {load_before:.2f} before, {os.getloadavg()[0]:.2f} after")
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


def _train(data: Path, out: Path, processes: int, args: argparse.Namespace) -> float:
    """Train one run; returns its last epoch's ms_per_sample."""
    flags = ["train", "--data", str(data), "--out", str(out), "--threads", "1"]
    flags += ["--model.kind", args.model, "--model.members", str(args.members)]
    flags += ["--epochs", str(args.epochs), "--batch_size", "12", "--validation_samples", "2"]
    if processes == 1:
        command = [sys.executable, "-m", "riskmap.cli", *flags]
    else:
        command = [sys.executable, "-m", "torch.distributed.run", "--standalone"]
        command += [f"--nproc-per-node={processes}", "-m", "riskmap.cli", *flags]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
    lines = (out / "log.jsonl").read_text(encoding="utf-8").splitlines()
    return float(json.loads(lines[-1])["ms_per_sample"])


def _synthetic_split(root: Path, count: int) -> Path:
    """A training split of ``count`` samples of the paper's shapes (``bench.train``'s)."""
    import numpy as np

    from riskmap.bench.train import synthetic_samples
    from riskmap.data import DatasetWriter, Sample
    from riskmap.mapping.features import FEATURE_NAMES

    split = root / "train"
    writer = DatasetWriter(split, "train", {"bench": "ddp"}, dt_s=0.1, horizon_steps=75)
    for i, item in enumerate(synthetic_samples(count)):
        expert = item.expert.numpy()
        sample = Sample(
            sample_id=f"b{i:04d}",
            features=item.features.numpy(),
            feature_names=FEATURE_NAMES,
            grid=item.grid,
            expert=expert,
            pose=np.array([expert[0, 0], expert[0, 1], 0.0, expert[0, 2]]),
            source="bench:ddp",
            time_s=float(i),
        )
        writer.write(sample)
    writer.finalize()
    return split
