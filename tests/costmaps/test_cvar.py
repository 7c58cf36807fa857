"""CVaR: closed-form values and its invariants over parametrized ensembles."""

import numpy as np
import pytest
import torch

from riskmap.costmaps.cvar import cvar, tail_weights


def test_closed_form_values() -> None:
    members = np.array([1.0, 2.0, 3.0, 4.0])  # E = 4
    assert cvar(members, 0.0) == pytest.approx(2.5)
    assert cvar(members, 0.5) == pytest.approx(3.5)  # the top half: (3 + 4) / 2
    assert cvar(members, 0.75) == pytest.approx(4.0)  # mass 1 atom: the max
    assert cvar(members, 0.625) == pytest.approx((4.0 + 0.5 * 3.0) / 1.5)
    assert cvar(members, -0.5) == pytest.approx(1.5)
    assert cvar(members, 1.0) == 4.0 and cvar(members, -1.0) == 1.0


@pytest.mark.parametrize("E", [1, 2, 5, 16])
@pytest.mark.parametrize("seed", [0, 1])
def test_invariants(E: int, seed: int) -> None:
    costmaps = torch.from_numpy(np.random.default_rng(seed).normal(size=(E, 7, 9)))
    nus = np.linspace(-1.0, 1.0, 41)
    values = torch.stack([cvar(costmaps, float(nu)) for nu in nus])  # [41, 7, 9]
    assert torch.all(values[1:] - values[:-1] >= -1e-12), "CVaR must not decrease with nu"
    torch.testing.assert_close(values[20], costmaps.mean(0))
    torch.testing.assert_close(values[-1], costmaps.amax(0))
    torch.testing.assert_close(values[0], costmaps.amin(0))
    assert torch.all(values <= costmaps.amax(0) + 1e-12)
    assert torch.all(values >= costmaps.amin(0) - 1e-12)
    for nu in nus:
        np.testing.assert_allclose(tail_weights(E, float(nu)).sum(), 1.0)


@pytest.mark.parametrize("nu", [1.01, -1.5, float("nan"), float("inf"), "0.5"])
def test_nu_outside_the_range_is_refused(nu) -> None:
    with pytest.raises(ValueError, match=r"nu .* in \[-1, 1\]"):
        cvar(np.zeros((4, 2, 2)), nu)


@pytest.mark.parametrize("nu", [True, False, np.bool_(True)])
def test_a_bool_nu_is_refused_not_taken_as_one(nu) -> None:
    with pytest.raises(ValueError, match=r"nu .* in \[-1, 1\]"):
        cvar(np.array([1.0, 2.0, 3.0, 4.0]), nu)


@pytest.mark.parametrize("nu", [np.float32(0.5), np.float64(0.5), np.float16(0.5)])
def test_numpy_scalar_nu_is_accepted(nu) -> None:
    assert cvar(np.array([1.0, 2.0, 3.0, 4.0]), nu) == pytest.approx(3.5)
    np.testing.assert_allclose(tail_weights(4, nu), [0.0, 0.0, 0.5, 0.5])
    assert cvar(np.array([1.0, 2.0, 3.0, 4.0]), np.int64(1)) == 4.0


def test_a_list_is_read_as_an_array_or_refused_clearly() -> None:
    value = cvar([[1.0, 2.0], [3.0, 6.0]], 0.0)  # E = 2 members of 2 cells
    assert isinstance(value, np.ndarray)
    np.testing.assert_allclose(value, [2.0, 4.0])
    with pytest.raises(ValueError, match="rectangular nesting of numbers"):
        cvar([[1.0, 2.0], [3.0]], 0.0)
    with pytest.raises(ValueError, match="costmaps must be a torch tensor, a NumPy array"):
        cvar("1 2 3", 0.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("nu", [0.9, 0.95, 0.5, 0.3, -0.4, -0.9, 1.0, -1.0, 0.0])
@pytest.mark.parametrize("layout", ["contiguous", "channels_last", "float64"])
def test_the_partial_selection_gives_the_sorted_tensors_bits(nu, layout) -> None:
    # Without a gradient cvar's torch path selects only the tail (topk); it must equal the dot
    # product of the weights with the fully sorted members, bit for bit (ties and zeros
    # included). With one it sorts, so the gradient goes where it went before.
    from riskmap.costmaps.cvar import tail_weights

    g = torch.Generator().manual_seed(5)
    x = torch.rand(1, 16, 20, 30, generator=g) - 0.5
    x[:, :, :5] = 0.25  # ties across members
    x[:, :, 5, :] = 0.0
    if layout == "channels_last":
        x = x.contiguous(memory_format=torch.channels_last)
    if layout == "float64":
        x = x.double()
    members = x[0]
    w = torch.as_tensor(tail_weights(16, nu), dtype=x.dtype)
    expected = torch.tensordot(w, torch.sort(members, dim=0).values, dims=1)
    got = cvar(members, nu)
    assert torch.equal(got.view(-1), expected.view(-1))
    assert torch.equal(torch.signbit(got), torch.signbit(expected))
    weights = torch.arange(600.0, dtype=x.dtype).reshape(20, 30)
    tracked = members.clone().requires_grad_(True)
    (cvar(tracked, nu) * weights).sum().backward()
    reference = members.clone().requires_grad_(True)
    (torch.tensordot(w, torch.sort(reference, dim=0).values, dims=1) * weights).sum().backward()
    assert tracked.grad is not None and torch.equal(tracked.grad, reference.grad)
