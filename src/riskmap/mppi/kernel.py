"""The fused CPU MPPI kernel (numba): noise, rollout, cost, temperature and update in one call.

Layout: the samples of one problem are processed ``LANES`` at a time, the lane innermost. Each
step runs four SIMD lane loops (the draws; noise recursion, controls and the RK2 midpoint; the
RK2 step; each lane's costmap cell: split so each loop's dependency chain fits the CPU's
out-of-order window), one copy loop per stored variable, a loop of vector gathers loading the
cell costs (``intrinsics.gather_rows``) and a SIMD loop adding them into the lanes' costs. The
rollout is compiled for the CPU's widest vectors (``intrinsics.prefer_wide_vectors``: 16
float32 lanes on AVX-512), the rest of the process at LLVM's default.
Per-lane state lives in per-task rows of scratch arrays allocated once per solve: as indexed
(never sliced) arguments of the parallel loop they are known not to alias, so LLVM
vectorizes without runtime checks; sample indices k0 + lane are unsigned (numba wraps negative
signed indices, which makes the store address non-affine). Sampled controls and states are
stored lane-contiguous, [B, T, 2, K] and [B, T, 5, K] (the solver hands out [B, K, T, .] views).
The gather is unconditional: the costmap is padded with one cell per problem past its last,
holding the off-map cost, which every off-map lane reads.

Two schedules, the same arithmetic per problem (so the same bits, tested): with at least as many
problems as threads, whole problems run in parallel, each on one thread (no barrier inside a
solve); with fewer, problems run one after the other (the samples of one stay in cache between
the rollout and the update), their samples in parallel. ``solve_kernel`` picks.

Everything here is a mirror of a documented pure function elsewhere: the model of ``model.py``,
the draws of ``random.py``, the cost of ``cost.py`` (nearest cell by the floor convention of
``GridSpec.world_to_cell``), the weights and temperature of ``weights.py`` (their passes in
``kernel_weights.py``). Tests hold each mirror to its original and the whole kernel to the torch
backend.
"""

from __future__ import annotations

import numba
import numpy as np

from riskmap.mppi.intrinsics import GATHER_WIDTH, gather_rows, prefer_wide_vectors
from riskmap.mppi.kernel_weights import _temperature, _weighted_mean, _weights
from riskmap.mppi.model import P_DMAX, P_VMAX, P_VMIN, rk2_finish, rk2_midpoint
from riskmap.mppi.noise import ALPHA, DRIVE, INIT, KEEP
from riskmap.mppi.random import normal_pair, sample_key

LANES = 64
"""Samples per inner SIMD loop."""
# Offsets (in lanes) of the per-lane scratch variables.
_S_X, _S_Y, _S_YAW, _S_C, _S_S, _S_V, _S_D, _S_DZV, _S_DZD, _S_EV, _S_ED, _S_COST = range(12)
_S_VT, _S_DT = 12, 13  # the sampled controls (v_target, delta_target) of the step
_S_CELL = 14  # the cost of the step's cell
_S_NV, _S_ND = 15, 16  # the step's normal draws
_S_CM, _S_SM, _S_VM, _S_DM = 17, 18, 19, 20  # the RK2 midpoint (cos yaw, sin yaw, v, delta)
_NUM_SCRATCH = 21


@numba.njit(inline="always")
def _init_lanes(b, k0, width, x0, noise, key, constants, scratch, keys, row, K, first):
    """Keys (of problem first + b), initial state and noise rates of samples k0 .. k0 + width."""
    L = LANES
    cos0, sin0 = np.cos(x0[b, 2]), np.sin(x0[b, 2])
    zero = scratch.dtype.type(0.0)
    for lane in range(width):
        keys[row, lane] = sample_key(key, (first + b) * K + k0 + lane)
        n_v, n_d = normal_pair(keys[row, lane], 0, constants)
        scratch[row, _S_X * L + lane] = x0[b, 0]
        scratch[row, _S_Y * L + lane] = x0[b, 1]
        scratch[row, _S_YAW * L + lane] = x0[b, 2]
        scratch[row, _S_C * L + lane] = cos0
        scratch[row, _S_S * L + lane] = sin0
        scratch[row, _S_V * L + lane] = x0[b, 3]
        scratch[row, _S_D * L + lane] = x0[b, 4]
        scratch[row, _S_DZV * L + lane] = noise[INIT, 0] * n_v
        scratch[row, _S_DZD * L + lane] = noise[INIT, 1] * n_d
        scratch[row, _S_EV * L + lane] = zero
        scratch[row, _S_ED * L + lane] = zero
        scratch[row, _S_COST * L + lane] = zero


