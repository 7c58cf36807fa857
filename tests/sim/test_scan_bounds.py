"""``scan_bounds.sector_tops``: the per-azimuth sky bound that lets rising rays stop marching."""

import math

import numpy as np

from riskmap.sim import scan_bounds


def test_a_tall_tile_raises_only_the_sectors_facing_it() -> None:
    # 100 x 100 tiles of 2 m from (-100, -100); all at 0 m but one 5 m tile, centre (50, 1)
    tiles = np.zeros((100, 100))
    tiles[75, 50] = 5.0
    s = 360
    sky = scan_bounds.sector_tops(0.0, 0.0, 1.0, tiles, -100.0, -100.0, 2.0, 100.0, s)
    # bearing atan2(1, 50) = 1.15 deg, half width <= pi / 2 * 1.414 / 50.01 = 2.54 deg, plus a
    # sector (1 deg) each side: sectors 180 + [1.15 - 3.54, 1.15 + 3.54] deg
    raised = np.flatnonzero(sky > 1.0)
    assert sky[raised].tolist() == [5.0] * len(raised)
    assert raised.min() == 180 + math.floor(1.146 - 2.54) - 1
    assert raised.max() == 180 + math.floor(1.146 + 2.54) + 1
    assert np.all(sky[sky <= 1.0] == 1.0)  # nothing else reaches the sensor's 1 m


def test_tiles_near_the_sensor_raise_every_sector_and_far_ones_none() -> None:
    tiles = np.zeros((100, 100))
    tiles[50, 51] = 3.0  # centre (1, 3), 3.2 m away: within two tiles
    tiles[99, 99] = 9.0  # centre (99, 99), 140 m away: beyond 100 m + two tiles
    sky = scan_bounds.sector_tops(0.0, 0.0, 1.0, tiles, -100.0, -100.0, 2.0, 100.0, 64)
    assert np.all(sky == 3.0)


def test_a_rising_ray_over_its_sector_bound_finds_nothing_to_hit() -> None:
    # every tile that a ray along sector k's azimuth crosses is at or below sky[k]
    rng = np.random.default_rng(0)
    tiles = rng.uniform(-2.0, 4.0, (60, 60))
    ox, oy, oz = 3.3, -7.1, 0.5
    s = 512
    sky = scan_bounds.sector_tops(ox, oy, oz, tiles, -60.0, -60.0, 2.0, 50.0, s)
    for azimuth in rng.uniform(-math.pi, math.pi, 200):
        k = min(max(math.floor((azimuth + math.pi) / (2 * math.pi / s)), 0), s - 1)
        t = np.linspace(0.0, 50.0, 5001)
        i = np.floor((ox + t * math.cos(azimuth) + 60.0) / 2.0).astype(int)
        j = np.floor((oy + t * math.sin(azimuth) + 60.0) / 2.0).astype(int)
        crossed = tiles[i, j]
        assert np.all(crossed[crossed >= oz] <= sky[k])
