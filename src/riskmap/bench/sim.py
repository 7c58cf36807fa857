"""`riskmap bench sim`: time world generation and one full lidar scan of the simulated site.

World generation: ``World.generate`` of the chosen preset (default: 400 m x 400 m at 0.25 m),
repeated over seeds. Scans: the UltraPuck lidar (32 x 1800 = 57 600 rays) at poses 5 m apart
along a trail, after warm-up scans (which also compile the numba kernels and pack the scene).
Reports the median, min and max, points per scan and the mix of surfaces hit.

``simulate`` (``--simulate-driving-s`` > 0): ``riskmap simulate --preset paper`` writing a
train split of that much driving into a temporary folder, ``--simulate-repeats`` times, in this
process at ``--threads``: samples per second of process CPU time, over the whole run and
without its world generations (each world's ``world_and_plan`` timed once beforehand, the same
work). Issue 18's target is 20 samples per second per process.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

from riskmap.bench import threading_layer
from riskmap.io import write_json_atomic

TARGET_MS = 30.0
"""Target median [ms] per 57 600-ray scan on 2 threads."""
TARGET_SAMPLES_PER_S = 20.0
"""Target `simulate --preset paper` samples per second per process (issue 18)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/sim.json", help="JSON result path")
    parser.add_argument("--preset", default="default", help="world preset: default or tiny")
    parser.add_argument("--repeats", type=int, default=50, help="timed scans")
    parser.add_argument("--worlds", type=int, default=3, help="timed world generations (seeds)")
    parser.add_argument("--threads", type=int, default=2, help="numba threads")
    parser.add_argument(
        "--simulate-driving-s",
        type=float,
        default=60.0,
        help="driving time [s] of the timed paper-preset simulate (0: skip it)",
    )
    parser.add_argument("--simulate-repeats", type=int, default=2, help="timed simulate runs")


def run(args: argparse.Namespace) -> int:
    import numba
    import numpy as np

    from riskmap.sim import LidarConfig, World, WorldConfig, raycast
    from riskmap.sim.lidar import Lidar

    if args.repeats < 1 or args.threads < 1 or args.worlds < 1:
        raise ValueError(
            f"repeats, worlds and threads must be >= 1, got repeats={args.repeats}, "
            f"worlds={args.worlds}, threads={args.threads}"
        )
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    config = WorldConfig.from_preset(args.preset)

    gen_ms = []
    for seed in range(args.worlds):
        start = time.perf_counter()
        world = World.generate(seed, config)
        gen_ms.append((time.perf_counter() - start) * 1e3)
    world = World.generate(0, config)

    lidar_config = LidarConfig.ultrapuck()
    lidar = Lidar(lidar_config)
    start = time.perf_counter()
    lidar.scene(world)
    pack_ms = (time.perf_counter() - start) * 1e3
    line = world.trails[0]
    step = max(1, round(5.0 / 0.1))  # poses 5 m apart (trail points ~0.1 m apart)
    x0, x1, y0, y1 = world.extent
    inner = [
        i for i in range(0, len(line) - 5, step)
        if x0 + 10 < line[i, 0] < x1 - 10 and y0 + 10 < line[i, 1] < y1 - 10
    ]  # fmt: skip
    poses = []
    for i in inner:
        d = line[i + 5] - line[i]
        poses.append((line[i, 0], line[i, 1], None, float(np.arctan2(d[1], d[0]))))
    for k in range(3):  # warm-up
        lidar.scan(world, poses[k % len(poses)], k)
    times_ms, cpu_ms, n_points = [], [], []
    surfaces = np.zeros(len(raycast.SURFACE_NAMES), dtype=np.int64)
    for k in range(args.repeats):
        pose = poses[k % len(poses)]
        start, start_cpu = time.perf_counter(), time.process_time()
        scan = lidar.scan(world, pose, k)
        times_ms.append((time.perf_counter() - start) * 1e3)
        cpu_ms.append((time.process_time() - start_cpu) * 1e3)
        n_points.append(len(scan))
        surfaces += np.bincount(scan.surface, minlength=len(surfaces))

    simulate = _time_simulate(args.simulate_driving_s, args.simulate_repeats)
    report: dict[str, Any] = {
        "benchmark": "sim",
        "world": {
            "preset": args.preset,
            "extent_m": config.extent_m,
            "resolution": config.resolution,
            "cells": [config.cells, config.cells],
            "trees": len(world.trees),
            "rocks": len(world.rocks),
            "generate_ms": _stats(gen_ms),
            "seeds": list(range(args.worlds)),
            "scene_pack_ms": pack_ms,
        },
        "scan": {
            "rays": lidar_config.n_rays,
            "beams": lidar_config.n_beams,
            "azimuth_steps": lidar_config.azimuth_steps,
            "max_range_m": lidar_config.max_range_m,
            "repeats": args.repeats,
            "poses": "5 m apart along trail 0",
            "ms": _stats(times_ms),
            "cpu_ms": _stats(cpu_ms),
            "points_per_scan": _stats(n_points),
            "surface_share": {
                name: float(surfaces[i] / max(surfaces.sum(), 1))
                for i, name in enumerate(raycast.SURFACE_NAMES)
                if i > 0
            },
        },
        "simulate": simulate,
        "target_ms_per_scan": TARGET_MS,
        "meets_target": float(np.median(times_ms)) <= TARGET_MS,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "threads": args.threads,
            "numba_threads": numba.get_num_threads(),
            "numba_threading_layer": threading_layer(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "load_average_1min": os.getloadavg()[0],
        },
    }
    g, s, p = (
        report["world"]["generate_ms"],
        report["scan"]["ms"],
        report["scan"]["points_per_scan"],
    )
    print(f"{'':>22} {'median':>9} {'min':>9} {'max':>9}")
    print(f"{'world generation ms':>22} {g['median']:>9.1f} {g['min']:>9.1f} {g['max']:>9.1f}")
    print(f"{'scan ms':>22} {s['median']:>9.2f} {s['min']:>9.2f} {s['max']:>9.2f}")
    c = report["scan"]["cpu_ms"]
    print(f"{'scan CPU ms':>22} {c['median']:>9.2f} {c['min']:>9.2f} {c['max']:>9.2f}")
    print(f"{'points per scan':>22} {p['median']:>9.0f} {p['min']:>9.0f} {p['max']:>9.0f}")
    print(
        f"target <= {TARGET_MS} ms per scan on {args.threads} threads: "
        f"{'met' if report['meets_target'] else 'missed'}"
    )
    if simulate is not None:
        rate = simulate["samples_per_cpu_s_without_world"]
        print(
            f"simulate --preset paper: {simulate['samples']} samples, "
            f"{rate['median']:.2f} samples per CPU second without world generation "
            f"({simulate['samples_per_cpu_s']['median']:.2f} with it); target "
            f">= {TARGET_SAMPLES_PER_S:g}: "
            f"{'met' if rate['median'] >= TARGET_SAMPLES_PER_S else 'missed'}"
        )
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


