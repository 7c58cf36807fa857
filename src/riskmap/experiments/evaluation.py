"""Offline evaluation of one method on a test split, as ``riskmap evaluate`` runs it.

``evaluate_method(EvaluateRequest(...))`` builds the method's costmapper (a run's ensemble, the
occupancy baseline with its threshold fit on a training split, the oracle, the zero floor, the
supervised ceiling), refuses bad settings before any solve, runs ``riskmap.eval.offline.evaluate``
and writes ``OUT/eval_<method>_nu<nu>.json`` (``--save-costmaps``: each sample's costmap too).
An existing file is rewritten only when it was made with the same settings (MPPI, batch size,
seed, test data, model). The CLI (``riskmap.cli.evaluate``) and the pipeline both call it.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from riskmap.data.shards import shard_roots
from riskmap.io import check_same_settings, write_text_atomic
from riskmap.mppi.config import MPPIConfig
from riskmap.parallel import Fanout, FanoutConfig

DEFAULT_ALGO = "maxent_mppi"
"""A run's ``algo`` when its config names none: ours (MaxEnt IRL with MPPI)."""
EVAL_THREADS = 2
"""torch threads an evaluation uses at most (the machine's cores if fewer)."""


@dataclass(frozen=True)
class EvaluateRequest:
    """One ``riskmap evaluate``: which method, on which test split, with which solve."""

    data: Path | tuple[Path, ...]
    """The test split folder, or several: shards of one test split (``riskmap.data.shards``;
    they must agree on features and settings)."""
    method: str = "learned"
    """A method of the registry (``riskmap.costmaps.registry.names()``)."""
    run: Path | None = None
    """The run folder (``learned`` only)."""
    out: Path | None = None
    """Folder for the JSON (default: ``run``; required for the other methods)."""
    nu: float = 0.0
    """CVaR risk level in [-1, 1]."""
    train: Path | None = None
    """Training split the occupancy threshold or the supervised ceiling is fit on (default:
    the ``train`` folder beside ``data``)."""
    save_costmaps: Path | None = None
    """Write each test sample's costmap to ``save_costmaps/<sample_id>.npz``."""
    truth_metrics: bool = False
    """Require the quality against the truth (else computed where the split has truth)."""
    mppi: MPPIConfig = field(default_factory=MPPIConfig.irl)
    """The MPPI solve on each costmap (default the irl preset: K 2048, 10 iterations);
    ``mppi.horizon`` is always the test split's ``horizon_steps``."""
    batch_size: int = 8
    """Problems B per MPPI call."""
    seed: int = 0
    """Seed of the MPPI solves."""
    tensorboard: bool = False
    """Also log the summary into the run's TensorBoard folder, ``RUN/tensorboard/evaluate``
    (a method with a run only)."""
    device: str = "cpu"
    """Where the ensemble, the CVaR fusion and the MPPI solves run: cpu (the numba kernel),
    cuda or cuda:N (the MPPI torch backend on that GPU). Not recorded in the settings."""
    workers: int = 1
    """Worker processes the MPPI batches are spread over (an integer >= 1); 1 runs without
    Ray, N > 1 on a local Ray runtime (``riskmap[ray]``); the JSON is the same."""
    ray_address: str | None = None
    """Join this Ray cluster (``host:port`` or ``auto``) instead of a local runtime."""


@dataclass(frozen=True)
class EvaluationRun:
    """What ``evaluate_method`` wrote."""

    path: Path
    """The evaluation JSON."""
    data: dict[str, Any]
    """Its content (``EvaluationResult.to_json`` with settings and provenance)."""


