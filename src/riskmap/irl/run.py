"""A training run in a folder: ``train_run(config, data, out, resume=...)``.

What ``riskmap train`` does, as a library call a script can make: train ``config`` on the split
``data`` into the run folder ``out`` (``riskmap.costmaps.run_folder``), writing after every
epoch the checkpoint (then the log line: a log entry implies its checkpoint), TensorBoard
events where tensorboard is installed (``RUN/tensorboard``: the epoch scalars, validation MHD
with its 95% CI, costmap images of fixed validation scenes at nu -0.9, 0, 0.9 every
``TENSORBOARD_IMAGE_EVERY`` epochs, the hyperparameters with the final metrics under
``hparams/``; per-step mismatch and gradient norm under ``steps/``), and, once, the resolved
config.yaml and provenance.json (``riskmap.irl.tensorboard_log``; its ``log_summary`` adds an
evaluation's or a drive's summary). ``resume=True`` continues a run that has begun, refusing
other settings, other data or fewer epochs, and repairs the log to the checkpoint's epochs (a
partial last line, a lost last entry, entries of epochs that will replay). No printing:
warnings and progress go to the optional ``progress`` (``TrainProgress``; the CLI draws them),
without one the warnings go to the ``riskmap.irl.run`` logger.

config.yaml holds the ``TrainRunConfig``: ``data``, ``val_data`` and every ``TrainConfig`` field
at top level, so ``riskmap train --config RUN/config.yaml --out OTHER`` reruns the run.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from riskmap.costmaps.run_folder import RunFolder
from riskmap.data.cache import DEFAULT_CACHE_MB, CachedSamples
from riskmap.data.shards import shard_roots
from riskmap.io import write_text_atomic
from riskmap.irl.run_log import append_jsonl, reconcile_log
from riskmap.irl.tensorboard_log import (
    TENSORBOARD_IMAGE_EVERY,
    costmap_images,
    final_metrics,
    hparams_of,
    mean_ci,
    open_writer,
)
from riskmap.irl.trainer import StepMetrics, TrainConfig

if TYPE_CHECKING:
    from riskmap.data.dataset import DrivingDataset

logger = logging.getLogger(__name__)

MAX_ENSEMBLE_MEMBERS = 1024
"""Most ensemble members a run takes (the paper uses 16); beyond, the weights and their
optimizer state would not fit in memory."""


@dataclass(frozen=True)
class TrainRunConfig:
    """One ``riskmap train`` run: the data and the ``TrainConfig`` (what config.yaml holds)."""

    data: Path | tuple[Path, ...] | None = None
    """The training split folder (``riskmap simulate`` or ``riskmap ingest`` wrote it), or
    several: shards of one split (``riskmap.data.shards``; they must agree on features and
    settings)."""
    val_data: Path | None = None
    """A validation split of worlds disjoint from ``data`` (e.g. ``riskmap simulate --split
    test --seed 1``), for the logged validation MHD; None: the log says it validates on
    training samples."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """The model, the inner MPPI solve and the optimization (``mppi.horizon`` is taken from
    the data's manifest)."""
    device: str = "cpu"
    """Where the networks, the CVaR fusion and the inner MPPI solve run: cpu (the numba
    kernel), cuda or cuda:N (the MPPI torch backend on that GPU; under torchrun ``cuda`` gives
    each process the GPU of its LOCAL_RANK). Not a training setting: a run resumes on any."""
    threads: int | None = None
    """torch and numba threads per process; None: ``OMP_NUM_THREADS`` where it is set, else the
    machine's cores divided among the processes torchrun starts on it (LOCAL_WORLD_SIZE), at
    least 1."""
    loader_workers: int = 0
    """DataLoader worker processes loading the training samples while a step trains (0: load
    in the training process)."""
    cache_mb: int = DEFAULT_CACHE_MB
    """Training samples kept in memory once loaded, up to this many MiB of maps
    (``riskmap.data.cache.CachedSamples``: later epochs read them without decoding their files
    again; the same values). 0: none. Only with ``loader_workers`` 0 (workers restart each
    epoch)."""

    def to_yaml_dict(self) -> dict[str, Any]:
        """config.yaml's mapping: data, val_data, then every TrainConfig field at top level
        (the machine's settings, device, threads, loader_workers and cache_mb, are not
        recorded)."""
        return {
            "data": None if self.data is None else _folder_text(self.data),
            "val_data": None if self.val_data is None else str(self.val_data),
            **json.loads(json.dumps(asdict(self.train))),
        }


@dataclass(frozen=True)
class TrainRunResult:
    """What ``train_run`` did."""

    run: RunFolder
    """The run folder."""
    config: TrainConfig
    """The resolved config it trained with (horizon from the data)."""
    epochs_done: int
    """Epochs the checkpoint holds now."""
    entries: tuple[dict[str, Any], ...]
    """The log entries of the epochs this call trained (empty for a no-op resume)."""
    notes: tuple[str, ...]
    """Warnings (log repairs, no tensorboard), as also passed to ``progress.note``."""
    rank: int = 0
    """This process's rank in a data-parallel run (0 alone writes the folder and its log
    entries; other ranks return no entries)."""


class TrainProgress(Protocol):
    """Callbacks of a run (the CLI draws a tqdm bar per epoch and prints the notes)."""

    def note(self, text: str) -> None:
        """A warning worth showing (a repaired log, a missing optional package)."""

    def epoch_started(self, epoch: int, samples: int) -> None:
        """Epoch ``epoch`` (1-based) begins over ``samples`` samples."""

    def step_done(self, step: StepMetrics) -> None:
        """One batch is done."""

    def epoch_done(self, entry: dict[str, Any]) -> None:
        """An epoch's log entry was written (after its checkpoint)."""


class _Quiet:
    """No progress and no notes (the ranks of a data-parallel run other than 0)."""

    def note(self, text: str) -> None:
        pass

    def epoch_started(self, epoch: int, samples: int) -> None:
        pass

    def step_done(self, step: StepMetrics) -> None:
        pass

    def epoch_done(self, entry: dict[str, Any]) -> None:
        pass


class _Silent(_Quiet):
    """No progress; notes go to this module's logger as warnings (``progress`` not given)."""

    def note(self, text: str) -> None:
        logger.warning("%s", text)


def _folder_text(data: Path | tuple[Path, ...]) -> str | list[str]:
    """config.yaml's ``data``: the folder, or the list of shards."""
    return str(data) if isinstance(data, str | Path) else [str(p) for p in data]


def train_run(
    config: TrainConfig,
    data: Path | str | Sequence[Path | str],
    out: Path | str,
    resume: bool = False,
    val_data: Path | str | None = None,
    progress: TrainProgress | None = None,
    device: str = "cpu",
    threads: int | None = None,
    loader_workers: int = 0,
    cache_mb: int = DEFAULT_CACHE_MB,
) -> TrainRunResult:
    """Train ``config`` on the split folder ``data`` into the run folder ``out``.

    config.mppi.horizon is replaced by the data's ``horizon_steps`` (the expert's T). Without
    ``resume`` a folder that already holds a checkpoint is refused; with it the run continues
    from its checkpoint, exactly as an uninterrupted run would, and a run already at
    ``config.epochs`` is a no-op that rewrites nothing. ValueError (naming the flag a user of
    ``riskmap train`` would change) for bad settings, other data, or fewer epochs than trained.

    Under torchrun (WORLD_SIZE > 1) the run is data-parallel (``riskmap.irl.distributed``):
    every rank trains its share of each batch, rank 0 alone writes the folder; the checkpoint
    is the same whatever the number of processes, so a run resumes with any. device, threads,
    loader_workers, cache_mb: ``TrainRunConfig``'s fields of those names.
    """
    from riskmap.device import resolve_device
    from riskmap.irl.distributed import DataParallel, check_world_size, world_size_of_environment

    if threads is not None and not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"--threads must be an integer >= 1 (or unset), got {threads!r}")
    if not (isinstance(loader_workers, int) and loader_workers >= 0):
        raise ValueError(f"--loader-workers must be an integer >= 0, got {loader_workers!r}")
    if isinstance(cache_mb, bool) or not (isinstance(cache_mb, int) and cache_mb >= 0):
        raise ValueError(f"--cache-mb must be an integer >= 0 (MiB), got {cache_mb!r}")
    where = resolve_device(device)
    check_world_size(world_size_of_environment(), config.batch_size, config.batch_size)
    parallel = DataParallel.from_environment(where)
    try:
        return _train_run(
            config,
            data,
            out,
            resume,
            val_data,
            progress,
            where,
            parallel,
            threads,
            loader_workers,
            cache_mb,
        )
    finally:
        if parallel is not None:
            parallel.close()


