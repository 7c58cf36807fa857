"""The evaluation subcommands of `riskmap`: evaluate (Table I's metric per method) and table.

``add_eval_commands(subparsers)`` registers them; each handler imports its stage when it runs.

- ``riskmap evaluate --run RUN --data TEST [--nu 0]``: the run's ensemble at CVaR_nu; writes
  ``RUN/eval_learned_nu<nu>.json``.
- ``riskmap evaluate --method occupancy --data TEST --out DIR [--train TRAIN]``: the baseline with
  its threshold fit on TRAIN (default: the ``train`` folder beside TEST); writes
  ``DIR/eval_occupancy_nu<nu>.json``. ``--method oracle`` likewise, on the hidden true cost;
  ``--method zero`` on an all-zero costmap (the floor); ``--method supervised`` on a per-cell
  regressor fit on TRAIN's truth (the ceiling of the features; ``riskmap.costmaps.supervised``).
  Where TEST has truth, the JSON gains ``truth`` (``--truth-metrics`` requires it);
  ``--save-costmaps DIR`` writes each sample's costmap to ``DIR/<sample_id>.npz``.
  ``--data`` must be a test split. An existing evaluation file is rewritten only when it was made
  with the same settings (MPPI, batch size, seed, test data, model); otherwise it is refused with
  the differences named (keep both with another ``--out``).
- ``riskmap table --runs PATH... [--out DIR]``: Tables I and II from run folders, evaluation
  folders and evaluation JSON files; prints Markdown, writes ``DIR/table.md`` and
  ``DIR/table.json``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from riskmap.cli.config import (
    LegacyFlag,
    build_dataclass,
    config_parser,
    gather_list_flag,
    real_number,
    translate_legacy,
)
from riskmap.experiments.evaluation import evaluation_filename, summary_of
from riskmap.experiments.tables import collect, read_run

EVALUATE_HELP = "MHD between MPPI plans on a method's costmaps and the expert (Table I)"
EVALUATE_LEGACY: tuple[LegacyFlag, ...] = (
    LegacyFlag("--samples", "mppi.num_samples", type=int),
    LegacyFlag("--iterations", "mppi.iterations", type=int),
)
"""Flags of the argparse CLI, kept: ``--samples`` = ``--mppi.num_samples``, ``--iterations`` =
``--mppi.iterations``; ``--batch-size``, ``--save-costmaps``, ``--truth-metrics`` are read as
``--batch_size``, ``--save_costmaps``, ``--truth_metrics``."""
EVALUATE_EPILOG = """\
examples:
  riskmap evaluate --run runs/r0 --data data/test --nu 0.9
  riskmap evaluate --method occupancy --data data/test --out runs/baselines
  riskmap evaluate --method zero --data data/test --out ev --mppi.num_samples 512
  riskmap evaluate --config ev.yaml --out ev2      # a YAML file of the same fields

aliases kept from earlier versions: --samples (--mppi.num_samples), --iterations
(--mppi.iterations), --batch-size, --save-costmaps, --truth-metrics (--a_b). mppi.horizon is
always the test split's horizon_steps.
"""


TABLE_HELP = "Tables I (MHD per method) and II (time per sample) as Markdown and JSON"


def add_eval_commands(commands: Any) -> None:
    """Add evaluate (parsed by ``evaluate_parser`` when it runs) and table to the `riskmap`
    subparsers."""
    evaluate = commands.add_parser(
        "evaluate", help=EVALUATE_HELP, add_help=False, prefix_chars="\x00"
    )
    evaluate.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    evaluate.set_defaults(handler=_evaluate)

    table = commands.add_parser("table", help=TABLE_HELP, add_help=False, prefix_chars="\x00")
    table.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    table.set_defaults(handler=_table)


def evaluate_parser() -> Any:
    """The jsonargparse parser of ``riskmap evaluate``: every field of ``EvaluateRequest``, its
    ``mppi`` the whole ``MPPIConfig`` (``--mppi.*``, defaults of ``MPPIConfig.irl()``);
    ``--method`` takes the registry's methods as they are when it is built."""
    import riskmap.costmaps.registry as registry
    from riskmap.experiments.evaluation import EvaluateRequest

    parser = config_parser("riskmap evaluate", EVALUATE_HELP + ".", EVALUATE_EPILOG)
    parser.add_argument(
        "--method",
        type=str,
        default="learned",
        choices=registry.names(),
        help="a method of riskmap.costmaps.registry: learned (needs --run), occupancy (threshold "
        "fit on --train), occupancy_fixed (the authors' 0.5 m), oracle (the true cost), zero "
        "(all-zero costmap: the floor), supervised (per-cell regressor fit on --train's true "
        "cost: the ceiling, sees the truth), and any registered since",
    )
    parser.add_argument("--nu", type=real_number, default=0.0, help="CVaR risk level in [-1, 1]")
    parser.add_argument(
        "--truth_metrics",
        action="store_true",
        help="alias --truth-metrics: require the quality against the truth (Spearman, lethal "
        "AUROC); without it they are computed wherever the test split has truth",
    )
    parser.add_argument(
        "--tensorboard",
        action="store_true",
        help="also log the summary into RUN/tensorboard/evaluate (needs --run)",
    )
    parser.add_argument(
        "--data",
        type=str | list[str],
        required=True,
        help="the test split folder, or several: shards of one test split (they must agree on "
        "features and settings)",
    )
    parser.add_class_arguments(
        EvaluateRequest,
        nested_key=None,
        fail_untyped=True,
        sub_configs=True,
        skip={"data", "method", "nu", "truth_metrics", "tensorboard"},
    )
    return parser