def evaluate_method(request: EvaluateRequest) -> EvaluationRun:
    """Evaluate one method on a test split and write its JSON (the body of ``riskmap evaluate``).

    Every setting is checked before any solve: the split must be a test split (with truth for
    ``truth_metrics`` and the oracle), the output folder known, an earlier file there made with
    the same settings, a ``save_costmaps`` folder outside any dataset. ValueError names the
    ``riskmap evaluate`` flag to change.
    """
    import torch

    import riskmap.costmaps.registry as registry
    from riskmap.costmaps.cvar import check_nu
    from riskmap.device import resolve_device
    from riskmap.eval.offline import evaluate

    torch.set_num_threads(min(os.cpu_count() or 1, EVAL_THREADS))
    device = resolve_device(request.device)
    fanout = FanoutConfig(request.workers, request.ray_address)
    check_flag_nu(request.nu, check_nu)
    out_dir = _output_folder(request)
    if request.tensorboard and request.run is None:
        raise ValueError("--tensorboard logs into a run's folder: give --run RUN")
    roots = shard_roots(request.data)  # one folder, or shards (riskmap.data.shards)
    truth = all(has_truth(root) for root in roots)
    test = _open_test(roots, with_truth=truth)
    if test.manifest.split != "test":
        raise ValueError(
            f"--data {request.data} is a {test.manifest.split!r} split (its manifest.json says "
            f"so); "
            f"evaluate measures on a test split (riskmap simulate --split test), so that Table I "
            f"never reports training worlds as the test split"
        )
    if request.truth_metrics and not truth:
        raise ValueError(
            f"--truth-metrics: test folder {request.data} has no truth files "
            f"(truth/<sample_id>.npz); "
            f"only simulated splits carry the hidden truth (riskmap simulate)"
        )
    method = registry.get(request.method)
    if method.needs_truth and not truth:
        raise ValueError(
            f"--method {request.method} needs the true cost; test folder {request.data} has none"
        )
    costmaps_dir = _costmaps_folder(request.save_costmaps) if request.save_costmaps else None
    mppi = request.mppi
    context = registry.MethodContext(
        feature_names=tuple(test.manifest.feature_names),
        features_from=f"test folder {test.root}",
        run=Path(request.run) if request.run is not None else None,
        open_train=lambda purpose, with_truth: _training_split(request, test, purpose, with_truth),
        device=device,
    )
    costmapper, extra = method.build(context)
    if "algo" in extra:  # a run's training algorithm; older configs name none
        extra["algo"] = extra["algo"] or DEFAULT_ALGO
    path = out_dir / evaluation_filename(request.method, request.nu)
    check_same_settings(
        path,
        _evaluation_settings(request, mppi, test, extra),
        "an evaluation",
        "pass --out ANOTHER_FOLDER to keep both, or remove the file to replace it",
    )
    sink = _costmap_writer(costmaps_dir, test) if costmaps_dir is not None else None
    with Fanout(fanout) as pool:
        result = evaluate(
            costmapper,
            test,
            request.nu,
            mppi_config=mppi,
            batch_size=request.batch_size,
            seed=request.seed,
            on_costmaps=sink,
            pool=pool,
        )
    data = result.to_json()
    if method.uses_nu:  # an ensemble, where the split has truth: does the spread follow the data?
        from riskmap.eval.uncertainty import split_uncertainty

        uncertainty = split_uncertainty(costmapper, roots if len(roots) > 1 else roots[0])
        if uncertainty is not None:
            data["uncertainty"] = uncertainty
    data["settings"] = data["settings"] | extra | {"model": extra.get("model", request.method)}
    if costmaps_dir is not None:
        data["settings"]["costmaps_saved_to"] = str(costmaps_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")
    if request.tensorboard:
        from riskmap.irl.tensorboard_log import log_summary

        log_summary(Path(str(request.run)), "evaluate", summary_of(data))
    if request.method == "learned" and truth:  # the report's costmap figures of this run
        from riskmap.eval.scene import write_offline_scene

        write_offline_scene(Path(str(request.run)), roots[0], mppi)  # drawn from shard 1
    return EvaluationRun(path, data)


COMPARED_PROVENANCE = ("model", "train_seed", "algo", "members", "height_threshold_m")
"""Provenance keys an earlier evaluation file must share to be replaced (with the solve's
settings, the test data's fingerprint, features and horizon); a run's newer epoch may replace."""


def _evaluation_settings(
    request: EvaluateRequest, mppi: MPPIConfig, test: Any, extra: dict[str, Any]
) -> dict[str, Any]:
    """What ``evaluate`` will record that decides its result, known before the solve."""
    from dataclasses import asdict

    from riskmap.eval.offline import data_fingerprint

    horizon = test.manifest.horizon_steps
    return {
        "mppi": asdict(mppi.with_(horizon=horizon)),
        "batch_size": request.batch_size,
        "seed": request.seed,
        "data_fingerprint": data_fingerprint(test),
        "feature_names": list(test.manifest.feature_names),
        "horizon_steps": horizon,
        "model": extra.get("model", request.method),
    } | {k: extra[k] for k in COMPARED_PROVENANCE if k in extra}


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


def _training_split(
    request: EvaluateRequest, test: Any, purpose: str, with_truth: bool = False
) -> Any:
    """The --train split (default: 'train' beside --data), checked against the test split: a
    method's ``MethodContext.open_train``."""
    from riskmap.data.dataset import DrivingDataset

    roots = shard_roots(request.data)
    data = roots[0]
    train_dir = Path(request.train) if request.train is not None else data.parent / "train"
    if with_truth and train_dir.is_dir() and not has_truth(train_dir):
        raise ValueError(
            f"--method {request.method} fits on the training split's true cost; {train_dir} has "
            f"no truth files (truth/<sample_id>.npz)"
        )
    if any(train_dir.resolve() == root.resolve() for root in roots):
        raise ValueError(
            f"--train {train_dir} is the test folder itself; the {purpose} is fit on "
            f"the training split only"
        )
    try:
        train = DrivingDataset(train_dir, normalize=False, with_truth=with_truth)
    except ValueError as error:
        hint = (
            ""
            if request.train is not None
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


def _open_test(roots: tuple[Path, ...], with_truth: bool) -> Any:
    from riskmap.data.dataset import DrivingDataset

    for data in roots:
        if data.is_dir() and not any(data.iterdir()):
            raise ValueError(
                f"test folder {data} is empty (no manifest.json, no samples); make one with "
                f"riskmap simulate --split test --out {data}"
            )
    folders = roots if len(roots) > 1 else roots[0]
    test = DrivingDataset(folders, normalize=False, with_truth=with_truth)
    if len(test) == 0:
        raise ValueError(f"test folder {' '.join(str(r) for r in roots)} holds no samples")
    return test


def has_truth(data: Path) -> bool:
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


def is_run_method(name: str) -> bool:
    """Whether evaluations of method ``name`` come from a trained run (``Method.needs_run``)."""
    import riskmap.costmaps.registry as registry

    method = registry.find(name)
    return method is not None and method.needs_run


def _output_folder(request: EvaluateRequest) -> Path:
    if is_run_method(request.method):
        if request.run is None:
            raise ValueError(
                f"--method {request.method} needs --run RUN (a folder from riskmap train)"
            )
        return Path(request.out) if request.out is not None else Path(request.run)
    if request.run is not None:
        raise ValueError(
            f"--method {request.method} takes no --run (it has no training); pass --out DIR"
        )
    if request.out is None:
        raise ValueError(f"--method {request.method} needs --out DIR: where the JSON goes")
    return Path(request.out)


def check_flag_nu(nu: float, check: Any) -> None:
    try:
        check(nu)
    except ValueError:
        raise ValueError(
            f"--nu must be a CVaR risk level in [-1, 1], got {nu!r}"
            + (" (not a finite number)" if not math.isfinite(nu) else "")
        ) from None


__all__ = [
    "EvaluateRequest",
    "EvaluationRun",
    "evaluate_method",
    "evaluation_filename",
    "summary_of",
]
