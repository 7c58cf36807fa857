"""`riskmap bench ingest`: bag ingestion throughput [scans/s], ROS 1, ROS 2 sqlite3 and mcap.

The bag: 32 clouds of a real sensor's size, the paper's 32-beam lidar (32 x 1800 = 57 600 points
per cloud, an organized cloud as a spinning lidar's driver publishes it: row = beam, NaN where a
ray hit nothing) scanning the tiny world along an expert drive, written in the sensor frame as
float32 x, y, z + intensity + ring at 10 Hz, with 10 Hz odometry, a steer topic and /tf_static.
Each repeat ingests it into a fresh dataset folder with the paper's map (80 m at 0.5 m/cell, 10
scans, skip 2, a sample per second) and T = 30 expert states (the tiny world's drive is too short
for 32 clouds + 7.5 s): decoding, dropping the NaN points, registration, mapping, and writing the
samples (float16 .npz) all count. Reports the median, min and max throughput per bag kind and
over all, the threads and the machine (with its load average: on a shared machine the figures
move with it), and checks the target (>= 20 scans/s on 2 cores) on whole bags; the cloud loop
alone (``streaming_scans_per_s``: without opening the bag, rosbags' per-bag set-up and the
odometry and tf pass, which a long log amortizes) is reported beside it.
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
HORIZON_STEPS = 30
"""T of the benchmark's samples (the drive has 32 clouds + this many states)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/ingest.json", help="JSON result path")
    parser.add_argument("--repeats", type=int, default=10, help="timed ingestions per bag kind")
    parser.add_argument("--threads", type=int, default=2, help="numba and torch threads")


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import numba
    import numpy as np
    import torch

    from riskmap.data.writer import DatasetWriter
    from riskmap.experiments.generate import SimulationConfig
    from riskmap.experiments.simlog import (
        ODOM_TOPIC,
        POINTS_TOPIC,
        STEER_TOPIC,
        simulate_log,
        write_sim_bag,
    )  # fmt: skip
    from riskmap.ingest.bagwriter import KINDS
    from riskmap.ingest.config import IngestConfig
    from riskmap.ingest.pointcloud import CloudLayout
    from riskmap.ingest.rosbag import ingest_bag
    from riskmap.sim.config import LidarConfig

    if args.repeats < 1 or args.threads < 1:
        raise ValueError(f"repeats and threads must be >= 1, got {args.repeats}, {args.threads}")
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    torch.set_num_threads(args.threads)
    lidar = LidarConfig.ultrapuck()  # the real sensor: 32 beams x 1800 columns
    sim = replace(SimulationConfig.tiny(), lidar=lidar)
    config = IngestConfig(points_topic=POINTS_TOPIC, odom_topic=ODOM_TOPIC, steer_topic=STEER_TOPIC)
    config = config.with_(horizon_steps=HORIZON_STEPS)
    states_needed = CLOUDS + HORIZON_STEPS
    log = simulate_log(sim, seed=0, max_steps=states_needed)
    if len(log.scans) < states_needed:
        raise ValueError(f"the benchmark drive has {len(log.scans)} states; need {states_needed}")
    points_per_cloud = lidar.n_beams * lidar.azimuth_steps
    returns = [len(log.scans[k]) for k in range(CLOUDS)]
    layout = CloudLayout(xyz_type="f4", ring=True)
    results: dict[str, Any] = {}
    every_rate: list[float] = []
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="riskmap-bench-ingest-") as tmp:
        for kind in KINDS:
            bag = write_sim_bag(
                Path(tmp) / ("bench.bag" if kind == "ros1" else f"bench_{kind}"), kind, log,
                layout=layout, steps=range(CLOUDS), organized=True,
            )  # fmt: skip
            rates, streaming, samples = [], [], 0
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
                    streaming.append(report.scans_per_s)
                samples = report.samples_written
                if report.clouds_read != CLOUDS:
                    raise ValueError(f"read {report.clouds_read} clouds of {CLOUDS}")
                if report.points_dropped_nonfinite != CLOUDS * points_per_cloud - sum(returns):
                    raise ValueError("the organized clouds' NaN points were not all dropped")
            results[kind] = {
                "scans_per_s": _stats(rates),
                "streaming_scans_per_s": _stats(streaming),
                "samples_per_run": samples,
            }
            every_rate.extend(rates)
    median = min(r["scans_per_s"]["median"] for r in results.values())
    report_json: dict[str, Any] = {
        "benchmark": "ingest",
        "bag": {
            "clouds": CLOUDS, "cloud_shape": [lidar.n_beams, lidar.azimuth_steps],
            "points_per_cloud": points_per_cloud, "organized": True,
            "returns_per_cloud": {"mean": float(np.mean(returns)), "min": int(min(returns)),
                                  "max": int(max(returns))},
            "xyz": "float32", "rate_hz": 10, "odometry_hz": 10,
        },
        "map": {"size_m": list(config.map.size_m), "resolution": config.map.resolution,
                "n_scans": config.n_scans, "scan_skip": config.scan_skip,
                "horizon_steps": config.horizon_steps},
        "repeats": args.repeats,
        "scans_per_s": _stats(every_rate),
        "scans_per_s_is": "whole bags: open, odometry and tf pass, clouds, samples (wall time)",
        "streaming_scans_per_s_is": "the cloud loop only (IngestReport.scans_per_s)",
        "threads": args.threads,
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
            "load_average_1min": [load_before, os.getloadavg()[0]],
        },
    }  # fmt: skip
    print(
        f"{CLOUDS} clouds of {lidar.n_beams} x {lidar.azimuth_steps} = {points_per_cloud} points "
        f"({np.mean(returns):.0f} returns on average)"
    )
    print(f"{'scans/s':>10} {'median':>9} {'min':>9} {'max':>9} {'stream':>9} {'samples':>8}")
    for kind, r in results.items():
        s, st = r["scans_per_s"], r["streaming_scans_per_s"]
        print(
            f"{kind:>10} {s['median']:>9.1f} {s['min']:>9.1f} {s['max']:>9.1f} "
            f"{st['median']:>9.1f} {r['samples_per_run']:>8}"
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
