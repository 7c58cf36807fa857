"""The log subcommands of `riskmap`: ingest, map, costmap.

``add_ingest_commands(subparsers)`` registers them; each handler imports its stage when it runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def add_ingest_commands(commands: Any) -> None:
    """Add ingest, map and costmap to the `riskmap` subparsers."""
    ingest = commands.add_parser(
        "ingest", help="read ROS 1/2 bags or KITTI folders into a dataset split"
    )
    ingest.add_argument("logs", nargs="+", type=Path, metavar="BAG", help="bags or KITTI folders")
    ingest.add_argument("--out", required=True, type=Path, help="the split's folder")
    ingest.add_argument("--split", default="train", choices=("train", "test"))
    _add_log_options(ingest)
    ingest.add_argument("--horizon", type=int, default=None, help="expert states T per sample")
    ingest.set_defaults(handler=_ingest)

    mapping = commands.add_parser("map", help="one point cloud file (LAS/LAZ, .bin) to features")
    mapping.add_argument("file", type=Path, help=".las, .laz, .bin (KITTI) or .npy")
    mapping.add_argument("--out", required=True, type=Path, help="features .npz")
    mapping.add_argument("--png", type=Path, default=None, help="layers PNG (default OUT.png)")
    mapping.add_argument("--map-size", type=float, default=None, help="map edge [m] (80)")
    mapping.add_argument("--resolution", type=float, default=None, help="[m/cell] (0.5)")
    mapping.add_argument("--pose", default=None, help="x,y,z,yaw the map is built around")
    mapping.set_defaults(handler=_map)

    costmap = commands.add_parser(
        "costmap", help="run a trained ensemble over a bag; write GridMaps to a bag"
    )
    costmap.add_argument("--run", required=True, type=Path, help="run folder or checkpoint")
    costmap.add_argument("--bag", required=True, type=Path, help="input bag")
    costmap.add_argument(
        "--out", required=True, type=Path, help="output bag, a new path (never replaced)"
    )
    costmap.add_argument("--nu", type=float, nargs="+", default=[0.0], help="CVaR levels")
    costmap.add_argument("--features", action="store_true", help="add the 12 feature layers")
    costmap.add_argument(
        "--format", default=None, choices=("ros1", "sqlite3", "mcap"), help="default: input's"
    )
    costmap.add_argument("--topic", default="/riskmap/costmap", help="GridMap topic")
    costmap.add_argument(
        "--occupancy-grid", nargs="?", const="", default=None, metavar="COST_LAYER",
        help="also write nav_msgs/OccupancyGrid of a cost layer (default: the first --nu's)",
    )  # fmt: skip
    _add_log_options(costmap)
    costmap.set_defaults(handler=_costmap)


def _add_log_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="default", help="default, tartandrive2 or rellis3d")
    parser.add_argument("--points", default=None, help="sensor_msgs/PointCloud2 topic")
    parser.add_argument("--odom", default=None, help="nav_msgs/Odometry topic")
    parser.add_argument("--steer", default=None, help="optional std_msgs/Float32|64 steer [rad]")
    parser.add_argument(
        "--sensor-to-base", default=None, help="x,y,z,roll,pitch,yaw cloud frame -> base (m, rad)"
    )
    parser.add_argument("--map-size", type=float, default=None, help="map edge [m] (80)")
    parser.add_argument("--resolution", type=float, default=None, help="[m/cell] (0.5)")


def _numbers(text: str, n: int, flag: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as error:
        raise ValueError(f"{flag} must be {n} comma-separated numbers, got {text!r}") from error
    if len(values) != n:
        raise ValueError(f"{flag} must be {n} comma-separated numbers, got {text!r}")
    return values


MAX_MAP_CELLS = 4096 * 4096
"""Most cells nx * ny a map may have (16.8 M: a 2 km square at 0.5 m/cell); the paper's is 160 x
160. Larger maps are refused up front rather than failing to allocate."""
FEATURE_BYTES_PER_CELL = 12 * 4
"""Bytes [B] of one cell's 12 float32 feature layers (the mapper needs several times more)."""


def _map_config(args: argparse.Namespace, base: Any) -> Any:
    from dataclasses import replace

    if args.map_size is not None:
        base = replace(base, size_m=(args.map_size, args.map_size))
    if args.resolution is not None:
        base = replace(base, resolution=args.resolution)
    _check_map_cells(base)
    return base


