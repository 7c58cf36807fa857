"""The `riskmap` command. Subcommands import their heavy dependencies only when they run."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

import riskmap

BENCHMARKS = {
    "mppi": ("riskmap.bench.mppi", "time MPPI solves (irl and mpc presets) against pytorch-mppi"),
    "mapping": (
        "riskmap.bench.mapping",
        "time one 160 x 160 x 12 lidar feature map from 300k and 1.2M points",
    ),
}
"""Benchmark name -> (module with configure(parser) and run(args) -> int, help line)."""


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
    for name, (module_name, help_line) in BENCHMARKS.items():
        sub = names.add_parser(name, help=help_line, description=help_line)
        module = importlib.import_module(module_name)
        module.configure(sub)
        sub.set_defaults(handler=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except ValueError as error:
        print(f"riskmap: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
