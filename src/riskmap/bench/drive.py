"""`riskmap bench drive`: closed-loop drives, their real-time factor and where the time goes.

``riskmap bench drive [--method oracle] [--run RUN] [--preset demo] [--course-seed 1]
[--repeats 1] [--map-refresh-hz HZ] [--out benchmarks/drive.json]``: ``navigate`` on the
preset's course in the course seed's world, at 1 thread (``--threads``), as ``riskmap
navigate`` drives it (``--map-refresh-hz``: another refresh rate, another drive). Per drive: the
process CPU time of the loop (setup excluded), the simulated autonomous time and their
ratio, the real-time factor per process (issue 18's target: >= 15x); the wall time beside it;
the loop's own stage timers (lidar, mapping, costmap, goal, mppi, vehicle, teleop) read with the
process CPU clock, so they add up to the CPU time on a shared machine where wall times do not;
the drive's outcome (distance, interventions, waypoints, exposure and ``trajectory_sha256``, a
digest of every logged state's bits), so a faster loop that drives differently shows.
Median, min and max over ``--repeats`` drives (the same drive each time: the loop is seeded).
``--method learned`` needs ``--run`` (a ``riskmap train`` run folder).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from riskmap.bench import machine
from riskmap.io import write_json_atomic

TARGET_REAL_TIME = 15.0
"""Target real-time factor per process (simulated s per CPU s at 1 thread), issue 18."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/drive.json", help="JSON result path")
    parser.add_argument("--method", default="oracle", help="costmap method (registry name)")
    parser.add_argument("--run", default=None, help="run folder of a learned method")
    parser.add_argument("--preset", default="demo", help="navigation preset (demo: 800 m)")
    parser.add_argument("--course-seed", type=int, default=1, help="course (world) seed, odd")
    parser.add_argument("--seed", type=int, default=0, help="drive seed (MPPI, lidar)")
    parser.add_argument("--nu", type=float, default=0.9, help="CVaR level of a learned method")
    parser.add_argument("--repeats", type=int, default=1, help="timed drives")
    parser.add_argument("--threads", type=int, default=1, help="numba and torch threads")
    parser.add_argument(
        "--map-refresh-hz",
        type=float,
        default=None,
        help="map and costmap refreshes per second (default: the preset's, 2; another rate is "
        "another drive, for measuring what a lower rate saves)",
    )


@contextmanager
def _cpu_stage_clock() -> Iterator[None]:
    """The closed loop's stage timers read the process CPU clock inside the block."""
    from riskmap.eval import closed_loop

    saved = closed_loop.time
    closed_loop.time = SimpleNamespace(perf_counter=time.process_time)  # type: ignore[assignment]
    try:
        yield
    finally:
        closed_loop.time = saved


def trajectory_digest(result: Any) -> str:
    """SHA-256 of a drive's logged times, states (float64, every bit), segments and
    interventions: equal digests, the same drive (a faster loop that drives differently shows)."""
    import hashlib
    import json
    from dataclasses import asdict

    import numpy as np

    digest = hashlib.sha256()
    for array in (result.times, result.states, result.segments):
        digest.update(np.ascontiguousarray(array).tobytes())
    events = [asdict(i) for i in result.interventions]
    digest.update(json.dumps(events, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import numpy as np

    from riskmap.costmaps import registry
    from riskmap.eval.closed_loop import navigate
    from riskmap.eval.course import RouteMap, hazard_map, make_course
    from riskmap.eval.nav_config import NavigationConfig
    from riskmap.mapping.features import FEATURE_NAMES
    from riskmap.sim import World, WorldConfig

    if args.repeats < 1 or args.threads < 1:
        raise ValueError(
            f"--repeats and --threads must be >= 1, got {args.repeats} and {args.threads}"
        )
    config = replace(NavigationConfig.from_preset(args.preset), threads=args.threads)
    if args.map_refresh_hz is not None:
        config = replace(config, map_refresh_hz=args.map_refresh_hz)
    context = registry.MethodContext(
        feature_names=tuple(FEATURE_NAMES),
        features_from="the navigation mapper",
        run=None if args.run is None else Path(args.run),
    )
    costmapper, provenance = registry.get(args.method).build(context)
    world = World.generate(args.course_seed, WorldConfig.from_preset(config.course.world_preset))
    routes = RouteMap.of(world)
    hazards = hazard_map(world, config.safety.footprint_m)
    course = make_course(world, config.course, np.random.default_rng(args.course_seed), routes)
    load_before = machine(args.threads)["load_average_1min"]
    drives: list[dict[str, Any]] = []
    for _ in range(args.repeats):
        cpu0, wall0 = time.process_time(), time.perf_counter()
        with _cpu_stage_clock():
            result = navigate(
                world, course, costmapper, args.nu, config, args.seed, hazards, routes
            )
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        stages = dict(result.stage_wall_s)
        loop_cpu = cpu - stages.get("setup", 0.0)
        simulated = result.autonomous_time_s
        drives.append(
            {
                "cpu_s": loop_cpu,
                "wall_s": wall,
                "autonomous_time_s": simulated,
                "real_time_factor_cpu": simulated / loop_cpu,
                "real_time_factor_wall": simulated / wall,
                "stage_cpu_s": stages,
                "autonomous_distance_m": result.autonomous_distance_m,
                "interventions": len(result.interventions),
                "completed": result.completed,
                "waypoints_reached": result.waypoints_reached,
                "exposure": {
                    "tall_grass_distance_m": result.tall_grass_distance_m,
                    "hidden_risk_distance_m": result.hidden_risk_distance_m,
                    "true_cost_integral": result.true_cost_integral,
                    "min_lethal_distance_m": result.min_lethal_distance_m,
                },
                "trajectory_sha256": trajectory_digest(result),
            }
        )
    factors = [d["real_time_factor_cpu"] for d in drives]
    report: dict[str, Any] = {
        "benchmark": "drive",
        "method": args.method,
        "run": args.run,
        "provenance": {k: str(v) for k, v in provenance.items()},
        "preset": args.preset,
        "course_seed": args.course_seed,
        "seed": args.seed,
        "lidar": {"azimuth_steps": config.lidar.azimuth_steps, "beams": config.lidar.n_beams},
        "map_cells": list(config.map.shape),
        "map_refresh_hz": config.map_refresh_hz,
        "drives": drives,
        "real_time_factor_cpu": {
            "median": float(np.median(factors)),
            "min": float(np.min(factors)),
            "max": float(np.max(factors)),
        },
        "target_real_time_factor": TARGET_REAL_TIME,
        "meets_target": float(np.median(factors)) >= TARGET_REAL_TIME,
        "machine": machine(args.threads) | {"load_average_1min_before": load_before},
    }
    d = drives[-1]
    print(
        f"{args.method} drive, {args.preset} preset, course {args.course_seed}, "
        f"{args.threads} thread(s)"
    )
    print(
        f"  {d['autonomous_time_s']:.1f} s driven in {d['cpu_s']:.1f} s CPU "
        f"({d['wall_s']:.1f} s wall): {d['real_time_factor_cpu']:.1f}x real time per process"
    )
    for name, seconds in d["stage_cpu_s"].items():
        print(f"  {name:>10} {seconds:8.2f} s CPU")
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0
