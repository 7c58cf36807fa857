"""The torch MPPI backend: the numba kernel's algorithm as whole-tensor passes, for CPU or GPU.

Layout: time-major, samples innermost. Controls [2, T, B, K] (v_target, delta_target), states
[5, T + 1, B, K] (row 0 holds x0), so the slice of one step is contiguous and every pass over the
horizon is one tensor operation. Per iteration:

1. Draws: all 2 + 2T normals of every sample at once (``random.normals_time_major``).
2. Noise: the rate recursion dz_t = alpha dz_{t-1} + drive n_{t+1} is linear, so all T steps are
   one batched matrix product with the [2, T, T + 1] matrix of alpha powers settled at
   construction (``noise_filter``); only eps_t = clip(keep eps_{t-1} + dz_t, ...) runs over t,
   two in-place operations per step.
3. Rollout (``rollout_time_major``): the steer state is the one sequential recursion (its rate
   clip is not linear): six in-place operations per step. Speed is a linear recursion (one
   matrix product, ``speed_response``); yaw, x and y are cumulative sums of the midpoint rates.
4. Cost (eq. 4, ``sample_costs``): one gather of every step's cell from the costmap padded with a
   border of off-map cost, summed over T, plus the goal term.
5. Temperature, weights and the update (``weights.py``; one weighted sum over K).

Nothing in the iteration loop reads a tensor value on the host (no ``.item()``, no branch on
data); the B problems run in the same passes; the large work tensors come from a ``Scratch``
reused across iterations and solves, the returned ones are allocated per solve. The solve runs
under ``torch.no_grad`` (not ``inference_mode``: IRL uses the samples in autograd graphs later).
Results equal the numba kernel's to float rounding (tests compare them in float64).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from riskmap.grid import GridSpec
from riskmap.mppi.config import BicycleConfig, MPPIConfig
from riskmap.mppi.cost import PAPER_OBJECTIVE_STEP_TERMS
from riskmap.mppi.model import CONTROL_DIM, STATE_DIM, YAW, V, X, Y
from riskmap.mppi.model import DELTA as STEER
from riskmap.mppi.noise import ALPHA, DRIVE, INIT, KEEP, noise_coefficients
from riskmap.mppi.random import normals_time_major
from riskmap.mppi.scratch import Scratch
from riskmap.mppi.weights import softmin_weights, temperature_for_ess

SEARCH_BITS_CPU = (2, 1)
"""Bits of log(lambda) per round of the temperature search on a CPU: 2 (15 rounds of 3 points,
fewer small operations) up to SMALL_SEARCH samples in all, else plain bisection (wider rounds
evaluate more exponentials per bit: at B = 16 three bits per round took 3x longer)."""
SMALL_SEARCH = 8192
"""B * K up to which the CPU search takes 2 bits per round (and sums over T are one product)."""
SEARCH_BITS_CUDA = 5
"""On a GPU: 6 rounds of 31 points (launches, not arithmetic, bound the time there)."""


def noise_filter(coefficients: np.ndarray, horizon: int) -> np.ndarray:
    """float64 [2, T, T + 1] F with dz[c, t] = sum_m F[c, t, m] n[c, m] (``noise.py``'s recursion).

    n[c, 0] is the initial-rate draw, n[c, 1 + s] the driving draw of step s:
    F[c, t, 0] = init alpha^(t + 1) and F[c, t, 1 + s] = drive alpha^(t - s) for s <= t.
    """
    T = horizon
    t = np.arange(T)[:, None]
    s = np.arange(T)[None, :]
    F = np.zeros((CONTROL_DIM, T, T + 1))
    for c in range(CONTROL_DIM):
        alpha = coefficients[ALPHA, c]
        F[c, :, 0] = coefficients[INIT, c] * alpha ** (np.arange(T) + 1.0)
        lag = np.maximum(t - s, 0).astype(np.float64)
        F[c, :, 1:] = np.where(s <= t, coefficients[DRIVE, c] * alpha**lag, 0.0)
    return F


def speed_response(model: BicycleConfig, dt: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(G [T, T], P [T]) float64 with v_{t+1} = P[t] v_0 + sum_s G[t, s] v_target_s.

    The midpoint step of v' = K_v (v_target - v) is v_{t+1} = A v_t + (1 - A) v_target_t with
    A = 1 - z + z^2 / 2, z = K_v dt (``model.py``).
    """
    z = model.k_v * dt
    A = 1.0 - z + 0.5 * z * z
    t = np.arange(horizon)[:, None]
    s = np.arange(horizon)[None, :]
    G = np.where(s <= t, (1.0 - A) * A ** np.maximum(t - s, 0).astype(np.float64), 0.0)
    return G, A ** (np.arange(horizon) + 1.0)


@dataclass(frozen=True)
class TorchResult:
    """One solve's tensors in the backend's layout (the solver turns them into an MPPISolution)."""

    controls: torch.Tensor
    """[2, T, B] nominal controls after the last update."""
    plan: torch.Tensor
    """[5, T + 1, B, 1] rollout of the clipped nominal from x0 (grid frame)."""
    states: torch.Tensor
    """[5, T + 1, B, K] the last iteration's sample states (row 0: x0; grid frame)."""
    sample_controls: torch.Tensor
    """[2, T, B, K] their controls."""
    costs: torch.Tensor
    """[B, K] their costs."""
    weights: torch.Tensor
    """[B, K] their weights."""
    temperature: torch.Tensor
    """[B] lambda of the last weights."""


class TorchBackend:
    """The settled matrices and the reusable work tensors of one solver on one device."""

    def __init__(self, config: MPPIConfig, device: torch.device, dtype: torch.dtype) -> None:
        self.config, self.device, self.dtype = config, device, dtype
        T = config.horizon
        coefficients = noise_coefficients(config.noise, T)

        def tensor(value: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(value, dtype=dtype, device=device)

        self._filter = tensor(noise_filter(coefficients, T))  # [2, T, T + 1]
        self._keep = tensor(coefficients[KEEP])[:, None, None]  # [2, 1, 1]
        G, P = speed_response(config.model, config.dt, T)
        self._speed = (tensor(G), tensor(P)[:, None, None])
        self._ones = tensor(np.tril(np.ones((T, T))))  # [T, T]: cumulative sums as one product
        model = config.model
        self._u_min = tensor(np.array(model.u_min))[:, None, None]  # [2, 1, 1]
        self._u_max = tensor(np.array(model.u_max))[:, None, None]
        self._target_ess = (
            config.target_ess * config.num_samples if config.target_ess is not None else None
        )
        self._on_cpu = device.type == "cpu"
        self.scratch = Scratch(device)
        self._plan_scratch = Scratch(device)  # K = 1: its own, so neither reallocates the other

    @torch.no_grad()
    def solve(
        self,
        x0: torch.Tensor,
        goal: torch.Tensor,
        costmap: torch.Tensor,
        grid: GridSpec,
        u_init: torch.Tensor,
        keys: list[int],
        out_of_map: torch.Tensor,
        first_problem: int = 0,
        goal_yaw: torch.Tensor | None = None,
    ) -> TorchResult:
        """x0 [B, 5], goal [B, 2], costmap [B, nx, ny] on ``grid`` (its own frame, origin 0),
        u_init [B, T, 2], out_of_map [B]; all on the device in the solve's dtype. first_problem:
        these are problems first_problem .. first_problem + B of a larger batch (their noise).
        goal_yaw: [B] [rad], read only with ``goal_heading_weight`` > 0."""
        cfg, dtype, scratch = self.config, self.dtype, self.scratch
        B, K, T = x0.shape[0], cfg.num_samples, cfg.horizon
        cells = padded_costmap(costmap, out_of_map)
        u_nom = u_init.permute(2, 1, 0).contiguous()  # [2, T, B]
        controls = torch.empty((CONTROL_DIM, T, B, K), dtype=dtype, device=self.device)
        states = torch.empty((STATE_DIM, T + 1, B, K), dtype=dtype, device=self.device)
        draws = scratch.get("draws", (CONTROL_DIM, T + 1, B * K), torch.float32)
        wide = draws if dtype == torch.float32 else scratch.get("draws.wide", draws.shape, dtype)
        eps_rows = controls.unbind(1)  # T views [2, B, K]
        for key in keys:
            normals_time_major(
                key, B * K, T + 1, self.device, scratch, out=draws, first_stream=first_problem * K
            )
            wide.copy_(draws)  # no-op in float32
            torch.bmm(self._filter, wide, out=controls.view(CONTROL_DIM, T, B * K))  # dz
            lo = (self._u_min - u_nom)[..., None].unbind(1)  # T views [2, B, 1]
            hi = (self._u_max - u_nom)[..., None].unbind(1)
            for t in range(T):
                if t > 0:
                    eps_rows[t].addcmul_(self._keep, eps_rows[t - 1])
                eps_rows[t].clamp_(lo[t], hi[t])
            controls.add_(u_nom[..., None])  # eps -> sampled controls
            self._rollout(x0, controls, states, scratch)
            costs = sample_costs(states, goal, cells, grid, cfg.objective(), scratch, goal_yaw)
            lambdas = self._temperature(costs)
            weights = softmin_weights(costs, lambdas)
            u_nom = torch.einsum("ctbk,bk->ctb", controls, weights)
        clipped = torch.maximum(torch.minimum(u_nom, self._u_max), self._u_min)
        plan = torch.empty((STATE_DIM, T + 1, B, 1), dtype=dtype, device=self.device)
        self._rollout(x0, clipped[..., None], plan, self._plan_scratch)
        return TorchResult(u_nom, plan, states, controls, costs, weights, lambdas)

    def _rollout(
        self, x0: torch.Tensor, controls: torch.Tensor, out: torch.Tensor, scratch: Scratch
    ) -> None:
        cfg = self.config
        cumsum = self._cumsum_for(controls.shape[2] * controls.shape[3])
        rollout_time_major(x0, controls, cfg.dt, cfg.model, self._speed, cumsum, out, scratch)

    def _cumsum_for(self, samples: int) -> Callable[[torch.Tensor, torch.Tensor], None]:
        """Cumulative sums over T for B * K = samples: on a CPU a product with the triangular
        ones up to SMALL_SEARCH samples (0.15 ms against 0.25 ms row by row at K 2048), row by
        row beyond (1.0 ms against 2.5 ms at B = 16); ``torch.cumsum`` on a GPU."""
        if not self._on_cpu:
            return cumsum_dim0
        if samples > SMALL_SEARCH:
            return cumsum_rows
        ones = self._ones

        def product(increments: torch.Tensor, out: torch.Tensor) -> None:
            T = increments.shape[0]
            torch.mm(ones, increments.view(T, -1), out=out.view(T, -1))

        return product

    def _temperature(self, costs: torch.Tensor) -> torch.Tensor:
        if self._target_ess is None:
            return torch.full(
                (costs.shape[0],), self.config.temperature, dtype=costs.dtype, device=costs.device
            )
        if self._on_cpu:  # the shape, not the data, picks the search: no host synchronisation
            bits = SEARCH_BITS_CPU[0] if costs.numel() <= SMALL_SEARCH else SEARCH_BITS_CPU[1]
        else:
            bits = SEARCH_BITS_CUDA
        return temperature_for_ess(costs, self._target_ess, self.config.temperature, bits)


def padded_costmap(costmap: torch.Tensor, out_of_map: torch.Tensor) -> torch.Tensor:
    """Flat [B * (nx + 2) * (ny + 2)]: each costmap inside a one-cell border of its off-map cost.

    costmap [B, nx, ny], out_of_map [B]. A cell index clamped into the padded grid lands on the
    border exactly when the unpadded one is off the map, so the lookup needs no mask.
    """
    B, nx, ny = costmap.shape
    padded = out_of_map[:, None, None].expand(B, nx + 2, ny + 2).clone()
    padded[:, 1:-1, 1:-1] = costmap
    return padded.reshape(-1)


def sample_costs(
    states: torch.Tensor,
    goal: torch.Tensor,
    cells: torch.Tensor,
    grid: GridSpec,
    objective: tuple[float, float, float, float, float],
    scratch: Scratch,
    goal_yaw: torch.Tensor | None = None,
) -> torch.Tensor:
    """Eq. 4 (``cost.py``) of states [5, T + 1, B, K] (grid frame, origin 0): costs [B, K].

    cells: ``padded_costmap`` [B * (nx + 2) * (ny + 2)]; goal [B, 2] [m]; objective:
    ``MPPIConfig.objective()`` (kappa, a, b, c, h); goal_yaw [B] [rad] (needed when h > 0). Each
    term of ``cost.trajectory_cost`` is one block here: the cells of the T steps after x0 (floor
    convention of ``GridSpec.world_to_cell``) times (a + b v) plus c v, then kappa times the
    final distance to the goal, then h (1 - cos) of the final heading's miss.
    """
    kappa, a, b, c, heading_weight = objective
    _, T1, B, K = states.shape
    nx, ny = grid.shape
    # Cell (ix, iy) by floor, clamped into the padded grid: -1 and nx (ny) are its border. The
    # flat index is integer arithmetic in the solve's floats, exact below 2^24 (float64 beyond).
    exact = states.dtype if B * (nx + 2) * (ny + 2) < 2**24 else torch.float64
    flat = scratch.get("cost.flat", (T1 - 1, B, K), exact)
    column = scratch.get("cost.column", (T1 - 1, B, K), exact)
    for axis, size, target in ((X, nx, flat), (Y, ny, column)):
        torch.div(states[axis, 1:], grid.resolution, out=target)
        target.clamp_(-0.5, size + 0.5).floor_()
    offsets = torch.arange(B, device=states.device, dtype=exact) * ((nx + 2) * (ny + 2))
    flat.mul_(ny + 2).add_(column).add_(offsets[None, :, None] + (ny + 2 + 1))
    index = scratch.get("cost.index", (T1 - 1, B, K), torch.int64)
    index.copy_(flat)
    step_cost = scratch.get("cost.step", (T1 - 1, B, K), states.dtype)
    torch.take(cells, index, out=step_cost)
    if (a, b, c) != PAPER_OBJECTIVE_STEP_TERMS:
        v = states[V, 1:]  # [T, B, K] [m/s]
        step_cost.mul_(a + b * v).add_(c * v)
    dx = states[X, -1] - goal[:, 0, None]
    dy = states[Y, -1] - goal[:, 1, None]
    distance = torch.sqrt(dx * dx + dy * dy)  # [B, K]
    total = step_cost.sum(dim=0) + kappa * distance
    if heading_weight > 0.0:
        if goal_yaw is None:
            raise ValueError("goal_heading_weight > 0 needs the goal's yaw [B] [rad]")
        yaw, g = states[YAW, -1], goal_yaw[:, None]  # [B, K], [B, 1]
        total = total + heading_weight * (1.0 - (yaw.cos() * g.cos() + yaw.sin() * g.sin()))
    return total


def rollout_time_major(
    x0: torch.Tensor,
    controls: torch.Tensor,
    dt: float,
    model: BicycleConfig,
    speed: tuple[torch.Tensor, torch.Tensor],
    cumsum: Callable[[torch.Tensor, torch.Tensor], None],
    out: torch.Tensor,
    scratch: Scratch,
) -> torch.Tensor:
    """States of the midpoint bicycle (``model.step``) into out [5, T + 1, B, K]; returns out.

    x0 [B, 5]; controls [2, T, B, K] within the limits. out[:, 0] is x0, out[:, t + 1] the state
    after control t. speed: (G [T, T], P [T, 1, 1]) of ``speed_response`` in out's dtype.
    cumsum(increments [T, B, K], out [T, B, K]): ``cumsum_rows`` or ``cumsum_dim0``.
    """
    _, T, B, K = controls.shape
    half, rate, k_delta = dt / 2.0, model.steer_rate_limit, model.k_delta
    out[:, 0] = x0.T[:, :, None]
    steer = out[STEER]
    pull = scratch.get("rollout.pull", (T, B, K), out.dtype)
    torch.mul(controls[1], k_delta, out=pull)  # K_delta delta_target
    first = scratch.get("rollout.first", (T, B, K), out.dtype)  # the clipped first-stage rates
    rate_mid = scratch.get("rollout.rate_mid", (B, K), out.dtype)
    rows, pulls, firsts = steer.unbind(0), pull.unbind(0), first.unbind(0)
    for t in range(T):  # delta' = clip(K_delta (delta_target - delta), +-rate): sequential
        torch.sub(pulls[t], rows[t], alpha=k_delta, out=rate_mid)  # K_delta (target - delta)
        torch.clamp(rate_mid, -rate, rate, out=firsts[t])
        rate_mid.sub_(firsts[t], alpha=k_delta * half).clamp_(-rate, rate)  # at delta_mid
        torch.add(rows[t], rate_mid, alpha=dt, out=rows[t + 1])
    steer_mid = first.mul_(half).add_(steer[:-1])  # delta + dt / 2 * the first rate
    v, v_target = out[V], controls[0]  # v_1 .. v_T = P v_0 + G v_target: a linear recursion
    torch.mm(speed[0], v_target.reshape(T, B * K), out=v[1:].view(T, B * K))
    v[1:].addcmul_(speed[1], x0[None, :, V, None])
    v_mid = scratch.get("rollout.v_mid", (T, B, K), out.dtype)
    torch.sub(v_target, v[:-1], out=v_mid).mul_(half * model.k_v).add_(v[:-1])
    inverse_l = 1.0 / model.wheelbase
    turn = scratch.get("rollout.turn", (T, B, K), out.dtype)  # yaw rate at the step's start
    torch.tan(steer[:-1], out=turn).mul_(v[:-1])
    turn_mid = scratch.get("rollout.turn_mid", (T, B, K), out.dtype)
    torch.tan(steer_mid, out=turn_mid).mul_(v_mid).mul_(dt * inverse_l)  # yaw increments
    yaw = out[YAW]
    cumsum(turn_mid, yaw[1:])
    yaw[1:].add_(x0[None, :, YAW, None])
    yaw_mid = turn.mul_(half * inverse_l).add_(yaw[:-1])
    step = turn_mid  # reused: the position increments
    for axis, trig in ((X, torch.cos), (Y, torch.sin)):
        trig(yaw_mid, out=step).mul_(v_mid).mul_(dt)
        cumsum(step, out[axis, 1:])
        out[axis, 1:].add_(x0[None, :, axis, None])
    return out


def cumsum_rows(increments: torch.Tensor, out: torch.Tensor) -> None:
    """out[t] = increments[0] + ... + increments[t] over the first dimension, row by row.

    On a CPU this beats ``torch.cumsum`` over an outer dimension (7x at [75, 1, 2048]) and a
    product with the triangular ones (1.6x at B = 1, 4x at B = 16).
    """
    out[0].copy_(increments[0])
    for t in range(1, increments.shape[0]):
        torch.add(out[t - 1], increments[t], out=out[t])


def cumsum_dim0(increments: torch.Tensor, out: torch.Tensor) -> None:
    """``torch.cumsum`` over the first dimension (one launch on a GPU)."""
    torch.cumsum(increments, dim=0, out=out)