def parse_evaluate(argv: Sequence[str]) -> Any:
    """The ``EvaluateRequest`` of ``riskmap evaluate`` arguments (old flags included)."""
    from riskmap.experiments.evaluation import EvaluateRequest

    translated, _ = translate_legacy("riskmap evaluate", argv, EVALUATE_LEGACY)
    translated = gather_list_flag(translated, "--data")  # --data A B: shards
    parser = evaluate_parser()
    values = parser.instantiate(parser.parse_args(translated))
    data = [values.data] if isinstance(values.data, str | Path) else list(values.data)
    values.data = Path(data[0]) if len(data) == 1 else tuple(Path(d) for d in data)
    return build_dataclass(EvaluateRequest, values)


def _evaluate(args: argparse.Namespace) -> int:
    from riskmap.experiments.evaluation import evaluate_method

    written = evaluate_method(parse_evaluate(args.argv))
    print(json.dumps(summary_of(written.data) | {"written": str(written.path)}, indent=2))
    return 0


def table_parser() -> Any:
    """The jsonargparse parser of ``riskmap table``: the fields of ``TablesRequest``."""
    from riskmap.experiments.tables import TablesRequest

    parser = config_parser("riskmap table", TABLE_HELP + ".")
    parser.add_argument(
        "--runs",
        nargs="+",
        type=str,
        default=None,
        metavar="PATH",
        help="run folders, folders of eval_*.json, or evaluation JSON files (required)",
    )
    parser.add_argument("--nu", type=real_number, default=0.0, help="the risk level Table I shows")
    parser.add_class_arguments(
        TablesRequest, nested_key=None, fail_untyped=True, skip={"runs", "nu"}
    )
    return parser


def parse_table(argv: Sequence[str]) -> Any:
    """The ``TablesRequest`` of ``riskmap table`` arguments."""
    from riskmap.experiments.tables import TablesRequest

    translated, _ = translate_legacy("riskmap table", argv, ())
    parser = table_parser()
    parsed = parser.parse_args(translated)
    if not parsed.runs:
        parser.error("--runs is required (run folders, evaluation folders or JSON files)")
    values = parser.instantiate(parsed)
    runs = tuple(Path(p) for p in values.runs)
    return TablesRequest(runs=runs, nu=values.nu, out=values.out)


def _table(args: argparse.Namespace) -> int:
    from riskmap.costmaps.cvar import check_nu
    from riskmap.experiments.evaluation import check_flag_nu
    from riskmap.experiments.tables import write_tables

    request = parse_table(args.argv)
    check_flag_nu(request.nu, check_nu)
    markdown, _, written = write_tables(list(request.runs), request.nu, request.out)
    print(markdown)
    if written:
        print(f"written: {', '.join(str(p) for p in written)}")
    return 0


__all__ = [
    "EVALUATE_LEGACY",
    "add_eval_commands",
    "collect",
    "evaluate_parser",
    "evaluation_filename",
    "parse_evaluate",
    "parse_table",
    "read_run",
    "summary_of",
    "table_parser",
]
