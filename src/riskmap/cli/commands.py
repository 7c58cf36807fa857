"""The pipeline subcommands of `riskmap`: simulate, dataset stats, train.

``add_commands(subparsers)`` registers them; each handler imports its stage when it runs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from riskmap.io import write_text_atomic
from riskmap.provenance import git_revision

CHECKPOINT_NAME = "checkpoint.pt"
LOG_NAME = "log.jsonl"
CONFIG_NAME = "config.yaml"
TENSORBOARD_DIR = "tensorboard"
MAX_ENSEMBLE_MEMBERS = 1024
"""Most ensemble members ``train --ensemble`` takes (the paper uses 16); beyond, the weights and
their optimizer state would not fit in memory."""


def add_commands(commands: Any) -> None:
    """Add simulate, dataset and train to the `riskmap` subparsers."""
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
    _add_ensemble_options(train)
    train.add_argument("--epochs", type=int, default=50)
    train.add_argument("--batch-size", type=int, default=12)
    train.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--out", required=True, type=Path, help="the run's folder")
    train.add_argument(
        "--val-data",
        type=Path,
        default=None,
        metavar="DIR",
        help="validation split for the logged validation MHD, of worlds disjoint from --data "
        "(e.g. riskmap simulate --split test --seed 1); without it the log says it validates "
        "on training samples",
    )
    train.add_argument(
        "--resume", action="store_true", help="continue the run in --out (if it has begun)"
    )
    train.set_defaults(handler=_train)


def _add_ensemble_options(train: Any) -> None:
    """The ensemble's uncertainty options (``CostmapNetConfig``; unset: its defaults)."""
    train.add_argument("--layout", default=None, help="independent or shared (the authors')")
    train.add_argument("--prior-scale", type=float, default=None, help="randomized prior, >= 0")
    train.add_argument("--anchor", default=None, help="member levels: median, reference or none")
    train.add_argument("--bootstrap", type=float, default=None, help="share of samples per member")
    train.add_argument(
        "--optimizer", default=None, choices=("member", "shared"), help="Adam state per member"
    )


