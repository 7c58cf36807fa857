"""`riskmap bench fanout`: 1 worker against N on Ray, for simulate and for closed-loop drives.

Simulate: a training split of ``--preset`` with ``--driving-s`` seconds of driving, written to
a fresh folder each repeat; throughput in samples per second. Drives: ``--courses`` course
seeds driven by the zero costmap on ``--nav-preset`` (``navigate_courses``), each repeat to a
fresh folder; throughput in drives per second. The N-worker runs use one local Ray runtime
started before them (its start-up is timed apart, as the pipeline starts one for all its steps);
each path first runs once untimed (numba compiles, workers import riskmap). The 1-worker path
runs in this process on ``--threads`` threads (default: every core), each of the N workers on
``cores // N``. The files of both paths are checked identical. The JSON has the median, min
and max per path, the speed-up of the medians, the machine, its thread counts and its 1-minute
load before and after (this machine is shared: a speed-up under load is a lower bound).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from riskmap.io import write_json_atomic

TARGET_SPEEDUP = 1.7
"""Target: 2 workers on a 2-core machine give at least this times the 1-worker throughput."""
COURSES = (1, 5, 7, 9)
"""Course seeds of the drives (odd, routable on the tiny and demo courses)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/fanout.json", help="JSON result path")
    parser.add_argument("--workers", type=int, default=2, help="workers N of the Ray path")
    parser.add_argument("--preset", default="demo", help="simulate preset")
    parser.add_argument("--driving_s", type=float, default=120.0, help="driving per split [s]")
    parser.add_argument("--nav_preset", default="tiny", help="navigate preset of the drives")
    parser.add_argument("--courses", type=int, nargs="+", default=list(COURSES), help="seeds")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per path")
    parser.add_argument("--threads", type=int, default=0, help="1-worker threads (0: cores)")
    parser.add_argument("--skip", default="", help="'simulate' or 'drives' to leave one out")


def run(args: argparse.Namespace) -> int:
    import numba
    import torch

    from riskmap.parallel import Fanout, FanoutConfig, check_workers, usable_cores, worker_threads

    check_workers(args.workers)
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    cores = usable_cores()
    threads = args.threads or cores
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    torch.set_num_threads(threads)
    load_before = os.getloadavg()[0]
    scratch = Path(tempfile.mkdtemp(prefix="riskmap-bench-fanout-"))
    report: dict[str, Any] = {"benchmark": "fanout", "workers": args.workers}
    try:
        start = time.perf_counter()
        with Fanout(FanoutConfig(workers=args.workers)) as pool:
            report["ray_start_s"] = time.perf_counter() - start
            stages = {"simulate": _simulate_stage(args), "drives": _drive_stage(args)}
            for name, (unit, count, work, compare) in stages.items():
                if name == args.skip:
                    continue
                report[name] = _compare(
                    scratch / name, unit, count, work, compare, args.repeats, pool
                )
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    report["target_speedup"] = TARGET_SPEEDUP
    report["machine"] = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "cpu_count": cores,
        "threads_one_worker": threads,
        "threads_per_worker": worker_threads(args.workers),
        "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
    }
    for name in ("simulate", "drives"):
        if name in report:
            r = report[name]
            print(
                f"{name}: 1 worker {r['one']['per_s']['median']:.3g} {r['unit']}/s, "
                f"{args.workers} workers {r['many']['per_s']['median']:.3g} {r['unit']}/s: "
                f"{r['speedup']:.2f}x (target {TARGET_SPEEDUP}x; load "
                f"{load_before:.1f} -> {os.getloadavg()[0]:.1f})"
            )
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


Work = Callable[[Path, Any], None]


def _simulate_stage(args: argparse.Namespace) -> tuple[str, Callable[[Path], int], Work, Any]:
    from riskmap.experiments.generate import simulate_split

    def work(out: Path, pool: Any) -> None:
        fanout = pool.config if pool is not None else None
        simulate_split(out, args.preset, "train", driving_s=args.driving_s, fanout=fanout)

    def count(out: Path) -> int:
        return sum(1 for p in (out / "samples").iterdir() if not p.name.startswith("."))

    return "samples", count, work, _same_split


def _drive_stage(args: argparse.Namespace) -> tuple[str, Callable[[Path], int], Work, Any]:
    from riskmap.experiments.navigation import NavigateRequest, navigate_courses

    def work(out: Path, pool: Any) -> None:
        request = NavigateRequest(method="zero", preset=args.nav_preset, out=out)
        fanout = pool.config if pool is not None else None
        navigate_courses(request, list(args.courses), fanout)

    def count(out: Path) -> int:
        return len(list(out.glob("nav_*.json")))

    return "drives", count, work, _same_drives


def _compare(
    root: Path,
    unit: str,
    count: Callable[[Path], int],
    work: Work,
    compare: Callable[[Path, Path], bool],
    repeats: int,
    pool: Any,
) -> dict[str, Any]:
    """Time ``work`` at 1 worker (``pool`` None) and on ``pool``, each after an untimed run."""
    result: dict[str, Any] = {"unit": unit}
    for key, use in (("one", None), ("many", pool)):
        work(root / f"{key}-warm", use)
        seconds = []
        for k in range(repeats):
            out = root / f"{key}-{k}"
            start = time.perf_counter()
            work(out, use)
            seconds.append(time.perf_counter() - start)
        n = count(root / f"{key}-0")
        result[key] = {
            "count": n,
            "seconds": _stats(seconds),
            "per_s": _stats([n / s for s in seconds]),
            "repeats": repeats,
        }
    result["identical_outputs"] = compare(root / "one-0", root / "many-0")
    result["speedup"] = result["many"]["per_s"]["median"] / result["one"]["per_s"]["median"]
    return result


def _same_split(a: Path, b: Path) -> bool:
    for sub in ("samples", "truth"):
        names = sorted(p.name for p in (a / sub).iterdir() if not p.name.startswith("."))
        other = sorted(p.name for p in (b / sub).iterdir() if not p.name.startswith("."))
        if names != other or any(
            (a / sub / n).read_bytes() != (b / sub / n).read_bytes() for n in names
        ):
            return False
    return (a / "normalization.json").read_bytes() == (b / "normalization.json").read_bytes()


def _same_drives(a: Path, b: Path) -> bool:
    import json

    def result(path: Path) -> Any:
        data = json.loads(path.read_text(encoding="utf-8"))
        return {k: v for k, v in data.items() if k not in ("metrics", "settings")}, {
            k: v
            for k, v in data.get("metrics", {}).items()
            if "wall" not in k and k != "real_time_factor"
        }

    names = sorted(p.name for p in a.glob("nav_*.json"))
    return names == sorted(p.name for p in b.glob("nav_*.json")) and all(
        result(a / n) == result(b / n) for n in names
    )


def _stats(values: list[float]) -> dict[str, float]:
    import numpy as np

    return {
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }
