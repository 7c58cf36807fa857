"""How informative a split is: chord/path ratio, decisions, headroom (hand-made windows)."""

import json
from pathlib import Path

import numpy as np
import pytest

from riskmap.cli import main
from riskmap.costmaps.costmapper import OracleCostmapper, ZeroCostmapper
from riskmap.data.dataset import DrivingDataset
from riskmap.eval import informativeness as inf
from riskmap.eval.observable import ObservableOracleCostmapper
from riskmap.eval.offline import evaluate
from riskmap.eval.statistics import bootstrap_ci
from riskmap.grid import GridSpec
from riskmap.sim.expert import ExpertConfig

GRID = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(80, 80))  # 40 m x 40 m
CENTRES = GRID.cell_centers()
PATCH_COST = 4.0


def _patch_cost() -> np.ndarray:
    """Cost 0 with a costly patch x in [10, 20] m, y in [17, 23] m across the line y = 20."""
    cost = np.zeros(GRID.shape)
    x, y = CENTRES[..., 0], CENTRES[..., 1]
    cost[(x >= 10) & (x <= 20) & (np.abs(y - 20) <= 3)] = PATCH_COST
    return cost


def _path(points: list[tuple[float, float]], n: int = 75) -> np.ndarray:
    """A window [n, 5] along the polyline through points (yaw, v, delta zero)."""
    xy = np.asarray(points, dtype=np.float64)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    out = np.zeros((n, 5))
    out[:, 0] = np.interp(t, s, xy[:, 0])
    out[:, 1] = np.interp(t, s, xy[:, 1])
    return out


def test_chord_path_ratio_of_hand_made_paths() -> None:
    assert inf.chord_path_ratio(_path([(0, 0), (30, 0)])) == pytest.approx(1.0)
    # (0, 0) -> (3, 4) -> (6, 0): chord 6 m, path 5 + 5 m
    assert inf.chord_path_ratio(np.array([[0, 0], [3, 4], [6, 0]])) == pytest.approx(0.6)
    assert inf.chord_path_ratio(np.zeros((5, 2))) == 1.0  # standing still


def test_path_mean_cost_is_the_arc_length_mean() -> None:
    # along y = 20 from x = 5 to x = 25: 10 of its 20 m lie on the patch (cost 4)
    mean = inf.path_mean_cost(np.array([[5.0, 20.0], [25.0, 20.0]]), _patch_cost(), GRID)
    assert mean == pytest.approx(2.0, abs=0.05)
    assert np.isnan(inf.path_mean_cost(np.array([[-5.0, -5.0], [-1.0, -1.0]]), _patch_cost(), GRID))


def test_a_straight_window_holds_no_decision() -> None:
    straight = _path([(2, 20), (30, 20)])  # crosses the patch, but there was no choice made
    assert not inf.holds_decision(straight, _patch_cost(), GRID)
    measures = inf.window_measures(
        [{"expert": straight, "grid": GRID, "truth_cost": _patch_cost()}]
    )
    assert measures["decision"].tolist() == [0.0]


def test_a_detour_around_a_costly_patch_holds_a_decision() -> None:
    detour = _path([(2, 20), (8, 27), (22, 27), (30, 20)])  # around the patch, 7 m off the chord
    assert inf.max_offset_from_chord(detour) == pytest.approx(7.0, abs=0.01)
    assert inf.holds_decision(detour, _patch_cost(), GRID)
    measures = inf.window_measures([{"expert": detour, "grid": GRID, "truth_cost": _patch_cost()}])
    assert measures["decision"].tolist() == [1.0]
    # the same detour where the ground costs the same everywhere is a wiggle, not a decision
    assert not inf.holds_decision(detour, np.zeros(GRID.shape), GRID)


def test_bad_decision_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="corridor_m"):
        inf.holds_decision(_path([(0, 0), (1, 1)]), _patch_cost(), GRID, corridor_m=0.0)
    with pytest.raises(ValueError, match="path"):
        inf.chord_path_ratio(np.zeros((3, 1)))


def test_headroom_ratio_and_its_paired_interval() -> None:
    zero = np.array([2.0, 2.2, 1.8, 2.0])
    oracle = np.array([1.0, 1.1, 0.9, 1.0])
    h = inf.headroom(zero, oracle)
    assert h["ratio"] == pytest.approx(2.0)
    assert h["ratio_ci95"][0] <= 2.0 <= h["ratio_ci95"][1]
    assert h["zero_mhd_m"]["ci95"][0] <= 2.0 <= h["zero_mhd_m"]["ci95"][1]
    with pytest.raises(ValueError, match="mhd_zero"):
        inf.headroom(zero, oracle[:2])


