"""The evaluation subcommands of `riskmap`: evaluate (Table I's metric per method) and table.

``add_eval_commands(subparsers)`` registers them; each handler imports its stage when it runs.

- ``riskmap evaluate --run RUN --data TEST [--nu 0]``: the run's ensemble at CVaR_nu; writes
  ``RUN/eval_learned_nu<nu>.json``.
- ``riskmap evaluate --method occupancy --data TEST --out DIR [--train TRAIN]``: the baseline with
  its threshold fit on TRAIN (default: the ``train`` folder beside TEST); writes
  ``DIR/eval_occupancy_nu<nu>.json``. ``--method oracle`` likewise, on the hidden true cost.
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
import math
import os
from pathlib import Path
from typing import Any

from riskmap.io import check_same_settings, write_text_atomic

CHECKPOINT_NAME = "checkpoint.pt"
"""A run's checkpoint (as ``riskmap train`` writes it)."""
LOG_NAME = "log.jsonl"
"""A run's per-epoch training log."""
CONFIG_NAME = "config.yaml"
"""A run's resolved configuration."""
EVAL_PATTERN = "eval_*.json"
"""Evaluation files in a run or evaluation folder."""
METHODS = ("learned", "occupancy", "occupancy_fixed", "oracle")
"""What ``evaluate --method`` accepts."""
DEFAULT_ALGO = "maxent_mppi"
"""A run's ``algo`` when its config names none: ours (MaxEnt IRL with MPPI)."""


def add_eval_commands(commands: Any) -> None:
    """Add evaluate and table to the `riskmap` subparsers."""
    evaluate = commands.add_parser(
        "evaluate", help="MHD between MPPI plans on a method's costmaps and the expert (Table I)"
    )
    evaluate.add_argument("--data", required=True, type=Path, help="a test split folder")
    evaluate.add_argument(
        "--method",
        default="learned",
        choices=METHODS,
        help="learned (needs --run), occupancy (threshold fit on --train), occupancy_fixed (the "
        "authors' 0.5 m), oracle (default learned)",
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
        help="training split the occupancy threshold is fit "
        "on (default: the 'train' folder beside --data)",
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
    import torch

    from riskmap.eval.offline import check_nu, evaluate
    from riskmap.mppi import MPPIConfig

    torch.set_num_threads(min(os.cpu_count() or 1, 2))
    _check_flag_nu(args.nu, check_nu)
    out_dir = _output_folder(args)
    test = _open_test(Path(args.data), with_truth=args.method == "oracle")
    if test.manifest.split != "test":
        raise ValueError(
            f"--data {args.data} is a {test.manifest.split!r} split (its manifest.json says so); "
            f"evaluate measures on a test split (riskmap simulate --split test), so that Table I "
            f"never reports training worlds as the test split"
        )
    mppi = MPPIConfig.irl().with_(num_samples=args.samples, iterations=args.iterations)
    if args.method == "learned":
        costmapper, extra = _learned(Path(args.run), test)
    elif args.method == "occupancy":
        costmapper, extra = _occupancy(args, test)
    elif args.method == "occupancy_fixed":
        costmapper, extra = _occupancy_fixed()
    else:
        from riskmap.costmaps.costmapper import OracleCostmapper

        costmapper, extra = OracleCostmapper(), {}
    path = out_dir / evaluation_filename(args.method, args.nu)
    check_same_settings(
        path,
        _evaluation_settings(args, mppi, test, extra),
        "an evaluation",
        "pass --out ANOTHER_FOLDER to keep both, or remove the file to replace it",
    )
    result = evaluate(
        costmapper, test, args.nu, mppi_config=mppi, batch_size=args.batch_size, seed=args.seed
    )
    data = result.to_json()
    if args.method == "learned":  # where the split has truth: does the spread follow the data?
        from riskmap.eval.uncertainty import split_uncertainty

        uncertainty = split_uncertainty(costmapper, Path(args.data))
        if uncertainty is not None:
            data["uncertainty"] = uncertainty
    if args.method == "occupancy_fixed":  # the same costmapper as occupancy, another Table I row
        data["method"] = args.method
    data["settings"] = data["settings"] | extra | {"model": extra.get("model", args.method)}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")
    print(json.dumps(summary_of(data) | {"written": str(path)}, indent=2))
    return 0


COMPARED_PROVENANCE = ("model", "train_seed", "algo", "members", "height_threshold_m")
"""Provenance keys an earlier evaluation file must share to be replaced (with the solve's
settings, the test data's fingerprint, features and horizon); a run's newer epoch may replace."""


def _evaluation_settings(
    args: argparse.Namespace, mppi: Any, test: Any, extra: dict[str, Any]
) -> dict[str, Any]:
    """What ``evaluate`` will record that decides its result, known before the solve."""
    from dataclasses import asdict

    from riskmap.eval.offline import data_fingerprint

    horizon = test.manifest.horizon_steps
    return {
        "mppi": asdict(mppi.with_(horizon=horizon)),
        "batch_size": args.batch_size,
        "seed": args.seed,
        "data_fingerprint": data_fingerprint(test),
        "feature_names": list(test.manifest.feature_names),
        "horizon_steps": horizon,
        "model": extra.get("model", args.method),
    } | {k: extra[k] for k in COMPARED_PROVENANCE if k in extra}


def _table(args: argparse.Namespace) -> int:
    from riskmap.eval.offline import check_nu
    from riskmap.eval.tables import build_tables, render_markdown

    _check_flag_nu(args.nu, check_nu)
    evaluations, runs = collect(args.runs)
    tables = build_tables(evaluations, runs, nu=args.nu)
    markdown = render_markdown(tables)
    print(markdown)
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "table.md", markdown)
        write_text_atomic(out / "table.json", json.dumps(tables, indent=2) + "\n")
        print(f"written: {out / 'table.md'}, {out / 'table.json'}")
    return 0


