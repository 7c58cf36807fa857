"""`riskmap map FILE`: one point cloud file (LAS/LAZ, a KITTI .bin, .npy) to a feature map.

LAS/LAZ (laspy; .laz needs lazrs) hold scaled world coordinates, often airborne: the map is
centred on the cloud's bounding box unless a pose is given, and its z is the cloud's 1st
percentile height (about the ground) so heights read as metres above ground. A KITTI .bin is in
the lidar frame: pose (0, 0, 0, 0) unless given. ``.npy``: float [N, >= 3] x, y, z in one frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from riskmap.mapping.features import FEATURE_NAMES, Features, MapConfig, build_features

GROUND_PERCENTILE = 1.0
"""Percentile of a LAS cloud's z taken as the vehicle's z by default [%]."""


def read_points(path: str | Path) -> np.ndarray:
    """float64 [N, 3] x, y, z [m] of a .las, .laz, .bin (KITTI) or .npy file."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"point file {str(p)!r} does not exist")
    suffix = p.suffix.lower()
    if suffix in (".las", ".laz"):
        try:
            import laspy
        except ImportError as error:
            raise ValueError(
                "LAS/LAZ files need laspy (and lazrs for .laz): pip install 'riskmap[ros]'"
            ) from error
        try:
            las = laspy.read(p)
        except Exception as error:  # laspy raises its own errors (and lazrs's) for damage
            raise ValueError(f"cannot read {str(p)!r}: {type(error).__name__}: {error}") from error
        return np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    if suffix == ".bin":
        from riskmap.ingest.kitti import read_bin

        return read_bin(p)[:, :3].astype(np.float64)
    if suffix == ".npy":
        try:
            pts = np.load(p, allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:
            raise ValueError(
                f"cannot read {str(p)!r} as a .npy array of points ({error}); expected a NumPy "
                f"float array [N, >= 3] x, y, z saved by np.save"
            ) from error
        if not isinstance(pts, np.ndarray):  # np.load opened a .npz (zip) archive
            pts.close()
            raise ValueError(
                f"{str(p)!r} is a .npz archive, not a .npy array; riskmap map reads a .npy float "
                f"array [N, >= 3] x, y, z (np.save)"
            )
        if pts.dtype.kind not in "fiu":
            raise ValueError(f"{str(p)!r} holds {pts.dtype} values; expected numbers x, y, z")
        if pts.ndim != 2 or pts.shape[1] < 3:
            raise ValueError(f"{str(p)!r} holds {list(pts.shape)}; expected [N, >= 3] x, y, z")
        return np.asarray(pts[:, :3], dtype=np.float64)
    raise ValueError(f"unknown point file type {suffix!r}; expected .las, .laz, .bin or .npy")


def default_pose(path: str | Path, points: np.ndarray) -> tuple[float, float, float, float]:
    if Path(path).suffix.lower() in (".las", ".laz") and len(points):
        lo, hi = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
        z = float(np.percentile(points[:, 2], GROUND_PERCENTILE))
        return (float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2, z, 0.0)
    return (0.0, 0.0, 0.0, 0.0)


def map_file(
    path: str | Path, config: MapConfig, pose: tuple[float, float, float, float] | None = None
) -> Features:
    points = read_points(path)
    return build_features(points, pose if pose is not None else default_pose(path, points), config)


def save_features(path: str | Path, features: Features) -> None:
    """Write a feature map as .npz: data [12, nx, ny] float32, names, grid, pose."""
    from riskmap.io import write_atomic

    arrays: dict[str, Any] = {
        "features": features.data,
        "feature_names": np.asarray(FEATURE_NAMES, dtype=np.str_),
        "grid_origin": np.asarray(features.grid.origin),
        "grid_resolution": np.asarray(features.grid.resolution),
        "grid_shape": np.asarray(features.grid.shape, dtype=np.int64),
        "pose": np.asarray(features.pose, dtype=np.float64),
        "n_points": np.asarray(features.n_points),
    }
    write_atomic(Path(path), lambda f: np.savez_compressed(f, allow_pickle=False, **arrays))
