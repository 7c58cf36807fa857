"""The uncertainty metrics against values worked out by hand on 4 x 4 maps."""

import math

import numpy as np
import pytest

from riskmap.eval.uncertainty import (
    cvar_reshape,
    interior_mask,
    member_summary,
    spread_by_class,
    spread_error_spearman,
    spread_novel_over_familiar,
)

NOVEL = 15


def test_interior_leaves_out_the_border() -> None:
    mask = interior_mask((4, 4), border=1)
    assert mask.sum() == 4 and mask[1:3, 1:3].all()
    assert interior_mask((4, 4), border=2).sum() == 0
    with pytest.raises(ValueError, match="border"):
        interior_mask((4, 4), border=-1)


def test_spread_novel_over_familiar_by_hand() -> None:
    std = np.full((1, 4, 4), 2.0)
    terrain = np.zeros((1, 4, 4), dtype=np.uint8)
    terrain[0, 1, 2] = terrain[0, 3, 0] = NOVEL
    std[0, 1, 2], std[0, 3, 0] = 4.0, 6.0
    # novel mean 5, familiar mean 2
    assert spread_novel_over_familiar(std, terrain, NOVEL, border=0) == pytest.approx(2.5)
    # border 1: only (1, 2) of the novel cells is interior; the other three cells are 2
    assert spread_novel_over_familiar(std, terrain, NOVEL, border=1) == pytest.approx(2.0)
    assert spread_novel_over_familiar(std, np.zeros_like(terrain), NOVEL, border=0) is None


def test_spread_by_class_by_hand() -> None:
    std = np.full((4, 4), 1.0)
    terrain = np.zeros((4, 4), dtype=np.uint8)
    terrain[1, 1] = terrain[1, 2] = NOVEL
    std[1, 1], std[1, 2] = 3.0, 5.0
    std[2, 2] = 2.0  # a class-0 interior cell: class 0 interior mean (1 + 2) / 2
    std[0, 0] = 100.0  # border: never read at border 1
    assert spread_by_class(std, terrain, border=1) == {0: (1.5, 2), NOVEL: (4.0, 2)}
    # border 0: class 0 is 14 cells: 100, 2 and twelve at 1
    expected = ((12 * 1.0 + 100 + 2) / 14, 14)
    assert spread_by_class(std, terrain, border=0)[0] == pytest.approx(expected)
    # samples pooled: [N, nx, ny]; class 0 interior 1, 2, 2, 4; rubble 3, 5, 6, 10
    both = spread_by_class(np.stack([std, 2 * std]), np.stack([terrain, terrain]), border=1)
    assert both == {0: (9.0 / 4, 4), NOVEL: (24.0 / 4, 4)}
    with pytest.raises(ValueError, match="std and terrain"):
        spread_by_class(std, terrain[:3])


def test_spread_error_spearman_by_hand() -> None:
    rng = np.random.default_rng(0)
    truth, mean, std = (rng.uniform(0, 50, (1, 4, 4)) for _ in range(3))  # border: noise
    truth[0, 1:3, 1:3] = [[1.0, 2.0], [3.0, 4.0]]
    mean[0, 1:3, 1:3] = [[1.0, 3.0], [2.0, 4.0]]  # rank errors 0, 1, 1, 0 (of 4)
    std[0, 1:3, 1:3] = [[0.1, 0.5], [0.2, 0.3]]  # ranks 1, 4, 2, 3
    # ranks of the error, ties averaged: 1.5, 3.5, 3.5, 1.5; Pearson of the ranks:
    # cov = (-1.5)(-1) + (1.5)(1) + (-0.5)(1) + (0.5)(-1) = 2, var 5 and 4: 2 / sqrt(20)
    got = spread_error_spearman(std, mean, truth, border=1)
    assert got == pytest.approx(1.0 / math.sqrt(5.0))
    # a constant rank error (the mean ranks as the truth does) leaves it undefined
    assert spread_error_spearman(std, truth, truth, border=1) is None


def test_cvar_reshape_by_hand() -> None:
    truth = np.arange(16, dtype=np.float64).reshape(1, 4, 4)  # 0 .. 15
    lethal = np.zeros((1, 4, 4), dtype=bool)
    lethal[0, 3, 2:] = True  # cells 14 and 15 are lethal: 14 cells remain
    truth[lethal] = 10.0
    gap = np.full((1, 4, 4), 7.0)
    gap[0, 3, 2:] = 100.0  # lethal: left out
    flat = gap.reshape(-1)
    flat[[13, 12, 11]] = [3.0, 3.0, 6.0]  # top round(0.2 * 14) = 3 cells: mean 4
    flat[[0, 1, 2, 3]] = [1.0, 1.0, 2.0, 0.0]  # bottom round(0.3 * 14) = 4 cells: mean 1
    low = np.full((1, 4, 4), -2.0)
    assert cvar_reshape(low + gap, low, truth, lethal, border=0) == pytest.approx(4.0)
    with pytest.raises(ValueError, match="shares"):
        cvar_reshape(low + gap, low, truth, lethal, border=0, top=0.0)


def test_member_summary_by_hand() -> None:
    members = np.array([[[0.0]], [[2.0]], [[4.0]], [[10.0]]])  # E = 4 on a 1 x 1 map
    summary = member_summary(members)
    assert summary["mean"][0, 0] == pytest.approx(4.0)
    assert summary["std"][0, 0] == pytest.approx(math.sqrt((16 + 4 + 0 + 36) / 4))
    # CVaR 0.9 of 4 atoms: the top 0.4 atoms = the max; CVaR -0.9 the min
    assert summary["high"][0, 0] == pytest.approx(10.0)
    assert summary["low"][0, 0] == pytest.approx(0.0)


@pytest.mark.parametrize("with_terrain", [True, False])
def test_the_member_spread_figure_is_written(tmp_path, with_terrain: bool) -> None:
    from riskmap.report.uncertainty import plot_member_spread

    rng = np.random.default_rng(0)
    terrain = np.zeros((30, 30), dtype=np.uint8)
    terrain[10:20, 10:20] = NOVEL
    terrain[:, :3] = 255
    out = plot_member_spread(
        rng.normal(size=(4, 30, 30)),
        rng.uniform(0, 3, (30, 30)),
        terrain if with_terrain else None,
        tmp_path / "spread.png",
        resolution_m=0.5,
        title="test",
    )
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