def summary_of(evaluation: dict[str, Any]) -> dict[str, Any]:
    """The printed part of an evaluation: method, model, nu, mean, std, n, per-sample MHDs."""
    settings = evaluation.get("settings", {})
    summary = {
        "method": evaluation["method"],
        "model": settings.get("model"),
        "nu": evaluation["nu"],
        "mean_mhd_m": evaluation["mean"],
        "std_mhd_m": evaluation["std"],
        "n": evaluation["n"],
        "seconds": evaluation.get("seconds"),
        "mppi_samples": settings.get("mppi", {}).get("num_samples"),
    }
    if "height_threshold_m" in settings:
        summary["height_threshold_m"] = settings["height_threshold_m"]
    summary["per_sample_mhd_m"] = {
        row["sample_id"]: round(float(row["mhd_m"]), 4) for row in evaluation["per_sample"]
    }
    return summary


def evaluation_filename(method: str, nu: float) -> str:
    """``eval_<method>_nu<nu>.json`` (nu as ``%g``: 0, 0.9, -0.9)."""
    return f"eval_{method}_nu{nu:g}.json"


def collect(paths: list[Path]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(evaluations, runs) from run folders, evaluation folders and evaluation JSON files.

    A learned evaluation found in a run folder is labelled with the run's model kind and seed
    from its checkpoint config; each evaluation gets ``source`` (its path). ValueError for a path
    that does not exist or holds neither.
    """
    evaluations: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    seen: set[Path] = set()
    for path in paths:
        if path.is_file():
            files, run = [path], None
        elif path.is_dir():
            files = sorted(path.glob(EVAL_PATTERN))
            run = read_run(path) if _is_run(path) else None
            if not files and run is None:
                raise ValueError(
                    f"{path} holds no evaluation ({EVAL_PATTERN}) and no run ({CHECKPOINT_NAME} "
                    f"or {LOG_NAME})"
                )
        else:
            raise ValueError(f"{path} does not exist (expected a run folder or evaluation JSON)")
        if run is not None:
            runs.append(run)
        for file in files:
            if file.resolve() in seen:
                continue
            seen.add(file.resolve())
            evaluation = _read_evaluation(file)
            if run is not None and evaluation.get("method") == "learned":
                settings = evaluation.setdefault("settings", {})
                settings["model"] = run["model"]
                settings["train_seed"] = run["seed"]
                settings["algo"] = run["algo"]
            evaluations.append(evaluation)
    return evaluations, runs


def read_run(run: Path) -> dict[str, Any]:
    """A run's table record: path, model kind, algo, seed (checkpoint config, else config.yaml)
    and its log entries."""
    config: dict[str, Any] = {}
    yaml_config: dict[str, Any] = {}
    if (run / CHECKPOINT_NAME).is_file():
        from riskmap.costmaps.checkpoint import load_checkpoint

        config = dict(load_checkpoint(run / CHECKPOINT_NAME).get("config", {}))
    if (run / CONFIG_NAME).is_file():
        from riskmap.io import read_yaml

        loaded = read_yaml(run / CONFIG_NAME)
        yaml_config = loaded if isinstance(loaded, dict) else {}
    train = config or dict(yaml_config.get("train") or {})
    model = dict(train.get("model") or {}).get("kind", "unknown")
    algo = train.get("algo") or yaml_config.get("algo") or DEFAULT_ALGO
    seed = train.get("seed", yaml_config.get("seed"))
    return {
        "path": str(run),
        "model": str(model),
        "algo": str(algo),
        "seed": seed,
        "log": _read_log(run / LOG_NAME),
    }


def _learned(run: Path, test: Any) -> tuple[Any, dict[str, Any]]:
    from riskmap.costmaps.costmapper import load_run

    costmapper, provenance = load_run(run, test.manifest.feature_names, f"test folder {test.root}")
    provenance["algo"] = provenance["algo"] or DEFAULT_ALGO
    return costmapper, provenance


def _occupancy(args: argparse.Namespace, test: Any) -> tuple[Any, dict[str, Any]]:
    from dataclasses import asdict

    from riskmap.costmaps.costmapper import OccupancyCostmapper
    from riskmap.data.dataset import DrivingDataset
    from riskmap.eval.offline import fit_occupancy_config

    data = Path(args.data)
    train_dir = Path(args.train) if args.train is not None else data.parent / "train"
    if train_dir.resolve() == data.resolve():
        raise ValueError(
            f"--train {train_dir} is the test folder itself; the occupancy threshold is fit on "
            f"the training split only"
        )
    try:
        train = DrivingDataset(train_dir, normalize=False)
    except ValueError as error:
        hint = (
            ""
            if args.train is not None
            else " (--train defaults to a 'train' folder beside --data)"
        )
        raise ValueError(
            f"cannot read the training split for the occupancy fit: {error}{hint}"
        ) from error
    if list(train.manifest.feature_names) != list(test.manifest.feature_names):
        raise ValueError(
            f"training folder {train_dir} has features {list(train.manifest.feature_names)}; "
            f"test folder {data} has {list(test.manifest.feature_names)}"
        )
    config = fit_occupancy_config(train)
    return OccupancyCostmapper(config), {
        "occupancy": asdict(config),
        "height_threshold_m": config.height_threshold_m,
        "threshold_fit_on": str(train_dir),
    }


def _occupancy_fixed() -> tuple[Any, dict[str, Any]]:
    """The occupancy baseline at the authors' fixed lethal height (no fit)."""
    from dataclasses import asdict

    from riskmap.costmaps.costmapper import OccupancyCostmapper
    from riskmap.costmaps.occupancy import OccupancyConfig

    config = OccupancyConfig()
    return OccupancyCostmapper(config), {
        "occupancy": asdict(config),
        "height_threshold_m": config.height_threshold_m,
        "threshold_fit_on": "fixed (the authors' lethal height)",
    }


def _open_test(data: Path, with_truth: bool) -> Any:
    from riskmap.data.dataset import DrivingDataset

    if data.is_dir() and not any(data.iterdir()):
        raise ValueError(
            f"test folder {data} is empty (no manifest.json, no samples); make one with "
            f"riskmap simulate --split test --out {data}"
        )
    test = DrivingDataset(data, normalize=False, with_truth=with_truth)
    if len(test) == 0:
        raise ValueError(f"test folder {data} holds no samples")
    return test


def _output_folder(args: argparse.Namespace) -> Path:
    if args.method == "learned":
        if args.run is None:
            raise ValueError("--method learned needs --run RUN (a folder from riskmap train)")
        return Path(args.out) if args.out is not None else Path(args.run)
    if args.run is not None:
        raise ValueError(
            f"--method {args.method} takes no --run (it has no training); pass --out DIR"
        )
    if args.out is None:
        raise ValueError(f"--method {args.method} needs --out DIR: where the JSON goes")
    return Path(args.out)


def _check_flag_nu(nu: float, check: Any) -> None:
    try:
        check(nu)
    except ValueError:
        raise ValueError(
            f"--nu must be a CVaR risk level in [-1, 1], got {nu!r}"
            + (" (not a finite number)" if not math.isfinite(nu) else "")
        ) from None


def _is_run(path: Path) -> bool:
    return any((path / name).is_file() for name in (CHECKPOINT_NAME, LOG_NAME, CONFIG_NAME))


def _read_evaluation(path: Path) -> dict[str, Any]:
    from riskmap.eval.offline import EvaluationResult

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"evaluation {path} is unreadable or not JSON: {error}") from error
    if not isinstance(data, dict):
        raise ValueError(f"evaluation {path} is not a JSON object")
    EvaluationResult.from_json(data, source=str(path))  # validates the keys
    split = dict(data.get("settings") or {}).get("data_split", "test")
    if split != "test":
        raise ValueError(
            f"evaluation {path} was measured on a {split!r} split; Tables I and II report the "
            f"test split only (rerun riskmap evaluate --data on a test split)"
        )
    return data | {"source": str(path)}


def _read_log(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    entries = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            entries.append(json.loads(line))
        except json.JSONDecodeError as error:
            raise ValueError(f"{path} line {number} is not JSON: {error}") from error
    return entries


__all__ = [
    "add_eval_commands",
    "collect",
    "evaluation_filename",
    "read_run",
    "summary_of",
]
