"""RollingMapper: which scans the map holds, and where it is centred."""

from __future__ import annotations

import numpy as np
import pytest

from riskmap.mapping import MapConfig, RollingMapper, build_features, map_grid

CONFIG = MapConfig(size_m=(10.0, 10.0), resolution=0.5)


def _scan(k: int) -> np.ndarray:
    """Scan k: three points (plus intensity) in cell (k, 0) of the map around the origin."""
    center = map_grid(CONFIG, (0.0, 0.0, 0.0, 0.0)).cell_to_world(np.array([k, 0]))
    return np.array([[*center, 0.0, 7.0], [*(center + 0.1), 0.2, 7.0], [*(center - 0.1), 0.1, 7.0]])


def _cells_seen(mapper: RollingMapper) -> list[int]:
    known = mapper.features((0.0, 0.0, 0.0, 0.0)).known
    return sorted(int(ix) for ix in np.flatnonzero(known[:, 0]))


def test_keeps_the_last_n_scans() -> None:
    mapper = RollingMapper(CONFIG, n_scans=3, skip=1)
    for k in range(5):
        mapper.add(_scan(k), (0.0, 0.0, 0.0, 0.0))
    assert len(mapper) == 3
    assert _cells_seen(mapper) == [2, 3, 4]


def test_skip_counts_back_from_the_newest() -> None:
    mapper = RollingMapper(CONFIG, n_scans=7, skip=3)
    for k in range(9):
        mapper.add(_scan(k), (0.0, 0.0, 0.0, 0.0))
    # Buffer holds scans 2..8; newest first every third: 8, 5, 2.
    assert _cells_seen(mapper) == [2, 5, 8]
    assert len(mapper.selected()) == 3


def test_map_is_centred_on_the_newest_pose() -> None:
    mapper = RollingMapper(CONFIG, n_scans=2)
    mapper.add(_scan(1), (0.0, 0.0, 0.0, 0.0))
    mapper.add(_scan(2), (3.1, -1.0, 0.4, 1.0))
    f = mapper.features()
    assert f.grid == map_grid(CONFIG, (3.1, -1.0, 0.4, 1.0))
    assert f.pose == (3.1, -1.0, 0.4, 1.0)
    expected = build_features(np.concatenate([_scan(2), _scan(1)]), f.pose, CONFIG)
    np.testing.assert_array_equal(f.data, expected.data)


def test_empty_mapper() -> None:
    mapper = RollingMapper(CONFIG, n_scans=2)
    with pytest.raises(ValueError, match="pose"):
        mapper.features()
    assert mapper.features((0.0, 0.0, 0.0, 0.0)).layer("unknown").min() == 1.0
    mapper.add(_scan(0), (0.0, 0.0, 0.0, 0.0))
    mapper.clear()
    assert len(mapper) == 0


def test_scan_is_copied() -> None:
    mapper = RollingMapper(CONFIG, n_scans=1)
    scan = _scan(3)
    mapper.add(scan, (0.0, 0.0, 0.0, 0.0))
    scan[:] = np.nan
    assert _cells_seen(mapper) == [3]


@pytest.mark.parametrize(("n_scans", "skip"), [(0, 1), (2, 0), (1.5, 1), (True, 1)])
def test_refuses_bad_arguments(n_scans: object, skip: object) -> None:
    with pytest.raises(ValueError, match=r"n_scans|skip"):
        RollingMapper(CONFIG, n_scans=n_scans, skip=skip)  # type: ignore[arg-type]


def test_add_validates() -> None:
    mapper = RollingMapper(CONFIG, n_scans=1)
    with pytest.raises(ValueError, match="points"):
        mapper.add(np.zeros((3, 2)), (0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="pose"):
        mapper.add(np.zeros((3, 3)), (0.0, 0.0))
