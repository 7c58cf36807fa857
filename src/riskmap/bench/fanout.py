"""`riskmap bench fanout`: 1 worker against N on Ray, for simulate and for closed-loop drives.

Simulate: a training split of ``--preset`` (default: the demo's, 240 s of driving, about 200
samples in two worlds; ``--driving_s`` replaces it), written to a fresh folder each repeat;
throughput in samples per second. Drives: every ``--methods`` method (default: the three that
need no training) on every ``--courses`` seed, on ``--nav_preset``, all given to the workers at
once as the demo's stretch of drives is (``navigate_requests``), each repeat to a fresh folder;
throughput in drives per second. The JSON states each job's size (samples, runs, worlds;
drives).

Three paths per stage: ``one`` (1 worker, in this process, on ``--threads`` threads: default
every core, as users run it), ``one_thread`` (1 worker on 1 thread: the work itself) and
``many`` (``--workers`` N on one local Ray runtime, each worker on ``cores // N`` threads). The
1-worker paths run before Ray starts, so nothing else of ours is on the machine; Ray's start is
timed apart (``ray_start_s``, as the pipeline starts one for all its steps). Every path first
runs a short untimed job (numba's kernels load, workers import riskmap). Per path and repeat:
the wall time and the CPU time of this process and all its descendants (Ray's workers, raylet
and GCS; read from /proc, else this process alone), their ratio (cores busy), and the
1-minute load average before the repeat; ``processes_ended`` counts processes of the tree
that ended during the timed repeats (their CPU is then missing: a lower bound). Summaries give
median, min and max. The files of the three paths are checked identical. ``speedup``: many
against one (the target); ``speedup_vs_one_thread``: against one thread;
``speedup_if_cpu_bound``: the speed-up the many path's CPU time allows on N idle cores (one's
wall over many's CPU / N): the target is out of reach where this is below it. On a shared
machine wall times move with the load: quote the CPU seconds per unit beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from riskmap.io import write_json_atomic

TARGET_SPEEDUP = 1.7
"""Target: 2 workers on a 2-core machine give at least this times the 1-worker throughput."""
COURSES = (1, 5, 7, 9)
"""Course seeds of the drives (odd, routable on the tiny and demo courses)."""
METHODS = ("zero", "occupancy_fixed", "oracle")
"""Methods of the drives: those of the demo's drives that need no training split or run."""
WARM_DRIVING_S = 20.0
"""Driving of the untimed warm-up split [s] (a run or two: every kernel, both workers)."""
PATHS = ("one", "one_thread", "many")
"""The timed paths: 1 worker on every core's threads, 1 worker on 1 thread, N workers."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/fanout.json", help="JSON result path")
    parser.add_argument("--workers", type=int, default=2, help="workers N of the Ray path")
    parser.add_argument("--preset", default="demo", help="simulate preset")
    parser.add_argument(
        "--driving_s", type=float, default=0.0, help="driving of the split [s] (0: the preset's)"
    )
    parser.add_argument("--nav_preset", default="tiny", help="navigate preset of the drives")
    parser.add_argument("--courses", type=int, nargs="+", default=list(COURSES), help="seeds")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), help="drive methods")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per path")
    parser.add_argument("--threads", type=int, default=0, help="1-worker threads (0: cores)")
    parser.add_argument("--skip", default="", help="'simulate' or 'drives' to leave one out")


@dataclass(frozen=True)
class Stage:
    """One workload of the benchmark."""

    unit: str
    """What ``count`` counts (samples, drives)."""
    work: Callable[[Path, Any, bool], None]
    """work(out, fanout config or None, warm-up): the job, written to ``out``."""
    count: Callable[[Path], int]
    """Units a finished job wrote."""
    job: Callable[[Path], dict[str, Any]]
    """The job's size, read from a finished job's folder."""
    same: Callable[[Path, Path], bool]
    """Whether two jobs' files are the same (timings left out)."""


