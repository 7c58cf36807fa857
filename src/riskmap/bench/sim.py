"""`riskmap bench sim`: time world generation and one full lidar scan of the simulated site.

World generation: ``World.generate`` of the chosen preset (default: 400 m x 400 m at 0.25 m),
repeated over seeds. Scans: the UltraPuck lidar (32 x 1800 = 57 600 rays) at poses 5 m apart
along a trail, after warm-up scans (which also compile the numba kernels and pack the scene).
Reports the median, min and max, points per scan and the mix of surfaces hit.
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


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/sim.json", help="JSON result path")
    parser.add_argument("--preset", default="default", help="world preset: default or tiny")
    parser.add_argument("--repeats", type=int, default=50, help="timed scans")
    parser.add_argument("--worlds", type=int, default=3, help="timed world generations (seeds)")
    parser.add_argument("--threads", type=int, default=2, help="numba threads")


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
    times_ms, n_points = [], []
    surfaces = np.zeros(len(raycast.SURFACE_NAMES), dtype=np.int64)
    for k in range(args.repeats):
        pose = poses[k % len(poses)]
        start = time.perf_counter()
        scan = lidar.scan(world, pose, k)
        times_ms.append((time.perf_counter() - start) * 1e3)
        n_points.append(len(scan))
        surfaces += np.bincount(scan.surface, minlength=len(surfaces))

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
            "points_per_scan": _stats(n_points),
            "surface_share": {
                name: float(surfaces[i] / max(surfaces.sum(), 1))
                for i, name in enumerate(raycast.SURFACE_NAMES)
                if i > 0
            },
        },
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
    print(f"{'points per scan':>22} {p['median']:>9.0f} {p['min']:>9.0f} {p['max']:>9.0f}")
    print(
        f"target <= {TARGET_MS} ms per scan on {args.threads} threads: "
        f"{'met' if report['meets_target'] else 'missed'}"
    )
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


def _stats(values: list[float] | list[int]) -> dict[str, float]:
    import numpy as np

    return {
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }
