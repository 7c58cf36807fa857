"""The report draws from files alone: a pipeline folder of small hand-made records (a scene, a
course's site and scene, drives, tables, a training log) becomes a page with every figure, with
the planner, the world generator and checkpoint loading made to fail if anything called them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from riskmap.eval.artifacts import (
    OFFLINE_SCENE_STEM,
    CourseScene,
    OfflineScene,
    Site,
    course_scene_stem,
    read_record,
    site_stem,
)
from riskmap.eval.course import Course
from riskmap.eval.nav_results import NavigationResult, result_filename, write_result
from riskmap.eval.safety import Intervention

N = 8
"""Cells a side of the hand-made maps."""


def _scene(run: str, members: int = 3) -> OfflineScene:
    rng = np.random.default_rng(0)
    plan = np.stack([np.linspace(0.5, 3.5, 5), np.linspace(0.5, 2.0, 5)], axis=1)  # [T, 2] [m]
    return OfflineScene(
        run=run,
        sample_id="w1-r0-t0",
        size_m=(4.0, 4.0),
        resolution_m=0.5,
        layers={k: rng.uniform(0, 1, (N, N)) for k in ("height_high", "diff", "terrain")},
        expert_xy=plan + 0.1,
        truth_cost=rng.uniform(0, 3, (N, N)),
        truth_terrain=np.zeros((N, N), dtype=np.uint8),
        baselines={"occupancy": (np.zeros((N, N)), plan), "oracle": (np.ones((N, N)), plan)},
        nus=(-0.9, 0.0, 0.9),
        costmaps=rng.uniform(0, 2, (3, N, N)),
        plans=np.stack([plan] * 3),
        members=rng.uniform(0, 2, (members, N, N)),
        sweep_nus=np.array([-0.9, 0.0, 0.9]),
        sweep_means=np.array([0.5, 1.0, 1.5]),
        sweep_samples=2,
        terrain_names={0: "dirt"},
        novel_class=5,
        config={"mppi": {"num_samples": 16}},
    )


def _drive(method: str, nu: float, y: float) -> NavigationResult:
    """A drive of course 1 along y = const from x = 0 to 20 m, one intervention at x = 10."""
    x = np.linspace(0.0, 20.0, 21)
    states = np.stack([x, np.full_like(x, y), np.zeros_like(x), np.ones_like(x), 0 * x], axis=1)
    course = Course(
        world_seed=1,
        start=np.array([0.0, 0.0]),
        start_yaw=0.0,
        waypoints=np.array([[20.0, 0.0]]),
        routes=(),
        mix={},
    )
    hit = Intervention("obstacle", (10.0, y), 1.0, 0, "rock", True, (9.0, y), (12.0, y))
    return NavigationResult(
        method=method,
        nu=nu,
        course=course,
        completed=True,
        interventions=[hit],
        waypoints_reached=1,
        autonomous_distance_m=20.0,
        autonomous_time_s=20.0,
        tall_grass_distance_m=1.0,
        hidden_risk_distance_m=0.5,
        true_cost_integral=3.0,
        min_lethal_distance_m=2.0,
        teleop_distance_m=3.0,
        wall_s=1.0,
        stage_wall_s={"mppi": 0.5},
        times=x.copy(),
        states=states,
        segments=(x > 10).astype(np.int32),
        settings={"preset": "tiny", "config": {"threads": 1}, "model": "linear"},
    )


def _folder(root: Path) -> list[str]:
    """Write the hand-made pipeline folder; returns the drives' file names in Table III order."""
    run = root / "runs" / "linear"
    run.mkdir(parents=True)
    log = [
        {"epoch": e, "mismatch": 1 / e, "validation_mhd_m": 2.0, "ms_per_sample": 5} for e in (1, 2)
    ]
    (run / "log.jsonl").write_text("".join(json.dumps(x) + "\n" for x in log))
    _scene("linear").save(run / OFFLINE_SCENE_STEM)
    nav = root / "navigation"
    nav.mkdir()
    names = []
    for method, nu, y in (("zero", 0.0, 5.0), ("learned", 0.0, 0.0)):
        write_result(_drive(method, nu, y), nav / result_filename(method, nu, 1))
        names.append(result_filename(method, nu, 1))
    classes = np.zeros((40, 40), dtype=np.uint8)
    classes[:, 20:] = 3
    hazards = np.zeros((40, 40), dtype=bool)
    hazards[20, 20] = True
    Site(classes, hazards, (-5.0, 35.0, -20.0, 20.0), ("dirt", "trail"), 1).save(site_stem(nav, 1))
    CourseScene(
        world_seed=1,
        centre=(10.0, 0.0),
        drives=tuple(names),
        reference=1,
        extent=(0.0, 20.0, -10.0, 10.0),
        features=np.zeros((2, N, N), np.float32),
        feature_names=("a", "b"),
        costmaps=np.stack([np.zeros((N, N)), np.eye(N)]).astype(np.float32),
    ).save(course_scene_stem(nav, 1))
    tables = root / "tables"
    tables.mkdir()
    row = {"method": "linear", "mean_m": 1.5, "ci95_m": [1.0, 2.0], "samples": 4}
    (tables / "table.json").write_text(json.dumps({"table_1": {"rows": [row]}}))
    (tables / "table.md").write_text("| Method | MHD |\n")
    return names


