"""The sighted expert (``ExpertConfig.sighted``): it routes on the true cost only where its scans
see, on ``unknown_cost`` elsewhere, and replans as it drives."""

import numpy as np
import pytest

from riskmap.grid import GridSpec
from riskmap.sim.expert import ExpertConfig, drive, sighted_cost

GRID = GridSpec.centered(center=(0.0, 0.0), size_m=(100.0, 100.0), resolution=1.0)
CENTRES = GRID.cell_centers()
START = np.array([-40.0, 0.0, 0.0, 3.0, 0.0])
GOAL = np.array([40.0, 0.0])


def test_sighted_cost_keeps_the_truth_where_seen_and_the_prior_elsewhere() -> None:
    cost = np.array([[0.0, 4.0], [0.3, 10.0]])
    known = np.array([[True, False], [True, False]])
    np.testing.assert_array_equal(sighted_cost(cost, known, 1.9), [[0.0, 1.9], [0.3, 1.9]])
    with pytest.raises(ValueError, match=r"known must have the cost's shape \(2, 2\)"):
        sighted_cost(cost, known[:1], 1.9)


def test_config_checks_the_prior_and_the_replan_period() -> None:
    assert ExpertConfig(replan_s=1.0).replan_steps == 10  # dt 0.1 s
    with pytest.raises(ValueError, match="unknown_cost must be a finite number >= 0"):
        ExpertConfig(unknown_cost=-1.0)
    with pytest.raises(ValueError, match=r"replan_s must be a whole number of dt \(0.1 s\)"):
        ExpertConfig(replan_s=0.25)


def test_a_sighted_expert_needs_eyes() -> None:
    cost = np.zeros(GRID.shape)
    lethal = np.zeros(GRID.shape, bool)
    config = ExpertConfig(sighted=True)
    with pytest.raises(ValueError, match="needs observe, got None"):
        drive(GRID, cost, lethal, START, GOAL, config, np.random.default_rng(0))


def _bush_on_the_chord() -> np.ndarray:
    """Cost 0.1 everywhere, a bush (cost 4) over x in [-5, 5], |y| < 8 on the chord y = 0."""
    cost = np.full(GRID.shape, 0.1)
    cost[(np.abs(CENTRES[..., 0]) < 5.0) & (np.abs(CENTRES[..., 1]) < 8.0)] = 4.0
    return cost


def _largest_offset(sight_m: float) -> float:
    """Largest |y| [m] of a sighted expert's drive past the bush when it sees the ground within
    sight_m of itself (a disc), the prior 0.1 (what the open ground costs) elsewhere."""
    cost = _bush_on_the_chord()
    calls: list[int] = []

    def observe(states: list[np.ndarray]) -> np.ndarray | None:
        calls.append(len(states) - 1)
        if (len(states) - 1) % 10:
            return None  # replans once a second
        here = states[-1][:2]
        return np.hypot(*(CENTRES - here).transpose(2, 0, 1)) <= sight_m

    config = ExpertConfig(sighted=True, unknown_cost=0.1, taste_sigma=0.0)
    lethal = np.zeros(GRID.shape, bool)
    run = drive(GRID, cost, lethal, START, GOAL, config, np.random.default_rng(0), observe=observe)
    assert run is not None and run.reached
    assert calls[:3] == [0, 1, 2]  # asked before every step
    return float(np.abs(run.states[:, 1]).max())


def test_the_expert_detours_around_a_bush_it_sees_and_not_around_one_it_does_not() -> None:
    # Seeing 30 m: the 16 m bush is in view before the vehicle reaches it; around it (9 m to a
    # side) costs far less than the 10 m through it at 4 (route cost 0.3 + 4 * 8 / 2.0 per m).
    assert _largest_offset(30.0) > 7.0
    # Seeing 1 m: the bush is seen only from inside it, too late to leave the chord by much (the
    # smoothed route and pure pursuit's 8 m lookahead keep the vehicle within a couple of metres).
    assert _largest_offset(1.0) < 3.0
