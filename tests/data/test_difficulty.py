"""Dataset-difficulty quantities against hand-computed values, and the report around them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from riskmap.data import DatasetWriter, dataset_difficulty, difficulty
from riskmap.data.difficulty import integrated_height_change, speeds, yaw_rates
from riskmap.report.dataset import dataset_stats, format_stats, plot_difficulty
from tests.data._synthetic import DT_S, T, make_sample, open_writer, write_split


def _window(yaw: list[float], v: list[float]) -> np.ndarray:
    w = np.zeros((len(yaw), 5))
    w[:, 2], w[:, 3] = yaw, v
    return w


def test_speed_and_yaw_rate_by_hand() -> None:
    w = _window([0.0, 0.1, 0.3, 0.3], [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(speeds(w), [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(yaw_rates(w, 0.1), [1.0, 2.0, 0.0], atol=1e-12)


def test_yaw_rate_unwraps_through_pi() -> None:
    # Turning left through +-pi in steps of 0.1 rad: every rate is +1 rad/s, not -61.8.
    yaw = np.angle(np.exp(1j * (math.pi - 0.2 + 0.1 * np.arange(5))))
    rates = yaw_rates(_window(list(yaw), [1.0] * 5), 0.1)
    np.testing.assert_allclose(rates, 1.0, atol=1e-9)


def test_integrated_height_change_by_hand() -> None:
    assert integrated_height_change(np.array([0.0, 1.0, 0.5, 0.5, 2.0])) == 3.0
    assert integrated_height_change(np.array([7.0])) == 0.0


def test_difficulty_pools_windows_and_skips_missing_heights() -> None:
    a = _window([0.0, 0.2], [1.0, 1.0])
    b = _window([0.0, -0.1, -0.2], [2.0, 2.0, 2.0])
    out = difficulty([(a, np.array([0.0, 1.0])), (b, None)], dt_s=0.1)
    np.testing.assert_array_equal(out["speed"], [1, 1, 2, 2, 2])
    np.testing.assert_allclose(out["yaw_rate"], [2.0, -1.0, -1.0])
    np.testing.assert_array_equal(out["height_change"], [1.0])
    assert (int(out["num_windows"]), int(out["num_windows_without_z"])) == (2, 1)


def test_bad_windows_refused() -> None:
    with pytest.raises(ValueError, match=r"expert must be \[T, 5\]"):
        speeds(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="dt_s must be > 0"):
        yaw_rates(np.zeros((3, 5)), 0.0)
    with pytest.raises(ValueError, match=r"expert_z must be \[T\]"):
        integrated_height_change(np.zeros((2, 2)))


def test_dataset_difficulty_matches_samples(tmp_path: Path) -> None:
    root = tmp_path / "train"
    samples = write_split(root, 3)
    out = dataset_difficulty(root)
    assert out["speed"].shape == (3 * T,) and out["yaw_rate"].shape == (3 * (T - 1),)
    assert float(out["window_s"]) == pytest.approx(T * DT_S)
    z = samples[1].expert_z
    assert z is not None
    assert out["height_change"][1] == pytest.approx(np.abs(np.diff(z)).sum())
    # The synthetic arc's yaw rate is 0.3 cos(0.5 t + i): recovered within the step error.
    assert np.max(np.abs(out["yaw_rate"])) == pytest.approx(0.3, abs=0.02)


def test_stats_counts(tmp_path: Path) -> None:
    root = tmp_path / "train"
    writer: DatasetWriter = open_writer(root)
    for i in range(3):
        writer.write(*make_sample(i, seed=0))
    sample, _ = make_sample(0, seed=1)
    writer.write(type(sample)(**{**sample.__dict__, "sample_id": "other"}))  # no truth
    stats = dataset_stats(root)
    assert (stats["samples"], stats["samples_with_truth"], stats["sources"]) == (4, 3, 2)
    # Source 0: maps at t = 0, 1, 2 s plus a 7.5 s window; source 1: one map, 7.5 s.
    assert stats["driving_time_s"] == pytest.approx(2.0 + 7.5 + 7.5)
    assert stats["grid_shapes"] == [[32, 28]] and stats["has_normalization"] is False
    text = format_stats(stats)
    assert "samples         4 (3 with ground truth)" in text and "17.0 s" in text


def test_difficulty_figure_written(tmp_path: Path) -> None:
    root = tmp_path / "train"
    write_split(root, 4)
    out = plot_difficulty(dataset_difficulty(root), tmp_path / "fig" / "difficulty.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    empty = difficulty([], dt_s=0.1)
    assert plot_difficulty(empty, tmp_path / "empty.png").stat().st_size > 0
    with pytest.raises(ValueError, match="stats lacks 'speed'"):
        plot_difficulty({}, tmp_path / "x.png")