@numba.njit(inline="always")
def _step_lanes(b, t, width, grid, p, noise, constants, u_nom, scratch, keys, cells, row):
    """Step t of the lanes: draw the noise, sample the controls, step the model, find the cell.

    Writes the sampled controls and the new state into scratch and the flat costmap index
    (ix * ny + iy, or nx * ny, the padding cell, off the map) of the new position into cells.
    Four lane loops, each through scratch: the draws; the noise, controls and RK2 midpoint; the
    RK2 step; the cell. One loop doing all four is a dependency chain of some 250 cycles per
    8 lanes, longer than the out-of-order window overlaps (1.2x slower); the same bits.
    """
    L = LANES
    zero = scratch.dtype.type(0.0)
    one = scratch.dtype.type(1.0)
    ox, oy, res, nx, ny = grid[0], grid[1], grid[2], grid[3], grid[4]
    ny_int = np.int32(ny)
    off_map = np.int32(nx) * ny_int
    nominal_v, nominal_d = u_nom[b, t, 0], u_nom[b, t, 1]
    lo_v, hi_v = p[P_VMIN] - nominal_v, p[P_VMAX] - nominal_v
    lo_d, hi_d = -p[P_DMAX] - nominal_d, p[P_DMAX] - nominal_d
    alpha_v, alpha_d = noise[ALPHA, 0], noise[ALPHA, 1]
    drive_v, drive_d = noise[DRIVE, 0], noise[DRIVE, 1]
    keep_v, keep_d = noise[KEEP, 0], noise[KEEP, 1]
    for lane in range(width):
        n_v, n_d = normal_pair(keys[row, lane], 1 + t, constants)
        scratch[row, _S_NV * L + lane] = n_v
        scratch[row, _S_ND * L + lane] = n_d
    for lane in range(width):
        # Noise: dz <- alpha dz + drive n;  eps <- clip(keep * eps + dz, limits - nominal).
        dzv = alpha_v * scratch[row, _S_DZV * L + lane] + drive_v * scratch[row, _S_NV * L + lane]
        dzd = alpha_d * scratch[row, _S_DZD * L + lane] + drive_d * scratch[row, _S_ND * L + lane]
        ev = min(max(keep_v * scratch[row, _S_EV * L + lane] + dzv, lo_v), hi_v)
        ed = min(max(keep_d * scratch[row, _S_ED * L + lane] + dzd, lo_d), hi_d)
        scratch[row, _S_DZV * L + lane] = dzv
        scratch[row, _S_DZD * L + lane] = dzd
        scratch[row, _S_EV * L + lane] = ev
        scratch[row, _S_ED * L + lane] = ed
        v_target = nominal_v + ev
        delta_target = nominal_d + ed
        scratch[row, _S_VT * L + lane] = v_target
        scratch[row, _S_DT * L + lane] = delta_target
        cos_mid, sin_mid, v_mid, delta_mid = rk2_midpoint(
            scratch[row, _S_C * L + lane],
            scratch[row, _S_S * L + lane],
            scratch[row, _S_V * L + lane],
            scratch[row, _S_D * L + lane],
            v_target,
            delta_target,
            p,
        )
        scratch[row, _S_CM * L + lane] = cos_mid
        scratch[row, _S_SM * L + lane] = sin_mid
        scratch[row, _S_VM * L + lane] = v_mid
        scratch[row, _S_DM * L + lane] = delta_mid
    for lane in range(width):
        mid = (
            scratch[row, _S_CM * L + lane],
            scratch[row, _S_SM * L + lane],
            scratch[row, _S_VM * L + lane],
            scratch[row, _S_DM * L + lane],
        )
        x, y, yaw, c, s, v, d = rk2_finish(
            scratch[row, _S_X * L + lane],
            scratch[row, _S_Y * L + lane],
            scratch[row, _S_YAW * L + lane],
            scratch[row, _S_C * L + lane],
            scratch[row, _S_S * L + lane],
            scratch[row, _S_V * L + lane],
            scratch[row, _S_D * L + lane],
            mid,
            scratch[row, _S_VT * L + lane],
            scratch[row, _S_DT * L + lane],
            p,
        )
        scratch[row, _S_X * L + lane] = x
        scratch[row, _S_Y * L + lane] = y
        scratch[row, _S_YAW * L + lane] = yaw
        scratch[row, _S_C * L + lane] = c
        scratch[row, _S_S * L + lane] = s
        scratch[row, _S_V * L + lane] = v
        scratch[row, _S_D * L + lane] = d
    for lane in range(width):
        # Nearest cell, floor convention of GridSpec.world_to_cell (clamp, then truncate).
        fx = (scratch[row, _S_X * L + lane] - ox) / res
        fy = (scratch[row, _S_Y * L + lane] - oy) / res
        inside = (fx >= zero) & (fx < nx) & (fy >= zero) & (fy < ny)
        ix = np.int32(min(max(fx, zero), nx - one))
        iy = np.int32(min(max(fy, zero), ny - one))
        cells[row, lane] = ix * ny_int + iy if inside else off_map


