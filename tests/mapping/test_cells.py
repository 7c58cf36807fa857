"""Per-cell statistics: the kernel's cell ids against GridSpec, and closed-form eigenvalues."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.grid import GridSpec
from riskmap.mapping import cells

GRID = GridSpec(origin=(-2.0, -1.0), resolution=0.5, shape=(8, 4))


def test_cell_ids_mirror_gridspec_flat_index() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-4.0, 4.0, size=(5000, 2))
    # Exact edges, just below the low edge, the high edge (excluded), far away.
    edges = np.array(
        [
            [-2.0, -1.0],
            [-2.0 - 1e-12, 0.0],
            [2.0, 0.0],
            [0.0, 1.0],
            [1.9999, 0.9999],
            [-0.5, -0.5],
            [0.0, -2.0e9],
        ]
    )
    xy = np.concatenate([xy, edges])
    expected = GRID.flat_index(xy)
    # Beyond int64 after division: GridSpec's cast is undefined there; the kernel says outside.
    xy = np.concatenate([xy, [[1e300, 0.0], [-1e300, -1e300], [0.0, 1e19]]])
    expected = np.concatenate([expected, [-1, -1, -1]])
    points = np.column_stack([xy, np.zeros(len(xy))])
    cell_of, count, *_ = cells.column_min_max(points, GRID.params, z_ref=0.0)
    np.testing.assert_array_equal(cell_of, expected)
    np.testing.assert_array_equal(count, np.bincount(expected[expected >= 0], minlength=32))


def test_column_min_max_by_hand() -> None:
    # Cell (0, 0) holds z 1, 3, 2; cell (7, 3) holds z -5; one NaN, one inf, one far point.
    points = np.array(
        [
            [-1.9, -0.9, 1.0],
            [-1.8, -0.6, 3.0],
            [-1.6, -0.8, 2.0],
            [1.9, 0.9, -5.0],
            [np.nan, 0.0, 0.0],
            [0.0, 0.0, np.inf],
            [50.0, 0.0, 0.0],
        ]
    )
    cell_of, count, z_min, z_max, n_nonfinite = cells.column_min_max(points, GRID.params, 0.5)
    np.testing.assert_array_equal(cell_of, [0, 0, 0, 31, -1, -1, -1])
    assert n_nonfinite == 2
    assert count[0] == 3 and count[31] == 1 and count.sum() == 4
    assert (z_min[0], z_max[0]) == (0.5, 2.5)  # heights relative to z_ref = 0.5
    assert (z_min[31], z_max[31]) == (-5.5, -5.5)
    assert np.isinf(z_min[1]) and np.isinf(z_max[1])


def test_height_range_excludes_points() -> None:
    points = np.array([[0.1, 0.1, 10.0], [0.1, 0.1, 10.0 + 100.0], [0.1, 0.1, 10.0 - 100.5]])
    cell_of, *_ = cells.column_min_max(points, GRID.params, z_ref=10.0, z_range=100.0)
    np.testing.assert_array_equal(cell_of >= 0, [True, True, False])


def test_band_moments_match_numpy_covariance() -> None:
    rng = np.random.default_rng(1)
    center = GRID.cell_to_world(np.array([3, 2]))
    xyz = np.column_stack([center + rng.uniform(-0.24, 0.24, (50, 2)), rng.normal(4.0, 0.3, 50)])
    cell_of, _, z_min, *_ = cells.column_min_max(xyz, GRID.params, z_ref=1.0)
    limit = np.full(GRID.num_cells, 3.2)  # keeps z - 1 < 3.2
    moments, band_max = cells.band_moments(xyz, cell_of, GRID.params, 1.0, z_min, limit)
    keep = xyz[:, 2] - 1.0 < 3.2
    c = 3 * 4 + 2
    assert moments[c, 0] == keep.sum()
    assert band_max[c] == pytest.approx(xyz[keep, 2].max() - 1.0, abs=1e-12)
    cov6 = cells.covariance_from_moments(moments)[:, c]
    expected = np.cov(xyz[keep].T, bias=True)
    got = np.array(
        [[cov6[0], cov6[3], cov6[4]], [cov6[3], cov6[1], cov6[5]], [cov6[4], cov6[5], cov6[2]]]
    )
    np.testing.assert_allclose(got, expected, atol=1e-14)
    assert np.all(moments[np.arange(GRID.num_cells) != c] == 0.0)


@pytest.mark.parametrize(
    ("matrix", "expected"),
    [
        (np.diag([1.0, 3.0, 2.0]), [3.0, 2.0, 1.0]),
        (np.eye(3) * 0.7, [0.7, 0.7, 0.7]),  # p = 0: all equal
        (np.zeros((3, 3)), [0.0, 0.0, 0.0]),
        (np.outer([1.0, 2.0, 2.0], [1.0, 2.0, 2.0]), [9.0, 0.0, 0.0]),  # rank one
        (np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 5.0]]), [5.0, 3.0, 1.0]),
    ],
)
def test_eigenvalues_by_hand(matrix: np.ndarray, expected: list[float]) -> None:
    np.testing.assert_allclose(cells.sym3_eigvalsh(matrix), expected, atol=1e-12)


def test_eigenvalues_match_lapack() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(2000, 3, 3)) * rng.uniform(1e-3, 10.0, size=(2000, 1, 1))
    cov = a @ np.swapaxes(a, -1, -2)
    expected = np.linalg.eigvalsh(cov)[..., ::-1]
    got = cells.sym3_eigvalsh(cov)
    scale = expected[..., :1]
    np.testing.assert_allclose(got / scale, expected / scale, atol=1e-10)
    assert np.all(got[..., 0] >= got[..., 1]) and np.all(got[..., 1] >= got[..., 2])


def test_shape_features_by_hand() -> None:
    lam = np.array([[3.0, 1.0, 0.0, 2.0], [2.0, 0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 2.0]])  # [3, M]
    valid = np.array([True, True, True, False])
    out = cells.shape_features(lam, valid, fill=-1.0)
    np.testing.assert_allclose(out[:, 0], [1 / 3, 1 / 3, 1 / 3, 1 / 6])
    np.testing.assert_allclose(out[:, 1], [1.0, 0.0, 0.0, 0.0])  # a line
    np.testing.assert_allclose(out[:, 2], -1.0)  # all points coincide: lambda_1 = 0
    np.testing.assert_allclose(out[:, 3], -1.0)  # not valid


def test_thread_chunks_agree_with_one_thread() -> None:
    # 120 000 points run in two chunks on two threads; sums may differ only in the last bits.
    import numba

    from riskmap.mapping import MapConfig, build_features

    rng = np.random.default_rng(7)
    n = 120_000
    cloud = np.column_stack([rng.uniform(-6, 6, (n, 2)), rng.normal(0.0, 0.3, n)])
    config = MapConfig(size_m=(10.0, 10.0))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = build_features(cloud, (0.0, 0.0, 0.0, 0.0), config)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
        two = build_features(cloud, (0.0, 0.0, 0.0, 0.0), config)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_allclose(two.data, one.data, atol=1e-6)
    assert one.n_points == two.n_points


def test_the_shape_of_a_subset_of_cells_is_their_shape_in_the_whole_map() -> None:
    # build_features computes the eigenvalue shape features only on the cells with enough band
    # points; that is exact only if every step is per cell: the subset's values must be the
    # whole map's there, bit for bit (cells of 0 to 40 points, some collinear or coincident).
    rng = np.random.default_rng(11)
    nx = ny = 40
    cell = rng.integers(0, nx * ny, 20_000)
    points = np.column_stack(
        [
            (cell // ny + rng.uniform(size=len(cell))) * 0.5,
            (cell % ny + 0.5) * 0.5,
            rng.normal(size=len(cell)),
        ]
    )
    points[cell % 7 == 0, 2] = 0.3  # some flat cells
    params = (0.0, 0.0, 0.5, nx, ny)
    cell_of, count, z_min, _, _ = cells.column_min_max(points, params, 0.0)
    z_base = np.where(count > 0, z_min, 0.0)
    moments, _ = cells.band_moments(points, cell_of, params, 0.0, z_base, np.full(nx * ny, 1.0))
    valid = moments[:, 0] >= 3
    assert 0 < valid.sum() < nx * ny
    whole = cells.shape_features(
        cells.sym3_eigvalsh_entries(cells.covariance_from_moments(moments)), valid, 0.0
    )
    lam = cells.sym3_eigvalsh_entries(cells.covariance_from_moments(moments[valid]))
    part = cells.shape_features(lam, np.ones(int(valid.sum()), bool), 0.0)
    assert np.array_equal(part, whole[:, valid])
