"""Registered scans + a trajectory -> dataset samples, mirroring ``riskmap.experiments.generate``.

The simulator scans at every expert state (10 Hz), maps with ``RollingMapper(map, n_scans,
scan_skip)`` semantics (the newest scan and every skip-th before it) and writes a sample every
``sample_every_s`` from the first scan whose map holds all ``ceil(n_scans / skip)`` scans, with the
expert's next T states starting at the map's time. Here the same happens on a log's clouds:

- each cloud with a valid pose (``Trajectory.poses`` at its stamp) is registered into the
  odometry frame, ``p_odom = T_odom_base(stamp) T_base_sensor p_sensor``, and added to the mapper;
  the map's pose is (x, y, z, yaw) of the base at the newest cloud's stamp;
- the k-th cloud of a segment (k from 0) may start a sample once k >= (used - 1) * skip, and only
  ``sample_every_s`` (less 1 ms) after the previous sample's stamp;
- its expert window is the trajectory resampled at ``stamp + i * dt_s`` for i < T (all valid, in
  one segment), so a log whose clouds come on the 0.1 s odometry knots gives the simulator's
  ``states[t : t + T]`` exactly.

Clouds whose stamp is not after the previous kept cloud's, before the first pose, after the
last, or in an odometry gap are dropped and counted; the mapper restarts after each gap.

Sample ids are ``<log name>-<source fingerprint>-<stamp ns>``: the fingerprint
(``source_fingerprint``) hashes the log's content, so two logs with the same file name in one
dataset never collide, while the same log resumes exactly wherever it lies (same name).
"""

from __future__ import annotations

import hashlib
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.data.format import Sample
from riskmap.data.writer import DatasetWriter
from riskmap.ingest.config import IngestConfig
from riskmap.ingest.frames import Transform, quat_to_matrix, rotate_translate
from riskmap.ingest.trajectory import NS_PER_S, Trajectory
from riskmap.mapping.features import FEATURE_NAMES, Features
from riskmap.mapping.rolling import RollingMapper

SAMPLE_TOLERANCE_NS = 1_000_000
"""Slack on ``sample_every_s`` [ns] (1 ms), so 10 Hz clouds with jitter still sample at 1 Hz."""
FINGERPRINT_CHUNK_BYTES = 1 << 20
"""Bytes [B] hashed at the start and at the end of each file of a log (1 MiB)."""
FINGERPRINT_DIGITS = 10
"""Hex digits of the source fingerprint in sample ids."""


@dataclass(frozen=True, eq=False)
class TimedCloud:
    """One cloud: its stamp, its points in its own frame and how to bring them to the base."""

    stamp_ns: int
    """Header stamp [ns]."""
    points: np.ndarray
    """float64 [N, 3] in the cloud's frame [m]."""
    to_base: Transform | None
    """Cloud frame -> base frame; None when the points are already in the odometry frame."""
    missing_transform: str = ""
    """Empty, or why the cloud's frame has no transform at its stamp (the cloud is dropped and
    counted in ``IngestReport.clouds_without_transform``)."""