def _time_simulate(driving_s: float, repeats: int) -> dict[str, Any] | None:
    """``simulate_split`` of the paper preset's train split for ``driving_s`` [s], ``repeats``
    times in this process: CPU seconds, samples, samples per CPU second with and without the
    world generations (each world's ``world_and_plan`` timed once beforehand). None if
    driving_s is 0."""
    import tempfile

    import numpy as np

    from riskmap.experiments.generate import SimulationConfig, simulate_split, world_seed
    from riskmap.experiments.sim_runs import world_and_plan

    if driving_s == 0:
        return None
    if not driving_s > 0 or repeats < 1:
        raise ValueError(
            f"--simulate-driving-s must be >= 0 [s] and --simulate-repeats >= 1, got "
            f"{driving_s} and {repeats}"
        )
    config = SimulationConfig.paper()
    runs: list[dict[str, float]] = []
    world_cpu: dict[int, float] = {}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            start = time.process_time()
            report = simulate_split(out, "paper", "train", seed=0, driving_s=driving_s)
            cpu = time.process_time() - start
        for seed in report.worlds:
            if seed not in world_cpu:
                t0 = time.process_time()
                world_and_plan(seed, config.world)
                world_cpu[seed] = time.process_time() - t0
        worlds = sum(world_cpu[seed] for seed in report.worlds)
        runs.append(
            {
                "cpu_s": cpu,
                "world_cpu_s": worlds,
                "samples": report.samples_written,
                "samples_per_cpu_s": report.samples_written / cpu,
                "samples_per_cpu_s_without_world": report.samples_written / (cpu - worlds),
            }
        )
    first_world = world_seed(0, "train", 0)
    return {
        "preset": "paper",
        "split": "train",
        "driving_s": driving_s,
        "samples": runs[0]["samples"],
        "first_world_seed": first_world,
        "runs": runs,
        "samples_per_cpu_s": _stats([r["samples_per_cpu_s"] for r in runs]),
        "samples_per_cpu_s_without_world": _stats(
            [r["samples_per_cpu_s_without_world"] for r in runs]
        ),
        "target_samples_per_s": TARGET_SAMPLES_PER_S,
        "meets_target": float(np.median([r["samples_per_cpu_s_without_world"] for r in runs]))
        >= TARGET_SAMPLES_PER_S,
    }


def _stats(values: list[float] | list[int]) -> dict[str, float]:
    import numpy as np

    return {
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }
