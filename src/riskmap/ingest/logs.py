"""The logs of one `riskmap ingest`, in this process or spread over workers.

``ingest_log(log, writer, config)`` ingests one bag or KITTI folder (``ingest_bag``,
``ingest_kitti``). ``ingest_logs(logs, root, config, pool)`` runs one ``ingest_log_task`` per log
on a ``riskmap.parallel.Fanout``: each worker attaches to the split folder the command's writer
opened (``DatasetWriter.attach``) and writes its log's samples, whose ids carry the log's name, so
workers never write the same file, and each file goes to its own temporary name first and is
renamed atomically: the folder ends up with the same files as logs ingested one after another.
The reports come back in log order.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from riskmap.data.writer import DatasetWriter
from riskmap.ingest import kitti, rosbag
from riskmap.ingest.config import IngestConfig
from riskmap.ingest.samples import IngestReport
from riskmap.parallel import Fanout


def ingest_log(
    log: Path,
    writer: DatasetWriter,
    config: IngestConfig,
    progress: Callable[[int], None] | None = None,
    on_total: Callable[[int], None] | None = None,
) -> IngestReport:
    """Ingest one bag or KITTI sequence folder into ``writer`` (resuming: samples already in
    the folder are skipped); progress(clouds read), on_total(clouds in the log)."""
    if kitti.is_kitti_folder(log):  # looked up when called (tests may replace them)
        return kitti.ingest_kitti(log, writer, config, progress=progress, on_total=on_total)
    return rosbag.ingest_bag(log, writer, config, progress=progress, on_total=on_total)


def ingest_log_task(log: Path, root: Path, config: IngestConfig) -> IngestReport:
    """``ingest_log`` in a worker: into split folder ``root``, which the command's writer
    opened (``DatasetWriter.attach``)."""
    return ingest_log(log, DatasetWriter.attach(root), config)


def ingest_logs(
    logs: Sequence[Path], root: Path, config: IngestConfig, pool: Fanout
) -> Iterator[tuple[Path, IngestReport]]:
    """(log, its report) for each of ``logs``, in order, each ingested by ``ingest_log_task``
    on ``pool`` into the split folder ``root`` (opened by a ``DatasetWriter`` first)."""
    tasks = [pool.submit(ingest_log_task, log, root, config) for log in logs]
    for log, task in zip(logs, tasks, strict=True):
        yield log, pool.result(task)


__all__ = ["ingest_log", "ingest_log_task", "ingest_logs"]
