"""The pipeline subcommands of `riskmap`: dataset stats, report, demo and reproduce.

``add_commands(subparsers)`` registers them; each handler imports its stage when it runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from riskmap.io import write_text_atomic


def add_commands(commands: Any) -> None:
    """Add dataset to the `riskmap` subparsers (simulate and train: ``riskmap.cli.simulate``,
    ``riskmap.cli.train``)."""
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
    from riskmap.eval.scene import write_expert_site

    site = write_expert_site(args.dir)  # the expert's world, drawn under its runs by the report
    if site is not None:
        print(f"expert site: {site}")
    if args.json is not None:
        text = json.dumps({**stats, "informativeness": measures}, indent=2) + "\n"
        write_text_atomic(args.json, text)
        print(f"stats JSON: {args.json}")
    return 0
