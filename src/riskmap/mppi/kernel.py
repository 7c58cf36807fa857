"""The fused CPU MPPI kernel (numba): noise, rollout, cost, temperature and update in one call.

Layout: the samples of one problem are processed ``LANES`` at a time with the lane as the innermost
loop, so each step of the bicycle model, the noise recursion and the costmap lookup run as SIMD
over lanes. Per-lane state lives in one flat scratch array at fixed offsets (separate arrays made
LLVM keep the loop scalar). Sampled controls and states are stored lane-contiguous, [B, T, 2, K]
and [B, T, 5, K]; the solver hands them out as [B, K, T, .] views.

Everything here is a mirror of a documented pure function elsewhere: the model of ``model.py``,
the draws of ``random.py``, the cost of ``cost.py`` (nearest cell by the floor convention of
``GridSpec.world_to_cell``), the weights and temperature of ``weights.py``. Tests hold each mirror
to its original and the whole kernel to the torch backend.
"""

from __future__ import annotations

import numba
import numpy as np

from riskmap.mppi.model import P_DMAX, P_VMAX, P_VMIN, rk2_step
from riskmap.mppi.noise import ALPHA, DRIVE, INIT, KEEP
from riskmap.mppi.random import normal_draw, sample_key

LANES = 64
"""Samples per inner SIMD loop."""
EXP_UNDERFLOW = 80.0
"""Weights exp(-x) with x beyond this are flushed to 0 (float32 denormals slowed the update 23x)."""
BISECTION_STEPS = 30
"""Bisection steps on log(lambda) when a target ESS is set."""
LOG_LAMBDA_SPAN = 12.0
"""The bracket is mean(c - c_min) * exp(+-LOG_LAMBDA_SPAN)."""

# Offsets of the per-lane scratch variables.
_S_X, _S_Y, _S_YAW, _S_C, _S_S, _S_V, _S_D, _S_DZV, _S_DZD, _S_EV, _S_ED, _S_COST = range(12)
_NUM_SCRATCH = 12


@numba.njit(inline="always")
def _rollout_lanes(b, k0, width, x0, goal, costmap, grid, oob, p, noise, key, table, u_nom,
                   u_samples, states, store_states, costs, scratch, keys, goal_weight):  # type: ignore[no-untyped-def]  # fmt: skip
    """Sample, roll out and score samples k0 .. k0 + width of problem b."""
    T = u_nom.shape[1]
    ox, oy, res, nx, ny = grid[0], grid[1], grid[2], grid[3], grid[4]
    ny_int = costmap.shape[1] // int(nx)
    K = costs.shape[1]
    L = LANES
    cos0, sin0 = np.cos(x0[b, 2]), np.sin(x0[b, 2])
    for lane in range(width):
        k = k0 + lane
        keys[lane] = sample_key(key, np.uint64(b * K + k))
        scratch[_S_X * L + lane] = x0[b, 0]
        scratch[_S_Y * L + lane] = x0[b, 1]
        scratch[_S_YAW * L + lane] = x0[b, 2]
        scratch[_S_C * L + lane] = cos0
        scratch[_S_S * L + lane] = sin0
        scratch[_S_V * L + lane] = x0[b, 3]
        scratch[_S_D * L + lane] = x0[b, 4]
        scratch[_S_DZV * L + lane] = noise[INIT, 0] * normal_draw(keys[lane], 0, table)
        scratch[_S_DZD * L + lane] = noise[INIT, 1] * normal_draw(keys[lane], 1, table)
        scratch[_S_EV * L + lane] = 0.0
        scratch[_S_ED * L + lane] = 0.0
        scratch[_S_COST * L + lane] = 0.0
    alpha_v, alpha_d = noise[ALPHA, 0], noise[ALPHA, 1]
    drive_v, drive_d = noise[DRIVE, 0], noise[DRIVE, 1]
    keep_v, keep_d = noise[KEEP, 0], noise[KEEP, 1]
    for t in range(T):
        nominal_v, nominal_d = u_nom[b, t, 0], u_nom[b, t, 1]
        lo_v, hi_v = p[P_VMIN] - nominal_v, p[P_VMAX] - nominal_v
        lo_d, hi_d = -p[P_DMAX] - nominal_d, p[P_DMAX] - nominal_d
        for lane in range(width):
            # Noise: dz <- alpha dz + drive n;  eps <- clip(keep * eps + dz, limits - nominal).
            dzv = alpha_v * scratch[_S_DZV * L + lane] + drive_v * normal_draw(
                keys[lane], 2 + 2 * t, table
            )
            dzd = alpha_d * scratch[_S_DZD * L + lane] + drive_d * normal_draw(
                keys[lane], 3 + 2 * t, table
            )
            ev = min(max(keep_v * scratch[_S_EV * L + lane] + dzv, lo_v), hi_v)
            ed = min(max(keep_d * scratch[_S_ED * L + lane] + dzd, lo_d), hi_d)
            scratch[_S_DZV * L + lane] = dzv
            scratch[_S_DZD * L + lane] = dzd
            scratch[_S_EV * L + lane] = ev
            scratch[_S_ED * L + lane] = ed
            v_target = nominal_v + ev
            delta_target = nominal_d + ed
            u_samples[b, t, 0, k0 + lane] = v_target
            u_samples[b, t, 1, k0 + lane] = delta_target
            x, y, yaw, c, s, v, d = rk2_step(
                scratch[_S_X * L + lane],
                scratch[_S_Y * L + lane],
                scratch[_S_YAW * L + lane],
                scratch[_S_C * L + lane],
                scratch[_S_S * L + lane],
                scratch[_S_V * L + lane],
                scratch[_S_D * L + lane],
                v_target,
                delta_target,
                p,
            )
            scratch[_S_X * L + lane] = x
            scratch[_S_Y * L + lane] = y
            scratch[_S_YAW * L + lane] = yaw
            scratch[_S_C * L + lane] = c
            scratch[_S_S * L + lane] = s
            scratch[_S_V * L + lane] = v
            scratch[_S_D * L + lane] = d
            # Nearest cell, floor convention of GridSpec.world_to_cell (clamp, then truncate).
            fx = (x - ox) / res
            fy = (y - oy) / res
            inside = (fx >= 0.0) & (fx < nx) & (fy >= 0.0) & (fy < ny)
            ix = int(min(max(fx, 0.0), nx - 1.0))
            iy = int(min(max(fy, 0.0), ny - 1.0))
            cell_cost = costmap[b, ix * ny_int + iy]
            scratch[_S_COST * L + lane] += cell_cost if inside else oob[b]
            if store_states:
                states[b, t, 0, k0 + lane] = x
                states[b, t, 1, k0 + lane] = y
                states[b, t, 2, k0 + lane] = yaw
                states[b, t, 3, k0 + lane] = v
                states[b, t, 4, k0 + lane] = d
    gx, gy = goal[b, 0], goal[b, 1]
    for lane in range(width):
        dx = scratch[_S_X * L + lane] - gx
        dy = scratch[_S_Y * L + lane] - gy
        costs[b, k0 + lane] = scratch[_S_COST * L + lane] + goal_weight * np.sqrt(dx * dx + dy * dy)


