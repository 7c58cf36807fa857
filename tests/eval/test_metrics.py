"""Modified Hausdorff distance against hand-computed values."""

import numpy as np
import pytest
import torch

from riskmap.metrics import modified_hausdorff


def test_identical_paths_are_zero() -> None:
    path = np.random.default_rng(0).normal(size=(20, 5))
    assert modified_hausdorff(path, path) == 0.0


def test_parallel_lines() -> None:
    a = np.column_stack([np.arange(10.0), np.zeros(10)])
    b = np.column_stack([np.arange(10.0), np.full(10, 3.0)])
    assert modified_hausdorff(a, b) == pytest.approx(3.0)


def test_asymmetric_case_takes_the_larger_mean() -> None:
    a = np.array([[0.0, 0.0]])
    b = np.array([[0.0, 1.0], [0.0, 3.0]])
    # d(a, b) = 1; d(b, a) = (1 + 3) / 2 = 2
    assert modified_hausdorff(a, b) == pytest.approx(2.0)
    assert modified_hausdorff(torch.from_numpy(b), a) == pytest.approx(2.0)


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match=r"a must have shape \[T, 2\+\]"):
        modified_hausdorff(np.zeros(3), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="b holds non-finite"):
        modified_hausdorff(np.zeros((3, 2)), np.full((3, 2), np.nan))
