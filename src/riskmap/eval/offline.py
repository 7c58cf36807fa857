"""Offline evaluation (the paper's Table I metric): how close a planner on a method's costmap
drives to the expert.

Per test sample: the method's costmap from the sample's raw features (``Costmapper.costmap``, at
risk level nu), one MPPI solve (the irl preset, horizon = the dataset's) from the expert's first
state to its last position, and the modified Hausdorff distance [m] between the lowest-cost
sample of that solve and the expert's states. Problems are solved in their own map's frame
(``riskmap.irl.trainer.local_problems``), B of them per call, each batch with a fixed seed, so
an evaluation is reproducible.

The occupancy baseline's height threshold is fit on a *training* split only
(``fit_occupancy_config``, now in ``riskmap.costmaps.occupancy`` and re-exported here): the test
split never chooses anything.

Where the dataset carries the hidden truth (``with_truth``), each sample also gets the costmap's
quality against it (``riskmap.eval.statistics``: Spearman correlation with the true cost over
interior non-lethal cells, AUROC of lethal cells), and the result their means (``truth``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

from riskmap.costmaps.costmapper import Costmapper, LearnedCostmapper, OccupancyCostmapper
from riskmap.costmaps.cvar import check_nu
from riskmap.costmaps.occupancy import DIFF, expert_cell_diffs, fit_occupancy_config
from riskmap.data.dataset import DrivingDataset
from riskmap.data.item import DrivingItem
from riskmap.data.splits import data_fingerprint
from riskmap.eval.statistics import (
    TRUTH_BORDER_CELLS,
    bootstrap_mean_ci,
    mean_defined,
    truth_auroc_lethal,
    truth_spearman,
)
from riskmap.irl.trainer import local_problems
from riskmap.metrics import modified_hausdorff
from riskmap.mppi import MPPI, MPPIConfig
from riskmap.parallel import Fanout

EVALUATION_FORMAT = 1
"""Version of the evaluation JSON layout (``EvaluationResult.to_json``)."""

BATCH_SEED_STRIDE = 1_000_003
"""Solve seed of batch j under evaluation seed s: s * BATCH_SEED_STRIDE + j."""

CostmapSink = Callable[[Sequence[DrivingItem], torch.Tensor, torch.Tensor | None], None]
"""``on_costmaps(samples, costmaps [B, nx, ny], members [B, E, nx, ny] or None)``."""


@dataclass(frozen=True)
class EvaluationResult:
    """One method evaluated on one test split."""

    method: str
    """The registry method (``riskmap.costmaps.registry``; ``Costmapper.method``)."""
    nu: float
    """The CVaR risk level in [-1, 1] the costmaps were made at (ignored by the methods that do
    not use it: ``Method.uses_nu``)."""
    per_sample: tuple[dict[str, Any], ...]
    """One ``{"sample_id": str, "mhd_m": float}`` per test sample, in id order."""
    mean: float
    """Mean MHD over the samples [m]."""
    std: float
    """Sample standard deviation (ddof 1) of the MHD over the samples [m]; 0 for one sample."""
    n: int
    """Number of samples."""
    seconds: float
    """Wall time of the whole evaluation (costmaps and solves) [s]."""
    settings: dict[str, Any] = field(default_factory=dict)
    """What made it: the MPPI config, batch size, seed, data folder and fingerprint, and (added
    by the command) the run, model kind and occupancy threshold."""
    ci95_m: tuple[float | None, float | None] | None = None
    """95% bootstrap interval of the mean MHD over the samples [m] (``bootstrap_mean_ci``);
    bounds None for one sample."""
    truth: dict[str, Any] | None = None
    """Quality against the hidden truth, where the split has it: ``spearman`` and
    ``auroc_lethal`` (means over the samples where each is defined, None where none is), the
    counts ``spearman_samples``, ``auroc_samples`` and the ``border_cells`` left out."""
    source: str | None = None
    """Where it was read from (a file path; ``from_json`` takes a ``source`` key of the data);
    not part of ``to_json``."""

    def to_json(self) -> dict[str, Any]:
        """Plain JSON data (``from_json`` reads it back); ``truth`` only where it was measured."""
        data: dict[str, Any] = {
            "format": EVALUATION_FORMAT,
            "method": self.method,
            "nu": self.nu,
            "mean": self.mean,
            "std": self.std,
            "n": self.n,
            "ci95_m": list(self.ci95_m) if self.ci95_m is not None else None,
            "seconds": self.seconds,
            "settings": self.settings,
        }
        if self.truth is not None:
            data["truth"] = dict(self.truth)
        data["per_sample"] = [dict(row) for row in self.per_sample]
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any], source: str = "evaluation") -> EvaluationResult:
        """Read ``to_json`` output; ValueError naming ``source`` if it is not one."""
        missing = [k for k in ("method", "nu", "per_sample", "mean", "std", "n") if k not in data]
        if missing:
            raise ValueError(f"{source} is not a riskmap evaluation: it lacks {missing}")
        return cls(
            method=str(data["method"]),
            nu=float(data["nu"]),
            per_sample=tuple(dict(row) for row in data["per_sample"]),
            mean=float(data["mean"]),
            std=float(data["std"]),
            n=int(data["n"]),
            seconds=float(data.get("seconds", 0.0)),
            settings=dict(data.get("settings", {})),
            ci95_m=tuple(data["ci95_m"]) if data.get("ci95_m") is not None else None,
            truth=dict(data["truth"]) if data.get("truth") is not None else None,
            source=str(data["source"]) if data.get("source") is not None else None,
        )


def evaluate(
    costmapper: Costmapper,
    dataset: DrivingDataset,
    nu: float = 0.0,
    mppi_config: MPPIConfig | None = None,
    batch_size: int = 8,
    seed: int = 0,
    on_costmaps: CostmapSink | None = None,
    truth_border: int = TRUTH_BORDER_CELLS,
    device: torch.device | str | None = None,
    pool: Fanout | None = None,
) -> EvaluationResult:
    """MHD [m] between the expert and the lowest-cost MPPI sample on each sample's costmap.

    costmapper: any ``Costmapper``; it gets the *raw* features [B, C, nx, ny] (so ``dataset``
    must be made with ``normalize=False``); one that ``needs_truth`` (the oracle) is made for
    each batch with its true cost (``with_truth``), so ``dataset`` must carry it.
    nu: CVaR risk level in [-1, 1].
    mppi_config: the solve (default ``MPPIConfig.irl()``); its horizon is always set to the
    dataset's ``horizon_steps`` T.
    batch_size: problems B per MPPI call. seed: batch j is solved with seed
    ``seed * BATCH_SEED_STRIDE + j``.
    on_costmaps: called per batch with (the batch's samples, the evaluated costmaps [B, nx, ny],
    each member's costmap [B, E, nx, ny] for a ``LearnedCostmapper``, else None); e.g. to save them.
    truth_border: cells left out on each side by the truth metrics (if ``dataset.with_truth``).
    device: where the MPPI solves run (default the CPU: the numba kernel; elsewhere the torch
    backend on it).
    pool: where the batches run (``riskmap.parallel.Fanout``; default here, in order), each an
    ``evaluate_batch``; the rows are the same for any pool.
    """
    check_nu(nu)
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if len(dataset) == 0:
        raise ValueError(f"test folder {str(dataset.root)!r} holds no samples")
    if dataset.stats is not None:
        raise ValueError(
            "evaluate needs raw features (DrivingDataset(..., normalize=False)); each "
            "Costmapper standardizes its own input"
        )
    check_features(costmapper, dataset)
    if costmapper.needs_truth and not dataset.with_truth:
        raise ValueError(
            f"the {costmapper.method} needs the true cost: load the test split with with_truth=True"
        )
    horizon = dataset.manifest.horizon_steps
    config = (mppi_config or MPPIConfig.irl()).with_(horizon=horizon)
    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    n = len(dataset)
    batches = [tuple(range(f, min(f + batch_size, n))) for f in range(0, n, batch_size)]
    run = pool if pool is not None else Fanout()
    shared_mapper, shared_data = run.share(costmapper), run.share(dataset)
    keep = on_costmaps is not None
    tasks = [
        run.submit(evaluate_batch, shared_mapper, shared_data, indices, nu, config,
                   seed * BATCH_SEED_STRIDE + j, truth_border, keep, device)
        for j, indices in enumerate(batches)
    ]  # fmt: skip
    for indices, task in zip(batches, tasks, strict=True):
        batch_rows, costmaps, members = run.result(task)
        if on_costmaps is not None:
            on_costmaps([dataset[i] for i in indices], costmaps, members)
        rows += batch_rows
    seconds = time.perf_counter() - start
    roots = getattr(dataset, "roots", (dataset.root,))  # one folder, or shards
    values = np.array([row["mhd_m"] for row in rows], dtype=np.float64)
    interval = bootstrap_mean_ci(values)
    settings = {
        "mppi": json.loads(json.dumps(asdict(config))),
        "batch_size": batch_size,
        "seed": seed,
        "data": str(dataset.root) if len(roots) == 1 else [str(r) for r in roots],
        "data_split": dataset.manifest.split,
        "data_fingerprint": data_fingerprint(dataset),
        "feature_names": list(dataset.manifest.feature_names),
        "horizon_steps": horizon,
        "ms_per_sample": 1e3 * seconds / len(rows),
        "torch_threads": torch.get_num_threads(),
    }
    return EvaluationResult(
        method=costmapper.method,
        nu=float(nu),
        per_sample=tuple(rows),
        mean=float(values.mean()),
        std=float(values.std(ddof=1)) if len(values) > 1 else 0.0,
        n=len(rows),
        seconds=seconds,
        settings=settings,
        ci95_m=(interval.low, interval.high),
        truth=_truth_summary(rows, truth_border) if dataset.with_truth else None,
    )


def evaluate_batch(
    costmapper: Costmapper,
    dataset: DrivingDataset,
    indices: Sequence[int],
    nu: float,
    config: MPPIConfig,
    seed: int,
    truth_border: int = TRUTH_BORDER_CELLS,
    keep_costmaps: bool = False,
    device: torch.device | str | None = None,
) -> tuple[list[dict[str, Any]], torch.Tensor | None, torch.Tensor | None]:
    """One batch of ``evaluate``, a pure function (it runs in a worker or here): the rows
    (``sample_id``, ``mhd_m`` and, where ``dataset`` carries truth, ``spearman`` and
    ``auroc_lethal``) of the samples at ``indices``, their plans solved with ``seed``; and, if
    ``keep_costmaps``, the costmaps [B, nx, ny] and each member's [B, E, nx, ny] (a
    ``LearnedCostmapper``; else None). device: where the MPPI solve runs (default the CPU: the
    numba kernel; elsewhere the torch backend on it)."""
    batch = [dataset[i] for i in indices]
    features = torch.stack([torch.as_tensor(s.features) for s in batch])  # [B, C, nx, ny]
    truth = (
        torch.stack([torch.as_tensor(s.truth_cost) for s in batch])  # [B, nx, ny]
        if dataset.with_truth
        else None
    )
    mapper = costmapper.with_truth(truth) if truth is not None else costmapper
    costmaps = mapper.costmap(features, nu)  # [B, nx, ny]
    members = None
    if keep_costmaps and isinstance(costmapper, LearnedCostmapper):
        members = costmapper.members(features)  # [B, E, nx, ny]
    grid, x0, goal, expert = local_problems(batch)
    solution = MPPI.on_device(config, device, seed=seed).solve(x0, goal, costmaps, grid, seed=seed)
    best = solution.best_trajectory.cpu()  # [B, T, 5]
    rows: list[dict[str, Any]] = []
    for b, sample in enumerate(batch):
        mhd = modified_hausdorff(best[b], expert[b])
        row: dict[str, Any] = {"sample_id": sample.sample_id, "mhd_m": mhd}
        if truth is not None:
            cost, lethal = costmaps[b].numpy(), np.asarray(sample.truth_lethal)
            row["spearman"] = truth_spearman(cost, truth[b].numpy(), lethal, truth_border)
            row["auroc_lethal"] = truth_auroc_lethal(cost, lethal, truth_border)
        rows.append(row)
    return rows, (costmaps if keep_costmaps else None), members


def _truth_summary(rows: Sequence[dict[str, Any]], border: int) -> dict[str, Any]:
    spearman, spearman_samples = mean_defined([row["spearman"] for row in rows])
    auroc, auroc_samples = mean_defined([row["auroc_lethal"] for row in rows])
    return {
        "spearman": spearman,
        "auroc_lethal": auroc,
        "spearman_samples": spearman_samples,
        "auroc_samples": auroc_samples,
        "border_cells": border,
    }


def check_features(costmapper: Costmapper, dataset: DrivingDataset) -> None:
    """ValueError if the dataset's feature layers are not the ones the costmapper reads."""
    names = tuple(dataset.manifest.feature_names)
    if isinstance(costmapper, LearnedCostmapper):
        trained = tuple(costmapper.stats.feature_names)
        if trained != names:
            raise ValueError(
                f"test folder {str(dataset.root)!r} has features {list(names)} ({len(names)}); "
                f"the run was trained on {list(trained)} ({len(trained)})"
            )
    if isinstance(costmapper, OccupancyCostmapper) and (
        len(names) <= DIFF or names[DIFF] != "diff"
    ):
        raise ValueError(
            f"the occupancy baseline reads 'diff' as feature layer {DIFF}; test folder "
            f"{str(dataset.root)!r} has features {list(names)}"
        )


__all__ = [
    "EVALUATION_FORMAT",
    "EvaluationResult",
    "check_features",
    "data_fingerprint",
    "evaluate",
    "expert_cell_diffs",
    "fit_occupancy_config",
]
