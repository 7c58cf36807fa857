"""The `riskmap` command. Subcommands import their heavy dependencies only when they run."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import riskmap
from riskmap.cli.commands import add_commands, add_report_commands
from riskmap.cli.evaluate import add_eval_commands
from riskmap.cli.ingest import add_ingest_commands
from riskmap.cli.navigate import add_nav_commands
from riskmap.cli.progress import configure_logging
from riskmap.cli.simulate import add_simulate_command
from riskmap.cli.train import add_train_command

BENCHMARKS = {
    "mppi": ("riskmap.bench.mppi", "time MPPI solves (irl and mpc presets) against pytorch-mppi"),
    "mapping": (
        "riskmap.bench.mapping",
        "time one 160 x 160 x 12 lidar feature map from 300k and 1.2M points",
    ),
    "train": (
        "riskmap.bench.train",
        "time IRL training steps (linear, resnet), value iteration, and ensemble + CVaR",
    ),
    "ingest": (
        "riskmap.bench.ingest",
        "time bag ingestion (ROS 1, ROS 2 sqlite3, mcap) of 32 x 1800-point clouds, scans/s",
    ),
    "sim": (
        "riskmap.bench.sim",
        "time world generation and one 32 x 1800-ray lidar scan of the simulated site",
    ),
    "fanout": (
        "riskmap.bench.fanout",
        "1 worker against N on Ray: simulate samples/s and closed-loop drives/s, speed-up",
    ),
    "costmap": (
        "riskmap.bench.costmap",
        "time one closed-loop costmap refresh (E 16 ensemble + CVaR): network vs inference path",
    ),
    "drive": (
        "riskmap.bench.drive",
        "time one closed-loop drive (oracle or a learned run): real-time factor, stage CPU times",
    ),
    "ddp": (
        "riskmap.bench.ddp",
        "time training per sample in 1 process against N torchrun processes (gloo, CPU)",
    ),
}
"""Benchmark name -> (module with configure(parser) and run(args) -> int, help line)."""


RENDER_HELP = "draw a world, one lidar scan, the mapper's features and the true cost as a PNG"


@dataclass(frozen=True)
class SimRenderRequest:
    """One ``riskmap sim render``: which world, and where to draw it."""

    seed: int = 0
    """World seed (integer >= 0)."""
    out: Path = Path("world.png")
    """The PNG's path."""
    preset: str = "default"
    """World preset: default or tiny."""


