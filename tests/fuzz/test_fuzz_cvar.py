"""cvar on any members and nu: within [min, max] of the members and monotone in nu, or a clear
ValueError (nu outside [-1, 1], non-finite members, no member)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from riskmap.costmaps.cvar import cvar

member = st.one_of(
    st.floats(-1e6, 1e6),
    st.sampled_from([0.0, -0.0, 1e300, -1e300, 5e-324]),
    st.floats(allow_nan=True, allow_infinity=True, width=32),
)
members = hnp.arrays(
    dtype=st.sampled_from([np.float32, np.float64]),
    shape=hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=6),
    elements=member,
)
nu = st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1.0, 0.0, 1.0]), st.floats(allow_nan=True))


def _as(x: np.ndarray, library: str) -> np.ndarray | torch.Tensor:
    return torch.from_numpy(x) if library == "torch" else x


@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")  # 1e300 -> f32
@given(costmaps=members, nu_a=nu, nu_b=nu, library=st.sampled_from(["numpy", "torch"]))
@example(np.array([1.0, np.inf]), -1.0, 0.0, "numpy")  # 0 * inf was NaN: now refused
@example(np.array([5e-324, 5e-324]), 0.0, -1.0, "numpy")  # the mean of subnormals rounds to 0
def test_cvar_is_bounded_and_monotone_or_refused(
    costmaps: np.ndarray, nu_a: float, nu_b: float, library: str
) -> None:
    ordered = not (math.isnan(nu_a) or math.isnan(nu_b))
    lo_nu, hi_nu = sorted((nu_a, nu_b)) if ordered else (nu_a, nu_b)
    try:
        low = np.asarray(cvar(_as(costmaps, library), lo_nu), dtype=np.float64)
        high = np.asarray(cvar(_as(costmaps, library), hi_nu), dtype=np.float64)
    except ValueError as error:
        message = str(error)
        bad_nu = not all(isinstance(v, float) and -1.0 <= v <= 1.0 for v in (nu_a, nu_b))
        empty = costmaps.ndim < 1 or costmaps.shape[0] < 1
        nonfinite = not np.isfinite(costmaps).all()
        assert bad_nu or empty or nonfinite, message
        assert ("nu" in message) or ("costmaps" in message), message
        return
    assert np.isfinite(costmaps).all() and costmaps.shape[0] >= 1
    c = costmaps.astype(np.float64)
    scale = np.abs(c).max(axis=0) if c.size else 0.0
    relative = 1e-6 if costmaps.dtype == np.float32 else 1e-12
    tol = relative * scale + 1e-300  # weights times subnormal members round to 0
    assert low.shape == costmaps.shape[1:]
    assert np.all(low >= c.min(axis=0) - tol) and np.all(low <= c.max(axis=0) + tol)
    assert np.all(high >= c.min(axis=0) - tol) and np.all(high <= c.max(axis=0) + tol)
    assert np.all(low <= high + tol), "CVaR must not decrease with nu"
