"""The pipeline subcommands of `riskmap`: simulate, dataset stats, train.

``add_commands(subparsers)`` registers them; each handler imports its stage when it runs.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from riskmap.io import write_text_atomic
from riskmap.provenance import git_revision

CHECKPOINT_NAME = "checkpoint.pt"
LOG_NAME = "log.jsonl"
CONFIG_NAME = "config.yaml"
TENSORBOARD_DIR = "tensorboard"


def add_commands(commands: Any) -> None:
    """Add simulate, dataset and train to the `riskmap` subparsers."""
    simulate = commands.add_parser(
        "simulate", help="drive the expert through simulated worlds and write a dataset split"
    )
    simulate.add_argument("--out", required=True, type=Path, help="the split's folder")
    simulate.add_argument("--preset", default="demo", help="tiny, demo or paper")
    simulate.add_argument("--seed", type=int, default=0, help="dataset seed (integer >= 0)")
    simulate.add_argument("--split", default="train", choices=("train", "test"))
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

    train = commands.add_parser("train", help="train a costmap ensemble by fast MaxEnt IRL")
    train.add_argument("--data", required=True, type=Path, help="a training split folder")
    train.add_argument(
        "--model", default="resnet", help="linear, linear_sigmoid, resnet or resnet_sigmoid"
    )
    train.add_argument("--ensemble", type=int, default=16, help="ensemble members E")
    train.add_argument(
        "--algo",
        default="mppi",
        choices=("mppi", "vi"),
        help="inner solve: mppi (ours) or vi (the value-iteration baseline)",
    )
    train.add_argument("--epochs", type=int, default=50)
    train.add_argument("--batch-size", type=int, default=12)
    train.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--out", required=True, type=Path, help="the run's folder")
    train.add_argument(
        "--resume", action="store_true", help="continue the run in --out (if it has begun)"
    )
    train.set_defaults(handler=_train)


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
    """Every step through ``riskmap.cli.main``, so each is exactly the command a user would type;
    rerunning resumes (see ``riskmap.pipeline``)."""
    from riskmap.pipeline import PLANS, run_pipeline

    return run_pipeline(PLANS[args.preset], Path(args.out))


def _simulate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from riskmap.sim.generate import SimulationConfig, simulate

    config = SimulationConfig.from_preset(args.preset)
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    total = config.driving_s[args.split]
    with tqdm(total=total, unit="s", desc=f"simulate {args.split}", leave=True) as bar:

        def advance(seconds: float) -> None:
            bar.update(min(seconds, max(total - bar.n, 0.0)))

        report = simulate(
            args.out,
            config,
            args.split,
            seed=args.seed,
            progress=advance,
            settings_extra={"preset": args.preset},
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
    from riskmap.eval.informativeness import format_informativeness, informativeness
    from riskmap.report.dataset import dataset_stats, format_stats, plot_difficulty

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


def _train(args: argparse.Namespace) -> int:
    import torch
    from tqdm import tqdm

    from riskmap.costmaps.checkpoint import load_checkpoint, save_checkpoint
    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.data.dataset import DrivingDataset
    from riskmap.irl.trainer import StepMetrics, TrainConfig, Trainer
    from riskmap.mppi import MPPIConfig

    torch.set_num_threads(min(os.cpu_count() or 1, 2))
    data = DrivingDataset(args.data)
    horizon = data.manifest.horizon_steps
    config = TrainConfig(
        model=CostmapNetConfig(kind=args.model, members=args.ensemble),
        mppi=MPPIConfig.irl().with_(horizon=horizon),
        epochs=args.epochs,
        batch_size=args.batch_size,
        learning_rate=args.lr,
        seed=args.seed,
        algo=args.algo,
    )
    run = Path(args.out)
    checkpoint = run / CHECKPOINT_NAME
    if checkpoint.exists() and not args.resume:
        raise ValueError(f"{run} already holds a run; pass --resume to continue it")
    trainer = Trainer(config, data.manifest.feature_names)
    if args.resume and checkpoint.exists():
        state = load_checkpoint(checkpoint)
        _check_same_config(state, config, checkpoint)
        trainer.load_state_dict(state, source=str(checkpoint))
    run.mkdir(parents=True, exist_ok=True)
    _write_run_config(run, config, args)
    _truncate_log(run / LOG_NAME, trainer.epoch)  # entries past the checkpoint are replayed
    samples = data  # loads lazily
    scalars = _tensorboard(run / TENSORBOARD_DIR, first_step=trainer.epoch + 1)
    for _ in range(trainer.epoch, config.epochs):
        with tqdm(total=len(samples), unit="sample", desc=f"epoch {trainer.epoch + 1}") as bar:

            def advance(step: StepMetrics, bar: tqdm = bar) -> None:
                bar.update(step.samples)

            steps = trainer.train_epoch(samples, on_step=advance)
        entry = {
            "epoch": trainer.epoch,
            "mismatch": sum(m.mismatch * m.samples for m in steps) / len(samples),
            "ess": _mean_or_none([m.ess for m in steps], [m.samples for m in steps]),
            "ms_per_sample": 1e3 * sum(m.seconds for m in steps) / len(samples),
            "validation_mhd_m": trainer.validation_mhd(samples),
        }
        state = trainer.state_dict() | {
            "normalization": data.stats.to_json() if data.stats is not None else None,
            "git_revision": git_revision(),
        }
        save_checkpoint(state, checkpoint)  # then the log: a log entry implies its checkpoint
        _append_jsonl(run / LOG_NAME, entry)
        if scalars is not None:
            for name, value in entry.items():
                if name != "epoch" and value is not None:
                    scalars.add_scalar(f"train/{name}", value, trainer.epoch)
            scalars.flush()
        print(json.dumps(entry))
    if scalars is not None:
        scalars.close()
    return 0


def _tensorboard(folder: Path, first_step: int) -> Any:
    """A TensorBoard writer (events from first_step on replace a resumed run's), or None if the
    optional ``tensorboard`` package is not installed (the JSONL log holds the same scalars)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        print("tensorboard is not installed: scalars go to the JSONL log only")
        return None
    return SummaryWriter(log_dir=str(folder), purge_step=first_step)


def _mean_or_none(values: list[float], weights: list[int]) -> float | None:
    """Weighted mean, or None where the values are NaN (the "vi" baseline has no ESS)."""
    import math

    total = sum(v * w for v, w in zip(values, weights, strict=True)) / sum(weights)
    return None if math.isnan(total) else total


def _check_same_config(state: dict[str, Any], config: Any, path: Path) -> None:
    """Resume only with the flags the run started with (``--epochs`` may grow)."""
    from dataclasses import asdict

    saved = {k: v for k, v in state.get("config", {}).items() if k != "epochs"}
    now = {k: v for k, v in asdict(config).items() if k != "epochs"}
    differing = sorted(k for k in saved.keys() | now.keys() if saved.get(k) != now.get(k))
    if differing:
        details = "; ".join(f"{k}: saved {saved.get(k)!r}, now {now.get(k)!r}" for k in differing)
        raise ValueError(
            f"{path} was trained with other settings; resume with the same flags ({details})"
        )


def _write_run_config(run: Path, config: Any, args: argparse.Namespace) -> None:
    from dataclasses import asdict

    import yaml

    resolved = {
        "train": json.loads(json.dumps(asdict(config))),
        "data": str(args.data),
        "seed": args.seed,
        "git_revision": git_revision(),
    }
    write_text_atomic(run / CONFIG_NAME, yaml.safe_dump(resolved, sort_keys=False))


def _truncate_log(path: Path, epoch: int) -> None:
    """Keep the log entries of epochs <= epoch."""
    if not path.exists():
        return
    kept = [
        line
        for line in path.read_text(encoding="utf-8").splitlines()
        if line.strip() and json.loads(line)["epoch"] <= epoch
    ]
    write_text_atomic(path, "".join(line + "\n" for line in kept))


def _append_jsonl(path: Path, entry: dict[str, Any]) -> None:
    with path.open("a", encoding="utf-8") as handle:
        handle.write(json.dumps(entry) + "\n")
