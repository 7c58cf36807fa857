"""Presets and bad input of the simulator configs."""

import pytest

from riskmap.sim import LidarConfig, World, WorldConfig
from riskmap.sim.config import MIN_WORLD_EXTENT_M, WORLD_PRESETS


@pytest.mark.parametrize("name", WORLD_PRESETS)
def test_presets_build(name: str) -> None:
    config = WorldConfig.from_preset(name)
    assert config.extent_m >= MIN_WORLD_EXTENT_M
    assert config.cells * config.resolution == pytest.approx(config.extent_m)


def test_default_preset_matches_the_issue() -> None:
    config = WorldConfig.default()
    assert config.extent_m >= 400.0 and config.resolution <= 0.25
    lidar = LidarConfig.ultrapuck()
    assert (lidar.n_beams, lidar.azimuth_steps, lidar.n_rays) == (32, 1800, 57_600)
    assert lidar.elevation_deg == (-25.0, 15.0)


def test_unknown_preset_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"default.*tiny"):
        WorldConfig.from_preset("huge")


def test_world_too_small_for_an_80_m_map_is_refused() -> None:
    with pytest.raises(ValueError, match="extent_m"):
        WorldConfig(extent_m=60.0)
    with pytest.raises(ValueError, match="extent_m"):
        WorldConfig.tiny().replace(extent_m=79.0)


@pytest.mark.parametrize(
    "changes",
    [
        {"resolution": 0.0},
        {"resolution": 0.35},  # 96 / 0.35 is not a whole number of cells
        {"class_shares": (0.5, 0.5, 0.5, 0.0)},
        {"tall_grass_height_m": (1.5, 0.6)},
        {"canopy_bottom_m": (2.0, 6.0)},
        {"rock_protrusion_m": (0.1, 0.5)},
        {"n_trails": 0},
        {"hidden_rock_share": 1.5},
        {"max_slope_deg": 90.0},
    ],
)
def test_bad_world_fields_are_value_errors(changes: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(changes)).split("_m")[0]):
        WorldConfig.tiny().replace(**changes)


def test_replace_rejects_unknown_fields() -> None:
    with pytest.raises(ValueError, match="unknown WorldConfig fields"):
        WorldConfig.tiny().replace(colour="green")


@pytest.mark.parametrize(
    "changes",
    [
        {"n_beams": 0},
        {"azimuth_steps": 1.5},
        {"elevation_deg": (15.0, -25.0)},
        {"max_range_m": -1.0},
        {"min_range_m": 200.0},
        {"range_noise_m": -0.01},
    ],
)
def test_bad_lidar_fields_are_value_errors(changes: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(changes))):
        LidarConfig(**changes)


def test_bad_seed_and_config_are_value_errors() -> None:
    with pytest.raises(ValueError, match="seed"):
        World.generate(-1, WorldConfig.tiny())
    with pytest.raises(ValueError, match="config"):
        World.generate(0, "tiny")  # type: ignore[arg-type]
