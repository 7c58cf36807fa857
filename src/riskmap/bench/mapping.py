"""`riskmap bench mapping`: time one 160 x 160 x 12 feature map from 300 000 and 1 200 000 points.

The cloud is synthetic and seeded, shaped like an aggregated lidar buffer: point density falling
with range (uniform in range and bearing out to 56 m, so points reach past the 80 m map's edge),
mostly rolling ground with a little noise, plus tree trunks with crowns and boulders. Reports the
median, min and max over repeats after a warm-up (which also compiles the numba kernels), the
ratio of the two sizes' medians, and the map's own figures (known cells, points in the map).
Growth (``growth``): the same build over ``GROWTH_POINTS`` (75 000 ... 1 200 000), wall and
process CPU times, and the time ratio over the points ratio (below 1: the per-cell part is fixed).
The machine's load average before and after is recorded (a shared machine: quote CPU times).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

from riskmap.bench import growth_ratio, threading_layer
from riskmap.io import write_json_atomic

SIZES = (300_000, 1_200_000)
"""Cloud sizes [points] timed."""
GROWTH_POINTS = (75_000, 150_000, 300_000, 600_000, 1_200_000)
"""Cloud sizes [points] of the growth sweep (``SIZES`` among them)."""
TARGET_MS = 25.0
"""Target median [ms] for 300 000 points: room for a 10 Hz loop."""
SEED = 0
"""Seed of the synthetic cloud."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/mapping.json", help="JSON result path")
    parser.add_argument("--repeats", type=int, default=30, help="timed builds per size")
    parser.add_argument("--threads", type=int, default=2, help="numba and torch threads")


def synthetic_cloud(n_points: int, seed: int = SEED) -> Any:
    """A seeded lidar-like world-frame cloud around the origin, float32 [n_points, 4] (xyz, i)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    n_trunk, n_crown, n_rock = n_points // 10, n_points // 10, n_points // 20
    n_ground = n_points - n_trunk - n_crown - n_rock

    def ground_z(x: Any, y: Any) -> Any:
        return 0.8 * np.sin(0.07 * x) + 0.5 * np.cos(0.11 * y) - 1.5  # vehicle at z = 0

    r = rng.uniform(2.0, 56.0, n_ground)
    bearing = rng.uniform(-np.pi, np.pi, n_ground)
    gx, gy = r * np.cos(bearing), r * np.sin(bearing)
    ground = np.column_stack([gx, gy, ground_z(gx, gy) + rng.normal(0.0, 0.03, n_ground)])

    n_trees = 150
    tree_xy = rng.uniform(-50.0, 50.0, size=(n_trees, 2))
    t = rng.integers(0, n_trees, n_trunk)
    trunk_xy = tree_xy[t] + rng.normal(0.0, 0.1, size=(n_trunk, 2))
    trunk_z = ground_z(*tree_xy[t].T) + rng.uniform(0.0, 4.0, n_trunk)
    c = rng.integers(0, n_trees, n_crown)
    crown_xy = tree_xy[c] + rng.normal(0.0, 1.5, size=(n_crown, 2))
    crown_z = ground_z(*tree_xy[c].T) + rng.normal(5.0, 0.8, n_crown)

    rocks = rng.uniform(-45.0, 45.0, size=(60, 2))
    k = rng.integers(0, len(rocks), n_rock)
    rock_xy = rocks[k] + rng.normal(0.0, 0.4, size=(n_rock, 2))
    rock_z = ground_z(*rocks[k].T) + np.abs(rng.normal(0.0, 0.5, n_rock))

    xyz = np.concatenate(
        [
            ground,
            np.column_stack([trunk_xy, trunk_z]),
            np.column_stack([crown_xy, crown_z]),
            np.column_stack([rock_xy, rock_z]),
        ]
    )
    xyz = xyz[rng.permutation(len(xyz))]
    intensity = rng.uniform(0.0, 1.0, len(xyz))
    return np.column_stack([xyz, intensity]).astype(np.float32)


def run(args: argparse.Namespace) -> int:
    import numba
    import numpy as np
    import torch

    from riskmap.mapping import MapConfig, build_features

    if args.repeats < 1 or args.threads < 1:
        raise ValueError(
            f"repeats and threads must be >= 1, got repeats={args.repeats}, threads={args.threads}"
        )
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    torch.set_num_threads(args.threads)
    config = MapConfig.paper()
    pose = (0.2, -0.1, 0.0, 0.3)

    load_before = os.getloadavg()[0]
    results: dict[str, Any] = {}
    for n in sorted(set(SIZES) | set(GROWTH_POINTS)):
        cloud = synthetic_cloud(n)
        for _ in range(3):  # warm-up: compile, caches
            features = build_features(cloud, pose, config)
        times_ms, cpu_ms = [], []
        repeats = args.repeats if n in SIZES else max(args.repeats // 3, 1)
        for _ in range(repeats):
            start, start_cpu = time.perf_counter(), time.process_time()
            build_features(cloud, pose, config)
            times_ms.append((time.perf_counter() - start) * 1e3)
            cpu_ms.append((time.process_time() - start_cpu) * 1e3)
        results[str(n)] = {
            "points": n,
            "median_ms": float(np.median(times_ms)),
            "min_ms": float(np.min(times_ms)),
            "max_ms": float(np.max(times_ms)),
            "cpu_median_ms": float(np.median(cpu_ms)),
            "cpu_min_ms": float(np.min(cpu_ms)),
            "cpu_max_ms": float(np.max(cpu_ms)),
            "repeats": repeats,
            "points_in_map": features.n_points,
            "known_cells": int(features.known.sum()),
        }
    small, large = (results[str(n)] for n in SIZES)
    rows = [results[str(n)] for n in GROWTH_POINTS]
    report = {
        "benchmark": "mapping",
        "map": {
            "size_m": list(config.size_m),
            "resolution": config.resolution,
            "shape": [len(features.names), *features.grid.shape],
        },
        "repeats": args.repeats,
        "results": results,
        "ratio_large_over_small": large["median_ms"] / small["median_ms"],
        "points_ratio": SIZES[1] / SIZES[0],
        # The cost is affine in N: a per-cell part (terrain, eigenvalues) plus a per-point part.
        "marginal_ms_per_million_points": (large["median_ms"] - small["median_ms"])
        / ((SIZES[1] - SIZES[0]) / 1e6),
        "growth": {
            "over_points": rows,
            "points_time_ratio_over_size_ratio": growth_ratio(rows, "points"),
            "points_cpu_ratio_over_size_ratio": growth_ratio(rows, "points", "cpu_median_ms"),
        },
        "target_ms_300k": TARGET_MS,
        "meets_target": small["median_ms"] <= TARGET_MS,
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
            "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
        },
    }

    print(
        f"{'points':>10} {'median ms':>10} {'min ms':>8} {'max ms':>8} {'cpu ms':>8} {'in map':>9}"
    )
    for r in results.values():
        print(
            f"{r['points']:>10} {r['median_ms']:>10.2f} {r['min_ms']:>8.2f} {r['max_ms']:>8.2f} "
            f"{r['cpu_median_ms']:>8.2f} {r['points_in_map']:>9}"
        )
    print(
        f"ratio {report['ratio_large_over_small']:.2f} for {report['points_ratio']:.0f}x points; "
        f"target <= {TARGET_MS} ms at 300k: {'met' if report['meets_target'] else 'missed'}"
    )
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0