def _ensemble_options(args: argparse.Namespace) -> dict[str, Any]:
    """The model fields the flags set (the others keep ``CostmapNetConfig``'s defaults)."""
    chosen = {
        "layout": args.layout,
        "prior_scale": args.prior_scale,
        "anchor": args.anchor,
        "bootstrap": args.bootstrap,
        "per_member_optimizer": None if args.optimizer is None else args.optimizer == "member",
    }
    return {k: v for k, v in chosen.items() if v is not None}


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
    rerunning resumes (see ``riskmap.experiments.pipeline``)."""
    from riskmap.experiments.pipeline import PLANS, run_pipeline

    return run_pipeline(PLANS[args.preset], Path(args.out))


def _simulate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from riskmap.experiments.generate import SimulationConfig, simulate

    config = SimulationConfig.from_preset(args.preset)
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.driving_s is not None:
        import math
        from dataclasses import replace

        if not (math.isfinite(args.driving_s) and args.driving_s > 0):
            raise ValueError(f"--driving-s must be a time > 0 [s], got {args.driving_s}")
        config = replace(config, driving_s=config.driving_s | {args.split: args.driving_s})
    Path(args.out).mkdir(parents=True, exist_ok=True)  # an unusable --out fails here, named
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
            variant=args.world,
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
    from riskmap.eval.scene import write_expert_site

    site = write_expert_site(args.dir)  # the expert's world, drawn under its runs by the report
    if site is not None:
        print(f"expert site: {site}")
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
    from riskmap.eval.offline import data_fingerprint
    from riskmap.irl.trainer import StepMetrics, TrainConfig, Trainer
    from riskmap.mppi import MPPIConfig

    torch.set_num_threads(min(os.cpu_count() or 1, 2))
    if not 1 <= args.ensemble <= MAX_ENSEMBLE_MEMBERS:
        raise ValueError(
            f"--ensemble (members E) must be an integer in [1, {MAX_ENSEMBLE_MEMBERS}], got "
            f"{args.ensemble}"
        )
    data = DrivingDataset(args.data)
    horizon = data.manifest.horizon_steps
    config = TrainConfig(
        model=CostmapNetConfig(kind=args.model, members=args.ensemble, **_ensemble_options(args)),
        mppi=MPPIConfig.irl().with_(horizon=horizon),
        epochs=args.epochs,
        batch_size=args.batch_size,
        learning_rate=args.lr,
        seed=args.seed,
        algo=args.algo,
    )
    validation, validation_on = _validation_samples(args, data, config.validation_samples)
    run = Path(args.out)
    checkpoint = run / CHECKPOINT_NAME
    if checkpoint.exists() and not args.resume:
        raise ValueError(f"{run} already holds a run; pass --resume to continue it")
    fingerprint = data_fingerprint(data)
    saved: dict[str, Any] | None = None
    if args.resume and checkpoint.exists():
        saved = load_checkpoint(checkpoint)
        _check_same_config(saved, config, checkpoint)
        _check_same_data(saved, data, fingerprint, checkpoint, run)
        done = int(saved.get("epoch", 0))
        if config.epochs < done:
            raise ValueError(
                f"--epochs {config.epochs} is fewer than the {done} epochs {checkpoint} has "
                f"trained; pass --epochs {done} or more to resume (a run is never cut back)"
            )
        if config.epochs == done:
            for note in _reconcile_log(run / LOG_NAME, done, saved, dry_run=True):
                print(f"riskmap: warning: {note}", file=sys.stderr)
            print(f"{run}: already trained {done} of {config.epochs} epochs; nothing to do")
            return 0  # a no-op rewrites nothing
    trainer = Trainer(config, data.manifest.feature_names)
    if saved is not None:
        trainer.load_state_dict(saved, source=str(checkpoint))
    run.mkdir(parents=True, exist_ok=True)
    _write_run_config(run, config, args)
    for note in _reconcile_log(run / LOG_NAME, trainer.epoch, saved):  # later entries replay
        print(f"riskmap: warning: {note}", file=sys.stderr)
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
            "validation_mhd_m": trainer.validation_mhd(validation),
            "validation_on": validation_on,
        }
        state = trainer.state_dict() | {
            "normalization": data.stats.to_json() if data.stats is not None else None,
            "git_revision": git_revision(),
            "data_fingerprint": fingerprint,
            "log_entry": entry,  # the log's last line, restored from here if it was lost
        }
        save_checkpoint(state, checkpoint)  # then the log: a log entry implies its checkpoint
        _append_jsonl(run / LOG_NAME, entry)
        if scalars is not None:
            for name, value in entry.items():
                if name != "epoch" and isinstance(value, int | float):
                    scalars.add_scalar(f"train/{name}", value, trainer.epoch)
            scalars.flush()
        print(json.dumps(entry))
    if scalars is not None:
        scalars.close()
    return 0


def _validation_samples(args: argparse.Namespace, train: Any, count: int) -> tuple[list[Any], str]:
    """(count validation samples spread evenly over the split, what they are, for the log).

    With --val-data: that split, standardized with the training statistics; refused if it is
    the training folder, has other features, or shares a world with it (by the splits'
    simulate reports, where both have one) or a sample id. Without: the first training
    samples, and the log says so.
    """
    import numpy as np

    from riskmap.data.dataset import DrivingDataset

    if args.val_data is None:
        chosen = [train[i] for i in range(min(count, len(train)))]
        return chosen, f"training samples ({len(chosen)}; no --val-data: not held out)"
    val_dir, train_dir = Path(args.val_data), Path(args.data)
    if val_dir.resolve() == train_dir.resolve():
        raise ValueError(f"--val-data {val_dir} is the training folder; pass a held-out split")
    try:
        val = DrivingDataset(val_dir, stats=train.stats)
    except ValueError as error:
        raise ValueError(f"cannot read --val-data {val_dir}: {error}") from error
    if len(val) == 0:
        raise ValueError(f"--val-data {val_dir} holds no samples")
    shared_worlds = sorted(set(_worlds(val_dir)) & set(_worlds(train_dir)))
    shared_ids = sorted(set(val.sample_ids) & set(train.sample_ids))
    if shared_worlds or shared_ids:
        raise ValueError(
            f"--val-data {val_dir} shares worlds {shared_worlds} / samples {shared_ids[:3]} with "
            f"the training split {train_dir}; simulate it at another --seed or --split"
        )
    picks = np.unique(np.linspace(0, len(val) - 1, min(count, len(val))).round().astype(int))
    chosen = [val[int(i)] for i in picks]
    worlds = _worlds(val_dir)
    where = f", worlds {worlds}" if worlds else ""
    return chosen, f"{val_dir} ({len(chosen)} of {len(val)} samples{where}; held out)"


def _worlds(split: Path) -> list[int]:
    """World seeds a simulated split was made in (its simulate_report.json), else []."""
    from riskmap.experiments.generate import REPORT_FILE

    path = split / REPORT_FILE
    if not path.is_file():
        return []
    return [int(w) for w in json.loads(path.read_text(encoding="utf-8")).get("worlds", [])]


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

    from riskmap.costmaps.networks import LEGACY_MODEL_FIELDS

    saved = {k: v for k, v in state.get("config", {}).items() if k != "epochs"}
    now = {k: v for k, v in asdict(config).items() if k != "epochs"}
    if isinstance(saved.get("model"), dict):  # name the model's field, older runs' defaults
        saved |= {f"model.{k}": v for k, v in (LEGACY_MODEL_FIELDS | saved.pop("model")).items()}
        now |= {f"model.{k}": v for k, v in now.pop("model").items()}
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


def _check_same_data(
    state: dict[str, Any], data: Any, fingerprint: str, path: Path, run: Path
) -> None:
    """Resume only on the data the run started on: the checkpoint's data fingerprint (sample
    ids, manifest settings, features, horizon), or for older checkpoints its normalization."""
    saved_fingerprint = state.get("data_fingerprint")
    now_stats = data.stats.to_json() if data.stats is not None else None
    if saved_fingerprint is not None:
        same, detail = (
            saved_fingerprint == fingerprint,
            (f"fingerprint saved {saved_fingerprint}, now {fingerprint}"),
        )
    else:
        same, detail = state.get("normalization") == now_stats, "other normalization statistics"
    if not same:
        named = _config_data(run)
        raise ValueError(
            f"{path} was trained on other data than --data {data.root} ({detail}"
            + (f"; its config.yaml names {named}" if named else "")
            + "); resume with the same --data, or train into a new --out"
        )


def _config_data(run: Path) -> str | None:
    """The ``data`` entry of a run's config.yaml (None if absent or unreadable)."""
    import yaml

    try:
        loaded = yaml.safe_load((run / CONFIG_NAME).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    return str(loaded["data"]) if isinstance(loaded, dict) and "data" in loaded else None


def _reconcile_log(
    path: Path, epoch: int, state: dict[str, Any] | None, dry_run: bool = False
) -> list[str]:
    """Make the log hold the entries of epochs 1..epoch, the checkpoint's: entries past it are
    dropped (they replay), a partial last line (a write cut short) is dropped, a lost last entry
    is restored from the checkpoint's ``log_entry``. Returns what was repaired or is still
    missing, naming the file; ValueError naming the file and line for a damaged line elsewhere.
    dry_run: report only, rewrite nothing."""
    if not path.exists():
        lines: list[str] = []
    else:
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
    notes: list[str] = []
    entries: list[dict[str, Any]] = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
            if not isinstance(entry, dict) or not isinstance(entry.get("epoch"), int):
                raise ValueError("not an object with an integer 'epoch'")
        except ValueError as error:  # json.JSONDecodeError is a ValueError
            if number == len(lines):
                notes.append(f"{path} line {number} is a partial entry (an interrupted write)")
                continue
            raise ValueError(
                f"{path} line {number} is not a log entry ({error}); fix or remove that line"
            ) from error
        if entry["epoch"] <= epoch:
            entries.append(entry)
    logged = {e["epoch"] for e in entries}
    last = (state or {}).get("log_entry")
    if epoch >= 1 and epoch not in logged and isinstance(last, dict) and last.get("epoch") == epoch:
        entries.append(last)
        logged.add(epoch)
        done = "restored" if not dry_run else "restorable (the next resume that trains does it)"
        notes.append(f"{path} lacked epoch {epoch}'s entry: {done} from the checkpoint")
    missing = sorted(set(range(1, epoch + 1)) - logged)
    if missing:
        notes.append(
            f"{path} lacks the entries of epochs {missing} (the checkpoint is at epoch {epoch}); "
            f"they cannot be restored"
        )
    if not dry_run and (path.exists() or entries):
        entries.sort(key=lambda e: int(e["epoch"]))
        write_text_atomic(path, "".join(json.dumps(e) + "\n" for e in entries))
    return notes


def _append_jsonl(path: Path, entry: dict[str, Any]) -> None:
    with path.open("a", encoding="utf-8") as handle:
        handle.write(json.dumps(entry) + "\n")
