"""KITTI / SemanticKITTI-style sequence folders in.

Layout (a sequence folder ``DIR``)::

    DIR/velodyne/NNNNNN.bin   float32 [N, 4] x, y, z [m], intensity, in the lidar frame
    DIR/poses.txt             one 3 x 4 row-major pose per scan (12 numbers a line)
    DIR/calib.txt             lines ``KEY: 12 numbers``; ``Tr`` = lidar -> camera-0 (optional)
    DIR/times.txt             one time [s] per scan (optional: 10 Hz assumed, and reported)

KITTI's poses are of camera 0 in the first camera frame, so the lidar's pose is
``T_w_lidar = Tr^-1 P_k Tr`` (SemanticKITTI's convention); with no ``Tr`` (or an identity one)
the poses are the lidar's. The world frame is then the first lidar frame (x forward, z up). The
base is ``T_w_base = T_w_lidar T_base_lidar^-1`` with ``IngestConfig.sensor_to_base`` (identity
when unset: heights are then relative to the lidar; pass the mount, e.g. KITTI's 0,0,1.73).
KITTI has no twist: v and the yaw rate come from central differences of the poses.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riskmap.data.writer import DatasetWriter
from riskmap.ingest.config import IngestConfig
from riskmap.ingest.frames import Transform
from riskmap.ingest.samples import (
    IngestReport,
    TimedCloud,
    apply_fixes,
    ingest_clouds,
    source_fingerprint,
    source_prefix,
)
from riskmap.ingest.trajectory import NS_PER_S, Trajectory

KITTI_HZ = 10.0
"""Scan rate assumed when times.txt is missing [1/s]."""


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternions [..., 4] (x, y, z, w) of rotation matrices [..., 3, 3]."""
    r = np.asarray(r, dtype=np.float64)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    w = np.sqrt(np.maximum(0.0, 1 + m00 + m11 + m22)) / 2
    x = np.sqrt(np.maximum(0.0, 1 + m00 - m11 - m22)) / 2
    y = np.sqrt(np.maximum(0.0, 1 - m00 + m11 - m22)) / 2
    z = np.sqrt(np.maximum(0.0, 1 - m00 - m11 + m22)) / 2
    x = np.copysign(x, r[..., 2, 1] - r[..., 1, 2])
    y = np.copysign(y, r[..., 0, 2] - r[..., 2, 0])
    z = np.copysign(z, r[..., 1, 0] - r[..., 0, 1])
    q = np.stack([x, y, z, w], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def is_kitti_folder(path: str | Path) -> bool:
    p = Path(path)
    return p.is_dir() and (p / "poses.txt").is_file() and (p / "velodyne").is_dir()


@dataclass(frozen=True, eq=False)
class KittiSequence:
    scans: list[Path]
    """The .bin files, sorted by name."""
    lidar_poses: np.ndarray
    """float64 [M, 4, 4] T_w_lidar per scan."""
    stamps_ns: np.ndarray
    """int64 [M] scan times [ns]."""
    assumed_rate: bool
    """True when times.txt was missing (KITTI_HZ assumed)."""


def _read_matrix_rows(path: Path, what: str) -> np.ndarray:
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        values = line.split(":", 1)[-1].split() if ":" in line else line.split()
        if len(values) != 12:
            raise ValueError(
                f"{path}:{n}: a {what} line needs 12 numbers (3 x 4), got {len(values)}"
            )
        rows.append([float(v) for v in values])
    return np.array(rows, dtype=np.float64).reshape(-1, 3, 4)


def _homogeneous(m34: np.ndarray) -> np.ndarray:
    out = np.zeros((*m34.shape[:-2], 4, 4))
    out[..., :3, :] = m34
    out[..., 3, 3] = 1.0
    return out


def read_kitti(root: str | Path) -> KittiSequence:
    """Read a sequence folder's index (not the scans); ValueError naming what is wrong."""
    root = Path(root)
    if not is_kitti_folder(root):
        raise ValueError(f"{str(root)!r} is not a KITTI sequence folder (velodyne/ and poses.txt)")
    scans = sorted((root / "velodyne").glob("*.bin"))
    poses = _homogeneous(_read_matrix_rows(root / "poses.txt", "poses.txt"))
    if len(scans) != len(poses):
        raise ValueError(
            f"{root}: {len(scans)} scans in velodyne/ but {len(poses)} poses.txt lines"
        )
    tr = np.eye(4)
    calib = root / "calib.txt"
    if calib.is_file():
        for line in calib.read_text().splitlines():
            if line.startswith("Tr:"):
                tr = _homogeneous(_read_matrix_rows_line(line))
    lidar = np.linalg.inv(tr) @ poses @ tr  # [M, 4, 4]
    times = root / "times.txt"
    if times.is_file():
        t = np.array([float(v) for v in times.read_text().split()])
        if len(t) != len(poses):
            raise ValueError(f"{root}: times.txt has {len(t)} times for {len(poses)} poses")
        stamps = np.round(t * NS_PER_S).astype(np.int64)
        assumed = False
    else:
        stamps = np.arange(len(poses), dtype=np.int64) * round(NS_PER_S / KITTI_HZ)
        assumed = True
    return KittiSequence(scans, lidar, stamps, assumed)


def _read_matrix_rows_line(line: str) -> np.ndarray:
    values = [float(v) for v in line.split(":", 1)[1].split()]
    if len(values) != 12:
        raise ValueError(f"calib.txt Tr needs 12 numbers (3 x 4), got {len(values)}")
    return np.array(values).reshape(3, 4)


def read_bin(path: str | Path) -> np.ndarray:
    """float32 [N, 4] x, y, z, intensity of a KITTI scan; ValueError on a partial record."""
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % 4:
        raise ValueError(f"{path}: {raw.size * 4} bytes is not a whole number of 16-byte points")
    return raw.reshape(-1, 4)


def ingest_kitti(
    root: str | Path,
    writer: DatasetWriter | None,
    config: IngestConfig,
    *,
    progress: Callable[[int], None] | None = None,
    on_total: Callable[[int], None] | None = None,
) -> IngestReport:
    """Ingest one sequence folder into ``writer`` (resuming like ``ingest_bag``)."""
    seq = read_kitti(root)
    report = IngestReport(source=Path(root).name)
    to_base = config.sensor_to_base or Transform()
    base = seq.lidar_poses @ np.linalg.inv(to_base.matrix)  # T_w_base = T_w_lidar T_lidar_base
    trajectory = Trajectory(
        seq.stamps_ns, base[:, :3, 3], quat_from_matrix(base[:, :3, :3]), None, None,
        max_gap_s=config.max_gap_s, wheelbase_m=config.wheelbase_m, min_speed=config.min_speed,
    )  # fmt: skip
    apply_fixes(report, trajectory)
    report.twist_from_poses = False  # expected for KITTI: not a warning
    if seq.assumed_rate:
        report.notes.append(f"no times.txt: scans assumed {KITTI_HZ:g} Hz")
    if on_total is not None:
        on_total(len(seq.scans))

    def stream() -> Iterator[TimedCloud]:
        for k, path in enumerate(seq.scans):
            try:
                pts = read_bin(path)[:, :3].astype(np.float64)
            except (OSError, ValueError) as error:
                report.clouds_undecodable += 1
                report.notes.append(str(error))
                continue
            finite = np.isfinite(pts).all(axis=1)
            report.points_dropped_nonfinite += int(pts.shape[0] - finite.sum())
            yield TimedCloud(int(seq.stamps_ns[k]), pts[finite], to_base)

    ingest_clouds(
        stream(), trajectory, writer, config, report,
        prefix=_kitti_prefix(Path(root), seq, writer), progress=progress,
    )  # fmt: skip
    return report


def _kitti_prefix(root: Path, seq: KittiSequence, writer: DatasetWriter | None) -> str:
    """Sample-id prefix of a sequence: its folder name and the fingerprint of its index files
    (poses, calib, times) and of its first and last scan."""
    index = [root / n for n in ("poses.txt", "calib.txt", "times.txt") if (root / n).is_file()]
    scans = [seq.scans[0], seq.scans[-1]] if seq.scans else []
    return source_prefix(root.resolve().name, source_fingerprint(root, index + scans), writer)