def _check_map_cells(config: Any) -> None:
    """ValueError naming --map-size and --resolution if the map has more than MAX_MAP_CELLS."""
    import math

    sx, sy = (float(v) for v in config.size_m)
    res = float(config.resolution)
    if not (math.isfinite(sx) and math.isfinite(sy) and math.isfinite(res) and res > 0):
        return  # MapConfig names what is wrong
    cells = math.ceil(sx / res) * math.ceil(sy / res)
    if cells > MAX_MAP_CELLS:
        raise ValueError(
            f"--map-size {sx:g} m at --resolution {res:g} m/cell is {cells:.3g} cells; at most "
            f"{MAX_MAP_CELLS} are allowed (a {math.isqrt(MAX_MAP_CELLS)} x "
            f"{math.isqrt(MAX_MAP_CELLS)} map). Its feature layers alone would take "
            f"{_bytes(cells * FEATURE_BYTES_PER_CELL)} of memory"
        )


def _bytes(n: float) -> str:
    """A byte count in words: ``3.2 GiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"


def _log_config(args: argparse.Namespace, needs_cloud_topic: bool = True) -> Any:
    from riskmap.ingest.config import IngestConfig
    from riskmap.ingest.frames import Transform

    config = IngestConfig.from_preset(args.preset)
    changes: dict[str, Any] = {"map": _map_config(args, config.map)}
    if args.points:
        changes["points_topic"] = args.points
    if args.odom:
        changes["odom_topic"] = args.odom
    if args.steer:
        changes["steer_topic"] = args.steer
    if args.sensor_to_base:
        changes["sensor_to_base"] = Transform.from_xyz_rpy(
            _numbers(args.sensor_to_base, 6, "--sensor-to-base")
        )
    if getattr(args, "horizon", None) is not None:
        changes["horizon_steps"] = args.horizon
    if getattr(args, "split", None) is not None:
        changes["split"] = args.split
    return config.with_(**changes)


def _ingest(args: argparse.Namespace) -> int:
    from riskmap.cli.progress import progress_bar
    from riskmap.data.writer import DatasetWriter
    from riskmap.ingest.kitti import ingest_kitti, is_kitti_folder
    from riskmap.ingest.rosbag import ingest_bag

    config = _log_config(args)
    bags = [p for p in args.logs if not is_kitti_folder(p)]
    if bags and not (config.points_topic and config.odom_topic):
        raise ValueError("bags need --points TOPIC and --odom TOPIC (or a --preset)")
    writer = DatasetWriter(
        args.out, config.split, config.settings(), dt_s=config.dt_s,
        horizon_steps=config.horizon_steps,
    )  # fmt: skip
    totals: dict[str, Any] = {"clouds": 0, "written": 0, "skipped": 0, "seconds": 0.0}
    longest_s = 0.0
    for log in args.logs:
        with progress_bar(None, unit="scan", desc=f"ingest {log.name}") as bar:

            def total(n: int, bar: Any = bar) -> None:
                bar.total = n
                bar.refresh()

            def advance(n: int, bar: Any = bar) -> None:
                bar.update(n)

            if is_kitti_folder(log):
                report = ingest_kitti(log, writer, config, progress=advance, on_total=total)
            else:
                report = ingest_bag(log, writer, config, progress=advance, on_total=total)
        for line in report.warnings():
            print(f"{log.name}: warning: {line}")
        print(
            f"{log.name}: {report.clouds_read} clouds, {report.samples_written} samples written, "
            f"{report.samples_skipped_existing} already there; {report.scans_per_s:.1f} scans/s"
        )
        _append_report(Path(args.out) / "ingest_report.jsonl", report.to_json())
        totals["clouds"] += report.clouds_read
        totals["written"] += report.samples_written
        totals["skipped"] += report.samples_skipped_existing
        totals["seconds"] += report.seconds
        longest_s = max(longest_s, report.odom_span_s)
    if totals["written"] == 0 and totals["skipped"] == 0:
        window_s = config.horizon_steps * config.dt_s
        raise ValueError(
            f"no samples from {len(args.logs)} log(s) ({totals['clouds']} clouds): a sample needs "
            f"a full map ({config.used_scans} clouds) and then --horizon T = "
            f"{config.horizon_steps} expert states ({window_s:g} s at {config.dt_s:g} s) of "
            f"odometry without a gap; the longest log's odometry spans {longest_s:.1f} s. "
            f"Give a shorter --horizon or longer logs (see the warnings above)"
        )
    if config.split == "train" and writer.existing_ids():
        writer.finalize()
    rate = totals["clouds"] / totals["seconds"] if totals["seconds"] > 0 else float("nan")
    print(
        f"{config.split}: {totals['written']} samples written, {totals['skipped']} already there, "
        f"{totals['clouds']} clouds at {rate:.1f} scans/s -> {args.out}"
    )
    return 0


def _append_report(path: Path, entry: dict[str, Any]) -> None:
    with path.open("a", encoding="utf-8") as handle:
        handle.write(json.dumps(entry) + "\n")


def _map(args: argparse.Namespace) -> int:
    from riskmap.ingest.mapfile import map_file, save_features
    from riskmap.io import check_output_file
    from riskmap.mapping.features import MapConfig
    from riskmap.report.features import plot_features

    config = _map_config(args, MapConfig.paper())
    pose = tuple(_numbers(args.pose, 4, "--pose")) if args.pose else None
    png = args.png if args.png is not None else Path(args.out).with_suffix(".png")
    check_output_file(args.out, "--out")
    check_output_file(png, "--png")
    features = map_file(args.file, config, pose)  # type: ignore[arg-type]
    save_features(args.out, features)
    plot_features(png, features, title=str(args.file.name))
    known = int((features.data[-1] < 0.5).sum())
    print(
        f"{args.file}: {features.n_points} points in the map, {known} known cells of "
        f"{features.grid.num_cells} -> {args.out}, {png}"
    )
    return 0


def _training_map(run: Path) -> dict[str, Any] | None:
    """size_m and resolution of the maps a run was trained on: the first sample of the training
    split its config.yaml names; None when the run is a bare checkpoint or the split is gone."""
    from riskmap.costmaps.costmapper import training_split
    from riskmap.data.format import list_sample_ids, load_sample_info, sample_path

    data = training_split(run)
    if data is None or not data.is_dir():
        return None
    ids = list_sample_ids(data)
    if not ids:
        return None
    grid = load_sample_info(sample_path(data, ids[0]))["grid"]
    return {"size_m": tuple(float(s) for s in grid.size_m), "resolution": float(grid.resolution)}


def _costmap(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from riskmap.costmaps.cvar import check_nu
    from riskmap.export.costmap import check_new_output, export_costmaps
    from riskmap.ingest.rosbag import bag_path

    for nu in args.nu:  # every argument is checked before anything is written
        try:
            check_nu(nu)
        except ValueError:
            raise ValueError(f"--nu must be CVaR risk levels in [-1, 1], got {nu!r}") from None
    bag_path(args.bag)
    check_new_output(Path(args.out), args.bag)
    if not Path(args.run).exists():
        raise ValueError(f"--run {str(args.run)!r} does not exist (a run folder or checkpoint)")
    config = _log_config(args)
    if not (config.points_topic and config.odom_topic):
        raise ValueError("costmap needs --points TOPIC and --odom TOPIC (or a --preset)")
    trained = _training_map(Path(args.run))
    if trained is not None:
        config = config.with_(map=_map_config(args, replace(config.map, **trained)))
        print(f"map as the run was trained: {trained} (flags override)")
    from riskmap.costmaps.run_folder import RunFolder

    checkpoint = RunFolder(args.run).checkpoint if Path(args.run).is_dir() else args.run
    report = export_costmaps(
        checkpoint, args.bag, args.out, config, list(args.nu),
        with_features=args.features, kind=args.format, topic=args.topic,
        occupancy_layer=args.occupancy_grid,
    )  # fmt: skip
    if report.ingest is not None:
        for line in report.ingest.warnings():
            print(f"{args.bag.name}: warning: {line}")
    print(
        f"{report.maps} GridMaps ({', '.join(report.layers)}) on {args.topic} and "
        f"{report.odometry_copied} odometry messages -> {args.out} ({report.kind})"
    )
    return 0