def run(args: argparse.Namespace) -> int:
    from riskmap.parallel import check_workers, usable_cores, worker_threads

    check_workers(args.workers)
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    if args.threads < 0:
        raise ValueError(f"--threads must be >= 0 (0: every core), got {args.threads}")
    cores = usable_cores()
    threads = args.threads or cores
    load_before = os.getloadavg()[0]
    stages = {"simulate": _simulate_stage(args), "drives": _drive_stage(args)}
    stages = {name: stage for name, stage in stages.items() if name != args.skip}
    scratch = Path(tempfile.mkdtemp(prefix="riskmap-bench-fanout-"))
    report: dict[str, Any] = {"benchmark": "fanout", "workers": args.workers}
    try:
        timed: dict[str, dict[str, Any]] = {name: {} for name in stages}
        for path, n in (("one", threads), ("one_thread", 1)):
            _set_threads(n)
            for name, stage in stages.items():
                timed[name][path] = _time_path(scratch / name / path, stage, None, args.repeats)
                timed[name][path]["threads"] = n
        report["ray_start_s"], timed_many = _time_many(scratch, stages, args)
        for name, stage in stages.items():
            timed[name]["many"] = timed_many[name]
            report[name] = _summary(scratch / name, stage, timed[name], args.workers)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    report["target_speedup"] = TARGET_SPEEDUP
    report["cpu_scope"] = "process tree (/proc)" if _proc_readable() else "this process only"
    report["machine"] = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "cpu_count": cores,
        "threads_one_worker": threads,
        "threads_per_worker": worker_threads(args.workers),
        "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
    }
    for name in stages:
        r = report[name]
        print(
            f"{name} ({r['one']['count']} {r['unit']}): "
            + ", ".join(
                f"{p} {r[p]['per_s']['median']:.3g}/s {r[p]['cpu_s_per_unit']['median']:.3g} cpu-s"
                for p in PATHS
            )
            + f"; speed-up {r['speedup']:.2f}x (target {TARGET_SPEEDUP}x, vs 1 thread "
            f"{r['speedup_vs_one_thread']:.2f}x, ceiling {r['speedup_if_cpu_bound']:.2f}x)"
        )
    print(f"load {load_before:.1f} -> {os.getloadavg()[0]:.1f}; wrote {args.out}")
    write_json_atomic(args.out, report)
    return 0


def _set_threads(threads: int) -> None:
    """numba's and torch's threads in this process."""
    import numba
    import torch

    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    torch.set_num_threads(threads)


def _time_many(
    scratch: Path, stages: dict[str, Stage], args: argparse.Namespace
) -> tuple[float, dict[str, dict[str, Any]]]:
    """Ray's start-up [s] and the many path of each stage, on one runtime."""
    from riskmap.parallel import Fanout, FanoutConfig, worker_threads

    start = time.perf_counter()
    with Fanout(FanoutConfig(workers=args.workers)) as pool:
        ray_start_s = time.perf_counter() - start
        timed = {}
        for name, stage in stages.items():
            timed[name] = _time_path(scratch / name / "many", stage, pool.config, args.repeats)
            timed[name]["threads"] = worker_threads(args.workers)
    return ray_start_s, timed


def _time_path(root: Path, stage: Stage, fanout: Any, repeats: int) -> dict[str, Any]:
    """A warm-up job, then ``repeats`` timed jobs into ``root/<k>``: their wall and CPU
    seconds and the load before each."""
    stage.work(root / "warm", fanout, True)
    wall, cpu, load, gone = [], [], [], 0
    for k in range(repeats):
        load.append(os.getloadavg()[0])
        cpu0, wall0 = tree_cpu(), time.perf_counter()
        stage.work(root / str(k), fanout, False)
        wall.append(time.perf_counter() - wall0)
        spent, ended = cpu_between(cpu0, tree_cpu())
        cpu.append(spent)
        gone += ended
    workers = fanout.workers if fanout else 1
    return {"wall": wall, "cpu": cpu, "load": load, "gone": gone, "workers": workers}


def _summary(
    root: Path, stage: Stage, timed: dict[str, dict[str, Any]], workers: int
) -> dict[str, Any]:
    """Each path's statistics, the job, the speed-ups and whether the outputs agree."""
    result: dict[str, Any] = {"unit": stage.unit, "job": stage.job(root / "one" / "0")}
    for path in PATHS:
        t = timed[path]
        n = stage.count(root / path / "0")
        result[path] = {
            "workers": t["workers"],
            "threads": t["threads"],
            "count": n,
            "repeats": len(t["wall"]),
            "seconds": _stats(t["wall"]),
            "per_s": _stats([n / s for s in t["wall"]]),
            "cpu_s": _stats(t["cpu"]),
            "cpu_s_per_unit": _stats([c / n for c in t["cpu"]]),
            "cores_busy": _stats([c / s for c, s in zip(t["cpu"], t["wall"], strict=True)]),
            "load_1min_before": _stats(t["load"]),
            "processes_ended": t.get("gone", 0),
        }
    result["identical_outputs"] = all(
        stage.same(root / "one" / "0", root / p / "0") for p in PATHS[1:]
    )
    one, single, many = (result[p] for p in PATHS)
    result["speedup"] = many["per_s"]["median"] / one["per_s"]["median"]
    result["speedup_vs_one_thread"] = many["per_s"]["median"] / single["per_s"]["median"]
    result["thread_speedup_one"] = one["per_s"]["median"] / single["per_s"]["median"]
    result["speedup_if_cpu_bound"] = one["seconds"]["median"] / (many["cpu_s"]["median"] / workers)
    return result