@dataclass
class IngestReport:
    """What an ingestion did; everything dropped or repaired is counted here."""

    source: str = ""
    clouds_read: int = 0
    clouds_used: int = 0
    clouds_out_of_order: int = 0
    clouds_before_first_pose: int = 0
    clouds_after_last_pose: int = 0
    clouds_in_gaps: int = 0
    clouds_undecodable: int = 0
    clouds_without_transform: int = 0
    """Clouds dropped because a moving /tf edge on their frame's path had no transform at the
    cloud's stamp (before its first sample, after its last, or in a gap)."""
    points_dropped_nonfinite: int = 0
    odom_messages: int = 0
    odom_out_of_order: int = 0
    odom_duplicates: int = 0
    odom_gaps: list[tuple[float, float]] = field(default_factory=list)
    twist_from_poses: bool = False
    samples_written: int = 0
    samples_skipped_existing: int = 0
    windows_incomplete: int = 0
    """Sample times skipped because an odometry gap cut their expert window (the log's end,
    where the last window cannot fit, is not counted)."""
    odom_span_s: float = 0.0
    """Time from the first to the last odometry message [s] (0 before ingestion)."""
    stopped_early: str = ""
    """Empty, or where a truncated or corrupt log stopped being readable and why."""
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def scans_per_s(self) -> float:
        return self.clouds_read / self.seconds if self.seconds > 0 else float("nan")

    def to_json(self) -> dict[str, Any]:
        return asdict(self) | {"scans_per_s": self.scans_per_s}

    def warnings(self) -> list[str]:
        """One line per thing the user should know (empty when the log was clean)."""
        out = []
        if self.stopped_early:
            out.append(f"log stopped early: {self.stopped_early}")
        checks = [
            (self.clouds_out_of_order, "clouds dropped: stamp not after the previous cloud's"),
            (self.clouds_before_first_pose, "clouds dropped: before the first odometry message"),
            (self.clouds_after_last_pose, "clouds dropped: after the last odometry message"),
            (self.clouds_in_gaps, "clouds dropped: inside an odometry gap"),
            (self.clouds_undecodable, "clouds dropped: could not be decoded"),
            (self.clouds_without_transform, "clouds dropped: no /tf transform at their stamp"),
            (self.odom_out_of_order, "odometry messages out of stamp order (sorted)"),
            (self.odom_duplicates, "odometry messages with a repeated stamp (first kept)"),
            (self.windows_incomplete, "sample times skipped: expert window not fully covered"),
        ]
        out += [f"{n} {what}" for n, what in checks if n]
        for start, length in self.odom_gaps:
            out.append(f"odometry gap of {length:.3f} s at {start:.3f} s (log split there)")
        if self.twist_from_poses:
            out.append("odometry twist is all zero: v and yaw rate from pose differences")
        return out + self.notes


def sample_prefix(name: str) -> str:
    """A sample-id-safe form of a log's name (letters, digits, ``_ . -``)."""
    safe = re.sub(r"[^A-Za-z0-9_.\-]", "_", name).lstrip(".") or "log"
    return safe[:80]


def source_fingerprint(root: Path, files: Iterable[Path]) -> str:
    """Hex digits of sha256 over each file's path relative to ``root``, its size in bytes, and
    its first and last ``FINGERPRINT_CHUNK_BYTES``: the same for the same log wherever it lies,
    different for logs that differ (in size, start or end) though their names agree."""
    digest = hashlib.sha256()
    for file in sorted(files):
        size = file.stat().st_size
        name = file.name if file == root else file.relative_to(root).as_posix()
        digest.update(f"{name}\0{size}\0".encode())
        with file.open("rb") as handle:
            digest.update(handle.read(FINGERPRINT_CHUNK_BYTES))
            if size > FINGERPRINT_CHUNK_BYTES:
                handle.seek(max(size - FINGERPRINT_CHUNK_BYTES, FINGERPRINT_CHUNK_BYTES))
                digest.update(handle.read())
    return digest.hexdigest()[:FINGERPRINT_DIGITS]


def source_prefix(name: str, fingerprint: str, writer: DatasetWriter | None) -> str:
    """``<name>-<fingerprint>``, the sample-id prefix of one log; ValueError if ``writer``'s
    folder holds this log's samples under the old ids ``<name>-<stamp>`` (without the
    fingerprint), which a resume could not match."""
    safe = sample_prefix(name)
    if writer is not None:
        legacy = re.compile(re.escape(safe) + r"-\d+")
        if any(legacy.fullmatch(i) for i in writer.existing_ids()):
            raise ValueError(
                f"{str(writer.root)!r} holds samples of a log named {name!r} with ids made by an "
                f"older riskmap (no source fingerprint); ingest into a new folder"
            )
    return f"{safe}-{fingerprint}"


