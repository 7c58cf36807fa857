"""A vehicle trajectory from timestamped odometry: sorted, split at gaps, interpolated in time.

Times are int64 nanoseconds throughout (ROS stamps), so exact knots are found exactly and no
float64 rounding of 1.7e18 ns ever moves a sample. Between two knots of one segment the position,
speed, yaw rate and steer are linear in time and the orientation is slerped; the yaw is the
heading of the slerped orientation, unwrapped to continue the knots' unwrapped yaw (so a
trajectory that turns twice reads yaw > 2 pi, as the simulator's states do). Nothing is ever
extrapolated: before the first knot, after the last, or inside a gap longer than ``max_gap_ns``
a query is invalid.

Steer (the front-wheel angle delta [rad]) is read from a topic when there is one (linear between
its samples, invalid farther than the gap limit from them); otherwise it is the kinematic
bicycle's ``delta = atan(L * yaw_rate / v)``, with |v| floored at ``min_speed`` [m/s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskmap.ingest.frames import normalize_quat, slerp, yaw_from_quat

NS_PER_S = 1_000_000_000


@dataclass(frozen=True, eq=False)
class TrajectoryFixes:
    """What building a trajectory had to repair (reported, never silent)."""

    out_of_order: int = 0
    """Odometry messages whose stamp was earlier than the one before (sorted back in place)."""
    duplicates: int = 0
    """Odometry messages with a stamp already seen (the first kept)."""
    gaps: tuple[tuple[float, float], ...] = ()
    """(start [s], length [s]) of each gap longer than the limit, relative to the first stamp."""
    twist_from_poses: bool = False
    """True when the twist was all zero and v, yaw rate came from pose differences."""


class Trajectory:
    """Odometry knots and their interpolation.

    stamps_ns: int64 [M] stamps; position: [M, 3] [m]; quat: [M, 4] (x, y, z, w); speed: [M]
    forward speed [m/s] (twist linear x in the child frame); yaw_rate: [M] [rad/s] or None to
    differentiate the poses; steer: optional (stamps_ns [S], delta [S] [rad]); max_gap_s: larger
    stamp gaps split the trajectory [s]; wheelbase_m: L for steer from yaw rate; min_speed: the
    |v| floor of that formula [m/s].
    """

    def __init__(
        self,
        stamps_ns: np.ndarray,
        position: np.ndarray,
        quat: np.ndarray,
        speed: np.ndarray | None,
        yaw_rate: np.ndarray | None,
        *,
        steer: tuple[np.ndarray, np.ndarray] | None = None,
        max_gap_s: float = 0.5,
        wheelbase_m: float = 3.0,
        min_speed: float = 0.5,
    ) -> None:
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        m = stamps.shape[0]
        position = np.asarray(position, dtype=np.float64).reshape(m, 3)
        quat = normalize_quat(np.asarray(quat, dtype=np.float64).reshape(m, 4))
        if m < 2:
            raise ValueError(f"a trajectory needs at least 2 odometry messages, got {m}")
        out_of_order = int(np.count_nonzero(np.diff(stamps) < 0))
        order = np.argsort(stamps, kind="stable")
        stamps = stamps[order]
        keep = np.concatenate([[True], np.diff(stamps) > 0])
        duplicates = int(m - np.count_nonzero(keep))
        idx = order[keep]
        self.stamps_ns = stamps[keep]
        self.position = position[idx]
        self.quat = quat[idx]
        if len(self.stamps_ns) < 2:
            raise ValueError("a trajectory needs odometry at 2 distinct stamps at least")
        self.yaw = np.unwrap(yaw_from_quat(self.quat))
        self.start_ns = int(self.stamps_ns[0])
        self.end_ns = int(self.stamps_ns[-1])
        gap_ns = round(max_gap_s * NS_PER_S)
        step = np.diff(self.stamps_ns)
        breaks = step > gap_ns  # [M-1]: no interpolation across knot i -> i+1
        self.segment = np.concatenate([[0], np.cumsum(breaks)])
        self._breaks = breaks
        twist_from_poses = False
        if speed is None or yaw_rate is None or not (np.any(speed) or np.any(yaw_rate)):
            fd_speed, fd_rate = finite_difference_twist(
                self.stamps_ns, self.position, self.yaw, self.segment
            )
            twist_from_poses = True
            self.speed, self.yaw_rate = fd_speed, fd_rate
        else:
            self.speed = np.asarray(speed, dtype=np.float64)[idx]
            self.yaw_rate = np.asarray(yaw_rate, dtype=np.float64)[idx]
        self.wheelbase_m = float(wheelbase_m)
        self.min_speed = float(min_speed)
        self.gap_ns = gap_ns
        if steer is not None:
            s_t = np.asarray(steer[0], dtype=np.int64)
            s_v = np.asarray(steer[1], dtype=np.float64)
            o = np.argsort(s_t, kind="stable")
            s_t, s_v = s_t[o], s_v[o]
            k = np.concatenate([[True], np.diff(s_t) > 0])
            self._steer: tuple[np.ndarray, np.ndarray] | None = (s_t[k], s_v[k])
            if len(s_t) == 0:
                raise ValueError("the steer topic holds no messages")
        else:
            self._steer = None
        self.fixes = TrajectoryFixes(
            out_of_order=out_of_order,
            duplicates=duplicates,
            gaps=tuple(
                ((int(self.stamps_ns[i]) - self.start_ns) / NS_PER_S, int(step[i]) / NS_PER_S)
                for i in np.nonzero(breaks)[0]
            ),
            twist_from_poses=twist_from_poses,
        )

    def __len__(self) -> int:
        return len(self.stamps_ns)

    def locate(self, query_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(i0 [Q], frac [Q], valid [Q]): query = (1 - frac) knot i0 + frac knot i0+1."""
        q = np.asarray(query_ns, dtype=np.int64)
        i0 = np.searchsorted(self.stamps_ns, q, side="right") - 1
        i0 = np.clip(i0, 0, len(self.stamps_ns) - 2)
        t0, t1 = self.stamps_ns[i0], self.stamps_ns[i0 + 1]
        frac = (q - t0).astype(np.float64) / (t1 - t0).astype(np.float64)
        valid = (q >= self.start_ns) & (q <= self.end_ns) & ~self._breaks[i0]
        valid |= np.isin(q, self.stamps_ns)  # a knot itself is always valid, gap or not
        frac = np.clip(frac, 0.0, 1.0)
        return i0, frac, valid

    def segment_of(self, i0: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """Segment ids [Q] of located queries."""
        return np.where(frac >= 1.0, self.segment[i0 + 1], self.segment[i0])

    def _lerp(self, values: np.ndarray, i0: np.ndarray, frac: np.ndarray) -> np.ndarray:
        f = frac.reshape(frac.shape + (1,) * (values.ndim - 1))
        return (1.0 - f) * values[i0] + f * values[i0 + 1]

    def poses(self, query_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position [Q, 3] [m], quat [Q, 4], yaw [Q] [rad, unwrapped], valid [Q])."""
        i0, frac, valid = self.locate(query_ns)
        position = self._lerp(self.position, i0, frac)
        quat = slerp(self.quat[i0], self.quat[i0 + 1], frac)
        yaw_lin = self._lerp(self.yaw, i0, frac)
        heading = yaw_from_quat(quat)
        yaw = yaw_lin + np.angle(np.exp(1j * (heading - yaw_lin)))
        exact0, exact1 = frac == 0.0, frac == 1.0
        yaw = np.where(exact0, self.yaw[i0], np.where(exact1, self.yaw[i0 + 1], yaw))
        return position, quat, yaw, valid

    def states(self, query_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(states [Q, 5] = x, y, yaw, v, delta; z [Q] [m]; valid [Q]) at the query stamps."""
        i0, frac, valid = self.locate(query_ns)
        position, _, yaw, _ = self.poses(query_ns)
        speed = self._lerp(self.speed, i0, frac)
        if self._steer is not None:
            s_t, s_v = self._steer
            q = np.asarray(query_ns, dtype=np.int64)
            delta = np.interp(q.astype(np.float64), s_t.astype(np.float64), s_v)
            near = np.searchsorted(s_t, q)
            lo = np.abs(q - s_t[np.clip(near - 1, 0, len(s_t) - 1)])
            hi = np.abs(s_t[np.clip(near, 0, len(s_t) - 1)] - q)
            valid = valid & (np.minimum(lo, hi) <= self.gap_ns)
            exact = s_t[np.clip(near, 0, len(s_t) - 1)] == q
            delta = np.where(exact, s_v[np.clip(near, 0, len(s_t) - 1)], delta)
        else:
            rate = self._lerp(self.yaw_rate, i0, frac)
            delta = steer_from_yaw_rate(rate, speed, self.wheelbase_m, self.min_speed)
        states = np.column_stack([position[:, 0], position[:, 1], yaw, speed, delta])
        return states, position[:, 2], valid


def steer_from_yaw_rate(
    yaw_rate: np.ndarray, speed: np.ndarray, wheelbase_m: float, min_speed: float
) -> np.ndarray:
    """Kinematic bicycle steer delta = atan(L * yaw_rate / v) [rad], |v| floored at min_speed."""
    v = np.asarray(speed, dtype=np.float64)
    sign = np.where(v < 0, -1.0, 1.0)
    return np.arctan(wheelbase_m * np.asarray(yaw_rate) / (sign * np.maximum(np.abs(v), min_speed)))


def finite_difference_twist(
    stamps_ns: np.ndarray, position: np.ndarray, yaw: np.ndarray, segment: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(forward speed [M] [m/s], yaw rate [M] [rad/s]) by central differences within segments.

    The speed is the displacement rate projected on the heading (negative when reversing).
    """
    t = (stamps_ns - stamps_ns[0]).astype(np.float64) / NS_PER_S
    speed = np.zeros(len(t))
    rate = np.zeros(len(t))
    for s in np.unique(segment):
        idx = np.nonzero(segment == s)[0]
        if len(idx) < 2:
            continue
        ts = t[idx]
        vx = np.gradient(position[idx, 0], ts)
        vy = np.gradient(position[idx, 1], ts)
        speed[idx] = vx * np.cos(yaw[idx]) + vy * np.sin(yaw[idx])
        rate[idx] = np.gradient(yaw[idx], ts)
    return speed, rate