@numba.njit(inline="always")
def _store_lanes(offset, width, scratch, row, out, b, t, j, k0):
    """Copy the scratch variable at ``offset`` into out[b, t, j, k0 : k0 + width].

    One store stream per loop: two into the same array at a distance known only at run time
    need an overlap check, which LLVM hoists out of the step loop where it always fails.
    """
    for lane in range(width):
        out[b, t, j, np.uint64(k0 + lane)] = scratch[row, offset * LANES + lane]


@numba.njit(inline="always")
def _add_cell_costs(b, width, costmap, cells, objective, scratch, row):
    """Add C (a + b v) + c v (cell cost C, speed v, ``MPPIConfig.objective``) to lane costs.

    Two loops: the indirect loads alone (vector gathers, ``intrinsics.gather_rows``; LLVM will
    not vectorize them, and a scalar loop's stores read back as vectors stall on store
    forwarding), then the arithmetic as a SIMD loop (the same operations, so the same bits).
    """
    L = LANES
    a, per_v, c = objective[1], objective[2], objective[3]
    gather_rows(costmap, b, cells, row, scratch, _S_CELL * L, width)
    for lane in range(width - width % GATHER_WIDTH, width):  # the rest, scalar
        scratch[row, _S_CELL * L + lane] = costmap[b, np.uint32(cells[row, lane])]
    for lane in range(width):
        v = scratch[row, _S_V * L + lane]
        cell = scratch[row, _S_CELL * L + lane]
        scratch[row, _S_COST * L + lane] += cell * (a + per_v * v) + c * v


@numba.njit(inline="always")
def _finish_lanes(b, k0, width, goal, objective, scratch, row, costs):
    """Total: running cost + kappa ||p_T - goal|| + h (1 - cos(yaw_T - goal yaw)); goal [B, 4]
    = (x, y, cos yaw, sin yaw), objective = (kappa, a, b, c, h)."""
    L = LANES
    gx, gy, gc, gs = goal[b, 0], goal[b, 1], goal[b, 2], goal[b, 3]
    kappa, h, one = objective[0], objective[4], scratch.dtype.type(1.0)
    for lane in range(width):
        dx = scratch[row, _S_X * L + lane] - gx
        dy = scratch[row, _S_Y * L + lane] - gy
        distance = np.sqrt(dx * dx + dy * dy)
        miss = one - (scratch[row, _S_C * L + lane] * gc + scratch[row, _S_S * L + lane] * gs)
        costs[b, np.uint64(k0 + lane)] = (
            scratch[row, _S_COST * L + lane] + kappa * distance + h * miss
        )


@numba.njit(inline="always")
def _rollout_chunk(
    b,
    k0,
    width,
    x0,
    goal,
    costmap,
    grid,
    p,
    noise,
    key,
    constants,
    objective,
    u_nom,
    u_samples,
    states,
    store,
    costs,
    scratch,
    keys,
    cells,
    row,
    first,
):
    """Sample, roll out and score samples k0 .. k0 + width of problem b (scratch row ``row``).

    Marks the function it is inlined into for the CPU's widest vectors (``prefer_wide_vectors``:
    512-bit on AVX-512 cores, 1.2x; the per-lane arithmetic is the same, so the same bits).
    """
    prefer_wide_vectors()
    K = costs.shape[1]
    _init_lanes(b, k0, width, x0, noise, key, constants, scratch, keys, row, K, first)
    for t in range(u_nom.shape[1]):
        _step_lanes(b, t, width, grid, p, noise, constants, u_nom, scratch, keys, cells, row)
        _store_lanes(_S_VT, width, scratch, row, u_samples, b, t, 0, k0)
        _store_lanes(_S_DT, width, scratch, row, u_samples, b, t, 1, k0)
        if store:
            _store_lanes(_S_X, width, scratch, row, states, b, t, 0, k0)
            _store_lanes(_S_Y, width, scratch, row, states, b, t, 1, k0)
            _store_lanes(_S_YAW, width, scratch, row, states, b, t, 2, k0)
            _store_lanes(_S_V, width, scratch, row, states, b, t, 3, k0)
            _store_lanes(_S_D, width, scratch, row, states, b, t, 4, k0)
        _add_cell_costs(b, width, costmap, cells, objective, scratch, row)
    _finish_lanes(b, k0, width, goal, objective, scratch, row, costs)


def solve_kernel(
    x0,
    goal,
    costmap,
    grid,
    p,
    noise,
    keys,
    constants,
    objective,
    fixed_lambda,
    target_ess,
    u_nom,
    u_samples,
    states,
    costs,
    weights,
    lambdas,
    ess,
    first=0,
):
    """Run ``keys.shape[0]`` MPPI iterations on B problems; updates u_nom in place.

    x0 [B, 5], goal [B, 4] (x, y, cos yaw, sin yaw), costmap [B, nx * ny + 1] (flat,
    ix * ny + iy, then the cost of a step off the map), grid [5] = (ox, oy, res, nx, ny), p (model
    params), noise [4, 2], keys uint64 [iterations], constants (``NORMAL_CONSTANTS``), objective
    [5] (``MPPIConfig.objective``), fixed_lambda, target_ess (samples; <= 0 for the fixed lambda),
    first (problem b draws problem first + b's noise). Outputs: u_nom [B, T, 2], u_samples
    [B, T, 2, K], states [B, T, 5, K] (last iteration only), costs, weights [B, K], lambdas,
    ess [B]. Problems in parallel when B >= numba's threads, else samples (module docstring)."""
    over_problems = costs.shape[0] >= numba.get_num_threads()
    run = _solve_over_problems if over_problems else _solve_over_samples
    run(
        x0,
        goal,
        costmap,
        grid,
        p,
        noise,
        keys,
        constants,
        objective,
        fixed_lambda,
        target_ess,
        u_nom,
        u_samples,
        states,
        costs,
        weights,
        lambdas,
        ess,
        first,
    )


