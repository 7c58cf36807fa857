"""Batched MPPI: B independent goal-reaching problems on costmaps, solved in one call.

``MPPI(config, backend="numba" | "torch", device=None, seed=0).solve(x0, goal, costmap, grid)``.
Inputs may be NumPy arrays or torch tensors; the solution comes back in the library of ``x0``.
Both backends run the same algorithm on the same counter-based noise, so given the same seed they
give the same solution (to floating-point rounding; tested in float64):

1. Nominal controls: a warm start shifted by one step, else hold [clip(v0), clip(delta0)]; with
   ``route_guide`` (and no warm start) then ``route_iterations`` iterations of step 2 on a map
   that tracks the costmap's cheapest route to the goal (``guide.py``).
2. Each iteration: K noisy control sequences around the nominal (``noise.py``), rolled out through
   the bicycle model (``model.py``), scored by eq. 4 (``cost.py``), weighted by a softmin at a fixed
   or ESS-targeted temperature (``weights.py``); the nominal becomes the weighted mean.
3. The solution holds the final nominal controls and their rollout, the last iteration's samples,
   costs and weights (what IRL state visitation needs), the lowest-cost sample, ESS and lambda.

Each solve draws fresh noise: the instance counts its solves, and the noise of solve n is a
function of (seed, n). ``solve(..., seed=s)`` uses (s, 0) instead, so a seed reproduces a solve.

Coordinates: every solve runs in the grid's own frame (``GridSpec.local``). Each backend, once
per solve and outside the kernel, subtracts ``grid.origin`` from x0's x, y and the goal in
float64 before casting them to the solve's dtype, solves on the grid at origin (0, 0), and adds
the origin back to the result. So a problem at UTM-sized coordinates (4e6 m) gives the controls,
costs and weights of the same problem near 0 (bitwise, when the shifted inputs are exact in
float64), in float32 as in float64, and the plan (``trajectory``, ``best_trajectory``) comes back
in float64, exact in the world frame at any offset. Not recoverable: x0 or goal handed in as
float32 at such offsets were rounded to float32's spacing (0.25 m at 4e6 m) before the solver
saw them (they warn, ``grid.warn_if_float32_far``); and the ``samples``, returned in the solve's
dtype, have their world positions rounded once to it (0.25 m at 4e6 m in float32; training
solves on grids at origin (0, 0), where nothing is added or rounded).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from riskmap.device import mppi_backend
from riskmap.grid import GridSpec, warn_if_float32_far
from riskmap.mppi import kernel
from riskmap.mppi.config import STEER_STATE_LIMIT_RAD, MPPIConfig
from riskmap.mppi.cost import default_out_of_map_cost, floored
from riskmap.mppi.finite import all_finite
from riskmap.mppi.guide import cheaper_start, route_starts
from riskmap.mppi.model import CONTROL_DIM, DELTA, STATE_DIM, V, kernel_params, rollout_kernel
from riskmap.mppi.noise import noise_coefficients
from riskmap.mppi.random import NORMAL_CONSTANTS, iteration_keys
from riskmap.mppi.torch_backend import TorchBackend
from riskmap.mppi.weights import effective_sample_size

Array = Any
"""np.ndarray or torch.Tensor, matching the library of the solve's ``x0``."""
Backend = Literal["numba", "torch"]


