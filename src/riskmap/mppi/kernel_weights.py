"""The fused kernel's per-iteration passes after the rollout (numba): temperature, weights, mean.

Mirrors of ``weights.py`` (the softmin weights and the ESS-targeted temperature), called by
``kernel.py`` once per problem and iteration; split from it only for its length. The ESS sums
and the weighted means are compiled for the CPU's widest vectors (``prefer_wide_vectors``): 1.4x
and 1.1x; their float64 sums are reassociated (fastmath), so float64 solves move by about 1e-14.
"""

from __future__ import annotations

import numba
import numpy as np

from riskmap.mppi.intrinsics import prefer_wide_vectors

EXP_UNDERFLOW = 80.0
"""Weights exp(-x) with x beyond this are flushed to 0 (float32 denormals slowed the update 23x)."""
BISECTION_STEPS = 30
"""Bisection steps on log(lambda) when a target ESS is set."""
LOG_LAMBDA_SPAN = 12.0
"""The bracket is mean(c - c_min) * exp(+-LOG_LAMBDA_SPAN)."""


@numba.njit(inline="always")
def _exp_neg(x):
    """exp(-x) for x >= 0 by (Taylor-8 of exp(-x / 256))^256; 0 beyond EXP_UNDERFLOW (relative
    error about 3e-8 in float64: it only steers the temperature bisection)."""
    y = -x * (1.0 / 256.0)
    e = 1.0 + y * (
        1.0
        + y
        * (
            0.5
            + y
            * (
                1.0 / 6.0
                + y
                * (
                    1.0 / 24.0
                    + y
                    * (1.0 / 120.0 + y * (1.0 / 720.0 + y * (1.0 / 5040.0 + y * (1.0 / 40320.0))))
                )
            )
        )
    )
    for _ in range(8):
        e = e * e
    return e if x < EXP_UNDERFLOW else 0.0


@numba.njit(fastmath=True)
def _ess_at(costs_b, c_min, inv_lambda):
    """Effective sample size (sum w)^2 / sum w^2 of the weights exp(-(c - c_min) / lambda)."""
    prefer_wide_vectors()
    total = 0.0
    total_sq = 0.0
    for k in range(costs_b.shape[0]):
        w = _exp_neg((costs_b[k] - c_min) * inv_lambda)
        total += w
        total_sq += w * w
    return total * total / total_sq


@numba.njit
def _temperature(costs_b, c_min, fixed_lambda, target_ess):
    """lambda of one problem: fixed, or by bisection on log(lambda) so the ESS reaches target."""
    if target_ess <= 0.0:
        return fixed_lambda
    spread = np.mean(costs_b) - c_min
    if not spread > 0.0:  # every sample costs the same: any lambda gives ESS = K
        return fixed_lambda
    lo = np.log(spread) - LOG_LAMBDA_SPAN
    hi = np.log(spread) + LOG_LAMBDA_SPAN
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if _ess_at(costs_b, c_min, np.exp(-mid)) < target_ess:
            lo = mid
        else:
            hi = mid
    return np.exp(hi)


@numba.njit
def _weights(costs_b, lam, out):
    """Normalized weights exp(-(c - c_min) / lam) into out; returns the ESS 1 / sum(w^2)."""
    c_min = np.min(costs_b)
    total = 0.0
    for k in range(costs_b.shape[0]):
        z = (costs_b[k] - c_min) / lam
        w = np.exp(-z) if z < EXP_UNDERFLOW else 0.0
        out[k] = w
        total += w
    total_sq = 0.0
    for k in range(costs_b.shape[0]):
        out[k] = out[k] / total
        total_sq += out[k] * out[k]
    return 1.0 / total_sq


@numba.njit(fastmath=True)
def _weighted_mean(weights_b, samples_row):
    prefer_wide_vectors()
    acc = 0.0
    for k in range(weights_b.shape[0]):
        acc += weights_b[k] * samples_row[k]
    return acc
