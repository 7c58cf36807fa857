"""`riskmap bench ingest`: bag ingestion throughput [scans/s], ROS 1, ROS 2 sqlite3 and mcap.

The bag: 32 clouds of 1800 points (every k-th return of the tiny simulated lidar's scans along
an expert drive, written in the sensor frame as float32 x, y, z + intensity, 10 Hz) with 10 Hz
odometry, a steer topic and /tf_static. Each repeat ingests it into a fresh dataset folder
with the paper's map (80 m at 0.5 m/cell, 10 scans, skip 2, a sample per second) and T = 30
expert states (the tiny world's drive is too short for 32 clouds + 7.5 s): decoding,
registration, mapping, and writing the samples (float16 .npz) all count. Reports the
median, min and max throughput and checks the target (>= 20 scans/s on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from riskmap.bench import threading_layer
from riskmap.io import write_json_atomic

TARGET_SCANS_PER_S = 20.0
"""Target median throughput [scans/s] on 2 cores."""
CLOUDS = 32
POINTS_PER_CLOUD = 1800
HORIZON_STEPS = 30
"""T of the benchmark's samples (the drive has 32 clouds + this many states)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/ingest.json", help="JSON result path")
    parser.add_argument("--repeats", type=int, default=10, help="timed ingestions per bag kind")
    parser.add_argument("--threads", type=int, default=2, help="numba and torch threads")


def run(args: argparse.Namespace) -> int:
    import numba
    import numpy as np
    import torch

    from riskmap.data.writer import DatasetWriter
    from riskmap.experiments.generate import SimulationConfig
    from riskmap.experiments.simlog import (
        ODOM_TOPIC,
        POINTS_TOPIC,
        STEER_TOPIC,
        SimLog,
        simulate_log,
        write_sim_bag,
    )  # fmt: skip
    from riskmap.ingest.bagwriter import KINDS
    from riskmap.ingest.config import IngestConfig
    from riskmap.ingest.pointcloud import CloudLayout
    from riskmap.ingest.rosbag import ingest_bag
    from riskmap.sim.lidar import Scan

    if args.repeats < 1 or args.threads < 1:
        raise ValueError(f"repeats and threads must be >= 1, got {args.repeats}, {args.threads}")
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    torch.set_num_threads(args.threads)
    sim = SimulationConfig.tiny()
    config = IngestConfig(points_topic=POINTS_TOPIC, odom_topic=ODOM_TOPIC, steer_topic=STEER_TOPIC)
    config = config.with_(horizon_steps=HORIZON_STEPS)
    states_needed = CLOUDS + HORIZON_STEPS
    log = simulate_log(sim, seed=0, max_steps=states_needed)
    if len(log.scans) < states_needed:
        raise ValueError(f"the benchmark drive has {len(log.scans)} states; need {states_needed}")
    thin = []
    for scan in log.scans:  # every k-th return: 1800-point clouds
        keep = np.linspace(0, len(scan) - 1, POINTS_PER_CLOUD).round().astype(int)
        thin.append(
            Scan(scan.points[keep], scan.intensity[keep], scan.ring[keep], scan.ray[keep],
                 scan.surface[keep], scan.origin, scan.pose, scan.index)
        )  # fmt: skip
    log = SimLog(log.config, log.world, log.run, log.run_index, thin)
    layout = CloudLayout(xyz_type="f4", ring=True)
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="riskmap-bench-ingest-") as tmp:
        for kind in KINDS:
            bag = write_sim_bag(
                Path(tmp) / ("bench.bag" if kind == "ros1" else f"bench_{kind}"), kind, log,
                layout=layout, steps=range(CLOUDS),
            )  # fmt: skip
            rates, samples = [], 0
            for k in range(args.repeats + 1):  # the first is warm-up (numba compiles)
                out = Path(tmp) / f"out_{kind}_{k}"
                start = time.perf_counter()
                writer = DatasetWriter(
                    out, "train", config.settings(), dt_s=config.dt_s,
                    horizon_steps=config.horizon_steps,
                )  # fmt: skip
                report = ingest_bag(bag, writer, config)
                seconds = time.perf_counter() - start
                shutil.rmtree(out)
                if k:
                    rates.append(report.clouds_read / seconds)
                samples = report.samples_written
                if report.clouds_read != CLOUDS:
                    raise ValueError(f"read {report.clouds_read} clouds of {CLOUDS}")
            results[kind] = {"scans_per_s": _stats(rates), "samples_per_run": samples}
    median = min(r["scans_per_s"]["median"] for r in results.values())
    report_json: dict[str, Any] = {
        "benchmark": "ingest",
        "bag": {
            "clouds": CLOUDS, "points_per_cloud": POINTS_PER_CLOUD, "xyz": "float32",
            "rate_hz": 10, "odometry_hz": 10,
        },
        "map": {"size_m": list(config.map.size_m), "resolution": config.map.resolution,
                "n_scans": config.n_scans, "scan_skip": config.scan_skip,
                "horizon_steps": config.horizon_steps},
        "repeats": args.repeats,
        "results": results,
        "target_scans_per_s": TARGET_SCANS_PER_S,
        "meets_target": median >= TARGET_SCANS_PER_S,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "threads": args.threads,
            "numba_threads": numba.get_num_threads(),
            "numba_threading_layer": threading_layer(),
            "torch_threads": torch.get_num_threads(),
            "numpy": np.__version__,
        },
    }  # fmt: skip
    print(f"{'scans/s':>10} {'median':>9} {'min':>9} {'max':>9} {'samples':>8}")
    for kind, r in results.items():
        s = r["scans_per_s"]
        print(
            f"{kind:>10} {s['median']:>9.1f} {s['min']:>9.1f} {s['max']:>9.1f} "
            f"{r['samples_per_run']:>8}"
        )
    print(
        f"target >= {TARGET_SCANS_PER_S} scans/s on {args.threads} threads: "
        f"{'met' if report_json['meets_target'] else 'missed'}"
    )
    write_json_atomic(args.out, report_json)
    print(f"wrote {args.out}")
    return 0


def _stats(values: list[float]) -> dict[str, float]:
    import numpy as np

    return {
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }
