"""The pipeline subcommands of `riskmap`: dataset stats, report, demo and reproduce.

``add_commands(subparsers)`` registers them; each handler imports its stage when it runs.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from riskmap.io import write_text_atomic

STATS_HELP = "print counts; write the dataset-difficulty figure"
REPORT_HELP = "write an HTML report of a pipeline folder"
DEMO_HELP = "the main job: simulate, train, evaluate, drive the course, report"
REPRODUCE_HELP = "the full-size experiment (paper-sized data, 4 approximators x 3 seeds; hours)"


@dataclass(frozen=True)
class DatasetStatsRequest:
    """One ``riskmap dataset stats``: which split, and what to write."""

    dir: Path
    """A split folder (holding manifest.json)."""
    out: Path | None = None
    """The difficulty figure's PNG (None: DIR/difficulty.png)."""
    no_headroom: bool = False
    """Skip the headroom (MHD of the zero costmap and of the oracle: two MPPI evaluations)."""
    json: Path | None = None
    """Also write the counts and measures as JSON here (None: print only)."""
    cost_per_metre: bool = False
    """The headroom's solves pay the costmap per metre, like ``riskmap evaluate
    --mppi.cost_per_metre true`` (the pipeline's Table I)."""


@dataclass(frozen=True)
class ReportRequest:
    """One ``riskmap report``: which pipeline folder to draw."""

    dir: Path
    """A folder laid out as `riskmap demo` writes it (the page goes to DIR/report)."""


@dataclass(frozen=True)
class DemoRequest:
    """One ``riskmap demo``: which experiment plan, and where."""

    preset: Literal["tiny", "demo"] = "demo"
    """The plan (``riskmap.experiments.pipeline.PLANS``): tiny (a minute) or demo."""
    out: Path = Path("runs/demo")
    """The pipeline folder (rerunning into it resumes)."""
    device: str = "cpu"
    """Where training, evaluation and the drives run: cpu, cuda or cuda:N (``riskmap train
    --device``)."""
    workers: int = 1
    """Worker processes (an integer >= 1) for simulate's runs, evaluate's batches and the
    drives; 1 runs without Ray, N > 1 on one local Ray runtime (``riskmap[ray]``)."""
    ray_address: str | None = None
    """Join this Ray cluster (``host:port`` or ``auto``) instead of a local runtime."""


@dataclass(frozen=True)
class ReproduceRequest:
    """One ``riskmap reproduce``: the paper-sized plan, and where."""

    preset: Literal["paper"] = "paper"
    """The plan (``riskmap.experiments.pipeline.PLANS``): paper."""
    out: Path = Path("runs/paper")
    """The pipeline folder (rerunning into it resumes)."""
    device: str = "cpu"
    """Where training, evaluation and the drives run: cpu, cuda or cuda:N (``riskmap train
    --device``)."""
    workers: int = 1
    """Worker processes (an integer >= 1) for simulate's runs, evaluate's batches and the
    drives; 1 runs without Ray, N > 1 on one local Ray runtime (``riskmap[ray]``)."""
    ray_address: str | None = None
    """Join this Ray cluster (``host:port`` or ``auto``) instead of a local runtime."""


def add_commands(commands: Any) -> None:
    """Add dataset to the `riskmap` subparsers (simulate and train: ``riskmap.cli.simulate``,
    ``riskmap.cli.train``)."""
    dataset = commands.add_parser("dataset", help="inspect a dataset split folder")
    actions = dataset.add_subparsers(dest="dataset_command", metavar="ACTION")
    actions.required = True
    stats = actions.add_parser("stats", help=STATS_HELP, add_help=False, prefix_chars="\x00")
    stats.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    stats.set_defaults(handler=_dataset_stats)


def add_report_commands(commands: Any) -> None:
    """Add report, demo and reproduce (they call the other commands, so they are registered
    last); each parses its request (``parse_report``, ``parse_demo``) when it runs."""
    for name, help_line, handler in (
        ("report", REPORT_HELP, _report),
        ("demo", DEMO_HELP, _demo),
        ("reproduce", REPRODUCE_HELP, _reproduce),
    ):
        sub = commands.add_parser(name, help=help_line, add_help=False, prefix_chars="\x00")
        sub.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        sub.set_defaults(handler=handler)


def report_parser() -> Any:
    """The jsonargparse parser of ``riskmap report``: ``ReportRequest`` (``dir`` positional)."""
    from riskmap.cli.config import request_parser

    return request_parser(
        ReportRequest,
        "riskmap report",
        REPORT_HELP + ".",
        {"dir": "a folder laid out as `riskmap demo` writes it"},
    )


def parse_report(argv: Sequence[str]) -> ReportRequest:
    """The ``ReportRequest`` of ``riskmap report`` arguments."""
    from riskmap.cli.config import parse_request

    request: ReportRequest = parse_request(ReportRequest, report_parser(), argv)
    return request


def demo_parser(reproduce: bool = False) -> Any:
    """The jsonargparse parser of ``riskmap demo`` (``DemoRequest``) or, with ``reproduce``,
    ``riskmap reproduce`` (``ReproduceRequest``)."""
    from riskmap.cli.config import request_parser

    if reproduce:
        return request_parser(ReproduceRequest, "riskmap reproduce", REPRODUCE_HELP + ".")
    return request_parser(DemoRequest, "riskmap demo", DEMO_HELP + ".")


def parse_demo(argv: Sequence[str], reproduce: bool = False) -> DemoRequest | ReproduceRequest:
    """The ``DemoRequest`` (``ReproduceRequest`` with ``reproduce``) of the arguments."""
    from riskmap.cli.config import parse_request

    cls = ReproduceRequest if reproduce else DemoRequest
    request: DemoRequest | ReproduceRequest = parse_request(cls, demo_parser(reproduce), argv)
    return request


def _report(args: argparse.Namespace) -> int:
    from riskmap.report.html import write_report

    print(f"report: {write_report(parse_report(args.argv).dir)}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    return run_demo(parse_demo(args.argv))


def _reproduce(args: argparse.Namespace) -> int:
    return run_demo(parse_demo(args.argv, reproduce=True))


def run_demo(request: DemoRequest | ReproduceRequest) -> int:
    """The experiment through the library (``riskmap.experiments.pipeline``), each step shown
    as the command it equals; rerunning resumes."""
    from riskmap.cli.train import TrainBars
    from riskmap.experiments.pipeline import PLANS, run_pipeline

    class Edge:
        train_progress = TrainBars()

        def announce(self, step: Any, kept: bool) -> None:
            line = f"\n$ riskmap {' '.join(step.argv)}"
            print(line + (f"\n(kept: {step.done} exists)" if kept else ""), flush=True)

        def dataset_stats(self, split: Path, cost_per_metre: bool = False) -> None:
            dataset_stats_of(DatasetStatsRequest(dir=split, cost_per_metre=cost_per_metre))

        def report(self, root: Path) -> Path:
            from riskmap.report.html import write_report

            return Path(write_report(root))

        def show(self, text: str) -> None:
            print(text, end="", flush=True)

    from riskmap.parallel import FanoutConfig

    fanout = FanoutConfig(request.workers, request.ray_address)
    page = run_pipeline(PLANS[request.preset], Path(request.out), Edge(), fanout, request.device)
    print(f"\ndone: open {page}")
    return 0


def stats_parser() -> Any:
    """The jsonargparse parser of ``riskmap dataset stats``: the fields of
    ``DatasetStatsRequest`` (``dir`` positional, ``--no-headroom`` a switch)."""
    from riskmap.cli.config import config_parser

    parser = config_parser("riskmap dataset stats", STATS_HELP + ".")
    parser.add_argument("dir", type=str, help="a split folder (holding manifest.json)")
    parser.add_argument(
        "--no_headroom",
        action="store_true",
        help="alias --no-headroom: skip the headroom (MHD of the zero costmap and of the oracle: "
        "two MPPI evaluations)",
    )
    parser.add_class_arguments(
        DatasetStatsRequest, nested_key=None, fail_untyped=True, skip={"dir", "no_headroom"}
    )
    return parser


def parse_stats(argv: Sequence[str]) -> DatasetStatsRequest:
    """The ``DatasetStatsRequest`` of ``riskmap dataset stats`` arguments."""
    from riskmap.cli.config import translate_legacy

    translated, _ = translate_legacy("riskmap dataset stats", argv, ())
    parser = stats_parser()
    values = parser.instantiate(parser.parse_args(translated))
    return DatasetStatsRequest(
        dir=Path(values.dir),
        out=values.out,
        no_headroom=bool(values.no_headroom),
        json=values.json,
        cost_per_metre=bool(values.cost_per_metre),
    )


def _dataset_stats(args: argparse.Namespace) -> int:
    return dataset_stats_of(parse_stats(args.argv))


def dataset_stats_of(args: DatasetStatsRequest) -> int:
    """Print a split's counts and informativeness; write its figure (and JSON)."""
    from riskmap.data import dataset_difficulty
    from riskmap.data.validate import check_split
    from riskmap.eval.informativeness import format_informativeness, informativeness
    from riskmap.report.dataset import dataset_stats, format_stats, plot_difficulty

    check_split(args.dir)  # a damaged split gets a list of its problems, not a summary
    stats = dataset_stats(args.dir)
    print(format_stats(stats))
    measures = informativeness(
        args.dir, with_headroom=not args.no_headroom, cost_per_metre=args.cost_per_metre
    )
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