def parse_sim_render(argv: Sequence[str]) -> SimRenderRequest:
    """The ``SimRenderRequest`` of ``riskmap sim render`` arguments."""
    from riskmap.cli.config import parse_request, request_parser

    parser = request_parser(SimRenderRequest, "riskmap sim render", RENDER_HELP + ".")
    request: SimRenderRequest = parse_request(SimRenderRequest, parser, argv)
    return request


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="riskmap",
        description="Learn risk-aware off-road costmaps from expert driving (MaxEnt IRL + MPPI).",
    )
    parser.add_argument("--version", action="version", version=f"riskmap {riskmap.__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    commands.required = True

    bench = commands.add_parser("bench", help="run a benchmark, print its table, write JSON")
    names = bench.add_subparsers(dest="benchmark", metavar="NAME")
    names.required = True
    for name, (_, help_line) in BENCHMARKS.items():
        sub = names.add_parser(name, help=help_line, add_help=False, prefix_chars="\x00")
        sub.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        sub.set_defaults(handler=_bench)

    sim = commands.add_parser("sim", help="the procedural off-road world and its lidar")
    sim_commands = sim.add_subparsers(dest="sim_command", metavar="COMMAND")
    sim_commands.required = True
    render = sim_commands.add_parser(
        "render", help=RENDER_HELP, add_help=False, prefix_chars="\x00"
    )
    render.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    render.set_defaults(handler=_sim_render)
    add_simulate_command(commands)
    add_commands(commands)
    add_train_command(commands)
    add_eval_commands(commands)
    add_ingest_commands(commands)
    add_nav_commands(commands)
    add_report_commands(commands)
    add_verbosity_flags(parser)
    return parser


VERBOSE_FLAGS = ("-v", "--verbose")
"""More diagnostics on stderr (debug lines); repeatable."""
QUIET_FLAGS = ("-q", "--quiet")
"""Only results (stdout) and errors: no progress, notes or warnings."""


def add_verbosity_flags(parser: argparse.ArgumentParser, top: bool = True) -> None:
    """``-v/--verbose`` and ``-q/--quiet`` on ``parser`` and every subcommand under it. A
    subcommand that passes its arguments on as they are (``argv``, ``prefix_chars`` without
    '-': train, navigate, simulate) has them taken out of its ``argv`` by ``verbosity``."""
    if "-" in parser.prefix_chars:
        default = 0 if top else argparse.SUPPRESS
        group = parser.add_argument_group("output")
        group.add_argument(
            *VERBOSE_FLAGS, action="count", default=default, help="more diagnostics on stderr"
        )
        group.add_argument(
            *QUIET_FLAGS,
            action="store_true",
            default=False if top else argparse.SUPPRESS,
            help="only results on stdout and errors on stderr (no progress, no notes)",
        )
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in set(action.choices.values()):
                add_verbosity_flags(sub, top=False)


def verbosity(args: argparse.Namespace) -> int:
    """-1 (quiet), 0, or the count of -v, from the parsed flags and a pass-through ``argv``
    (whose -v/-q tokens before a ``--`` are removed); ValueError if both are given."""
    verbose, quiet = int(getattr(args, "verbose", 0)), bool(getattr(args, "quiet", False))
    rest = getattr(args, "argv", None)
    if isinstance(rest, list):
        end = rest.index("--") if "--" in rest else len(rest)
        kept = []
        for i, token in enumerate(rest):
            if i < end and token in VERBOSE_FLAGS:
                verbose += 1
            elif i < end and token in QUIET_FLAGS:
                quiet = True
            else:
                kept.append(token)
        args.argv = kept
    if verbose and quiet:
        raise ValueError(
            "-v/--verbose and -q/--quiet contradict each other: give one of them (or neither)"
        )
    return -1 if quiet else verbose


def bench_parser(name: str) -> Any:
    """The jsonargparse parser of ``riskmap bench NAME``: the benchmark's own flags
    (``configure(parser)`` of its module), ``--config FILE.yaml`` and ``--print_config``."""
    from riskmap.cli.config import config_parser

    module_name, help_line = BENCHMARKS[name]
    parser = config_parser(f"riskmap bench {name}", help_line + ".")
    importlib.import_module(module_name).configure(parser)
    return parser


def _bench(args: argparse.Namespace) -> int:
    """Parse the benchmark's settings (one config object: flags, or a YAML file) and run it."""
    parser = bench_parser(args.benchmark)
    values = parser.parse_args(list(args.argv)).as_dict()
    values.pop("config", None)
    module = importlib.import_module(BENCHMARKS[args.benchmark][0])
    return int(module.run(argparse.Namespace(**values)))


def _sim_render(args: argparse.Namespace) -> int:
    from riskmap.eval.world_view import world_view
    from riskmap.report.world import plot_world_view

    request = parse_sim_render(args.argv)
    summary = plot_world_view(world_view(request.seed, preset=request.preset), request.out)
    x, y, _, yaw = summary.pose
    print(
        f"wrote {summary.out}: scan at ({x:.1f}, {y:.1f}) m, yaw {yaw:.2f} rad, "
        f"{summary.scan_points} points; tall grass within 15 m with diff > 0.5 m: "
        f"{100 * summary.tall_grass_diff_over_half_m:.0f}%"
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command, ``-v``/``-q`` setting the ``riskmap`` logger (``configure_logging``);
    bad input (ValueError) and a file or folder the system refuses (OSError: missing, not
    writable, a folder where a file goes) exit 2 with one line naming it."""
    args = build_parser().parse_args(argv)
    try:
        configure_logging(verbosity(args))
        return int(args.handler(args))
    except ValueError as error:
        print(f"riskmap: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"riskmap: error: {describe_os_error(error)}", file=sys.stderr)
        return 2


def describe_os_error(error: OSError) -> str:
    """``cannot use PATH: REASON`` (both paths for a rename), from an OSError."""
    reason = error.strerror or str(error)
    paths = [p for p in (error.filename, error.filename2) if p is not None]
    if not paths:
        return f"{type(error).__name__}: {reason}"
    named = " -> ".join(repr(str(p)) for p in paths)
    return f"cannot use {named}: {reason}"


if __name__ == "__main__":
    sys.exit(main())
