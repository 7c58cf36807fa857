"""Property tests: random clouds, NaNs and duplicates included, never give a non-finite value."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from riskmap.mapping import FEATURE_INDEX, MapConfig, RollingMapper, build_features

CONFIG = MapConfig(size_m=(4.0, 3.0), resolution=0.5, k_overhang=1.0, max_height=50.0)
POSE = (0.3, -0.2, 0.1, 0.0)

coordinate = st.one_of(
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0).map(lambda v: round(v * 4) / 4),  # on cell edges
    st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 49.99, -50.0, 0.0]),
)


@st.composite
def clouds(draw: st.DrawFn) -> np.ndarray:
    """[N, 3] points: distinct ones, then duplicates of them, in random order."""
    base = draw(st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=0, max_size=40))
    points = np.array(base, dtype=np.float64).reshape(-1, 3)
    if len(points):
        picks = draw(st.lists(st.integers(0, len(points) - 1), max_size=40))
        points = np.concatenate([points, points[picks]])
    order = draw(st.permutations(range(len(points))))
    return points[list(order)]


@settings(max_examples=150, deadline=None, derandomize=True)
@given(points=clouds(), dz=st.floats(-5.0, 5.0))
def test_random_clouds_give_finite_values(points: np.ndarray, dz: float) -> None:
    pose = (POSE[0], POSE[1], POSE[2] + dz, POSE[3])
    f = build_features(points, pose, CONFIG)
    assert np.isfinite(f.data).all()  # everywhere, so in every known cell
    finite = np.isfinite(points).all(axis=1)
    assert f.n_nonfinite == int((~finite).sum())
    assert f.n_points <= int(finite.sum())
    known = f.known
    assert int((~known).sum()) == int(f.layer("unknown").sum())
    shape = f.data[FEATURE_INDEX["svd1"] : FEATURE_INDEX["roughness"] + 1]
    assert np.all((shape >= -1e-6) & (shape <= 1.0 + 1e-6))
    low, mean, high, top = (
        f.layer(n) for n in ("height_low", "height_mean", "height_high", "height_max")
    )
    assert np.all(low[known] <= top[known])
    band = known & (high >= low)  # cells with at least one point in the band
    assert np.all(low[band] <= mean[band] + 1e-5) and np.all(mean[band] <= high[band] + 1e-5)
    assert np.all(high[known] <= f.layer("terrain")[known] + CONFIG.k_overhang + 1e-5)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    scans=st.lists(clouds(), min_size=1, max_size=6),
    n_scans=st.integers(1, 4),
    skip=st.integers(1, 3),
)
def test_rolling_mapper_equals_build_on_selected_scans(
    scans: list[np.ndarray], n_scans: int, skip: int
) -> None:
    mapper = RollingMapper(CONFIG, n_scans=n_scans, skip=skip)
    for scan in scans:
        mapper.add(scan, POSE)
    newest_first = scans[::-1][:n_scans][::skip]
    expected = build_features(np.concatenate(newest_first), POSE, CONFIG)
    got = mapper.features()
    np.testing.assert_array_equal(got.data, expected.data)
    assert got.n_nonfinite == expected.n_nonfinite