@dataclass(frozen=True)
class MPPISolution:
    """The result of one batched solve (arrays in the library of the inputs)."""

    controls: Array
    """[B, T, 2] nominal controls (v_target [m/s], delta_target [rad]) after the last update."""
    trajectory: Array
    """[B, T, 5] rollout of ``controls`` from x0 (the plan), world frame, float64 whatever the
    solve's dtype (exact world positions at any offset)."""
    samples: Array
    """[B, K, T, 5] sampled trajectories of the last iteration (may be a strided view), world
    frame, in the solve's dtype (world positions rounded once to it)."""
    sample_controls: Array
    """[B, K, T, 2] their controls (may be a strided view)."""
    costs: Array
    """[B, K] their costs (eq. 4)."""
    weights: Array
    """[B, K] their normalized weights (each row sums to 1)."""
    best_trajectory: Array
    """[B, T, 5] the lowest-cost sample of the last iteration, world frame, float64."""
    best_cost: Array
    """[B] its cost."""
    ess: Array
    """[B] effective sample size 1 / sum(w^2) of the last weights, in [1, K]."""
    temperature: Array
    """[B] lambda of the last weights."""

    @property
    def batch_size(self) -> int:
        return int(self.controls.shape[0])

    def shifted_controls(self) -> Array:
        """Nominal controls advanced one step (the last repeated), for a warm start."""
        if isinstance(self.controls, torch.Tensor):
            return torch.cat([self.controls[:, 1:], self.controls[:, -1:]], dim=1)
        return np.concatenate([self.controls[:, 1:], self.controls[:, -1:]], axis=1)