def _train_run(
    config: TrainConfig,
    data_flag: Path | str | Sequence[Path | str],
    out: Path | str,
    resume: bool,
    val_data: Path | str | None,
    progress: TrainProgress | None,
    device: Any,
    parallel: Any,
    threads: int | None,
    loader_workers: int,
    cache_mb: int,
) -> TrainRunResult:
    """``train_run`` once the device and the process group are settled."""
    import numpy as np

    from riskmap.costmaps.checkpoint import load_checkpoint, save_checkpoint
    from riskmap.data.dataset import DrivingDataset
    from riskmap.data.splits import data_fingerprint
    from riskmap.irl.distributed import check_world_size, rank_device, set_threads
    from riskmap.irl.trainer import Trainer
    from riskmap.provenance import git_revision

    writer = parallel is None or parallel.is_writer
    rank = 0 if parallel is None else parallel.rank
    events: TrainProgress = progress if progress is not None else _Silent()
    if not writer:
        events = _Quiet()
    notes: list[str] = []

    def note(text: str) -> None:
        notes.append(text)
        events.note(text)

    device = rank_device(device, parallel)
    set_threads(threads, 1 if parallel is None else parallel.local_world_size)
    check_members(config.model.members, "model.members (members E)")
    folders = shard_roots(data_flag)  # one folder, or shards
    data = folders[0] if len(folders) == 1 else folders
    dataset = DrivingDataset(data)
    if parallel is not None:
        check_world_size(parallel.world_size, config.batch_size, len(dataset))
    config = replace(config, mppi=config.mppi.with_(horizon=dataset.manifest.horizon_steps))
    validation, validation_on = validation_samples(
        dataset, data, None if val_data is None else Path(val_data), config
    )
    run = RunFolder(Path(out))
    if run.checkpoint.exists() and not resume:
        raise ValueError(f"{run.root} already holds a run; pass --resume to continue it")
    fingerprint = data_fingerprint(dataset)
    saved: dict[str, Any] | None = None
    if resume and run.checkpoint.exists():
        saved = load_checkpoint(run.checkpoint)
        check_same_config(saved, config, run.checkpoint)
        check_same_data(saved, dataset, fingerprint, run)
        done = int(saved.get("epoch", 0))
        if config.epochs < done:
            raise ValueError(
                f"--epochs {config.epochs} is fewer than the {done} epochs {run.checkpoint} has "
                f"trained; pass --epochs {done} or more to resume (a run is never cut back)"
            )
        if config.epochs == done:
            for text in reconcile_log(run.log, done, saved, dry_run=True):
                note(text)
            return TrainRunResult(run, config, done, (), tuple(notes), rank)  # rewrites nothing
    trainer = Trainer(config, dataset.manifest.feature_names, device, parallel)
    trainer.loader_workers = loader_workers
    samples = CachedSamples(dataset, cache_mb * 2**20) if loader_workers == 0 else dataset
    if saved is not None:
        trainer.load_state_dict(saved, source=str(run.checkpoint))
    if not writer:
        return _train_epochs(trainer, samples, config, run, rank)
    run.root.mkdir(parents=True, exist_ok=True)
    resolved = TrainRunConfig(data, None if val_data is None else Path(val_data), config)
    write_run_config(run, resolved)
    for text in reconcile_log(run.log, trainer.epoch, saved):  # later entries replay
        note(text)
    scalars = open_writer(run.tensorboard, trainer.epoch + 1, note)
    epoch_samples = min(len(dataset), config.samples_per_epoch or len(dataset))
    steps_per_epoch = math.ceil(epoch_samples / config.batch_size)
    step_scalars = (
        None
        if scalars is None
        else open_writer(run.tensorboard / "steps", trainer.epoch * steps_per_epoch + 1, note)
    )
    done_steps = [0]

    def on_step(metrics: StepMetrics) -> None:
        events.step_done(metrics)
        done_steps[0] += 1
        if step_scalars is not None:  # global step: batches since the run began, 1-based
            at = trainer.epoch * steps_per_epoch + done_steps[0]
            step_scalars.add_scalar("step/mismatch", metrics.mismatch, at)
            step_scalars.add_scalar("step/grad_norm", metrics.grad_norm, at)
            if not math.isnan(metrics.ess):
                step_scalars.add_scalar("step/ess", metrics.ess, at)

    provenance = {"git_revision": git_revision(), "data_fingerprint": fingerprint}
    entries = []
    try:
        for _ in range(trainer.epoch, config.epochs):
            events.epoch_started(trainer.epoch + 1, epoch_samples)
            done_steps[0] = 0
            steps = trainer.train_epoch(samples, on_step=on_step)
            distances = trainer.validation_distances(validation)
            trained = sum(m.samples for m in steps)  # samples_per_epoch, or all of them
            entry = {
                "epoch": trainer.epoch,
                "mismatch": sum(m.mismatch * m.samples for m in steps) / trained,
                "ess": _mean_or_none([m.ess for m in steps], [m.samples for m in steps]),
                "ms_per_sample": 1e3 * sum(m.seconds for m in steps) / trained,
                "validation_mhd_m": float(np.mean(distances)),
                "validation_on": validation_on,
            }
            state = trainer.state_dict() | {
                "normalization": dataset.stats.to_json() if dataset.stats is not None else None,
                **provenance,
                "log_entry": entry,  # the log's last line, restored from here if it was lost
            }
            save_checkpoint(state, run.checkpoint)  # then the log: an entry implies its checkpoint
            append_jsonl(run.log, entry)
            write_text_atomic(
                run.provenance, json.dumps(provenance | {"epoch": trainer.epoch}, indent=2) + "\n"
            )
            if scalars is not None:
                for name, value in entry.items():
                    if name != "epoch" and isinstance(value, int | float):
                        scalars.add_scalar(f"train/{name}", value, trainer.epoch)
                low, high = mean_ci(distances)
                scalars.add_scalar("validation/mhd_m", entry["validation_mhd_m"], trainer.epoch)
                if low is not None and high is not None:
                    scalars.add_scalar("validation/mhd_ci95_low_m", low, trainer.epoch)
                    scalars.add_scalar("validation/mhd_ci95_high_m", high, trainer.epoch)
                last = trainer.epoch == config.epochs
                if trainer.epoch == 1 or trainer.epoch % TENSORBOARD_IMAGE_EVERY == 0 or last:
                    costmap_images(scalars, trainer, validation, trainer.epoch)
                if last:
                    scalars.add_hparams(
                        hparams_of(config),
                        final_metrics(entry, distances),
                        run_name="hparams",
                        global_step=trainer.epoch,
                    )
                scalars.flush()
                if step_scalars is not None:
                    step_scalars.flush()
            entries.append(entry)
            events.epoch_done(entry)
    finally:
        for writer in (scalars, step_scalars):
            if writer is not None:
                writer.close()
    return TrainRunResult(run, config, trainer.epoch, tuple(entries), tuple(notes), rank)


