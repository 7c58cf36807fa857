"""Typed navigation records: a drive's JSON read back by column name, the navigation config
rebuilt from what a drive saved, and the point where routes part."""

from __future__ import annotations

import json
from dataclasses import asdict, replace

import numpy as np
import pytest

from riskmap.eval.nav_config import NavigationConfig
from riskmap.eval.nav_results import NavigationResult, read_result, write_result
from riskmap.eval.scene import DIVERGENCE_CAP_M, divergence_point
from tests.report.test_report_draws import _drive


def test_a_result_comes_back_from_its_json(tmp_path) -> None:
    drive = _drive("learned", 0.9, 2.0)
    back = read_result(write_result(drive, tmp_path / "nav.json"))
    assert back.to_json() == drive.to_json()
    assert back.counted == 1 and back.interventions[0].landing_xy == (12.0, 2.0)
    assert back.course.routes == ()  # the JSON keeps no routes


def test_trajectory_columns_are_read_by_name() -> None:
    data = _drive("zero", 0.0, 3.0).to_json()
    trajectory = data["trajectory"]
    order = [6, 2, 0, 5, 1, 4, 3]  # segment, y, t, delta, x, v, yaw
    trajectory["columns"] = [trajectory["columns"][i] for i in order]
    trajectory["rows"] = [[row[i] for i in order] for row in trajectory["rows"]]
    back = NavigationResult.from_json(data)
    np.testing.assert_array_equal(back.column("x"), np.linspace(0.0, 20.0, 21))
    np.testing.assert_array_equal(back.column("y"), np.full(21, 3.0))
    assert back.column("segment")[10] == 0 and back.column("segment")[11] == 1
    with pytest.raises(ValueError, match="unknown trajectory column 'z'"):
        back.column("z")
    del trajectory["columns"][0]
    with pytest.raises(ValueError, match=r"lacks columns \['segment'\]"):
        NavigationResult.from_json(data)


def test_a_result_without_a_trajectory_is_refused() -> None:
    data = _drive("zero", 0.0, 3.0).to_json()
    del data["trajectory"]
    with pytest.raises(ValueError, match=r"lacks \['trajectory'\]"):
        NavigationResult.from_json(data)


@pytest.mark.parametrize("preset", ["default", "fast", "demo", "tiny"])
def test_the_config_comes_back_from_what_a_drive_saved(preset: str) -> None:
    config = NavigationConfig.from_preset(preset)
    changed = replace(config, n_scans=6, mppi=config.mppi.with_(num_samples=64))
    saved = json.loads(json.dumps(asdict(changed)))  # tuples became lists
    assert NavigationConfig.from_json(saved) == changed
    assert NavigationConfig.from_json(saved) != config


def test_a_config_with_an_unknown_field_is_refused() -> None:
    saved = json.loads(json.dumps(asdict(NavigationConfig.tiny())))
    saved["mppi"]["samples"] = 3
    with pytest.raises(ValueError, match=r"NavigationConfig.mppi has unknown fields \['samples'\]"):
        NavigationConfig.from_json(saved)


def test_the_routes_part_where_the_others_lie_farthest() -> None:
    # Reference along y = 0, x = 0..20; the other along y = 0 up to x = 10, then y = 3 beyond:
    # the gap is 0 up to x = 10, then 3 m (x >= 11: the nearest point is (x, 3) or (10, 0)).
    ref = _drive("learned", 0.0, 0.0)
    other = _drive("zero", 0.0, 0.0)
    states = other.states.copy()
    states[11:, 1] = 3.0
    other = replace(other, states=states)
    centre = divergence_point([ref, other], reference=0)
    # At x = 11 the nearest of the other is (10, 0) at 1 m; at x = 12, (10, 0) is 2 m away and
    # (12, 3) 3 m: 2 m; from x = 13 on, 3 m: the first maximum is x = 13.
    np.testing.assert_allclose(centre, [13.0, 0.0])
    far = replace(other, states=states + np.array([0.0, 100.0, 0, 0, 0]))
    gaps = divergence_point([ref, far], reference=0)  # all capped: the first point
    assert DIVERGENCE_CAP_M < 100.0
    np.testing.assert_allclose(gaps, [0.0, 0.0])


def test_the_course_scene_is_mapped_with_the_config_the_drive_saved(tmp_path) -> None:
    """A drive made with a 20 m map (not its tiny preset's 40 m) is re-mapped at 20 m."""
    from riskmap.eval.nav_results import result_filename
    from riskmap.eval.scene import course_scene
    from riskmap.sim.config import WorldConfig
    from riskmap.sim.world import World

    preset = NavigationConfig.tiny()
    config = replace(preset, map=replace(preset.map, size_m=(20.0, 20.0)))
    drive = replace(_drive("zero", 0.0, 1.0), settings={"config": asdict(config)})
    write_result(drive, tmp_path / result_filename("zero", 0.0, 1))
    scene = course_scene(tmp_path, World.generate(1, WorldConfig.tiny()))
    assert scene is not None and scene.drives == ("nav_zero_nu0_course1.json",)
    x0, x1, y0, y1 = scene.extent
    assert (x1 - x0, y1 - y0) == (20.0, 20.0)  # 40 m had the preset been used
    assert scene.costmaps.shape == (1, 40, 40)  # 20 m at 0.5 m/cell
    np.testing.assert_array_equal(scene.costmaps, 0.0)  # the zero costmap
    assert scene.config["map"]["size_m"] == [20.0, 20.0]
