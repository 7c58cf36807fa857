"""The torch backend's pieces against closed forms and the reference model, in float64."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from riskmap.mppi import MPPIConfig, NoiseConfig
from riskmap.mppi.model import rollout
from riskmap.mppi.noise import ALPHA, DRIVE, INIT, noise_coefficients
from riskmap.mppi.scratch import Scratch
from riskmap.mppi.torch_backend import (
    cumsum_dim0,
    cumsum_rows,
    noise_filter,
    padded_costmap,
    rollout_time_major,
    speed_response,
)
from riskmap.mppi.weights import temperature_for_ess


def test_noise_filter_by_hand() -> None:
    """alpha 0.5, init 2, drive 1, T 3: F[t, 0] = 2 * 0.5^(t+1), F[t, 1+s] = 0.5^(t-s), s <= t."""
    coefficients = np.zeros((4, 2))
    coefficients[INIT], coefficients[DRIVE], coefficients[ALPHA] = 2.0, 1.0, 0.5
    F = noise_filter(coefficients, 3)
    expected = np.array(
        [[1.0, 1.0, 0.0, 0.0], [0.5, 0.5, 1.0, 0.0], [0.25, 0.25, 0.5, 1.0]]
    )  # [T, T + 1]
    np.testing.assert_array_equal(F[0], expected)
    np.testing.assert_array_equal(F[1], expected)


@pytest.mark.parametrize("kind", ["ou", "gaussian"])
def test_noise_filter_equals_the_recursion(kind: str) -> None:
    T = 12
    coefficients = noise_coefficients(NoiseConfig(kind=kind, sigma=(1.0, 0.3)), T)
    n = np.random.default_rng(0).normal(size=(2, T + 1))
    dz = coefficients[INIT] * n[:, 0]
    for t in range(T):
        dz = coefficients[ALPHA] * dz + coefficients[DRIVE] * n[:, t + 1]
        got = np.einsum("cm,cm->c", noise_filter(coefficients, T)[:, t], n)
        np.testing.assert_allclose(got, dz, rtol=1e-12, atol=1e-15)


def test_speed_response_by_hand() -> None:
    """K_v dt = 0.1: A = 1 - 0.1 + 0.005 = 0.905, the step keeps 1 - A = 0.095 of the target."""
    G, P = speed_response(MPPIConfig().model, 0.1, 2)
    np.testing.assert_allclose(P, [0.905, 0.905**2], rtol=1e-14)
    np.testing.assert_allclose(G, [[0.095, 0.0], [0.905 * 0.095, 0.095]], rtol=1e-14)


def test_padded_costmap_by_hand() -> None:
    costmap = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])
    padded = padded_costmap(costmap, torch.tensor([9.0])).reshape(4, 4)
    expected = torch.full((4, 4), 9.0)
    expected[1:3, 1:3] = costmap[0]
    assert torch.equal(padded, expected)


@pytest.mark.parametrize("cumsum", [cumsum_rows, cumsum_dim0])
def test_cumulative_sums(cumsum) -> None:
    increments = torch.tensor([[[1.0, 2.0]], [[3.0, -1.0]], [[0.5, 0.5]]])  # [T 3, B 1, K 2]
    out = torch.empty_like(increments)
    cumsum(increments, out)
    assert torch.equal(out, torch.tensor([[[1.0, 2.0]], [[4.0, 1.0]], [[4.5, 1.5]]]))


def test_time_major_rollout_equals_the_reference_model() -> None:
    config = MPPIConfig.tiny().with_(dtype="float64")
    model, T, B, K = config.model, config.horizon, 2, 5
    gen = torch.Generator().manual_seed(0)
    x0 = torch.tensor([[0.0, 1.0, 0.3, 4.0, 0.1], [2.0, -1.0, -2.0, 9.0, -0.3]])
    x0 = x0.to(torch.float64)
    lo = torch.tensor(model.u_min, dtype=torch.float64)
    hi = torch.tensor(model.u_max, dtype=torch.float64)
    controls = lo + (hi - lo) * torch.rand(B, K, T, 2, generator=gen, dtype=torch.float64)
    expected = rollout(x0[:, None, :].expand(B, K, 5), controls, config.dt, model)  # [B, K, T, 5]
    G, P = speed_response(model, config.dt, T)
    speed = (torch.from_numpy(G), torch.from_numpy(P)[:, None, None])
    for cumsum in (cumsum_rows, cumsum_dim0):
        out = torch.empty(5, T + 1, B, K, dtype=torch.float64)
        rollout_time_major(
            x0, controls.permute(3, 2, 0, 1), config.dt, model, speed, cumsum, out, Scratch()
        )
        np.testing.assert_allclose(out[:, 1:].permute(2, 3, 1, 0), expected, rtol=0, atol=1e-10)
        assert torch.equal(out[:, 0], x0.T[:, :, None].expand(5, B, K))


def test_temperature_search_width_does_not_change_lambda() -> None:
    costs = torch.rand(3, 500, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    costs = costs * torch.tensor([[1.0], [50.0], [0.0]], dtype=torch.float64)  # last: all equal
    lambdas = [temperature_for_ess(costs, 40.0, 7.0, bits) for bits in (1, 2, 3, 5)]
    for lam in lambdas[1:]:
        np.testing.assert_allclose(lam, lambdas[0], rtol=1e-9)
    assert float(lambdas[0][2]) == 7.0
    with pytest.raises(ValueError, match="bits_per_round must divide"):
        temperature_for_ess(costs, 40.0, 7.0, 4)


def test_scratch_reuses_a_name_until_its_shape_changes() -> None:
    scratch = Scratch()
    a = scratch.get("a", (2, 3), torch.float32)
    assert scratch.get("a", (2, 3), torch.float32).data_ptr() == a.data_ptr()
    assert scratch.get("a", (3, 3), torch.float32).shape == (3, 3)
    assert scratch.get("a", (3, 3), torch.float64).dtype == torch.float64
