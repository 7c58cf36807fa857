"""Odometry interpolation, frames, and steer from yaw rate against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskmap.ingest.frames import Transform, chain, quat_from_rpy, quat_from_yaw
from riskmap.ingest.kitti import quat_from_matrix
from riskmap.ingest.trajectory import NS_PER_S, Trajectory

T0 = 1_700_000_000 * NS_PER_S


def circle(n: int = 41, radius: float = 10.0, speed: float = 5.0, dt: float = 0.1) -> Trajectory:
    """A counter-clockwise circle at constant speed; knots every dt."""
    t = np.arange(n) * dt
    yaw = speed / radius * t + math.pi / 2
    pos = np.column_stack(
        [radius * np.cos(yaw - math.pi / 2), radius * np.sin(yaw - math.pi / 2), 0 * t]
    )
    quat = np.array([quat_from_yaw(y) for y in yaw])
    stamps = T0 + np.round(t * NS_PER_S).astype(np.int64)
    return Trajectory(
        stamps, pos, quat, np.full(n, speed), np.full(n, speed / radius), wheelbase_m=3.0
    )


def test_circle_states_closed_form() -> None:
    traj = circle()
    q = T0 + np.array([0, 50_000_000, 1_234_567_890], dtype=np.int64)  # on and between knots
    states, z, valid = traj.states(q)
    assert valid.all()
    t = (q - T0) / NS_PER_S
    np.testing.assert_allclose(states[:, 2], 0.5 * t + math.pi / 2, atol=1e-12)
    np.testing.assert_allclose(states[:, 3], 5.0)
    np.testing.assert_allclose(states[:, 4], math.atan(3.0 / 10.0), atol=1e-12)  # L / R
    np.testing.assert_allclose(states[0, :2], [10.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(z, 0.0)


def test_yaw_unwrapped_past_pi() -> None:
    traj = circle(n=200)  # 20 s at 0.5 rad/s: 10 rad
    states, _, _ = traj.states(traj.stamps_ns[[-1]])
    assert states[0, 2] == pytest.approx(0.5 * 19.9 + math.pi / 2)


def test_no_extrapolation_and_gap() -> None:
    traj = circle()
    keep = np.r_[0:10, 20:41]
    gap = Trajectory(traj.stamps_ns[keep], traj.position[keep], traj.quat[keep], None, None)
    _, _, valid = gap.states(
        np.array([T0 - 1, T0 + 1_450_000_000, traj.end_ns + 1, T0 + 900_000_000], dtype=np.int64)
    )
    assert valid.tolist() == [False, False, False, True]
    assert gap.fixes.gaps == ((0.9, 1.1),) or np.allclose(gap.fixes.gaps, [(0.9, 1.1)])
    assert gap.fixes.twist_from_poses


def test_duplicates_and_out_of_order_sorted() -> None:
    traj = circle()
    idx = np.r_[0:5, 6, 5, 7:41, 40]
    fixed = Trajectory(
        traj.stamps_ns[idx], traj.position[idx], traj.quat[idx], traj.speed[idx], traj.yaw_rate[idx]
    )
    assert fixed.fixes.out_of_order == 1 and fixed.fixes.duplicates == 1
    np.testing.assert_array_equal(fixed.stamps_ns, traj.stamps_ns)


def test_transform_chain_and_inverse() -> None:
    a = Transform((1.0, 2.0, 0.5), quat_from_rpy(0.1, -0.2, 0.7))
    b = Transform((0.3, 0.0, 1.2), quat_from_rpy(0.0, 0.05, -1.0))
    edges = {"lidar": ("mount", b), "mount": ("base", a)}
    found = chain(edges, "base", "lidar")
    assert found is not None
    np.testing.assert_allclose(found.matrix, a.matrix @ b.matrix, atol=1e-12)
    back = chain(edges, "lidar", "base")
    assert back is not None
    np.testing.assert_allclose(back.matrix, np.linalg.inv(a.matrix @ b.matrix), atol=1e-12)
    assert chain(edges, "base", "camera") is None


def test_quat_from_matrix_round_trip() -> None:
    q = np.array(quat_from_rpy(0.3, -0.4, 2.5))
    m = Transform(rotation=tuple(q)).matrix[:3, :3]
    got = quat_from_matrix(m)
    assert abs(abs(float(np.dot(got, q))) - 1.0) < 1e-12