@pytest.fixture
def no_compute(monkeypatch: pytest.MonkeyPatch) -> None:
    """The planner, the world generator and checkpoint loading raise if called."""
    import riskmap.costmaps.costmapper as costmapper
    from riskmap.mppi import MPPI
    from riskmap.sim.world import World

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the report computed")

    monkeypatch.setattr(MPPI, "solve", refuse)
    monkeypatch.setattr(World, "generate", refuse)
    monkeypatch.setattr(costmapper, "load_learned", refuse)


def test_a_report_is_drawn_from_hand_made_files(tmp_path: Path, no_compute: None) -> None:
    from riskmap.report.html import write_report

    _folder(tmp_path)
    page = write_report(tmp_path).read_text()
    out = tmp_path / "report"
    figures = (
        "table1.png",
        "training.png",
        "scene.png",
        "cvar_sweep.png",
        "member_spread_linear.png",
        "navigation_scene.png",
        "navigation_course1.png",
    )
    for figure in figures:
        assert (out / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", figure
        assert f'src="{figure}"' in page
    assert "Table III" in page and "No training split" in page
    assert "<h2>Costmaps by risk level (one test scene)</h2>" in page


def test_the_scene_of_other_drives_is_not_drawn(tmp_path: Path, no_compute: None) -> None:
    """A course scene naming a drive that is not in the folder is left out (a stale scene)."""
    from riskmap.report.html import write_report

    names = _folder(tmp_path)
    (tmp_path / "navigation" / names[0]).unlink()
    page = write_report(tmp_path).read_text()
    assert 'src="navigation_scene.png"' not in page
    assert 'src="navigation_course1.png"' in page


def test_missing_records_say_which_stage_writes_them(tmp_path: Path, no_compute: None) -> None:
    from riskmap.report.html import write_report

    _folder(tmp_path)
    for path in [*(tmp_path / "navigation").glob("site_*"), *(tmp_path / "runs").rglob("scene.*")]:
        path.unlink()
    page = write_report(tmp_path).read_text()
    assert "riskmap evaluate --run RUN</code> writes one" in page
    assert "no site (rerun <code>riskmap navigate</code>)" in page


def test_plot_scene_needs_one_costmap_per_drive(tmp_path: Path) -> None:
    from riskmap.report.navigation import plot_scene

    _folder(tmp_path)
    site = Site.load(site_stem(tmp_path / "navigation", 1))
    scene = CourseScene.load(course_scene_stem(tmp_path / "navigation", 1))
    with pytest.raises(ValueError, match="one costmap per result: 1 results, 2 costmaps"):
        plot_scene(site, [_drive("zero", 0.0, 1.0)], scene, tmp_path / "x.png")


def test_records_round_trip_and_refuse_another_kind(tmp_path: Path) -> None:
    scene = _scene("resnet", members=1)
    scene.save(tmp_path / "scene")
    back = OfflineScene.load(tmp_path / "scene")
    assert back.nus == (-0.9, 0.0, 0.9) and back.terrain_names == {0: "dirt"}
    np.testing.assert_array_equal(back.costmaps, scene.costmaps)
    np.testing.assert_array_equal(back.baselines["oracle"][1], scene.baselines["oracle"][1])
    assert back.config == {"mppi": {"num_samples": 16}}
    with pytest.raises(ValueError, match="is not a site record"):
        Site.load(tmp_path / "scene")
    with pytest.raises(ValueError, match="cannot read the site record"):
        Site.load(tmp_path / "nowhere")
    arrays, meta = read_record(tmp_path / "scene", "offline_scene")
    assert meta["run"] == "resnet" and arrays["members"].shape == (1, N, N)