def _train_epochs(
    trainer: Any, dataset: Any, config: TrainConfig, run: RunFolder, rank: int
) -> TrainRunResult:
    """A rank other than 0: train its shares of the epochs, write nothing."""
    for _ in range(trainer.epoch, config.epochs):
        trainer.train_epoch(dataset)
    return TrainRunResult(run, config, trainer.epoch, (), (), rank)


def check_members(members: int, name: str) -> None:
    """ValueError unless 1 <= members <= MAX_ENSEMBLE_MEMBERS (``name`` is the setting)."""
    if not 1 <= members <= MAX_ENSEMBLE_MEMBERS:
        raise ValueError(f"{name} must be an integer in [1, {MAX_ENSEMBLE_MEMBERS}], got {members}")


def validation_samples(
    train: DrivingDataset,
    train_dir: Path | tuple[Path, ...],
    val_dir: Path | None,
    config: TrainConfig,
) -> tuple[list[Any], str]:
    """(``config.validation_samples`` validation samples spread evenly over the split, what
    they are, for the log).

    With ``val_dir``: that split, standardized with the training statistics; refused if it is
    the training folder, has other features, or shares a world with it (by the splits'
    simulate reports, where both have one) or a sample id. Without: the first training
    samples, and the log says so.
    """
    import numpy as np

    from riskmap.data.dataset import DrivingDataset
    from riskmap.data.splits import split_worlds

    count = config.validation_samples
    if val_dir is None:
        chosen = [train[i] for i in range(min(count, len(train)))]
        return chosen, f"training samples ({len(chosen)}; no --val-data: not held out)"
    train_dirs = shard_roots(train_dir)  # one folder, or shards
    if any(val_dir.resolve() == t.resolve() for t in train_dirs):
        raise ValueError(f"--val-data {val_dir} is the training folder; pass a held-out split")
    try:
        val = DrivingDataset(val_dir, stats=train.stats)
    except ValueError as error:
        raise ValueError(f"cannot read --val-data {val_dir}: {error}") from error
    if len(val) == 0:
        raise ValueError(f"--val-data {val_dir} holds no samples")
    train_worlds = {w for t in train_dirs for w in split_worlds(t)}
    shared_worlds = sorted(set(split_worlds(val_dir)) & train_worlds)
    shared_ids = sorted(set(val.sample_ids) & set(train.sample_ids))
    if shared_worlds or shared_ids:
        raise ValueError(
            f"--val-data {val_dir} shares worlds {shared_worlds} / samples {shared_ids[:3]} with "
            f"the training split {train_dir}; simulate it at another --seed or --split"
        )
    picks = np.unique(np.linspace(0, len(val) - 1, min(count, len(val))).round().astype(int))
    chosen = [val[int(i)] for i in picks]
    worlds = split_worlds(val_dir)
    where = f", worlds {worlds}" if worlds else ""
    return chosen, f"{val_dir} ({len(chosen)} of {len(val)} samples{where}; held out)"


