"""Device check: the torch MPPI backend's irl solve and one training epoch on a GPU, as JSON.

One short command on a machine with CUDA (a few minutes, most of it making the demo data):

    python benchmarks/gpu_check.py               # --device cuda -> benchmarks/gpu_check.json
    python benchmarks/gpu_check.py --data runs/demo/data/train --cpu-baseline
    python benchmarks/gpu_check.py --device cpu --samples 64 --horizon 10 ...   # smoke test

What it times (each after warm-up calls, synchronising the device before each clock read):

- the irl solve (``MPPIConfig.irl``: K 2048, T 75, 10 iterations) of ``riskmap bench mppi``'s
  problem with ``MPPI(config, backend="torch", device=...)``, inputs already on the device, at
  B = 1 and B = ``--batch`` (16), with the plan's quality and, at B = 1, the numba backend's plan
  on the CPU for comparison (same seed and noise: their final distances to the goal should agree);
- one training epoch: ``riskmap train --epochs 1 --device DEVICE`` on ``--data`` (else on a demo
  split made here by ``riskmap simulate --preset demo``), read back from the run's ``log.jsonl``
  (ms per sample of the training steps) and its wall time; ``--cpu-baseline`` also trains the
  same epoch without ``--device`` (the CPU default) for the speed-up.

Targets (issue 15): irl solve <= 5 ms at B = 1 and <= 0.5 ms per problem at B = 16; training
>= 10x the CPU's samples per second. Without CUDA, ``--device cuda`` exits 2 with a message.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TARGET_IRL_B1_MS = 5.0
"""Target [ms] of one irl solve at B = 1 on one GPU."""
TARGET_IRL_BATCH_MS_PER_PROBLEM = 0.5
"""Target [ms] per problem of the irl solve at B = 16 on one GPU."""
TARGET_TRAIN_SPEEDUP = 10.0
"""Target ratio of the GPU's training samples per second to the CPU's."""
DEMO_TRAIN_ARGS = "--model resnet_sigmoid --ensemble 16"
"""The demo's training settings (``experiments/pipeline.py``: resnet_sigmoid, 16 members)."""
SEED = 0


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="gpu_check", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--device", default="cuda", help="torch device (default: cuda)")
    parser.add_argument("--out", default="benchmarks/gpu_check.json", help="JSON result path")
    parser.add_argument("--repeats", type=int, default=20, help="timed solves per batch size")
    parser.add_argument("--samples", type=int, default=2048, help="MPPI K (irl preset: 2048)")
    parser.add_argument("--horizon", type=int, default=75, help="MPPI T (irl preset: 75)")
    parser.add_argument("--iterations", type=int, default=10, help="MPPI iterations (irl: 10)")
    parser.add_argument("--batch", type=int, default=16, help="B of the batched solve")
    parser.add_argument("--data", default=None, help="a training split; default: make one")
    parser.add_argument("--data-preset", default="demo", help="simulate preset of that split")
    parser.add_argument(
        "--driving-s", type=float, default=None, help="driving time of the split made [s]"
    )
    parser.add_argument(
        "--train-args", default=DEMO_TRAIN_ARGS, help=f"riskmap train flags ({DEMO_TRAIN_ARGS!r})"
    )
    parser.add_argument("--skip-train", action="store_true", help="time the solves only")
    parser.add_argument(
        "--cpu-baseline", action="store_true", help="also train the epoch on the CPU"
    )
    args = parser.parse_args(argv)
    for name in ("repeats", "samples", "horizon", "iterations", "batch"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    try:
        device = torch.device(args.device)
    except RuntimeError as error:
        message = f"gpu_check: --device {args.device!r} is not a torch device ({error})"
        print(message, file=sys.stderr)
        return 2
    if device.type == "cuda" and not torch.cuda.is_available():
        print(
            f"gpu_check: --device {args.device} needs CUDA, but this machine has none "
            f"(torch {torch.__version__}, built for CUDA {torch.version.cuda}); run it on a GPU "
            f"machine, or pass --device cpu for a smoke test",
            file=sys.stderr,
        )
        return 2
    load_before = os.getloadavg()
    from riskmap.mppi import MPPIConfig

    # the paper's solve (the route guide's Dijkstra would run on the host)
    config = MPPIConfig.irl().with_(
        route_guide=False,
        num_samples=args.samples,
        horizon=args.horizon,
        iterations=args.iterations,
    )
    results: dict[str, Any] = {
        "irl_b1": time_solves(config, device, 1, args.repeats),
        f"irl_b{args.batch}": time_solves(config, device, args.batch, max(args.repeats // 2, 2)),
    }
    results["irl_b1"]["numba_cpu_final_distance_m"] = numba_final_distance(config)
    if not args.skip_train:
        with tempfile.TemporaryDirectory(prefix="gpu_check_") as scratch:
            data = args.data or make_data(Path(scratch), args.data_preset, args.driving_s)
            extra = shlex.split(args.train_args)
            results["train_epoch"] = time_epoch(data, Path(scratch) / "run", device, extra)
            if args.cpu_baseline:
                results["train_epoch_cpu"] = time_epoch(data, Path(scratch) / "cpu", None, extra)
    report = {
        "benchmark": "gpu_check",
        "results": results,
        "targets": targets(results, args.batch),
        "device": device_info(device),
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "load_average_1min": {"before": load_before[0], "after": os.getloadavg()[0]},
        },
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    for name, entry in results.items():
        print(f"{name:<16} {json.dumps({k: v for k, v in entry.items() if k != 'wall_s'})}")
    for name, target in report["targets"].items():
        print(f"target {name}: {target}")
    print(f"device: {report['device']['name']}; wrote {out}")
    return 0


def time_solves(config: Any, device: Any, B: int, repeats: int) -> dict[str, Any]:
    """Wall times [ms] of ``repeats`` torch-backend solves of B problems (after 3 warm-ups)."""
    import numpy as np
    import torch

    from riskmap.bench.mppi import benchmark_problem
    from riskmap.mppi import MPPI

    problem = benchmark_problem(B)
    inputs = {
        "x0": torch.as_tensor(problem["x0"], device=device),
        "goal": torch.as_tensor(problem["goal"], device=device),
        "costmap": torch.as_tensor(problem["costmap"], dtype=torch.float32, device=device),
        "grid": problem["grid"],
    }
    solver = MPPI(config, backend="torch", device=device, seed=SEED)
    solution = None
    times = []
    for i in range(3 + repeats):
        synchronize(device)
        start = time.perf_counter()
        solution = solver.solve(**inputs)
        synchronize(device)
        if i >= 3:
            times.append((time.perf_counter() - start) * 1e3)
    assert solution is not None
    final = torch.linalg.vector_norm(
        solution.trajectory[:, -1, :2].cpu() - torch.as_tensor(problem["goal"]), dim=1
    )
    entry = summary(times)
    entry.update(
        {
            "median_ms_per_problem": entry["median_ms"] / B,
            "B": B,
            "K": config.num_samples,
            "T": config.horizon,
            "iterations": config.iterations,
            "final_distance_m": float(final.mean()),
            "mean_cost": float(solution.costs.mean()),
            "ess": float(solution.ess.mean()),
            "gpu_memory_peak_mb": peak_memory_mb(device),
        }
    )
    assert np.isfinite(entry["final_distance_m"])
    return entry


def numba_final_distance(config: Any) -> float:
    """The numba backend's final distance to the goal [m] on the B = 1 problem (CPU)."""
    import numpy as np

    from riskmap.bench.mppi import benchmark_problem
    from riskmap.mppi import MPPI

    problem = benchmark_problem(1)
    solution = MPPI(config, backend="numba", seed=SEED).solve(**problem)
    return float(np.linalg.norm(solution.trajectory[0, -1, :2] - problem["goal"][0]))


def make_data(root: Path, preset: str, driving_s: float | None) -> str:
    """A training split made by ``riskmap simulate`` under root; returns its folder."""
    from riskmap.cli import main as cli

    out = root / "train"
    argv = ["simulate", "--out", str(out), "--preset", preset, "--seed", str(SEED)]
    if driving_s is not None:
        argv += ["--driving-s", str(driving_s)]
    start = time.perf_counter()
    if cli(argv) != 0:
        raise SystemExit(f"gpu_check: riskmap {' '.join(argv)} failed")
    print(f"made {out} in {time.perf_counter() - start:.0f} s")
    return str(out)


def time_epoch(data: str, run: Path, device: Any, extra: list[str]) -> dict[str, Any]:
    """One epoch of ``riskmap train`` (with ``--device`` unless device is None): its log entry."""
    from riskmap.cli import main as cli

    argv = ["train", "--data", data, "--out", str(run), "--epochs", "1", *extra]
    if device is not None and device.type != "cpu":
        argv += ["--device", str(device)]
    start = time.perf_counter()
    code = cli(argv)
    wall = time.perf_counter() - start
    if code != 0:
        return {"error": f"riskmap {' '.join(argv)} exited {code} (see its message above)"}
    entry = json.loads((run / "log.jsonl").read_text().splitlines()[-1])
    ms = float(entry["ms_per_sample"])
    return {
        "ms_per_sample": ms,
        "samples_per_s": 1e3 / ms,
        "command_wall_s": wall,
        "mismatch": entry.get("mismatch"),
        "ess": entry.get("ess"),
        "argv": argv[5:],
    }


def targets(results: dict[str, Any], batch: int) -> dict[str, Any]:
    b1 = results["irl_b1"]["median_ms"]
    per_problem = results[f"irl_b{batch}"]["median_ms_per_problem"]
    found = {
        "irl_b1_ms": {"target": TARGET_IRL_B1_MS, "got": b1, "met": b1 <= TARGET_IRL_B1_MS},
        f"irl_b{batch}_ms_per_problem": {
            "target": TARGET_IRL_BATCH_MS_PER_PROBLEM,
            "got": per_problem,
            "met": per_problem <= TARGET_IRL_BATCH_MS_PER_PROBLEM,
        },
    }
    gpu, cpu = results.get("train_epoch", {}), results.get("train_epoch_cpu", {})
    if "samples_per_s" in gpu and "samples_per_s" in cpu:
        ratio = gpu["samples_per_s"] / cpu["samples_per_s"]
        found["train_speedup_over_cpu"] = {
            "target": TARGET_TRAIN_SPEEDUP,
            "got": ratio,
            "met": ratio >= TARGET_TRAIN_SPEEDUP,
        }
    return found


def summary(times_ms: list[float]) -> dict[str, Any]:
    return {
        "median_ms": statistics.median(times_ms),
        "min_ms": min(times_ms),
        "max_ms": max(times_ms),
        "repeats": len(times_ms),
    }


def synchronize(device: Any) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def peak_memory_mb(device: Any) -> float | None:
    import torch

    if device.type != "cuda":
        return None
    return float(torch.cuda.max_memory_allocated(device)) / 2**20


def device_info(device: Any) -> dict[str, Any]:
    import torch

    info: dict[str, Any] = {
        "requested": str(device),
        "torch": torch.__version__,
        "cuda": torch.version.cuda,
    }
    if device.type == "cuda":
        properties = torch.cuda.get_device_properties(device)
        info.update(
            {
                "name": torch.cuda.get_device_name(device),
                "memory_gb": properties.total_memory / 2**30,
                "capability": f"{properties.major}.{properties.minor}",
            }
        )
    else:
        info["name"] = platform.processor() or platform.machine()
    return info


if __name__ == "__main__":
    raise SystemExit(main())
