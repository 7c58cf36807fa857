"""State visitation: hand-counted cells, invariants, and one IRL gradient step on a toy map."""

import numpy as np
import pytest
import torch

from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.grid import GridSpec
from riskmap.irl.visitation import (
    maxent_costmap_gradient,
    state_visitation,
    torch_state_visitation,
)
from riskmap.mppi import MPPI, MPPIConfig


@pytest.fixture
def grid() -> GridSpec:
    return GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 3))


def test_hand_counted_visitation(grid: GridSpec) -> None:
    # Two samples of three steps; sample 0 weight 0.75, sample 1 weight 0.25.
    xy = torch.tensor(
        [[[[0.5, 0.5], [1.5, 0.5], [1.5, 0.7]], [[3.5, 2.5], [9.0, 9.0], [-0.5, 0.0]]]]
    )
    weights = torch.tensor([[0.75, 0.25]])
    d = state_visitation(xy, grid, weights)
    expected = torch.zeros(1, 4, 3)
    expected[0, 0, 0] = 0.75
    expected[0, 1, 0] = 1.5
    expected[0, 3, 2] = 0.25  # the off-map steps (9, 9) and (-0.5, 0) are dropped
    torch.testing.assert_close(d, expected / expected.sum())


def test_per_metre_visitation_weighs_speed(grid: GridSpec) -> None:
    """A step at 3 m/s covers three times the ground of one at 1 m/s: D = 0.25 / 0.75."""
    states = torch.tensor([[[[0.5, 0.5, 0.0, 1.0], [1.5, 0.5, 0.0, 3.0]]]])  # [1, 1, 2, 4]
    d = state_visitation(states, grid, per_metre=True)
    expected = torch.zeros(1, 4, 3)
    expected[0, 0, 0], expected[0, 1, 0] = 0.25, 0.75
    torch.testing.assert_close(d, expected)
    with pytest.raises(ValueError, match="per_metre"):
        state_visitation(states[..., :2], grid, per_metre=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_visitation_sums_to_one_and_lies_on_visited_cells(grid: GridSpec, seed: int) -> None:
    rng = np.random.default_rng(seed)
    trajectories = torch.from_numpy(rng.uniform(-1.0, 5.0, size=(3, 6, 10, 5)))
    weights = torch.from_numpy(rng.dirichlet(np.ones(6), size=3))
    d = state_visitation(trajectories, grid, weights)
    torch.testing.assert_close(d.sum(dim=(1, 2)), torch.ones(3, dtype=d.dtype))
    assert torch.all(d >= 0)
    expert = trajectories[:, :1]  # one trajectory of weight 1
    d_expert = state_visitation(expert, grid)
    visited = torch.zeros(3, grid.num_cells, dtype=torch.bool)
    flat = grid.flat_index(expert[..., :2]).reshape(3, -1)
    for b in range(3):
        visited[b, flat[b][flat[b] >= 0]] = True
    assert torch.all(d_expert.reshape(3, -1)[~visited] == 0)
    assert torch.all(d_expert.reshape(3, -1)[visited] > 0)


def test_no_step_on_the_map_gives_zero(grid: GridSpec) -> None:
    d = state_visitation(torch.full((1, 2, 3, 2), 100.0), grid)
    assert torch.all(d == 0)


def test_one_gradient_step_lowers_expert_cells_and_raises_learner_cells() -> None:
    """A linear ensemble on a toy map: features one-hot in 'left' and 'right' halves."""
    grid = GridSpec.centered(center=(0.0, 0.0), size_m=(40.0, 40.0), resolution=0.5)
    centres = torch.from_numpy(grid.cell_centers())
    upper = (centres[..., 1] > 0).double()
    features = torch.stack([upper, 1.0 - upper, torch.ones_like(upper)])[None].float()
    torch.manual_seed(0)
    net = build_costmap_net(CostmapNetConfig(kind="linear", members=2), in_channels=3)
    with torch.no_grad():  # the upper half costs 1 per step, the lower half 0
        net.weight[0] = torch.tensor([1.0, 0.0, 0.0])
        net.bias.zero_()
    costmap = net.member(features, 0)  # [1, nx, ny]
    # The expert arcs through the upper half; the learner, on this costmap, stays below it.
    expert = torch.zeros(1, 1, 75, 5)
    x = torch.linspace(-15.0, 15.0, 75)
    expert[0, 0, :, 0], expert[0, 0, :, 1] = x, 6.0 * torch.sin(torch.pi * (x + 15.0) / 30.0)
    solver = MPPI(MPPIConfig.irl().with_(num_samples=512, iterations=3), seed=0)
    x0 = torch.tensor([[-15.0, 0.0, 0.0, 4.0, 0.0]])
    solution = solver.solve(x0, expert[:, 0, -1, :2], costmap.detach(), grid)
    d_learner = state_visitation(solution.samples, grid, solution.weights)
    d_expert = state_visitation(expert, grid)
    gradient = maxent_costmap_gradient(d_expert, d_learner.to(d_expert.dtype))
    optimizer = torch.optim.SGD(net.parameters(), lr=50.0)
    costmap.backward(gradient=gradient)
    optimizer.step()
    after = net.member(features, 0).detach()
    change = (after - costmap.detach())[0]
    expert_only = (d_expert[0] > 0) & (d_learner[0] < 1e-4)
    learner_only = (d_learner[0] > 1e-4) & (d_expert[0] == 0)
    assert expert_only.any() and learner_only.any()
    assert change[expert_only].mean() < 0, "cost must drop where the expert drove"
    assert change[learner_only].mean() > 0, "cost must rise where the learner drove"


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("origin", [(0.0, 0.0), (-3.3, 1.7)])
def test_compiled_visitation_equals_torch_bit_for_bit(
    dtype: torch.dtype, origin: tuple[float, float]
) -> None:
    """The CPU's compiled counts add the same numbers in the same order as index_add_."""
    grid = GridSpec(origin=origin, resolution=0.3, shape=(7, 5))
    rng = np.random.default_rng(4)
    raw = rng.uniform(-2.0, 4.0, size=(3, 9, 5, 40)).astype(np.float64)
    raw[0, 0, 0, 0] = np.nan  # never on the map
    raw[1, 2, 1, 3] = np.inf
    raw[2, :2, :, 5] = 0.3 * 7 + origin[0]  # exactly the high edge: off the map
    states = torch.from_numpy(raw).to(dtype)  # [B, T, 5, K] as MPPI stores it
    trajectories = states.permute(0, 3, 1, 2)  # [B, K, T, 5], strided like solution.samples
    weights = torch.from_numpy(rng.dirichlet(np.ones(40), size=3)).to(dtype)
    fast = state_visitation(trajectories, grid, weights)
    reference = torch_state_visitation(trajectories, grid, weights)
    assert fast.dtype == reference.dtype
    assert torch.equal(fast, reference)
    assert torch.equal(
        state_visitation(trajectories, grid), torch_state_visitation(trajectories, grid)
    )


def test_compiled_visitation_equals_torch_on_mppi_samples() -> None:
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(80, 80))
    solver = MPPI(MPPIConfig.irl().with_(num_samples=256, iterations=2), seed=3)
    x0 = torch.tensor([[5.0, 20.0, 0.0, 4.0, 0.0], [30.0, 10.0, 1.0, 3.0, 0.0]])
    goal = torch.tensor([[35.0, 22.0], [38.0, 37.0]])
    solution = solver.solve(x0, goal, torch.rand(2, 80, 80), grid)
    fast = state_visitation(solution.samples, grid, solution.weights)
    assert torch.equal(fast, torch_state_visitation(solution.samples, grid, solution.weights))
