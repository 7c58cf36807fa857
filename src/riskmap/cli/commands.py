"""The pipeline subcommands of `riskmap`: simulate, dataset stats, train.

``add_commands(subparsers)`` registers them; each handler imports its stage when it runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from riskmap.io import write_text_atomic


def add_commands(commands: Any) -> None:
    """Add simulate and dataset to the `riskmap` subparsers (train: ``riskmap.cli.train``)."""
    simulate = commands.add_parser(
        "simulate", help="drive the expert through simulated worlds and write a dataset split"
    )
    simulate.add_argument("--out", required=True, type=Path, help="the split's folder")
    simulate.add_argument("--preset", default="demo", help="tiny, demo or paper")
    simulate.add_argument("--seed", type=int, default=0, help="dataset seed (integer >= 0)")
    simulate.add_argument("--split", default="train", choices=("train", "test"))
    simulate.add_argument(
        "--world",
        default="standard",
        choices=("standard", "novel"),
        help="novel: test worlds with rubble, a terrain no training split holds",
    )
    simulate.add_argument(
        "--driving-s",
        type=float,
        default=None,
        metavar="SECONDS",
        help="accepted driving time of the split [s] (default: the preset's); e.g. a small "
        "validation split: --split test --seed 1 --driving-s 30",
    )
    simulate.set_defaults(handler=_simulate)

    dataset = commands.add_parser("dataset", help="inspect a dataset split folder")
    actions = dataset.add_subparsers(dest="dataset_command", metavar="ACTION")
    actions.required = True
    stats = actions.add_parser("stats", help="print counts; write the dataset-difficulty figure")
    stats.add_argument("dir", type=Path, help="a split folder (holding manifest.json)")
    stats.add_argument("--out", type=Path, default=None, help="PNG (default DIR/difficulty.png)")
    stats.add_argument(
        "--no-headroom",
        action="store_true",
        help="skip the headroom (MHD of the zero costmap and of the oracle: two MPPI evaluations)",
    )
    stats.add_argument(
        "--json", type=Path, default=None, help="also write the counts and measures as JSON here"
    )
    stats.set_defaults(handler=_dataset_stats)


def add_report_commands(commands: Any) -> None:
    """Add report and demo (they call the other commands, so they are registered last)."""
    report = commands.add_parser("report", help="write an HTML report of a pipeline folder")
    report.add_argument("dir", type=Path, help="a folder laid out as `riskmap demo` writes it")
    report.set_defaults(handler=_report)
    demo = commands.add_parser(
        "demo", help="the main job: simulate, train, evaluate, drive the course, report"
    )
    demo.add_argument("--preset", default="demo", choices=("tiny", "demo"))
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="the pipeline folder")
    demo.set_defaults(handler=_demo)
    reproduce = commands.add_parser(
        "reproduce",
        help="the full-size experiment (paper-sized data, 4 approximators x 3 seeds; hours)",
    )
    reproduce.add_argument("--preset", default="paper", choices=("paper",))
    reproduce.add_argument(
        "--out", type=Path, default=Path("runs/paper"), help="the pipeline folder"
    )
    reproduce.set_defaults(handler=_demo)


def _report(args: argparse.Namespace) -> int:
    from riskmap.report.html import write_report

    print(f"report: {write_report(args.dir)}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    """The experiment through the library (``riskmap.experiments.pipeline``), each step shown
    as the command it equals; rerunning resumes."""
    from riskmap.cli.train import TrainBars
    from riskmap.experiments.pipeline import PLANS, run_pipeline

    class Edge:
        train_progress = TrainBars()

        def announce(self, step: Any, kept: bool) -> None:
            line = f"\n$ riskmap {' '.join(step.argv)}"
            print(line + (f"\n(kept: {step.done} exists)" if kept else ""), flush=True)

        def dataset_stats(self, split: Path) -> None:
            _dataset_stats(argparse.Namespace(dir=split, out=None, no_headroom=False, json=None))

        def report(self, root: Path) -> Path:
            from riskmap.report.html import write_report

            return Path(write_report(root))

    page = run_pipeline(PLANS[args.preset], Path(args.out), Edge())
    print(f"\ndone: open {page}")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from riskmap.experiments.generate import SimulationConfig, simulate_split

    total = SimulationConfig.from_preset(args.preset).driving_s[args.split]
    if args.driving_s is not None and args.driving_s > 0:  # a bad one is refused below, named
        total = args.driving_s
    with tqdm(total=total, unit="s", desc=f"simulate {args.split}", leave=True) as bar:

        def advance(seconds: float) -> None:
            bar.update(min(seconds, max(total - bar.n, 0.0)))

        report = simulate_split(
            args.out,
            args.preset,
            args.split,
            seed=args.seed,
            driving_s=args.driving_s,
            variant=args.world,
            progress=advance,
        )
    print(
        f"{args.split}: {report.samples_written} samples written, "
        f"{report.samples_skipped_existing} already there; {report.runs_accepted} runs kept, "
        f"{report.runs_discarded_lethal} discarded for entering a lethal cell, "
        f"{report.runs_unreachable + report.runs_goal_missed} without a reachable goal; "
        f"{report.driving_s:.0f} s of driving in worlds {report.worlds} -> {args.out}"
    )
    return 0


def _dataset_stats(args: argparse.Namespace) -> int:
    from riskmap.data import dataset_difficulty
    from riskmap.data.validate import check_split
    from riskmap.eval.informativeness import format_informativeness, informativeness
    from riskmap.report.dataset import dataset_stats, format_stats, plot_difficulty

    check_split(args.dir)  # a damaged split gets a list of its problems, not a summary
    stats = dataset_stats(args.dir)
    print(format_stats(stats))
    measures = informativeness(args.dir, with_headroom=not args.no_headroom)
    print(format_informativeness(measures))
    out = args.out if args.out is not None else Path(args.dir) / "difficulty.png"
    plot_difficulty(dataset_difficulty(args.dir), out)
    print(f"difficulty figure: {out}")
    if args.json is not None:
        text = json.dumps({**stats, "informativeness": measures}, indent=2) + "\n"
        write_text_atomic(args.json, text)
        print(f"stats JSON: {args.json}")
    return 0