def check_same_config(state: dict[str, Any], config: TrainConfig, path: Path) -> None:
    """Resume only with the settings the run started with (``epochs`` may grow)."""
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


def check_same_data(
    state: dict[str, Any], data: DrivingDataset, fingerprint: str, run: RunFolder
) -> None:
    """Resume only on the data the run started on: the checkpoint's data fingerprint (sample
    ids, manifest settings, features, horizon), or for older checkpoints its normalization."""
    saved_fingerprint = state.get("data_fingerprint")
    now_stats = data.stats.to_json() if data.stats is not None else None
    if saved_fingerprint is not None:
        same = saved_fingerprint == fingerprint
        detail = f"fingerprint saved {saved_fingerprint}, now {fingerprint}"
    else:
        same, detail = state.get("normalization") == now_stats, "other normalization statistics"
    if not same:
        try:
            named = run.training_split()
        except ValueError:  # a damaged config.yaml names nothing
            named = None
        raise ValueError(
            f"{run.checkpoint} was trained on other data than --data {data.root} ({detail}"
            + (f"; its config.yaml names {named}" if named else "")
            + "); resume with the same --data, or train into a new --out"
        )


def write_run_config(run: RunFolder, config: TrainRunConfig) -> None:
    """config.yaml: the resolved ``TrainRunConfig`` (``riskmap train --config`` reads it)."""
    import yaml

    header = "# riskmap train: rerun with  riskmap train --config THIS_FILE --out NEW_RUN\n"
    text = yaml.safe_dump(config.to_yaml_dict(), sort_keys=False)
    write_text_atomic(run.config, header + text)


def _mean_or_none(values: list[float], weights: list[int]) -> float | None:
    """Weighted mean, or None where the values are NaN (the "vi" baseline has no ESS)."""
    total = sum(v * w for v, w in zip(values, weights, strict=True)) / sum(weights)
    return None if math.isnan(total) else total


__all__ = [
    "MAX_ENSEMBLE_MEMBERS",
    "TrainProgress",
    "TrainRunConfig",
    "TrainRunResult",
    "reconcile_log",
    "train_run",
]
