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
DEFAULT_ALGO = "maxent_mppi"
"""A run's ``algo`` when its config names none: ours (MaxEnt IRL with MPPI)."""


def add_eval_commands(commands: Any) -> None:
    """Add evaluate and table to the `riskmap` subparsers (``--method``: the registry's
    methods when they are added)."""
    from riskmap.costmaps import registry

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
    import torch

    from riskmap.costmaps import registry
    from riskmap.costmaps.cvar import check_nu
    from riskmap.eval.offline import evaluate
    from riskmap.mppi import MPPIConfig

    method = registry.get(args.method)
    torch.set_num_threads(min(os.cpu_count() or 1, 2))
    _check_flag_nu(args.nu, check_nu)
    out_dir = _output_folder(args)
    has_truth = _has_truth(Path(args.data))
    test = _open_test(Path(args.data), with_truth=has_truth)
    if test.manifest.split != "test":
        raise ValueError(
            f"--data {args.data} is a {test.manifest.split!r} split (its manifest.json says so); "
            f"evaluate measures on a test split (riskmap simulate --split test), so that Table I "
            f"never reports training worlds as the test split"
        )
    if args.truth_metrics and not has_truth:
        raise ValueError(
            f"--truth-metrics: test folder {args.data} has no truth files (truth/<sample_id>.npz); "
            f"only simulated splits carry the hidden truth (riskmap simulate)"
        )
    if method.needs_truth and not has_truth:
        raise ValueError(
            f"--method {args.method} needs the true cost; test folder {args.data} has none"
        )
    costmaps_dir = _costmaps_folder(args.save_costmaps) if args.save_costmaps else None
    mppi = MPPIConfig.irl().with_(num_samples=args.samples, iterations=args.iterations)
    context = registry.MethodContext(
        feature_names=tuple(test.manifest.feature_names),
        features_from=f"test folder {test.root}",
        run=Path(args.run) if args.run is not None else None,
        open_train=lambda purpose, with_truth: _training_split(args, test, purpose, with_truth),
    )
    costmapper, extra = method.build(context)
    if "algo" in extra:  # a run's training algorithm; older configs name none
        extra["algo"] = extra["algo"] or DEFAULT_ALGO
    path = out_dir / evaluation_filename(args.method, args.nu)
    check_same_settings(
        path,
        _evaluation_settings(args, mppi, test, extra),
        "an evaluation",
        "pass --out ANOTHER_FOLDER to keep both, or remove the file to replace it",
    )
    sink = _costmap_writer(costmaps_dir, test) if costmaps_dir is not None else None
    result = evaluate(
        costmapper,
        test,
        args.nu,
        mppi_config=mppi,
        batch_size=args.batch_size,
        seed=args.seed,
        on_costmaps=sink,
    )
    data = result.to_json()
    if method.uses_nu:  # an ensemble, where the split has truth: does the spread follow the data?
        from riskmap.eval.uncertainty import split_uncertainty

        uncertainty = split_uncertainty(costmapper, Path(args.data))
        if uncertainty is not None:
            data["uncertainty"] = uncertainty
    data["settings"] = data["settings"] | extra | {"model": extra.get("model", args.method)}
    if costmaps_dir is not None:
        data["settings"]["costmaps_saved_to"] = str(costmaps_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")
    if args.method == "learned" and has_truth:  # the report's costmap figures of this run
        from riskmap.eval.scene import write_offline_scene

        write_offline_scene(Path(args.run), Path(args.data), mppi)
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
    from riskmap.costmaps.cvar import check_nu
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
        "ci95_mhd_m": evaluation.get("ci95_m"),
        "seconds": evaluation.get("seconds"),
        "mppi_samples": settings.get("mppi", {}).get("num_samples"),
    }
    if "height_threshold_m" in settings:
        summary["height_threshold_m"] = settings["height_threshold_m"]
    if evaluation.get("truth") is not None:
        summary["truth"] = evaluation["truth"]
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
            if run is not None and _is_run_method(str(evaluation.get("method"))):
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


