"""`riskmap bench mppi` times the paper's irl solve, like for like with pytorch-mppi."""

from __future__ import annotations

import dataclasses

from riskmap.bench.mppi import paper_irl_config
from riskmap.mppi import MPPIConfig


def test_the_paper_solve_is_the_irl_preset_without_the_route_guide() -> None:
    paper, preset = paper_irl_config(), MPPIConfig.irl()
    assert preset.route_guide and not paper.route_guide
    assert dataclasses.replace(paper, route_guide=True) == preset
    assert (paper.num_samples, paper.horizon, paper.iterations) == (2048, 75, 10)
