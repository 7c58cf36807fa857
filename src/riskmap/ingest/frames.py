"""Rigid transforms and quaternions for ingestion: the one module for frames of real logs.

Quaternions are (x, y, z, w), as ROS stores them; rotations act on column vectors; frames follow
REP-103 (x forward, y left, z up). ``Transform(translation, rotation)`` maps points given in a
child frame into its parent frame: ``p_parent = R p_child + t``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

IDENTITY_QUAT = (0.0, 0.0, 0.0, 1.0)


def normalize_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternions [..., 4] (x, y, z, w); ValueError on a zero or non-finite one."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(norm < 1e-12):
        raise ValueError("quaternions must be finite and non-zero (x, y, z, w)")
    return q / norm


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] of unit quaternions [..., 4] (x, y, z, w)."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def yaw_from_quat(q: np.ndarray) -> np.ndarray:
    """Yaw [rad] in (-pi, pi] of quaternions [..., 4] (x, y, z, w): the heading of the x axis."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a rotation by ``yaw`` [rad] about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) [rad] (ROS's convention)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions [..., 4] (x, y, z, w)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def slerp(q0: np.ndarray, q1: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions [N, 4] at fractions frac [N] in [0, 1].

    Takes the short way (flips q1 where q0 . q1 < 0); nearly equal pairs fall back to a
    normalized linear blend. frac = 0 returns q0 exactly.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    frac = np.asarray(frac, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    close = sin_theta < 1e-9
    safe = np.where(close, 1.0, sin_theta)
    w0 = np.where(close, 1.0 - frac, np.sin((1.0 - frac) * theta) / safe)
    w1 = np.where(close, frac, np.sin(frac * theta) / safe)
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Transform:
    """A rigid transform from a child frame into its parent: p_parent = R p_child + t."""

    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """t [m], the child origin in the parent frame."""
    rotation: tuple[float, float, float, float] = IDENTITY_QUAT
    """R as a unit quaternion (x, y, z, w)."""

    def __post_init__(self) -> None:
        t = tuple(float(v) for v in self.translation)
        if len(t) != 3 or not all(math.isfinite(v) for v in t):
            raise ValueError(f"translation must be 3 finite numbers [m], got {self.translation!r}")
        if len(tuple(self.rotation)) != 4:
            raise ValueError(f"rotation must be a quaternion (x, y, z, w), got {self.rotation!r}")
        q = normalize_quat(np.asarray(self.rotation, dtype=np.float64))
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "rotation", tuple(float(v) for v in q))

    @classmethod
    def from_xyz_rpy(cls, values: Iterable[float]) -> Transform:
        """From (x [m], y [m], z [m], roll [rad], pitch [rad], yaw [rad])."""
        v = [float(x) for x in values]
        if len(v) != 6:
            raise ValueError(f"need 6 numbers x,y,z,roll,pitch,yaw (m, rad), got {len(v)}: {v}")
        return cls((v[0], v[1], v[2]), quat_from_rpy(v[3], v[4], v[5]))

    @property
    def matrix(self) -> np.ndarray:
        """float64 [4, 4] homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = quat_to_matrix(np.asarray(self.rotation))
        m[:3, 3] = self.translation
        return m

    @property
    def is_identity(self) -> bool:
        return self.translation == (0.0, 0.0, 0.0) and self.rotation == IDENTITY_QUAT

    def compose(self, child: Transform) -> Transform:
        """self * child: maps points of ``child``'s child frame into self's parent frame."""
        r = quat_to_matrix(np.asarray(self.rotation))
        t = r @ np.asarray(child.translation) + np.asarray(self.translation)
        q = quat_multiply(np.asarray(self.rotation), np.asarray(child.rotation))
        return Transform(tuple(t.tolist()), tuple(q.tolist()))

    def inverse(self) -> Transform:
        r = quat_to_matrix(np.asarray(self.rotation))
        t = -(r.T @ np.asarray(self.translation))
        x, y, z, w = self.rotation
        return Transform(tuple(t.tolist()), (-x, -y, -z, w))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """points [N, 3] in the child frame -> float64 [N, 3] in the parent frame."""
        if self.is_identity:
            return np.asarray(points, dtype=np.float64)
        r = quat_to_matrix(np.asarray(self.rotation))
        return np.asarray(points, dtype=np.float64) @ r.T + np.asarray(self.translation)


def chain(edges: dict[str, tuple[str, Transform]], parent: str, child: str) -> Transform | None:
    """The transform from ``child`` into ``parent`` through a static tree, or None.

    edges: child frame -> (its parent frame, child-to-parent transform), as /tf_static holds them.
    """
    parent, child = parent.lstrip("/"), child.lstrip("/")

    def to_root(frame: str) -> list[tuple[str, Transform]]:
        path: list[tuple[str, Transform]] = [(frame, Transform())]
        seen = {frame}
        acc = Transform()
        while frame in edges:
            up, step = edges[frame]
            acc = step.compose(acc)
            frame = up
            if frame in seen:  # a cycle in the tree
                break
            seen.add(frame)
            path.append((frame, acc))
        return path

    from_child = {frame: t for frame, t in to_root(child)}  # child -> frame
    for frame, parent_to_frame in to_root(parent):  # parent -> frame
        if frame in from_child:
            return parent_to_frame.inverse().compose(from_child[frame])
    return None
