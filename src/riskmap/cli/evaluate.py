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
from pathlib import Path
from typing import Any

from riskmap.experiments.evaluation import evaluation_filename, summary_of
from riskmap.experiments.tables import collect, read_run


def add_eval_commands(commands: Any) -> None:
    """Add evaluate and table to the `riskmap` subparsers (``--method``: the registry's
    methods when they are added)."""
    import riskmap.costmaps.registry as registry

    evaluate = commands.add_parser(
        "evaluate", help="MHD between MPPI plans on a method's costmaps and the expert (Table I)"
    )
    evaluate.add_argument("--data", required=True, type=Path, help="a test split folder")
    evaluate.add_argument(
        "--method",
        default="learned",
        choices=registry.names(),
        help="a method of riskmap.costmaps.registry: learned (needs --run), occupancy (threshold "
        "fit on --train), occupancy_fixed (the authors' 0.5 m), oracle (the true cost), zero "
        "(all-zero costmap: the floor), supervised (per-cell regressor fit on --train's true "
        "cost: the ceiling, sees the truth), and any registered since (default learned)",
    )
    evaluate.add_argument("--run", type=Path, default=None, help="a run folder (learned)")
    evaluate.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder for the JSON (default: RUN; required for occupancy and oracle)",
    )
    evaluate.add_argument("--nu", type=float, default=0.0, help="CVaR risk level in [-1, 1]")
    evaluate.add_argument(
        "--train",
        type=Path,
        default=None,
        help="training split the occupancy threshold or the supervised ceiling is fit "
        "on (default: the 'train' folder beside --data)",
    )
    evaluate.add_argument(
        "--save-costmaps",
        type=Path,
        default=None,
        metavar="DIR",
        help="write each test sample's costmap to DIR/<sample_id>.npz (cost, ensemble members, "
        "grid origin and resolution); not inside a dataset folder",
    )
    evaluate.add_argument(
        "--truth-metrics",
        action="store_true",
        help="require the quality against the truth (Spearman, lethal AUROC); without it they "
        "are computed wherever the test split has truth",
    )
    evaluate.add_argument("--samples", type=int, default=2048, help="MPPI samples K")
    evaluate.add_argument("--iterations", type=int, default=10, help="MPPI iterations")
    evaluate.add_argument("--batch-size", type=int, default=8, help="problems B per MPPI call")
    evaluate.add_argument("--seed", type=int, default=0, help="seed of the MPPI solves")
    evaluate.set_defaults(handler=_evaluate)

    table = commands.add_parser(
        "table", help="Tables I (MHD per method) and II (time per sample) as Markdown and JSON"
    )
    table.add_argument(
        "--runs",
        required=True,
        nargs="+",
        type=Path,
        metavar="PATH",
        help="run folders, folders of eval_*.json, or evaluation JSON files",
    )
    table.add_argument("--nu", type=float, default=0.0, help="the risk level Table I shows")
    table.add_argument("--out", type=Path, default=None, help="folder for table.md, table.json")
    table.set_defaults(handler=_table)


def _evaluate(args: argparse.Namespace) -> int:
    from riskmap.experiments.evaluation import EvaluateRequest, evaluate_method

    request = EvaluateRequest(
        data=Path(args.data),
        method=args.method,
        run=args.run,
        out=args.out,
        nu=args.nu,
        train=args.train,
        save_costmaps=args.save_costmaps,
        truth_metrics=args.truth_metrics,
        samples=args.samples,
        iterations=args.iterations,
        batch_size=args.batch_size,
        seed=args.seed,
    )
    written = evaluate_method(request)
    print(json.dumps(summary_of(written.data) | {"written": str(written.path)}, indent=2))
    return 0


def _table(args: argparse.Namespace) -> int:
    from riskmap.costmaps.cvar import check_nu
    from riskmap.experiments.evaluation import check_flag_nu
    from riskmap.experiments.tables import write_tables

    check_flag_nu(args.nu, check_nu)
    markdown, _, written = write_tables(list(args.runs), args.nu, args.out)
    print(markdown)
    if written:
        print(f"written: {', '.join(str(p) for p in written)}")
    return 0


__all__ = [
    "add_eval_commands",
    "collect",
    "evaluation_filename",
    "read_run",
    "summary_of",
]
