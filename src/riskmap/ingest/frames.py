"""Rigid transforms and quaternions for ingestion: the one module for frames of real logs.

Quaternions are (x, y, z, w), as ROS stores them; rotations act on column vectors; frames follow
REP-103 (x forward, y left, z up). ``Transform(translation, rotation)`` maps points given in a
child frame into its parent frame: ``p_parent = R p_child + t``.

A tf tree (``TransformTree``) holds the fixed edges of /tf_static and the moving edges of /tf; a
moving edge (``TransformSeries``) is interpolated in time as tf2 does it: translation linear,
rotation slerped between the two samples around the query stamp, never extrapolated (a stamp
before the first sample or after the last has no transform), and, as riskmap's odometry, not
across a gap between samples longer than ``max_gap_ns``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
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
        return rotate_translate(points, quat_to_matrix(np.asarray(self.rotation)), self.translation)


def rotate_translate(points: np.ndarray, r: np.ndarray, t: Iterable[float]) -> np.ndarray:
    """float64 [N, 3] ``points @ r.T + t`` of points [N, 3], r [3, 3], t [3] [m].

    Bit for bit that expression, about 3x faster on large clouds: the translation is added in
    place, column by column (numpy's broadcast over a last axis of 3 and a fresh [N, 3] result
    cost more than the product).
    """
    out = np.asarray(points, dtype=np.float64) @ np.asarray(r, dtype=np.float64).T  # [N, 3]
    for k, v in enumerate(t):
        out[:, k] += float(v)
    return out


def chain(edges: Mapping[str, tuple[str, Transform]], parent: str, child: str) -> Transform | None:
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


@dataclass(frozen=True, eq=False)
class TransformSeries:
    """One moving edge of a tf tree: child-to-parent transforms sampled at stamps."""

    parent: str
    """The parent frame (header.frame_id)."""
    stamps_ns: np.ndarray
    """int64 [M] sample stamps [ns], strictly increasing."""
    translation: np.ndarray
    """float64 [M, 3] t [m] of each sample."""
    rotation: np.ndarray
    """float64 [M, 4] unit quaternions (x, y, z, w) of each sample."""
    max_gap_ns: int
    """No interpolation between two samples farther apart than this [ns]."""

    @classmethod
    def from_samples(
        cls,
        parent: str,
        stamps_ns: Iterable[int],
        translation: Iterable[Iterable[float]],
        rotation: Iterable[Iterable[float]],
        max_gap_ns: int,
    ) -> TransformSeries:
        """Samples in any order: sorted by stamp, the first of a repeated stamp kept.

        stamps_ns: [M] int; translation: [M, 3] [m]; rotation: [M, 4] (x, y, z, w), normalized
        here (ValueError on a zero or non-finite one); M >= 1.
        """
        stamps = np.asarray(list(stamps_ns), dtype=np.int64)
        m = stamps.shape[0]
        if m == 0:
            raise ValueError(f"a /tf edge to {parent!r} needs at least one sample, got none")
        t = np.asarray(list(translation), dtype=np.float64).reshape(m, 3)
        if not np.all(np.isfinite(t)):
            raise ValueError(f"the /tf edge to {parent!r} has a non-finite translation [m]")
        q = normalize_quat(np.asarray(list(rotation), dtype=np.float64).reshape(m, 4))
        order = np.argsort(stamps, kind="stable")
        stamps = stamps[order]
        keep = np.concatenate([[True], np.diff(stamps) > 0])
        idx = order[keep]
        return cls(parent, stamps[keep], t[idx], q[idx], int(max_gap_ns))

    def at(self, stamp_ns: int) -> Transform | None:
        """The child-to-parent transform at ``stamp_ns`` [ns], or None where it is not known
        (before the first sample, after the last, or inside a gap longer than ``max_gap_ns``).

        Between samples k and k+1, with f = (stamp - t_k) / (t_k+1 - t_k): translation
        (1 - f) t_k + f t_k+1, rotation slerp(q_k, q_k+1, f); at a sample, that sample exactly.
        """
        stamps = self.stamps_ns
        k = int(np.searchsorted(stamps, stamp_ns, side="right")) - 1
        if k < 0:
            return None
        if stamps[k] == stamp_ns:
            return Transform(tuple(self.translation[k]), tuple(self.rotation[k]))
        if k + 1 >= len(stamps) or int(stamps[k + 1] - stamps[k]) > self.max_gap_ns:
            return None
        f = float(stamp_ns - int(stamps[k])) / float(int(stamps[k + 1]) - int(stamps[k]))
        t = (1.0 - f) * self.translation[k] + f * self.translation[k + 1]
        q = slerp(self.rotation[k : k + 1], self.rotation[k + 1 : k + 2], np.array([f]))[0]
        return Transform(tuple(t.tolist()), tuple(q.tolist()))


class TransformTree:
    """The frames of a log: fixed edges (/tf_static) and moving ones (/tf), child -> parent.

    A child on both keeps its moving edge (the later, as tf2 would have it).
    """

    def __init__(
        self,
        static: Mapping[str, tuple[str, Transform]],
        dynamic: Mapping[str, TransformSeries],
    ) -> None:
        self.static = {c: e for c, e in static.items() if c not in dynamic}
        self.dynamic = dict(dynamic)

    def frames(self, which: str = "all") -> list[str]:
        """Sorted frame names of the ``"static"`` edges, the ``"dynamic"`` ones, or ``"all"``."""
        if which not in ("static", "dynamic", "all"):
            raise ValueError(f"which must be 'static', 'dynamic' or 'all', got {which!r}")
        names: set[str] = set()
        if which in ("static", "all"):
            names |= set(self.static) | {p for p, _ in self.static.values()}
        if which in ("dynamic", "all"):
            names |= set(self.dynamic) | {s.parent for s in self.dynamic.values()}
        return sorted(names)

    def static_chain(self, parent: str, child: str) -> Transform | None:
        """``chain`` through the fixed edges only (the same at every stamp), or None."""
        return chain(self.static, parent, child)

    def connects(self, parent: str, child: str) -> bool:
        """True when some path of fixed and moving edges joins the two frames."""
        return chain(_Linked(self), parent, child) is not None

    def lookup(self, parent: str, child: str, stamp_ns: int) -> Transform | None:
        """The transform from ``child`` into ``parent`` at ``stamp_ns`` [ns], or None when they
        are not joined or a moving edge on the path has no transform at that stamp."""
        return chain(_EdgesAt(self, int(stamp_ns)), parent, child)


class _EdgesAt(Mapping[str, tuple[str, Transform]]):
    """The tree's edges at one stamp, moving ones evaluated lazily (only those walked)."""

    def __init__(self, tree: TransformTree, stamp_ns: int) -> None:
        self.tree, self.stamp_ns = tree, stamp_ns
        self._done: dict[str, tuple[str, Transform] | None] = {}

    def _get(self, child: str) -> tuple[str, Transform] | None:
        if child in self.tree.static:
            return self.tree.static[child]
        series = self.tree.dynamic.get(child)
        if series is None:
            return None
        if child not in self._done:
            tf = series.at(self.stamp_ns)
            self._done[child] = None if tf is None else (series.parent, tf)
        return self._done[child]

    def __contains__(self, child: object) -> bool:
        return isinstance(child, str) and self._get(child) is not None

    def __getitem__(self, child: str) -> tuple[str, Transform]:
        edge = self._get(child)
        if edge is None:
            raise KeyError(child)
        return edge

    def __iter__(self) -> Iterator[str]:
        return iter([*self.tree.static, *self.tree.dynamic])

    def __len__(self) -> int:
        return len(self.tree.static) + len(self.tree.dynamic)


class _Linked(_EdgesAt):
    """Every edge present (moving ones as identity): for connectivity only."""

    def __init__(self, tree: TransformTree) -> None:
        super().__init__(tree, 0)

    def _get(self, child: str) -> tuple[str, Transform] | None:
        if child in self.tree.static:
            return self.tree.static[child]
        series = self.tree.dynamic.get(child)
        return None if series is None else (series.parent, Transform())