@numba.njit(parallel=True, error_model="numpy", cache=True)
def _solve_over_samples(
    x0,
    goal,
    costmap,
    grid,
    p,
    noise,
    keys,
    constants,
    objective,
    fixed_lambda,
    target_ess,
    u_nom,
    u_samples,
    states,
    costs,
    weights,
    lambdas,
    ess,
    first=0,
):
    """``solve_kernel`` with the problems in sequence, the samples of each in parallel."""
    B, K = costs.shape
    T = u_nom.shape[1]
    chunks = (K + LANES - 1) // LANES
    iterations = keys.shape[0]
    scratch = np.empty((chunks, _NUM_SCRATCH * LANES), dtype=costs.dtype)
    lane_keys = np.empty((chunks, LANES), dtype=np.uint32)
    cells = np.empty((chunks, LANES), dtype=np.int32)
    for b in range(B):  # one problem at a time: its samples stay in cache between the passes
        for it in range(iterations):
            store = it == iterations - 1
            for chunk in numba.prange(chunks):
                k0 = chunk * LANES
                width = min(LANES, K - k0)
                _rollout_chunk(
                    b,
                    k0,
                    width,
                    x0,
                    goal,
                    costmap,
                    grid,
                    p,
                    noise,
                    np.uint32(keys[it]),
                    constants,
                    objective,
                    u_nom,
                    u_samples,
                    states,
                    store,
                    costs,
                    scratch,
                    lane_keys,
                    cells,
                    chunk,
                    first,
                )
            c_min = np.min(costs[b])
            lambdas[b] = _temperature(costs[b], c_min, fixed_lambda, target_ess)
            ess[b] = _weights(costs[b], lambdas[b], weights[b])
            for task in numba.prange(T * 2):
                t, j = task // 2, task % 2
                u_nom[b, t, j] = _weighted_mean(weights[b], u_samples[b, t, j])


@numba.njit(parallel=True, error_model="numpy", cache=True)
def _solve_over_problems(
    x0,
    goal,
    costmap,
    grid,
    p,
    noise,
    keys,
    constants,
    objective,
    fixed_lambda,
    target_ess,
    u_nom,
    u_samples,
    states,
    costs,
    weights,
    lambdas,
    ess,
    first=0,
):
    """``solve_kernel`` with the problems in parallel, the samples of each in sequence."""
    B, K = costs.shape
    T = u_nom.shape[1]
    chunks = (K + LANES - 1) // LANES
    iterations = keys.shape[0]
    scratch = np.empty((B, _NUM_SCRATCH * LANES), dtype=costs.dtype)  # one row per problem
    lane_keys = np.empty((B, LANES), dtype=np.uint32)
    cells = np.empty((B, LANES), dtype=np.int32)
    for b in numba.prange(B):
        for it in range(iterations):
            store = it == iterations - 1
            for chunk in range(chunks):
                k0 = chunk * LANES
                width = min(LANES, K - k0)
                _rollout_chunk(
                    b,
                    k0,
                    width,
                    x0,
                    goal,
                    costmap,
                    grid,
                    p,
                    noise,
                    np.uint32(keys[it]),
                    constants,
                    objective,
                    u_nom,
                    u_samples,
                    states,
                    store,
                    costs,
                    scratch,
                    lane_keys,
                    cells,
                    b,
                    first,
                )
            c_min = np.min(costs[b])
            lambdas[b] = _temperature(costs[b], c_min, fixed_lambda, target_ess)
            ess[b] = _weights(costs[b], lambdas[b], weights[b])
            for task in range(T * 2):
                t, j = task // 2, task % 2
                u_nom[b, t, j] = _weighted_mean(weights[b], u_samples[b, t, j])


@numba.njit(cache=True, error_model="numpy")
def shift_positions(states, ox, oy):
    """Add (ox, oy) [m] to the x and y rows of states [B, T, 5, K] in place (map -> world frame),
    once per solve after ``solve_kernel``, outside it; one sweep over B * T * 2 * K values."""
    B, T, _, K = states.shape
    for b in range(B):
        for t in range(T):
            for k in range(K):
                states[b, t, 0, k] += ox
            for k in range(K):
                states[b, t, 1, k] += oy
