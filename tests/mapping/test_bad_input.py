"""Bad input: non-finite points dropped and counted, empty clouds, far points, refused arguments."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.mapping import FEATURE_INDEX, MapConfig, build_features

CONFIG = MapConfig(size_m=(10.0, 10.0), resolution=0.5)
POSE = (1.0, 2.0, 0.5, 0.0)


def _cloud(seed: int = 0, n: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = np.asarray(POSE[:2]) + rng.uniform(-5.0, 5.0, size=(n, 2))
    return np.column_stack([xy, rng.normal(0.0, 0.2, n)])


def test_nonfinite_points_dropped_and_counted() -> None:
    clean = _cloud()
    dirty = clean.copy()
    dirty = np.concatenate(
        [dirty, [[np.nan, 1.0, 0.0], [1.0, np.inf, 0.0], [1.0, 2.0, -np.inf], [np.nan] * 3]]
    )
    a = build_features(clean, POSE, CONFIG)
    b = build_features(dirty, POSE, CONFIG)
    assert (a.n_nonfinite, b.n_nonfinite) == (0, 4)
    assert a.n_points == b.n_points
    np.testing.assert_array_equal(a.data, b.data)


def test_empty_cloud_gives_all_unknown_map() -> None:
    f = build_features(np.empty((0, 3)), POSE, CONFIG)
    np.testing.assert_array_equal(f.layer("unknown"), 1.0)
    others = [i for name, i in FEATURE_INDEX.items() if name != "unknown"]
    np.testing.assert_array_equal(f.data[others], 0.0)
    assert (f.n_points, f.n_nonfinite) == (0, 0)
    all_nan = build_features(np.full((7, 4), np.nan), POSE, CONFIG)
    np.testing.assert_array_equal(all_nan.data, f.data)
    assert all_nan.n_nonfinite == 7


def test_points_far_outside_are_ignored() -> None:
    clean = _cloud(1)
    far = np.array(
        [
            [1e300, 0.0, 0.0],
            [-1e300, 1e300, 0.0],
            [1e6, 2.0, 0.0],
            [1.0, 2.0, 1e300],
            [1.0, 2.0, POSE[2] - 100.5],
            [1.0, -3.5, 0.0],
        ]
    )
    a = build_features(clean, POSE, CONFIG)
    b = build_features(np.concatenate([clean, far]), POSE, CONFIG)
    np.testing.assert_array_equal(a.data, b.data)
    assert b.n_points == a.n_points and b.n_nonfinite == 0


@pytest.mark.parametrize(
    "points",
    [
        np.zeros((5, 2)),
        np.zeros(5),
        np.zeros((5, 3, 1)),
        np.zeros((5, 3), dtype=np.int64),
        np.zeros((5, 3), dtype=bool),
        np.zeros((5, 3), dtype=complex),
        [[0.0, 0.0, 0.0]],
    ],
    ids=["N2", "1d", "3d", "int", "bool", "complex", "list"],
)
def test_wrong_points_raise_naming_the_argument(points: object) -> None:
    with pytest.raises(ValueError, match="points"):
        build_features(points, POSE, CONFIG)


@pytest.mark.parametrize(
    "pose", [(0.0, 0.0, 0.0), np.zeros((1, 4)), (0.0, np.nan, 0.0, 0.0), ("a", 0, 0, 0)]
)
def test_wrong_pose_raises_naming_the_argument(pose: object) -> None:
    with pytest.raises(ValueError, match="pose"):
        build_features(np.zeros((3, 3)), pose, CONFIG)


def test_float16_points_are_accepted() -> None:
    f = build_features(_cloud(2).astype(np.float16), POSE, CONFIG)
    assert np.isfinite(f.data).all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"resolution": 0.0}, "resolution"),
        ({"resolution": -0.5}, "resolution"),
        ({"resolution": float("nan")}, "resolution"),
        ({"size_m": (0.2, 10.0)}, "smaller than one cell"),
        ({"size_m": (0.0, 10.0)}, "size_m"),
        ({"size_m": (10.0,)}, "size_m"),
        ({"k_overhang": 0.0}, "k_overhang"),
        ({"inflate_cells": 0}, "inflate_cells"),
        ({"inflate_cells": 1.5}, "inflate_cells"),
        ({"smooth_sigma": -1.0}, "smooth_sigma"),
        ({"min_shape_points": 2}, "min_shape_points"),
        ({"max_height": float("inf")}, "max_height"),
        ({"unknown_fill": float("nan")}, "unknown_fill"),
    ],
)
def test_config_refuses_bad_values(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MapConfig(**kwargs)  # type: ignore[arg-type]


def test_smallest_map_is_one_cell() -> None:
    config = MapConfig(size_m=(0.5, 0.5), resolution=0.5)
    offsets = np.array([[0.1, 0.1, 0.0], [0.2, 0.1, 0.1], [0.1, 0.2, 0.3]])
    f = build_features(np.asarray(POSE[:3]) + offsets - 0.2, POSE, config)
    assert f.data.shape == (12, 1, 1) and f.n_points == 3 and f.layer("unknown")[0, 0] == 0.0
