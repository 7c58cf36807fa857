"""The log subcommands of `riskmap`: ingest, map, costmap.

``add_ingest_commands(subparsers)`` registers them; each handler imports its stage when it runs.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from riskmap.cli.config import (
    LegacyFlag,
    add_dataclass,
    build_dataclass,
    config_parser,
    parse_request,
    real_number,
    request_parser,
    translate_legacy,
)

logger = logging.getLogger(__name__)

MAP_HELP = "one point cloud file (LAS/LAZ, .bin) to features"


@dataclass(frozen=True)
class MapRequest:
    """One ``riskmap map``: a point cloud file, the map around it, and where to write it."""

    file: Path
    """.las, .laz, .bin (KITTI) or .npy."""
    out: Path
    """The features .npz."""
    png: Path | None = None
    """The layers PNG (None: OUT with .png)."""
    map_size: float | None = None
    """Map edge [m] (None: the paper's 80)."""
    resolution: float | None = None
    """[m/cell] (None: the paper's 0.5)."""
    pose: str | None = None
    """x,y,z,yaw the map is built around (None: the cloud's origin)."""


def map_parser() -> Any:
    """The jsonargparse parser of ``riskmap map``: ``MapRequest`` (``file`` positional;
    ``--map-size`` is read as ``--map_size``)."""
    return request_parser(
        MapRequest,
        "riskmap map",
        MAP_HELP + ".",
        positional={"file": ".las, .laz, .bin (KITTI) or .npy"},
        reals={
            "map_size": "alias --map-size: map edge [m] (null: the paper's 80)",
            "resolution": "[m/cell] (null: the paper's 0.5)",
        },
    )


def parse_map(argv: Sequence[str]) -> MapRequest:
    """The ``MapRequest`` of ``riskmap map`` arguments."""
    request: MapRequest = parse_request(MapRequest, map_parser(), argv)
    return request


INGEST_HELP = "read ROS 1/2 bags or KITTI folders into a dataset split"
DEFAULT_PRESET = "default"
"""``--preset`` when none is given (``IngestConfig.default()``: no topics)."""


def _sensor_to_base(text: Any) -> str:
    """``--sensor-to-base x,y,z,roll,pitch,yaw`` (m, rad) as the field's YAML text."""
    from riskmap.ingest.frames import Transform

    transform = Transform.from_xyz_rpy(_numbers(str(text), 6, "--sensor-to-base"))
    return json.dumps({"translation": transform.translation, "rotation": transform.rotation})


LOG_LEGACY: tuple[LegacyFlag, ...] = (
    LegacyFlag("--preset", "preset"),
    LegacyFlag("--points", "points_topic"),
    LegacyFlag("--odom", "odom_topic"),
    LegacyFlag("--steer", "steer_topic"),
    LegacyFlag("--sensor-to-base", "sensor_to_base", convert=_sensor_to_base),
    LegacyFlag("--map-size", "map.size_m", type=float, convert=lambda v: f"[{v!r}, {v!r}]"),
    LegacyFlag("--resolution", "map.resolution", type=float),
    LegacyFlag("--horizon", "horizon_steps", type=int),
)
"""Flags of the argparse CLI, kept as aliases of ``IngestConfig`` fields: ``--points``,
``--odom``, ``--steer`` = ``--points_topic``, ``--odom_topic``, ``--steer_topic``;
``--sensor-to-base x,y,z,roll,pitch,yaw`` = ``--sensor_to_base`` (a transform);
``--map-size S`` = ``--map.size_m [S, S]``; ``--resolution`` = ``--map.resolution``;
``--horizon`` = ``--horizon_steps``; ``--preset`` is read first (it decides the defaults)."""

LOG_ALIASES = """\
aliases kept from earlier versions: --points, --odom, --steer (--*_topic), --sensor-to-base
x,y,z,roll,pitch,yaw [m, rad] (--sensor_to_base), --map-size S (--map.size_m [S, S]),
--resolution (--map.resolution), --horizon (--horizon_steps).
"""

INGEST_EPILOG = (
    """\
examples:
  riskmap ingest log.bag --out data/real --preset tartandrive2
  riskmap ingest a.bag b.bag --out data/r --points /points --odom /odom --map-size 40
  riskmap ingest log.bag --out data/r --preset rellis3d --n_scans 20 --map.resolution 0.25
  riskmap ingest log.bag --out data/r --config ingest.yaml    # a YAML file of the same fields

"""
    + LOG_ALIASES
)


COSTMAP_HELP = "run a trained ensemble over a bag; write GridMaps to a bag"
COSTMAP_EPILOG = (
    """\
examples:
  riskmap costmap --run runs/r0 --bag log.bag --out costmaps.bag --nu -0.9 0 0.9
  riskmap costmap --run runs/r0 --bag log.bag --out c.bag --preset tartandrive2 --occupancy-grid
  riskmap costmap --run runs/r0 --bag log.bag --out c.bag --points /p --odom /o --n_scans 20

The map is the run's training map (size and resolution) unless a flag or --config sets it.
"""
    + LOG_ALIASES
)


def add_ingest_commands(commands: Any) -> None:
    """Add ingest (parsed by ``ingest_parser`` when it runs), map and costmap to the `riskmap`
    subparsers."""
    ingest = commands.add_parser("ingest", help=INGEST_HELP, add_help=False, prefix_chars="\x00")
    ingest.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    ingest.set_defaults(handler=_ingest)

    mapping = commands.add_parser("map", help=MAP_HELP, add_help=False, prefix_chars="\x00")
    mapping.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    mapping.set_defaults(handler=_map)
    costmap = commands.add_parser("costmap", help=COSTMAP_HELP, add_help=False, prefix_chars="\x00")
    costmap.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    costmap.set_defaults(handler=_costmap)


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


def _map_config(args: Any, base: Any) -> Any:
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


def _add_ingest_config(parser: Any, preset: str, trained: dict[str, Any] | None = None) -> None:
    """``--preset`` and every ``IngestConfig`` field as a flag, defaults those of ``preset``
    (its map's ``trained`` size and resolution, if given)."""
    from dataclasses import replace

    from riskmap.ingest.config import PRESETS, IngestConfig

    default = IngestConfig.from_preset(preset)
    if trained is not None:
        default = default.with_(map=replace(default.map, **trained))
    parser.add_argument(
        "--preset",
        type=str,
        default=preset,
        help=f"{', '.join(PRESETS)}: the IngestConfig (topics) the fields start from",
    )
    add_dataclass(parser, IngestConfig, None, default=default)


def ingest_parser(preset: str = DEFAULT_PRESET) -> Any:
    """The jsonargparse parser of ``riskmap ingest``: the logs, ``--out`` and every field of
    ``IngestConfig`` (``--map.*`` the ``MapConfig``), its defaults those of ``preset``."""
    parser = config_parser("riskmap ingest", INGEST_HELP + ".", INGEST_EPILOG)
    parser.add_argument("logs", nargs="+", type=str, help="bags or KITTI folders")
    parser.add_argument("--out", type=str | None, default=None, help="the split's folder")
    _add_ingest_config(parser, preset)
    from riskmap.parallel import FanoutConfig

    add_dataclass(parser, FanoutConfig, None)  # --workers N (one log per task), --ray-address
    return parser


def parse_ingest(argv: Sequence[str]) -> tuple[Any, list[Path], Path]:
    """(``IngestConfig``, the logs, the split's folder) from ``riskmap ingest`` arguments."""
    config, logs, out, _ = parse_ingest_fanout(argv)
    return config, logs, out


def parse_ingest_fanout(argv: Sequence[str]) -> tuple[Any, list[Path], Path, Any]:
    """``parse_ingest``'s values and the ``FanoutConfig`` (``--workers``, ``--ray-address``)."""
    from riskmap.ingest.config import IngestConfig
    from riskmap.parallel import FanoutConfig

    if any(a in ("-h", "--help") for a in argv):  # help needs no valid preset
        ingest_parser().parse_args(["--help"])
    translated, legacy = translate_legacy("riskmap ingest", argv, LOG_LEGACY)
    parser = ingest_parser(str(legacy.get("--preset", DEFAULT_PRESET)))
    parsed = parser.parse_args(translated)
    if parsed.out is None:
        parser.error("--out is required (the split's folder)")
    values = parser.instantiate(parsed)
    config = build_dataclass(IngestConfig, values)
    _check_map_cells(config.map)
    fanout = build_dataclass(FanoutConfig, values)
    return config, [Path(p) for p in values.logs], Path(values.out), fanout


def costmap_parser(preset: str = DEFAULT_PRESET, trained: dict[str, Any] | None = None) -> Any:
    """The jsonargparse parser of ``riskmap costmap``: the run, bags and export flags and every
    field of ``IngestConfig``, its defaults those of ``preset`` with the ``trained`` map."""
    parser = config_parser("riskmap costmap", COSTMAP_HELP + ".", COSTMAP_EPILOG)
    parser.add_argument("--run", type=str | None, default=None, help="run folder or checkpoint")
    parser.add_argument("--bag", type=str | None, default=None, help="input bag")
    parser.add_argument(
        "--out", type=str | None, default=None, help="output bag, a new path (never replaced)"
    )
    parser.add_argument("--nu", type=real_number, nargs="+", default=[0.0], help="CVaR levels")
    parser.add_argument("--features", action="store_true", help="add the 12 feature layers")
    parser.add_argument(
        "--format", type=str | None, default=None, choices=("ros1", "sqlite3", "mcap", None),
        help="the output bag's format (default: the input's)",
    )  # fmt: skip
    parser.add_argument("--topic", type=str, default="/riskmap/costmap", help="GridMap topic")
    parser.add_argument(
        "--occupancy_grid", nargs="?", const="", default=None, metavar="COST_LAYER",
        help="alias --occupancy-grid: also write nav_msgs/OccupancyGrid of a cost layer "
        "(default: the first --nu's)",
    )  # fmt: skip
    parser.add_argument(
        "--device", type=str, default="cpu",
        help="where the ensemble and its CVaR fusion run: cpu, cuda or cuda:N",
    )  # fmt: skip
    _add_ingest_config(parser, preset, trained)
    return parser


def parse_costmap(argv: Sequence[str], trained: dict[str, Any] | None = None) -> tuple[Any, Any]:
    """(the command's settings, ``IngestConfig``) from ``riskmap costmap`` arguments; the map
    defaults to ``trained`` (size_m, resolution) where given."""
    from riskmap.ingest.config import IngestConfig

    if any(a in ("-h", "--help") for a in argv):  # help needs no valid preset
        costmap_parser().parse_args(["--help"])
    translated, legacy = translate_legacy("riskmap costmap", argv, LOG_LEGACY)
    parser = costmap_parser(str(legacy.get("--preset", DEFAULT_PRESET)), trained)
    parsed = parser.parse_args(translated)
    for name, what in (("run", "run folder or checkpoint"), ("bag", "input"), ("out", "output")):
        if parsed[name] is None:
            parser.error(f"--{name} is required (the {what})")
    values = parser.instantiate(parsed)
    config = build_dataclass(IngestConfig, values)
    _check_map_cells(config.map)
    settings = argparse.Namespace(
        run=Path(values.run),
        bag=Path(values.bag),
        out=Path(values.out),
        nu=list(values.nu),
        features=bool(values.features),
        format=values.format,
        topic=values.topic,
        occupancy_grid=values.occupancy_grid,
        device=values.device,
    )
    return settings, config


def _ingest(args: argparse.Namespace) -> int:
    from riskmap.data.writer import DatasetWriter
    from riskmap.ingest.kitti import is_kitti_folder
    from riskmap.ingest.logs import ingest_log, ingest_logs
    from riskmap.parallel import Fanout

    config, logs, out, fanout = parse_ingest_fanout(args.argv)
    bags = [p for p in logs if not is_kitti_folder(p)]
    if bags and not (config.points_topic and config.odom_topic):
        raise ValueError("bags need --points TOPIC and --odom TOPIC (or a --preset)")
    with Fanout(fanout) as pool:  # started first: a refused --ray-address writes nothing
        writer = DatasetWriter(
            out, config.split, config.settings(), dt_s=config.dt_s,
            horizon_steps=config.horizon_steps,
        )  # fmt: skip
        done = (
            ingest_logs(logs, out, config, pool)  # a task per log; a line per log, no bars
            if fanout.uses_ray
            else ((log, _ingest_with_bar(log, writer, config, ingest_log)) for log in logs)
        )
        totals = _report_logs(done, out)
    if totals["written"] == 0 and totals["skipped"] == 0:
        window_s = config.horizon_steps * config.dt_s
        raise ValueError(
            f"no samples from {len(logs)} log(s) ({totals['clouds']} clouds): a sample needs "
            f"a full map ({config.used_scans} clouds) and then --horizon T = "
            f"{config.horizon_steps} expert states ({window_s:g} s at {config.dt_s:g} s) of "
            f"odometry without a gap; the longest log's odometry spans "
            f"{totals['longest_s']:.1f} s. Give a shorter --horizon or longer logs (see the "
            "warnings above)"
        )
    if config.split == "train" and writer.existing_ids():
        writer.finalize()
    rate = totals["clouds"] / totals["seconds"] if totals["seconds"] > 0 else float("nan")
    print(
        f"{config.split}: {totals['written']} samples written, {totals['skipped']} already there, "
        f"{totals['clouds']} clouds at {rate:.1f} scans/s -> {out}"
    )
    return 0


def _report_logs(done: Any, out: Path) -> dict[str, Any]:
    """Print each (log, report) of ``done`` and append it to the split's ingest_report.jsonl
    as it finishes, in log order; the totals."""
    totals: dict[str, Any] = {"clouds": 0, "written": 0, "skipped": 0, "seconds": 0.0}
    totals["longest_s"] = 0.0
    for log, report in done:
        for line in report.warnings():
            logger.warning("%s: %s", log.name, line)
        print(
            f"{log.name}: {report.clouds_read} clouds, {report.samples_written} samples written, "
            f"{report.samples_skipped_existing} already there; {report.scans_per_s:.1f} scans/s"
        )
        _append_report(out / "ingest_report.jsonl", report.to_json())
        totals["clouds"] += report.clouds_read
        totals["written"] += report.samples_written
        totals["skipped"] += report.samples_skipped_existing
        totals["seconds"] += report.seconds
        totals["longest_s"] = max(totals["longest_s"], report.odom_span_s)
    return totals


def _ingest_with_bar(log: Path, writer: Any, config: Any, ingest_log: Any) -> Any:
    """``ingest_log`` of one log with a progress bar over its clouds."""
    from riskmap.cli.progress import progress_bar

    with progress_bar(None, unit="scan", desc=f"ingest {log.name}") as bar:

        def total(n: int) -> None:
            bar.total = n
            bar.refresh()

        return ingest_log(log, writer, config, progress=bar.update, on_total=total)


def _append_report(path: Path, entry: dict[str, Any]) -> None:
    with path.open("a", encoding="utf-8") as handle:
        handle.write(json.dumps(entry) + "\n")


def _map(argv: argparse.Namespace) -> int:
    from riskmap.ingest.mapfile import map_file, save_features
    from riskmap.io import check_output_file
    from riskmap.mapping.features import MapConfig
    from riskmap.report.features import plot_features

    args = parse_map(argv.argv)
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


def _costmap(argv: argparse.Namespace) -> int:
    from riskmap.costmaps.cvar import check_nu
    from riskmap.device import resolve_device
    from riskmap.export.costmap import check_new_output, export_costmaps
    from riskmap.ingest.rosbag import bag_path

    args, config = parse_costmap(argv.argv)
    device = resolve_device(args.device)
    for nu in args.nu:  # every argument is checked before anything is written
        try:
            check_nu(nu)
        except ValueError:
            raise ValueError(f"--nu must be CVaR risk levels in [-1, 1], got {nu!r}") from None
    bag_path(args.bag)
    check_new_output(args.out, args.bag)
    if not args.run.exists():
        raise ValueError(f"--run {str(args.run)!r} does not exist (a run folder or checkpoint)")
    if not (config.points_topic and config.odom_topic):
        raise ValueError("costmap needs --points TOPIC and --odom TOPIC (or a --preset)")
    trained = _training_map(args.run)
    if trained is not None:  # the run's map is the default; a flag or --config overrides it
        _, config = parse_costmap(argv.argv, trained)
        logger.info("map as the run was trained: %s (flags override)", trained)
    from riskmap.costmaps.run_folder import RunFolder

    checkpoint = RunFolder(args.run).checkpoint if args.run.is_dir() else args.run
    report = export_costmaps(
        checkpoint, args.bag, args.out, config, list(args.nu),
        with_features=args.features, kind=args.format, topic=args.topic,
        occupancy_layer=args.occupancy_grid, device=device,
    )  # fmt: skip
    if report.ingest is not None:
        for line in report.ingest.warnings():
            logger.warning("%s: %s", args.bag.name, line)
    print(
        f"{report.maps} GridMaps ({', '.join(report.layers)}) on {args.topic} and "
        f"{report.odometry_copied} odometry messages -> {args.out} ({report.kind})"
    )
    return 0