class MPPI:
    """A batched MPPI solver; holds only its settled configuration and a solve counter."""

    def __init__(
        self,
        config: MPPIConfig,
        backend: Backend = "numba",
        device: str | torch.device | None = None,
        seed: int = 0,
    ) -> None:
        if backend not in ("numba", "torch"):
            raise ValueError(f"backend must be 'numba' or 'torch', got {backend!r}")
        if backend == "numba" and device is not None and torch.device(device).type != "cpu":
            raise ValueError(f"the numba backend runs on the CPU only, got device={device!r}")
        self.config = config
        self.backend: Backend = backend
        self.device = torch.device(device if device is not None else "cpu")
        self.seed = int(seed)
        self._solves = 0
        self._torch_dtype = torch.float32 if config.dtype == "float32" else torch.float64
        np_dtype = np.float32 if config.dtype == "float32" else np.float64
        self._np_dtype = np_dtype
        self._params = kernel_params(config.model, config.dt, np_dtype)
        self._noise = noise_coefficients(config.noise, config.horizon).astype(np_dtype)
        self._target_ess_samples = (
            config.target_ess * config.num_samples if config.target_ess is not None else 0.0
        )
        self._torch = (
            TorchBackend(config, self.device, self._torch_dtype) if backend == "torch" else None
        )

    @classmethod
    def on_device(
        cls, config: MPPIConfig, device: torch.device | str | None = None, seed: int = 0
    ) -> MPPI:
        """The solver for ``device`` (None: the CPU): the numba kernel on the CPU, the torch
        backend on any other device (``riskmap.device.mppi_backend``)."""
        where = torch.device("cpu") if device is None else torch.device(device)
        backend = mppi_backend(where)
        return cls(config, backend=backend, device=None if backend == "numba" else where, seed=seed)

    def solve(
        self,
        x0: Array,
        goal: Array,
        costmap: Array,
        grid: GridSpec,
        warm_start: MPPISolution | None = None,
        seed: int | None = None,
        first_problem: int = 0,
    ) -> MPPISolution:
        """Solve B problems. x0: [B, 5] states; goal: [B, 2] [m] or [B, 3] (x, y [m], yaw [rad];
        the yaw is read only with ``goal_heading_weight`` > 0, which needs it); costmap:
        [B, nx, ny] on grid.

        warm_start: a previous solution of the same B problems (its controls are shifted one
        step). seed: if given, the noise of this solve depends on it alone. first_problem: these
        are problems first_problem .. first_problem + B of a larger batch, and draw that batch's
        noise (a data-parallel rank solving its share gets the one-process solve's samples).
        """
        if not (isinstance(first_problem, int) and first_problem >= 0):
            raise ValueError(f"first_problem must be an integer >= 0, got {first_problem!r}")
        as_numpy = not isinstance(x0, torch.Tensor)
        x0_t, goal_t, costmap_t = _validated(x0, goal, costmap, grid, self._torch_dtype)
        if goal_t.shape[1] == 2:
            if self.config.goal_heading_weight > 0:
                raise ValueError(
                    "goal must have shape [B, 3] (x, y, yaw) when goal_heading_weight > 0, got "
                    f"{tuple(goal_t.shape)}"
                )
            goal_t = torch.cat([goal_t, torch.zeros_like(goal_t[:, :1])], dim=1)  # [B, 3]
        _check_cost_range(costmap_t, self.config.horizon, self._torch_dtype)
        if self.config.cost_per_metre:  # a map's level would be a price of length: set it to 0
            costmap_t = floored(costmap_t)
        u_init = self._initial_controls(x0_t, warm_start)
        guided = self.config.route_guide and warm_start is None
        iterations = self.config.iterations + (self.config.route_iterations if guided else 0)
        if seed is None:
            keys = iteration_keys(self.seed, self._solves, iterations)
            self._solves += 1
        else:
            keys = iteration_keys(int(seed), 0, iterations)
        run = self._run_backend
        out_of_map = self._out_of_map(costmap_t)
        if guided:  # the guide's iterations draw the keys after the solve's own
            keys, guide_keys = keys[: self.config.iterations], keys[self.config.iterations :]
            u_init = self._guided_start(
                x0_t, goal_t, costmap_t, grid, u_init, guide_keys, out_of_map, first_problem
            )
        solution = run(
            x0_t, goal_t, costmap_t, grid, u_init, keys, out_of_map.to(x0_t.dtype), first_problem
        )
        _check_finite_solution(solution)
        return _to_numpy(solution) if as_numpy else solution

    def _guided_start(
        self,
        x0: torch.Tensor,
        goal: torch.Tensor,
        costmap: torch.Tensor,
        grid: GridSpec,
        hold: torch.Tensor,
        keys: np.ndarray,
        out_of_map: torch.Tensor,
        first_problem: int,
    ) -> torch.Tensor:
        """``route_guide``'s start (``guide.py``): pure pursuit along the cheapest route where
        it bends (hold elsewhere), then ``route_iterations`` on its tracking map; hold where
        holding costs less under the objective."""
        pursuit, track_np, bends = route_starts(
            x0.cpu().numpy(), goal.cpu().numpy(), costmap.double().cpu().numpy(), grid, self.config
        )
        bend = torch.from_numpy(bends).to(hold.device)[:, None, None]
        guided = torch.where(bend, torch.from_numpy(pursuit).to(hold), hold)
        if len(keys):
            track = torch.from_numpy(track_np).to(costmap)
            stage = self._run_backend(
                x0, goal, track, grid, guided, keys, self._out_of_map(track).to(x0), first_problem
            )
            guided = torch.as_tensor(stage.controls).to(hold)
        return cheaper_start([hold, guided], x0, goal, costmap, grid, self.config, out_of_map)

    @property
    def _run_backend(self) -> Callable[..., MPPISolution]:
        """This solver's iterations on its backend (``_solve_numba`` or ``_solve_torch``)."""
        return self._solve_numba if self.backend == "numba" else self._solve_torch

    def _out_of_map(self, costmap: torch.Tensor) -> torch.Tensor:
        """[B] cost of an off-map step on costmap [B, nx, ny] (``MPPIConfig.out_of_map_cost``)."""
        if self.config.out_of_map_cost is None:
            return default_out_of_map_cost(costmap)
        return torch.full((costmap.shape[0],), self.config.out_of_map_cost)

    def _initial_controls(self, x0: torch.Tensor, warm_start: MPPISolution | None) -> torch.Tensor:
        B, T = x0.shape[0], self.config.horizon
        if warm_start is not None:
            shifted = torch.as_tensor(warm_start.shifted_controls())
            if tuple(shifted.shape) != (B, T, CONTROL_DIM):
                raise ValueError(
                    f"warm_start has controls of shape {tuple(shifted.shape)}; expected "
                    f"[B, T, 2] = {(B, T, CONTROL_DIM)} for this solve"
                )
            return shifted.to(dtype=self._torch_dtype, device=x0.device)
        model = self.config.model
        hold = torch.stack(
            [
                x0[:, V].clamp(model.v_min, model.v_max),
                x0[:, DELTA].clamp(-model.steer_limit, model.steer_limit),
            ],
            dim=-1,
        ).to(self._torch_dtype)  # [B, 2]
        return hold[:, None, :].expand(B, T, CONTROL_DIM).contiguous()

    def _solve_numba(
        self,
        x0: torch.Tensor,
        goal: torch.Tensor,
        costmap: torch.Tensor,
        grid: GridSpec,
        u_init: torch.Tensor,
        keys: np.ndarray,
        out_of_map: torch.Tensor,
        first_problem: int = 0,
    ) -> MPPISolution:
        cfg, dtype = self.config, self._np_dtype
        B, K, T = x0.shape[0], cfg.num_samples, cfg.horizon
        shift = _origin_shift(grid)  # re-centre in float64, then cast: the kernel sees map frame
        x0_np = np.ascontiguousarray(x0.cpu().numpy() - shift, dtype=dtype)
        goal64 = goal.cpu().numpy()  # [B, 3]
        goal_np = np.empty((goal64.shape[0], 4), dtype=dtype)  # x, y, cos yaw, sin yaw
        goal_np[:, :2] = goal64[:, :2] - shift[:2]
        goal_np[:, 2], goal_np[:, 3] = np.cos(goal64[:, 2]), np.sin(goal64[:, 2])
        cells = costmap.shape[1] * costmap.shape[2]
        costmap_np = np.empty((B, cells + 1), dtype=dtype)  # padded: the off-map cost last
        costmap_np[:, :cells] = costmap.cpu().numpy().reshape(B, cells)
        costmap_np[:, cells] = out_of_map.cpu().numpy()
        u_nom = np.array(u_init.cpu().numpy(), dtype=dtype, order="C")
        u_samples = np.empty((B, T, CONTROL_DIM, K), dtype=dtype)
        states = np.empty((B, T, STATE_DIM, K), dtype=dtype)
        costs = np.empty((B, K), dtype=dtype)
        weights = np.empty((B, K), dtype=dtype)
        lambdas = np.empty(B, dtype=dtype)
        ess = np.empty(B, dtype=dtype)
        kernel.solve_kernel(
            x0_np,
            goal_np,
            costmap_np,
            np.array(grid.local().params, dtype=dtype),
            self._params,
            self._noise,
            keys,
            NORMAL_CONSTANTS,
            np.array(cfg.objective(), dtype=dtype),
            dtype(cfg.temperature),
            float(self._target_ess_samples),
            u_nom,
            u_samples,
            states,
            costs,
            weights,
            lambdas,
            ess,
            first_problem,
        )
        trajectory = np.empty((B, T, STATE_DIM), dtype=dtype)
        rollout_kernel(x0_np, u_nom, self._params, trajectory)
        samples = states.transpose(0, 3, 1, 2)  # [B, T, 5, K] -> [B, K, T, 5]
        best = np.argmin(costs, axis=1)
        rows = np.arange(B)
        best_trajectory = samples[rows, best] + shift  # [B, T, 5] float64, world frame
        if grid.origin != (0.0, 0.0):  # samples back to the world, in place, in the solve's dtype
            kernel.shift_positions(states, dtype(shift[0]), dtype(shift[1]))
        return _to_torch(
            MPPISolution(
                controls=u_nom,
                trajectory=trajectory + shift,  # float64, world frame
                samples=samples,
                sample_controls=u_samples.transpose(0, 3, 1, 2),
                costs=costs,
                weights=weights,
                best_trajectory=best_trajectory,
                best_cost=costs[rows, best],
                ess=ess,
                temperature=lambdas,
            )
        )

    def _solve_torch(
        self,
        x0: torch.Tensor,
        goal: torch.Tensor,
        costmap: torch.Tensor,
        grid: GridSpec,
        u_init: torch.Tensor,
        keys: np.ndarray,
        out_of_map: torch.Tensor,
        first_problem: int = 0,
    ) -> MPPISolution:
        assert self._torch is not None  # settled at construction for backend="torch"
        device, dtype = self.device, self._torch_dtype
        shift = torch.from_numpy(_origin_shift(grid)).to(device)  # float64 [5]
        x0 = (x0.to(device) - shift).to(dtype)  # re-centred in float64, then cast
        goal_yaw = goal[:, 2].to(device=device, dtype=dtype)
        goal = (goal[:, :2].to(device) - shift[:2]).to(dtype)
        costmap = costmap.to(device=device, dtype=dtype)
        u_nom = u_init.to(device=device, dtype=dtype)
        out_of_map = out_of_map.to(device=device, dtype=dtype)
        result = self._torch.solve(
            x0,
            goal,
            costmap,
            grid.local(),
            u_nom,
            keys.tolist(),
            out_of_map,
            first_problem,
            goal_yaw,
        )
        samples = result.states[:, 1:].permute(2, 3, 1, 0)  # [5, T, B, K] -> [B, K, T, 5]
        costs = result.costs
        best = costs.argmin(dim=1)
        rows = torch.arange(costs.shape[0], device=device)
        best_trajectory = samples[rows, best].to(torch.float64) + shift  # [B, T, 5], world frame
        if grid.origin != (0.0, 0.0):  # samples back to the world, in the solve's dtype
            result.states[:2] += shift[:2, None, None, None].to(dtype)
        plan = result.plan[:, 1:, :, 0].permute(2, 1, 0).to(torch.float64)  # [B, T, 5]
        return MPPISolution(
            controls=result.controls.permute(2, 1, 0).contiguous(),
            trajectory=plan + shift,
            samples=samples,
            sample_controls=result.sample_controls.permute(2, 3, 1, 0),
            costs=costs,
            weights=result.weights,
            best_trajectory=best_trajectory,
            best_cost=costs[rows, best],
            ess=effective_sample_size(result.weights),
            temperature=result.temperature,
        )