def _simulate_stage(args: argparse.Namespace) -> Stage:
    from riskmap.experiments.generate import simulate_split

    def work(out: Path, fanout: Any, warm: bool) -> None:
        driving = WARM_DRIVING_S if warm else (args.driving_s or None)
        simulate_split(out, args.preset, "train", driving_s=driving, fanout=fanout)

    def count(out: Path) -> int:
        return sum(1 for p in (out / "samples").iterdir() if not p.name.startswith("."))

    def job(out: Path) -> dict[str, Any]:
        made = json.loads((out / "simulate_report.json").read_text(encoding="utf-8"))
        runs = sum(v for k, v in made.items() if k.startswith("runs_"))
        return {
            "preset": args.preset,
            "split": "train",
            "samples": made["samples_written"],
            "driving_s": made["driving_s"],
            "runs": runs,
            "runs_accepted": made["runs_accepted"],
            "worlds": len(made["worlds"]),
        }

    return Stage("samples", work, count, job, _same_split)


def _drive_stage(args: argparse.Namespace) -> Stage:
    from riskmap.experiments.navigation import NavigateRequest, navigate_requests

    courses, methods = list(args.courses), list(args.methods)

    def work(out: Path, fanout: Any, warm: bool) -> None:
        if warm:  # one course per worker, every method: each worker loads every kernel
            drives = [(m, c) for c in courses[: fanout.workers if fanout else 1] for m in methods]
        else:
            drives = [(m, c) for m in methods for c in courses]
        requests = [
            NavigateRequest(method=m, preset=args.nav_preset, out=out, course_seed=c)
            for m, c in drives
        ]
        navigate_requests(requests, fanout)

    def count(out: Path) -> int:
        return len(list(out.glob("nav_*.json")))

    def job(out: Path) -> dict[str, Any]:
        return {"nav_preset": args.nav_preset, "methods": methods, "courses": courses,
                "drives": count(out)}  # fmt: skip

    return Stage("drives", work, count, job, _same_drives)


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


def tree_cpu_s(pid: int | None = None, proc: Path = Path("/proc")) -> float:
    """CPU seconds (user + system, with reaped children's) of process ``pid`` (default: this
    one) and all its descendants, read from ``proc``; this process's ``time.process_time``
    where /proc cannot be read."""
    return sum(tree_cpu(pid, proc).values())


def tree_cpu(pid: int | None = None, proc: Path = Path("/proc")) -> dict[int, float]:
    """pid -> CPU seconds of process ``pid`` (default: this one) and each of its descendants
    (``tree_cpu_s``'s terms; {pid: process_time} where /proc cannot be read)."""
    pid = os.getpid() if pid is None else pid
    if not _proc_readable(proc):
        return {pid: time.process_time()}
    table = _proc_table(proc)
    tick = os.sysconf("SC_CLK_TCK")
    tree, frontier = {pid}, [pid]
    while frontier:
        parent = frontier.pop()
        for child, (ppid, _) in table.items():
            if ppid == parent and child not in tree:
                tree.add(child)
                frontier.append(child)
    return {p: table[p][1] / tick for p in tree if p in table}


def cpu_between(before: dict[int, float], after: dict[int, float]) -> tuple[float, int]:
    """(CPU seconds the tree spent between two ``tree_cpu`` readings, processes gone meanwhile):
    each process's growth, a new one's whole time; a process that ended in between (a killed
    worker) takes the time it spent since ``before`` with it, so the sum is then a lower
    bound and the count says so."""
    spent = sum(t - before.get(p, 0.0) for p, t in after.items())
    return spent, sum(1 for p in before if p not in after)


def _proc_readable(proc: Path = Path("/proc")) -> bool:
    return (proc / "self" / "stat").is_file()


def _proc_table(proc: Path) -> dict[int, tuple[int, int]]:
    """pid -> (parent pid, utime + stime + cutime + cstime [clock ticks]) of every process."""
    table = {}
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text()
        except OSError:  # gone meanwhile
            continue
        fields = text.rsplit(")", 1)[1].split()  # after "pid (comm)": state, ppid, ...
        table[int(entry.name)] = (int(fields[1]), sum(int(f) for f in fields[11:15]))
    return table


def _stats(values: list[float]) -> dict[str, float]:
    import numpy as np

    return {
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }
