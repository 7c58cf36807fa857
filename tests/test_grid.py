"""GridSpec: hand-computed cells, negative coordinates, exact edges, both array libraries."""

import numpy as np
import pytest
import torch

from riskmap.grid import GridSpec


@pytest.fixture
def grid() -> GridSpec:
    # x in [-10, 10) m, y in [-5, 5) m at 0.5 m/cell: 40 x 20 cells.
    return GridSpec(origin=(-10.0, -5.0), resolution=0.5, shape=(40, 20))


def test_hand_computed_cells(grid: GridSpec) -> None:
    xy = np.array([[-10.0, -5.0], [-9.75, -4.9], [0.0, 0.0], [0.49, 0.51], [9.99, 4.99]])
    expected = np.array([[0, 0], [0, 0], [20, 10], [20, 11], [39, 19]])
    np.testing.assert_array_equal(grid.world_to_cell(xy), expected)


def test_floor_not_truncation_below_low_edge(grid: GridSpec) -> None:
    # Half a cell below the low corner: floor gives -1 (outside); truncation toward 0 would give 0.
    ij = grid.world_to_cell(np.array([[-10.25, -5.25]]))
    np.testing.assert_array_equal(ij, [[-1, -1]])
    assert not grid.contains(np.array([[-10.25, 0.0]]))[0]


def test_negative_coordinates_floor() -> None:
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(3, 3))
    ij = grid.world_to_cell(np.array([[-0.1, -1.0], [-1.5, -2.0]]))
    np.testing.assert_array_equal(ij, [[-1, -1], [-2, -2]])


def test_exact_edges_are_half_open(grid: GridSpec) -> None:
    # The low edge belongs to the grid, the high edge does not.
    xy = np.array([[-10.0, -5.0], [10.0, 0.0], [0.0, 5.0], [-0.5, -0.5]])
    np.testing.assert_array_equal(grid.contains(xy), [True, False, False, True])
    np.testing.assert_array_equal(grid.world_to_cell(xy[3:]), [[19, 9]])


def test_flat_index_is_c_order_of_ix_iy(grid: GridSpec) -> None:
    xy = np.array([[0.1, 0.1], [-9.9, 4.9], [50.0, 0.0]])
    flat = grid.flat_index(xy)
    np.testing.assert_array_equal(flat, [20 * 20 + 10, 0 * 20 + 19, -1])
    values = np.arange(grid.num_cells).reshape(grid.shape)
    assert values[20, 10] == flat[0]


def test_cell_centres_round_trip(grid: GridSpec) -> None:
    centres = grid.cell_centers()
    assert centres.shape == (40, 20, 2)
    np.testing.assert_allclose(centres[0, 0], [-9.75, -4.75])
    np.testing.assert_allclose(centres[39, 19], [9.75, 4.75])
    ij = grid.world_to_cell(centres.reshape(-1, 2)).reshape(40, 20, 2)
    np.testing.assert_array_equal(ij[..., 0], np.arange(40)[:, None].repeat(20, 1))
    np.testing.assert_array_equal(ij[..., 1], np.arange(20)[None, :].repeat(40, 0))


def test_torch_matches_numpy(grid: GridSpec) -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-12.0, 12.0, size=(1000, 2))
    got = grid.world_to_cell(torch.from_numpy(xy))
    assert isinstance(got, torch.Tensor) and got.dtype == torch.int64
    np.testing.assert_array_equal(got.numpy(), grid.world_to_cell(xy))
    np.testing.assert_array_equal(
        grid.flat_index(torch.from_numpy(xy)).numpy(), grid.flat_index(xy)
    )


def test_centered_grid() -> None:
    grid = GridSpec.centered(center=(100.0, -20.0), size_m=(80.0, 80.0), resolution=0.5)
    assert grid.shape == (160, 160)
    assert grid.origin == (60.0, -60.0)
    np.testing.assert_array_equal(grid.world_to_cell(np.array([100.0, -20.0])), [80, 80])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"origin": (0.0, 0.0), "resolution": 0.0, "shape": (4, 4)}, "resolution"),
        ({"origin": (0.0, 0.0), "resolution": -1.0, "shape": (4, 4)}, "resolution"),
        ({"origin": (0.0, float("nan")), "resolution": 1.0, "shape": (4, 4)}, "origin"),
        ({"origin": (0.0, 0.0), "resolution": 1.0, "shape": (0, 4)}, "shape"),
        ({"origin": (0.0, 0.0), "resolution": 1.0, "shape": (2.5, 4)}, "shape"),
    ],
)
def test_bad_specs_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GridSpec(**kwargs)


def test_bad_point_shape_is_refused(grid: GridSpec) -> None:
    with pytest.raises(ValueError, match=r"\[\.\.\., 2\]"):
        grid.world_to_cell(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="costmap"):
        grid.check_array(np.zeros((40, 21)), "costmap")


def test_float32_points_far_out_are_located_in_float64() -> None:
    """The origin is never rounded to the points' dtype: a float32 point exactly at 4e6 m lies
    0.1 m below a grid whose origin is 4e6 + 0.1 m (float32 would round the origin to 4e6)."""
    grid = GridSpec(origin=(4e6 + 0.1, 0.0), resolution=0.5, shape=(4, 4))
    xy = np.array([[4e6, 0.3], [4e6 + 0.5, 0.3]], dtype=np.float32)
    expected = [[-1, 0], [0, 0]]
    np.testing.assert_array_equal(grid.world_to_cell(xy), expected)
    np.testing.assert_array_equal(grid.world_to_cell(torch.from_numpy(xy)).numpy(), expected)


def test_local_grid_is_the_same_cells_at_the_origin() -> None:
    grid = GridSpec(origin=(5e5 - 20.0, 4e6 - 20.0), resolution=0.5, shape=(80, 80))
    local = grid.local()
    assert local == GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(80, 80))
    assert local.local() is local
    xy = np.array([[5e5 + 0.3, 4e6 - 7.9]])
    np.testing.assert_array_equal(
        grid.world_to_cell(xy), local.world_to_cell(xy - np.array(grid.origin))
    )