def _validated(
    x0: Array, goal: Array, costmap: Array, grid: GridSpec, dtype: torch.dtype
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Check shapes, dtypes and finiteness; return x0 and goal as float64 (world positions keep
    their precision until a backend re-centres them) and the costmap as ``dtype``, all on x0's
    device."""
    if not isinstance(grid, GridSpec):
        raise ValueError(f"grid must be a riskmap.GridSpec, got {type(grid).__name__}")
    x0_t = _float_tensor(x0, "x0")
    if x0_t.ndim != 2 or x0_t.shape[1] != STATE_DIM:
        raise ValueError(
            f"x0 must have shape [B, 5] ([x, y, yaw, v, delta]), got {tuple(x0_t.shape)}"
        )
    B = x0_t.shape[0]
    if B < 1:
        raise ValueError("x0 holds no problem: B must be >= 1")
    goal_t = _float_tensor(goal, "goal")
    far = max(abs(grid.origin[0]), abs(grid.origin[1]))
    warn_if_float32_far("x0 positions", x0_t.dtype, far)
    warn_if_float32_far("goal positions", goal_t.dtype, far)
    if goal_t.ndim != 2 or goal_t.shape[0] != B or goal_t.shape[1] not in (2, 3):
        raise ValueError(
            f"goal must have shape [B, 2] = {(B, 2)} or [B, 3] (x, y, yaw), got "
            f"{tuple(goal_t.shape)}"
        )
    costmap_t = _float_tensor(costmap, "costmap")
    if tuple(costmap_t.shape) != (B, *grid.shape):
        raise ValueError(
            f"costmap must have shape [B, nx, ny] = {(B, *grid.shape)} (B from x0, (nx, ny) from "
            f"the grid), got {tuple(costmap_t.shape)}"
        )
    for name, tensor in (("x0", x0_t), ("goal", goal_t), ("costmap", costmap_t)):
        if not all_finite(tensor):
            bad = ~torch.isfinite(tensor)
            where = tuple(int(i) for i in torch.nonzero(bad)[0])
            raise ValueError(
                f"{name} must be finite; it holds {int(bad.sum())} NaN/inf value(s), the first "
                f"at index {where}"
            )
    _check_speed(x0_t)
    steer = x0_t[:, DELTA].abs().max()
    if float(steer) > STEER_STATE_LIMIT_RAD:
        raise ValueError(
            f"x0 steer (column 4) must lie within +-{STEER_STATE_LIMIT_RAD} rad, got |delta| = "
            f"{float(steer):.3g}"
        )
    device = x0_t.device
    return (
        x0_t.to(torch.float64),
        goal_t.to(device=device, dtype=torch.float64),
        costmap_t.to(device=device, dtype=dtype),
    )


STATE_SPEED_LIMIT_MPS = 100.0
"""|v| of an initial state beyond this [m/s] is refused: no ground vehicle drives 360 km/h, and
at 1e4 m/s the rollouts overflow float32 into NaN plans."""
COST_HEADROOM = 4.0
"""A trajectory's cost sums T + 1 terms of at most max |costmap| each; costmaps beyond
finfo(dtype).max / (COST_HEADROOM (T + 1)) are refused so the sum (and the weights) stay finite."""


def _check_speed(x0: torch.Tensor) -> None:
    """ValueError for an initial speed so large the rollouts would overflow into NaN."""
    speed = float(x0[:, V].abs().max())
    if speed > STATE_SPEED_LIMIT_MPS:
        raise ValueError(
            f"x0 speed (column 3) must lie within +-{STATE_SPEED_LIMIT_MPS:g} m/s, got |v| = "
            f"{speed:.6g} m/s"
        )


def _check_cost_range(costmap: torch.Tensor, horizon: int, dtype: torch.dtype) -> None:
    """ValueError if |costmap| is so large that summing it over the horizon overflows dtype."""
    limit = torch.finfo(dtype).max / (COST_HEADROOM * (horizon + 1))
    peak = float(costmap.abs().max()) if costmap.numel() else 0.0
    if peak > limit:
        raise ValueError(
            f"costmap values must lie within +-{limit:.3g} (the {dtype} range over a horizon of "
            f"{horizon} steps), got max |cost| = {peak:.3g}; rescale the costmap"
        )


def _check_finite_solution(solution: MPPISolution) -> None:
    """ValueError if the solve produced NaN or inf despite finite input (never a silent NaN)."""
    for name in ("trajectory", "best_trajectory", "best_cost", "weights", "ess"):
        if not all_finite(getattr(solution, name)):
            raise ValueError(
                f"MPPI produced a non-finite {name} from finite input: the states or costs "
                f"overflowed the solver's precision; check x0's speed and the costmap's scale"
            )


def _float_tensor(value: Array, name: str) -> torch.Tensor:
    if isinstance(value, np.ndarray):
        if value.dtype.kind != "f":
            raise ValueError(f"{name} must hold floating-point numbers, got dtype {value.dtype}")
        return torch.from_numpy(np.ascontiguousarray(value))
    if not isinstance(value, torch.Tensor):
        raise ValueError(
            f"{name} must be a NumPy array or torch tensor, got {type(value).__name__}"
        )
    if not value.is_floating_point():
        raise ValueError(f"{name} must hold floating-point numbers, got dtype {value.dtype}")
    return value


def _origin_shift(grid: GridSpec) -> np.ndarray:
    """float64 [5] (ox, oy, 0, 0, 0): a world state minus this is the state in the grid's frame."""
    return np.array((*grid.origin, 0.0, 0.0, 0.0))


def _to_torch(solution: MPPISolution) -> MPPISolution:
    fields = {name: torch.from_numpy(np.asarray(value)) for name, value in vars(solution).items()}
    return MPPISolution(**fields)


def _to_numpy(solution: MPPISolution) -> MPPISolution:
    fields = {name: value.detach().cpu().numpy() for name, value in vars(solution).items()}
    return MPPISolution(**fields)