def _training_split(
    args: argparse.Namespace, test: Any, purpose: str, with_truth: bool = False
) -> Any:
    """The --train split (default: 'train' beside --data), checked against the test split: a
    method's ``MethodContext.open_train``."""
    from riskmap.data.dataset import DrivingDataset

    data = Path(args.data)
    train_dir = Path(args.train) if args.train is not None else data.parent / "train"
    if with_truth and train_dir.is_dir() and not _has_truth(train_dir):
        raise ValueError(
            f"--method {args.method} fits on the training split's true cost; {train_dir} has no "
            f"truth files (truth/<sample_id>.npz)"
        )
    if train_dir.resolve() == data.resolve():
        raise ValueError(
            f"--train {train_dir} is the test folder itself; the {purpose} is fit on "
            f"the training split only"
        )
    try:
        train = DrivingDataset(train_dir, normalize=False, with_truth=with_truth)
    except ValueError as error:
        hint = (
            ""
            if args.train is not None
            else " (--train defaults to a 'train' folder beside --data)"
        )
        raise ValueError(
            f"cannot read the training split for the {purpose}: {error}{hint}"
        ) from error
    if list(train.manifest.feature_names) != list(test.manifest.feature_names):
        raise ValueError(
            f"training folder {train_dir} has features {list(train.manifest.feature_names)}; "
            f"test folder {data} has {list(test.manifest.feature_names)}"
        )
    return train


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


def _has_truth(data: Path) -> bool:
    """Whether a split folder holds a truth file for every sample (simulated splits do)."""
    from riskmap.data.format import list_sample_ids, truth_path

    try:
        ids = list_sample_ids(data)
    except ValueError:
        return False
    return bool(ids) and all(truth_path(data, sample_id).is_file() for sample_id in ids)


def _costmaps_folder(folder: Path) -> Path:
    """--save-costmaps DIR, refused if it is a file or lies in a dataset folder."""
    from riskmap.data.format import MANIFEST_FILE

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"--save-costmaps {folder} is a file; pass a folder for the costmaps")
    for parent in (folder.resolve(), *folder.resolve().parents):
        if (parent / MANIFEST_FILE).is_file():
            raise ValueError(
                f"--save-costmaps {folder} lies in the dataset folder {parent} (it holds "
                f"{MANIFEST_FILE}); costmaps go to a folder of their own"
            )
    return folder


def _costmap_writer(folder: Path, test: Any) -> Any:
    """An ``on_costmaps`` sink writing ``folder/<sample_id>.npz`` atomically; refuses (before
    any solve) a folder that already holds a costmap of one of the test samples."""
    import io

    import numpy as np

    from riskmap.io import write_atomic

    existing = [i for i in test.sample_ids if (folder / f"{i}.npz").exists()]
    if existing:
        raise ValueError(
            f"--save-costmaps {folder} already holds costmaps of {len(existing)} of these test "
            f"samples (e.g. {existing[0]}.npz); pass another folder or remove them"
        )
    folder.mkdir(parents=True, exist_ok=True)

    def write(samples: Any, costmaps: Any, members: Any) -> None:
        for b, sample in enumerate(samples):
            grid = sample["grid"]
            arrays = {
                "cost": costmaps[b].numpy().astype(np.float32),  # [nx, ny]
                "grid_origin": np.asarray(grid.origin, dtype=np.float64),  # [2] [m]
                "grid_resolution": np.float64(grid.resolution),  # [m/cell]
            }
            if members is not None:
                arrays["members"] = members[b].numpy().astype(np.float16)  # [E, nx, ny]
            buffer = io.BytesIO()
            np.savez(buffer, allow_pickle=False, **arrays)
            write_atomic(folder / f"{sample['sample_id']}.npz", _writer_of(buffer.getvalue()))

    return write


def _writer_of(data: bytes) -> Any:
    """A ``write_atomic`` callback writing these bytes."""

    def write(handle: Any) -> None:
        handle.write(data)

    return write


def _is_run_method(name: str) -> bool:
    """Whether evaluations of method ``name`` come from a trained run (``Method.needs_run``)."""
    from riskmap.costmaps import registry

    method = registry.find(name)
    return method is not None and method.needs_run


def _output_folder(args: argparse.Namespace) -> Path:
    if _is_run_method(args.method):
        if args.run is None:
            raise ValueError(
                f"--method {args.method} needs --run RUN (a folder from riskmap train)"
            )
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