@numba.njit(inline="always")
def _exp_neg(x):  # type: ignore[no-untyped-def]
    """exp(-x) for x >= 0 by (Taylor-8 of exp(-x / 256))^256; 0 beyond EXP_UNDERFLOW.

    Relative error about 3e-8 in float64: it only steers the temperature bisection.
    """
    y = -x * (1.0 / 256.0)
    e = 1.0 + y * (1.0 + y * (0.5 + y * (1.0 / 6.0 + y * (1.0 / 24.0 + y * (
        1.0 / 120.0 + y * (1.0 / 720.0 + y * (1.0 / 5040.0 + y * (1.0 / 40320.0))))))))  # fmt: skip
    for _ in range(8):
        e = e * e
    return e if x < EXP_UNDERFLOW else 0.0


@numba.njit(fastmath=True)
def _ess_at(costs_b, c_min, inv_lambda):  # type: ignore[no-untyped-def]
    """Effective sample size (sum w)^2 / sum w^2 of the weights exp(-(c - c_min) / lambda)."""
    total = 0.0
    total_sq = 0.0
    for k in range(costs_b.shape[0]):
        w = _exp_neg((costs_b[k] - c_min) * inv_lambda)
        total += w
        total_sq += w * w
    return total * total / total_sq


@numba.njit
def _temperature(costs_b, c_min, fixed_lambda, target_ess):  # type: ignore[no-untyped-def]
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
def _weights(costs_b, lam, out):  # type: ignore[no-untyped-def]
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
def _weighted_mean(weights_b, samples_row):  # type: ignore[no-untyped-def]
    acc = 0.0
    for k in range(weights_b.shape[0]):
        acc += weights_b[k] * samples_row[k]
    return acc


@numba.njit(parallel=True, error_model="numpy", cache=True)
def solve_kernel(x0, goal, costmap, grid, oob, p, noise, keys, table, goal_weight, fixed_lambda,
                 target_ess, u_nom, u_samples, states, costs, weights, lambdas, ess):  # type: ignore[no-untyped-def]  # fmt: skip
    """Run ``keys.shape[0]`` MPPI iterations on B problems; updates u_nom in place.

    x0 [B, 5], goal [B, 2], costmap [B, nx * ny] (flat, ix * ny + iy), grid [5] = (ox, oy, res,
    nx, ny), oob [B] (cost of a step off the map), p (model params), noise [4, 2], keys uint64
    [iterations], table float32 normal knots, goal_weight, fixed_lambda, target_ess (samples;
    <= 0 for the fixed lambda). Outputs: u_nom [B, T, 2], u_samples [B, T, 2, K],
    states [B, T, 5, K] (last iteration only), costs, weights [B, K], lambdas, ess [B].
    """
    B, K = costs.shape
    chunks = (K + LANES - 1) // LANES
    iterations = keys.shape[0]
    for it in range(iterations):
        store = it == iterations - 1
        for task in numba.prange(B * chunks):
            b = task // chunks
            k0 = (task % chunks) * LANES
            width = min(LANES, K - k0)
            scratch = np.empty(_NUM_SCRATCH * LANES, dtype=costs.dtype)
            lane_keys = np.empty(LANES, dtype=np.uint64)
            _rollout_lanes(b, k0, width, x0, goal, costmap, grid, oob, p, noise, keys[it], table,
                           u_nom, u_samples, states, store, costs, scratch, lane_keys, goal_weight)  # fmt: skip
        for b in numba.prange(B):
            c_min = np.min(costs[b])
            lambdas[b] = _temperature(costs[b], c_min, fixed_lambda, target_ess)
            ess[b] = _weights(costs[b], lambdas[b], weights[b])
        T = u_nom.shape[1]
        for task in numba.prange(B * T * 2):
            b = task // (T * 2)
            t = (task // 2) % T
            j = task % 2
            u_nom[b, t, j] = _weighted_mean(weights[b], u_samples[b, t, j])
