"""The counter-based normals: the same numbers in both backends, and normally distributed."""

import numba
import numpy as np
import torch
from scipy import stats

from riskmap.mppi.random import (
    NORMAL_CONSTANTS,
    _radius,
    iteration_keys,
    normal_pair,
    normals_torch,
    sample_key,
)


@numba.njit
def _kernel_draws(key, B, K, num_pairs, coef):
    out = np.empty((B, K, 2 * num_pairs), dtype=np.float32)
    for b in range(B):
        for k in range(K):
            sample = sample_key(key, b * K + k)
            for m in range(num_pairs):
                out[b, k, 2 * m], out[b, k, 2 * m + 1] = normal_pair(sample, m, coef)
    return out


def _torch_draws(key: int, B: int, K: int, num_draws: int) -> np.ndarray:
    return normals_torch(key, B, K, num_draws, torch.from_numpy(NORMAL_CONSTANTS)).numpy()


def test_backends_draw_the_same_numbers() -> None:
    key = int(iteration_keys(seed=3, solve_index=0, iterations=1)[0])
    kernel = _kernel_draws(np.uint32(key), 3, 500, 20, NORMAL_CONSTANTS)
    np.testing.assert_array_equal(kernel, _torch_draws(key, 3, 500, 40))


def test_draws_are_standard_normal() -> None:
    key = int(iteration_keys(seed=0, solve_index=0, iterations=1)[0])
    draws = _torch_draws(key, 4, 2048, 76).astype(np.float64)  # 622 592 draws
    flat = draws.ravel()
    assert abs(flat.mean()) < 0.005
    assert abs(flat.var() - 1.0) < 0.01
    assert abs(stats.kurtosis(flat, fisher=False) - 3.0) < 0.05
    assert stats.kstest(flat, "norm").statistic < 0.003
    # Neighbouring draws (the two of a Box-Muller pair; successive steps) are uncorrelated.
    assert abs(np.corrcoef(draws[..., 0::2].ravel(), draws[..., 1::2].ravel())[0, 1]) < 0.01
    assert abs(np.corrcoef(draws[..., 2:-2].ravel(), draws[..., 4:].ravel())[0, 1]) < 0.01


def test_streams_differ_by_problem_sample_and_iteration() -> None:
    keys = iteration_keys(seed=0, solve_index=0, iterations=2)
    assert keys[0] != keys[1]
    a = _torch_draws(int(keys[0]), 2, 4, 8)
    b = _torch_draws(int(keys[1]), 2, 4, 8)
    assert not np.array_equal(a, b)
    assert not np.array_equal(a[0], a[1])
    assert not np.array_equal(a[0, 0], a[0, 1])


@numba.njit
def _radii(hashes, coef):
    out = np.empty(hashes.shape[0], dtype=np.float32)
    for i in range(hashes.shape[0]):
        out[i] = _radius(hashes[i], coef)
    return out


def test_radius_reads_every_exponent_of_u() -> None:
    """u = n / 2^24 with n = 2 (h >> 9) + 1 from 1 (u = 6e-8) to 2^24 - 1: each of u's 24
    binary exponents (read from n's float32 bits) gives sqrt(-2 ln u) to float32 rounding."""
    n_half = np.array([0] + [2**k for k in range(23)] + [2**k - 1 for k in range(2, 24)])
    hashes = (n_half << 9).astype(np.uint32)  # (h >> 9) = n_half: n = 2 n_half + 1
    u = (2.0 * n_half + 1.0) / 2.0**24
    expected = np.sqrt(-2.0 * np.log(u))
    got = _radii(hashes, NORMAL_CONSTANTS)
    np.testing.assert_allclose(got, expected, rtol=2e-6, atol=0)