def test_headroom_by_source_resamples_runs_and_lists_them() -> None:
    # run a: zero 2, oracle 1 (twice); run b: zero 1, oracle 1 (twice). Pooled: 1.5 / 1 = 1.5,
    # zero - oracle 0.5. Resampling the two runs: ratios 2 (a, a), 1.5 and 1 (b, b).
    zero = np.array([2.0, 2.0, 1.0, 1.0])
    oracle = np.ones(4)
    h = inf.headroom(zero, oracle, ["a", "a", "b", "b"])
    assert h["sources"] == 2 and h["ratio"] == pytest.approx(1.5)
    assert h["ratio_ci95_by_source"] == pytest.approx([1.0, 2.0])
    assert h["difference_m"]["mean"] == pytest.approx(0.5)
    assert h["difference_m"]["ci95_by_source"] == pytest.approx([0.0, 1.0])
    assert [(s["source"], s["n"], s["zero_mhd_m"]) for s in h["per_source"]] == [
        ("a", 2, 2.0),
        ("b", 2, 1.0),
    ]
    assert "sources" not in inf.headroom(zero, oracle)
    with pytest.raises(ValueError, match="sources"):
        inf.headroom(zero, oracle, ["a"])


def test_bootstrap_interval_covers_the_mean_and_shrinks_with_n() -> None:
    rng = np.random.default_rng(0)
    small, large = rng.normal(1.0, 1.0, 20), rng.normal(1.0, 1.0, 500)
    lo_s, hi_s = bootstrap_ci(small)
    lo_l, hi_l = bootstrap_ci(large)
    assert lo_s <= small.mean() <= hi_s and lo_l <= large.mean() <= hi_l
    assert hi_l - lo_l < hi_s - lo_s


def test_stats_reports_informativeness_on_a_tiny_split(tiny, tmp_path: Path, capsys) -> None:
    out = tmp_path / "stats.json"
    figure = tmp_path / "difficulty.png"
    assert main(["dataset", "stats", str(tiny.test), "--out", str(figure), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "chord/path" in printed and "decisions" in printed and "headroom" in printed
    stats = json.loads(out.read_text())
    assert stats["samples"] > 0
    measures = stats["informativeness"]
    windows = measures["windows"]
    assert windows["n"] == stats["samples"]
    q = windows["chord_path_ratio"]["quantiles"]
    assert 0.0 < q["0.05"] <= q["0.5"] <= q["0.95"] <= 1.0
    assert 0.0 <= windows["decision"]["share"] <= 1.0
    # the headroom is the offline evaluation's own numbers, not a second implementation
    data = DrivingDataset(tiny.test, normalize=False, with_truth=True)
    head = measures["headroom"]
    assert head["zero_mhd_m"]["mean"] == pytest.approx(evaluate(ZeroCostmapper(), data).mean)
    assert head["oracle_mhd_m"]["mean"] == pytest.approx(evaluate(OracleCostmapper(), data).mean)
    assert head["ratio"] == pytest.approx(head["zero_mhd_m"]["mean"] / head["oracle_mhd_m"]["mean"])
    # windows are grouped by the run they come from
    runs = {data[i]["source"] for i in range(len(data))}
    assert head["sources"] == len(runs) and sum(s["n"] for s in head["per_source"]) == len(data)
    assert "by run" in printed
    # and the decision windows get their own headroom, over just those windows
    decided = round(windows["decision"]["share"] * windows["decision"]["n"])
    by_decision = measures["headroom_decision_windows"]
    assert (by_decision is None) if decided == 0 else (by_decision["n"] == decided)
    # the observable oracle's headroom over the same windows, and the path's unknown share
    seen = evaluate(ObservableOracleCostmapper(), data).mean
    observable = measures["observable_headroom"]
    assert observable["oracle_mhd_m"]["mean"] == pytest.approx(seen)
    assert observable["ratio"] == pytest.approx(head["zero_mhd_m"]["mean"] / seen)
    assert observable["unknown_cost"] == ExpertConfig().unknown_cost
    assert 0.0 <= windows["unknown_on_path"]["mean"] <= 1.0
    assert "observable" in printed and "unknown on path" in printed


def test_stats_without_headroom_skips_the_solves(tiny, tmp_path: Path) -> None:
    out = tmp_path / "stats.json"
    args = ["dataset", "stats", str(tiny.test), "--out", str(tmp_path / "d.png")]
    assert main([*args, "--no-headroom", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["informativeness"]["headroom"] is None


def test_stats_per_metre_plans_the_headroom_as_a_per_metre_table(tiny, tmp_path: Path) -> None:
    from riskmap.mppi import MPPIConfig

    out = tmp_path / "stats.json"
    args = ["dataset", "stats", str(tiny.test), "--out", str(tmp_path / "d.png")]
    assert main([*args, "--cost_per_metre", "true", "--json", str(out)]) == 0
    head = json.loads(out.read_text())["informativeness"]["headroom"]
    assert head["cost_per_metre"] is True
    data = DrivingDataset(tiny.test, normalize=False, with_truth=True)
    per_metre = MPPIConfig.irl().with_(cost_per_metre=True)
    zero = evaluate(ZeroCostmapper(), data, mppi_config=per_metre).mean
    per_step = evaluate(ZeroCostmapper(), data).mean
    assert zero != pytest.approx(per_step)  # the two planners differ on this split ...
    assert head["zero_mhd_m"]["mean"] == pytest.approx(zero)  # ... and stats used per metre
