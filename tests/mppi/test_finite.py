"""The solver's finiteness check: the same answer through NumPy as through torch."""

import numpy as np
import pytest
import torch

from riskmap.mppi.finite import all_finite


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize(
    "make",
    [
        lambda a: a,  # NumPy float64
        lambda a: a.astype(np.float32),
        lambda a: torch.from_numpy(a),
        lambda a: torch.from_numpy(a).to(torch.float16),  # not a NumPy float: torch's check
        lambda a: torch.from_numpy(a).requires_grad_(),  # detached, not refused
        lambda a: torch.from_numpy(a)[:, ::2],  # a strided view
    ],
)
def test_all_finite_finds_one_nan_or_inf_in_any_layout(make, bad: float) -> None:  # type: ignore[no-untyped-def]
    clean = np.arange(12.0).reshape(3, 4)
    dirty = clean.copy()
    dirty[2, 2] = bad  # column 2 survives the [:, ::2] view
    assert all_finite(make(clean))
    assert not all_finite(make(dirty))
