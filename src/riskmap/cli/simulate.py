"""`riskmap simulate`: a ``SimulationConfig`` as flags, run by
``riskmap.experiments.generate.simulate_split``.

``--preset tiny|demo|paper|heldout`` picks the named constructor the config starts from; every
field is a flag on top of it (``--expert.dt``, ``--world.extent_m``, ``--lidar.*``, ``--map.*``,
``--runs_per_world``), ``--config FILE.yaml`` sets any of them from a file, ``--help`` lists each
field's docstring and default (the default preset's). A split's manifest records the resolved
config, so a resumed split is refused if the settings changed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from riskmap.cli.config import (
    LegacyFlag,
    add_dataclass,
    build_dataclass,
    config_parser,
    translate_legacy,
)

HELP = "drive the expert through simulated worlds and write a dataset split"
VARIANTS = ("standard", "novel")
"""``--world`` (the world variant; ``riskmap.sim.novel.WORLD_VARIANTS``)."""
DEFAULT_PRESET = "demo"

LEGACY: tuple[LegacyFlag, ...] = (
    LegacyFlag("--preset", "preset"),
    LegacyFlag("--world", "variant", applies=lambda v: v in VARIANTS),
    LegacyFlag("--driving-s", "split_driving_s", type=float),
)
"""``--world standard|novel`` is the variant (``--world.*`` the world's fields); ``--driving-s``
the split's driving time; ``--preset`` is read first (it decides the defaults)."""

EPILOG = """\
examples:
  riskmap simulate --out data/train --preset demo
  riskmap simulate --out data/val --preset demo --split test --seed 1 --driving-s 20
  riskmap simulate --out data/t --preset tiny --expert.cruise_speed 4 --runs_per_world 2
  riskmap simulate --out data/t --preset tiny --world novel --split test   # rubble
  riskmap simulate --out data/train --preset demo --workers 2   # runs on a local Ray runtime
"""


def add_simulate_command(commands: Any) -> None:
    """Register ``simulate``; its flags are parsed by ``simulate_parser`` when it runs."""
    simulate = commands.add_parser("simulate", help=HELP, add_help=False, prefix_chars="\x00")
    simulate.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    simulate.set_defaults(handler=_simulate)


def simulate_parser(preset: str) -> Any:
    """The jsonargparse parser of ``riskmap simulate``, its defaults those of ``preset``."""
    from riskmap.experiments.generate import SPLITS, SimulationConfig
    from riskmap.parallel import FanoutConfig

    parser = config_parser("riskmap simulate", HELP + ".", EPILOG)
    parser.add_argument("--out", type=str | None, default=None, help="the split's folder")
    parser.add_argument(
        "--preset",
        type=str,
        default=preset,
        help="tiny, demo, paper or heldout (multi-world test splits): the SimulationConfig the "
        "fields start from",
    )
    parser.add_argument("--seed", type=int, default=0, help="dataset seed (integer >= 0)")
    parser.add_argument("--split", type=str, default="train", choices=SPLITS)
    parser.add_argument(
        "--variant",
        type=str,
        default="standard",
        choices=VARIANTS,
        help="alias --world: novel makes test worlds with rubble, a terrain no training split "
        "holds",
    )
    parser.add_argument(
        "--split_driving_s",
        type=float | None,
        default=None,
        help="alias --driving-s: accepted driving time of the split [s] (default: the "
        "preset's); e.g. a small validation split: --split test --seed 1 --driving-s 30",
    )
    add_dataclass(parser, SimulationConfig, None, default=SimulationConfig.from_preset(preset))
    add_dataclass(parser, FanoutConfig, None)  # --workers N, --ray-address ADDR
    return parser


def parse_simulate(argv: Sequence[str]) -> tuple[Any, argparse.Namespace]:
    """(``SimulationConfig``, the command's other settings) from ``riskmap simulate`` argv."""
    from riskmap.experiments.generate import SimulationConfig
    from riskmap.parallel import FanoutConfig

    translated, legacy = translate_legacy("riskmap simulate", argv, LEGACY)
    parser = simulate_parser(str(legacy.get("--preset", DEFAULT_PRESET)))
    parsed = parser.parse_args(translated)
    if parsed.out is None:
        parser.error("--out is required (the split's folder)")
    values = parser.instantiate(parsed)
    settings = argparse.Namespace(
        out=Path(values.out),
        preset=values.preset,
        seed=values.seed,
        split=values.split,
        world=values.variant,
        driving_s=values.split_driving_s,
        fanout=build_dataclass(FanoutConfig, values),
    )
    return build_dataclass(SimulationConfig, values), settings


def _simulate(args: argparse.Namespace) -> int:
    from riskmap.cli.progress import progress_bar
    from riskmap.experiments.generate import simulate_split

    if any(a in ("-h", "--help") for a in args.argv):  # help needs no valid preset
        simulate_parser(DEFAULT_PRESET).parse_args(["--help"])
    config, run = parse_simulate(args.argv)
    total = config.driving_s[run.split]
    if run.driving_s is not None and run.driving_s > 0:  # a bad one is refused below, named
        total = run.driving_s
    bars: list[Any] = []  # opened at the first progress: a refused setting draws no bar

    def advance(seconds: float) -> None:
        if not bars:
            bars.append(progress_bar(total=total, unit="s", desc=f"simulate {run.split}"))
        bar = bars[0]
        bar.update(min(seconds, max(total - bar.n, 0.0)))

    try:
        report = simulate_split(
            run.out,
            run.preset,
            run.split,
            seed=run.seed,
            driving_s=run.driving_s,
            variant=run.world,
            progress=advance,
            config=config,
            fanout=run.fanout,
        )
    finally:
        for bar in bars:
            bar.close()
    print(
        f"{run.split}: {report.samples_written} samples written, "
        f"{report.samples_skipped_existing} already there; {report.runs_accepted} runs kept, "
        f"{report.runs_discarded_lethal} discarded for entering a lethal cell, "
        f"{report.runs_unreachable + report.runs_goal_missed} without a reachable goal; "
        f"{report.driving_s:.0f} s of driving in worlds {report.worlds} -> {run.out}",
        file=sys.stdout,
    )
    return 0


__all__ = ["add_simulate_command", "parse_simulate", "simulate_parser"]
