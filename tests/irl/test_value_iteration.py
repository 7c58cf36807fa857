"""The value-iteration baseline: policy and visitation invariants, and its route."""

import math

import pytest
import torch

from riskmap.irl.value_iteration import MOVES, expected_visitation, soft_value_iteration


@pytest.mark.parametrize("seed", [0, 1])
def test_policy_is_a_distribution_over_allowed_moves(seed: int) -> None:
    torch.manual_seed(seed)
    costmap = torch.rand(9, 7, dtype=torch.float64)
    log_policy = soft_value_iteration(costmap, goal=(8, 6), iterations=30)
    policy = log_policy.exp()
    torch.testing.assert_close(policy.sum(0), torch.ones(9, 7, dtype=torch.float64))
    assert torch.all(policy[0, 0, :] == 0)  # move (-1, -1) from the ix = 0 edge leaves the map
    assert torch.all(policy[MOVES.index((1, 1)), -1, :] == 0)


def test_visitation_sums_to_one_and_starts_at_the_start() -> None:
    costmap = torch.ones(10, 10, dtype=torch.float64)
    log_policy = soft_value_iteration(costmap, goal=(9, 9), iterations=40)
    d = expected_visitation(log_policy, start=(0, 0), goal=(9, 9), steps=30)
    assert float(d.sum()) == pytest.approx(1.0)
    assert torch.all(d >= 0)
    assert d[0, 0] > 0 and d[9, 9] > 0


def test_low_cost_corridor_attracts_the_policy() -> None:
    costmap = torch.full((15, 15), 5.0, dtype=torch.float64)
    costmap[:, 7] = 0.1  # a cheap corridor along ix at iy = 7
    log_policy = soft_value_iteration(costmap, goal=(14, 7), iterations=60)
    d = expected_visitation(log_policy, start=(0, 7), goal=(14, 7), steps=40)
    assert float(d[:, 7].sum()) > 0.9
    assert math.isfinite(float(log_policy[:, 0, 7].logsumexp(0)))
