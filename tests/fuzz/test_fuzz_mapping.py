"""build_features on any points, pose and offset: finite features or a clear ValueError."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from riskmap.mapping import MapConfig, build_features

CONFIG = MapConfig(size_m=(6.0, 4.0), resolution=0.5, k_overhang=1.0, max_height=20.0)

extreme = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1.7e308, 3.5e38, -0.0, 5e-324])
near = st.floats(-5.0, 5.0)
value = st.one_of(near, near, near, extreme, st.floats(allow_nan=True, allow_infinity=True))
offsets = st.sampled_from([0.0, 5e5, 4e6, -4e6, 1e9, 1e15])


@given(
    cloud=st.lists(st.tuples(value, value, value), max_size=60),
    pose=st.tuples(value, value, value, value),
    offset=st.tuples(offsets, offsets),
    dtype=st.sampled_from([np.float32, np.float64]),
)
@example(cloud=[], pose=(0.0, -1.7e308, 0.0, 0.0), offset=(0.0, 0.0), dtype=np.float64)  # was an
# OverflowError in map_grid (found by this test); now refused: pose beyond MAX_WORLD_COORDINATE_M
@example(cloud=[(1.0, 2.0, np.nan)], pose=(4e6, 4e6, 0.0, 1.0), offset=(0.0, 0.0), dtype=np.float32)
def test_any_cloud_any_pose_any_offset(
    cloud: list[tuple[float, float, float]],
    pose: tuple[float, float, float, float],
    offset: tuple[float, float],
    dtype: type,
) -> None:
    shift = np.array([offset[0], offset[1], 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow in casts; float32 far out
        points = (np.array(cloud, dtype=np.float64).reshape(-1, 3) + shift).astype(dtype)
        moved = (pose[0] + offset[0], pose[1] + offset[1], pose[2], pose[3])
        try:
            f = build_features(points, moved, CONFIG)
        except ValueError as error:
            assert "pose" in str(error)  # points of any float values are never refused
            return
    assert np.isfinite(f.data).all()
    assert f.n_points + f.n_nonfinite <= len(points)
    assert f.n_nonfinite == int((~np.isfinite(points).all(axis=1)).sum())


@pytest.mark.parametrize(
    "bad", [np.zeros((3, 2)), np.zeros(3), [[0.0, 0.0, 0.0]], np.zeros((2, 3), int)]
)
def test_malformed_points_are_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="points must"):
        build_features(bad, (0.0, 0.0, 0.0, 0.0), CONFIG)