def ingest_clouds(
    clouds: Iterable[TimedCloud],
    trajectory: Trajectory,
    writer: DatasetWriter | None,
    config: IngestConfig,
    report: IngestReport,
    *,
    prefix: str,
    progress: Callable[[int], None] | None = None,
    on_map: Callable[[int, Features], None] | None = None,
    require_window: bool = True,
) -> None:
    """Map the clouds and write the samples not in the writer's folder yet (see module doc).

    on_map(stamp_ns, features): called with every map a sample is made from (export uses it,
    with writer None). require_window=False (export only, writer None): maps at every sample
    time, whether or not an expert window fits after it.
    """
    if writer is not None and not require_window:
        raise ValueError("require_window=False is for map-only runs (writer=None)")
    start = time.perf_counter()
    report.odom_span_s = max(
        report.odom_span_s, (trajectory.end_ns - trajectory.start_ns) / NS_PER_S
    )
    existing = writer.existing_ids() if writer is not None else set()
    mapper = RollingMapper(config.map, n_scans=config.n_scans, skip=config.scan_skip)
    first_full = (config.used_scans - 1) * config.scan_skip
    every_ns = round(config.sample_every_s * NS_PER_S) - SAMPLE_TOLERANCE_NS
    window_ns = np.arange(config.horizon_steps, dtype=np.int64) * config.dt_ns
    prev_stamp: int | None = None
    last_sample: int | None = None
    missed: int | None = -1
    segment = -1
    count = 0
    for cloud in clouds:
        report.clouds_read += 1
        if progress is not None:
            progress(1)
        stamp = int(cloud.stamp_ns)
        if cloud.missing_transform:
            report.clouds_without_transform += 1
            continue
        if prev_stamp is not None and stamp <= prev_stamp:
            report.clouds_out_of_order += 1
            continue
        q = np.array([stamp], dtype=np.int64)
        position, quat, yaw, valid = trajectory.poses(q)
        if not valid[0]:
            if stamp < trajectory.start_ns:
                report.clouds_before_first_pose += 1
            elif stamp > trajectory.end_ns:
                report.clouds_after_last_pose += 1
            else:
                report.clouds_in_gaps += 1
            continue
        i0, frac, _ = trajectory.locate(q)
        seg = int(trajectory.segment_of(i0, frac)[0])
        if seg != segment:
            mapper.clear()
            segment, count = seg, 0
        prev_stamp = stamp
        points = cloud.points
        if cloud.to_base is not None:
            base = cloud.to_base.apply(points)
            points = rotate_translate(base, quat_to_matrix(quat[0]), position[0])  # [N, 3] odom
        pose = (position[0, 0], position[0, 1], position[0, 2], yaw[0])
        mapper.add(points, pose)
        report.clouds_used += 1
        count += 1
        if count - 1 < first_full or (last_sample is not None and stamp - last_sample < every_ns):
            continue
        states, z, ok = trajectory.states(stamp + window_ns)
        i0w, fracw, _ = trajectory.locate(stamp + window_ns)
        if require_window and (not ok.all() or np.any(trajectory.segment_of(i0w, fracw) != seg)):
            if stamp + int(window_ns[-1]) <= trajectory.end_ns and missed != last_sample:
                report.windows_incomplete += 1  # a gap ahead (not just the log's end)
                missed = last_sample
            continue
        last_sample = stamp
        sample_id = f"{prefix}-{stamp}"
        if sample_id in existing:
            report.samples_skipped_existing += 1
            continue
        features = mapper.features()
        if on_map is not None:
            on_map(stamp, features)
        if writer is None:
            continue
        sample = Sample(
            sample_id=sample_id,
            features=features.data,
            feature_names=FEATURE_NAMES,
            grid=features.grid,
            expert=states,
            pose=np.array(pose, dtype=np.float64),
            source=report.source or prefix,
            time_s=(stamp - trajectory.start_ns) / NS_PER_S,
            expert_z=z,
        )
        writer.write(sample)
        report.samples_written += 1
    report.seconds += time.perf_counter() - start


def apply_fixes(report: IngestReport, trajectory: Trajectory) -> None:
    """Copy the trajectory's repairs into the report."""
    fixes = trajectory.fixes
    report.odom_out_of_order += fixes.out_of_order
    report.odom_duplicates += fixes.duplicates
    report.odom_gaps += list(fixes.gaps)
    report.twist_from_poses = report.twist_from_poses or fixes.twist_from_poses
