"""The route guide: MPPI's first nominal controls from the cheapest route on the costmap.

MPPI samples its K control sequences around a nominal; started from "hold the current speed and
steer", its samples explore a fan around a near-straight drive, and where the costmap's cheapest
way to the goal bends around costly ground (the expert's detours) no sample finds it in 10
iterations (README, Table I). With ``MPPIConfig.route_guide`` a solve without a warm start first
finds that route and a drive along it, then runs its own iterations from that drive, so its
samples explore around the cheapest route while the objective (eq. 4) alone decides the plan:

1. **Route** (``cheapest_route``): Dijkstra over the 8-connected grid (``riskmap.mppi.routes``)
   from the goal's cell (the goal clamped onto the map) to the start's, each metre priced
   ``route_price``: ``route_length_cost`` plus what the objective pays for the cell per metre
   (a step of the objective costs C (a + b v) + c v and covers v dt metres; the per-step terms
   are priced at ``route_speed``, the mean speed that reaches the goal in T steps). The route
   runs from x0's position through the cell centres to the goal, resampled every
   ``ROUTE_STEP_M`` and smoothed by a moving average of ``ROUTE_SMOOTHING_M`` (ends pinned).
2. **Drive** (``pursuit_controls``): pure pursuit along the route on the solver's bicycle
   (lookahead max(``LOOKAHEAD_M``, ``LOOKAHEAD_TIME_S`` v), the route extended straight past
   the goal) at one speed setpoint that, lagging at K_v, covers the route's length in T steps.
   It starts only the problems whose route bends (``BEND_SAVING``): it costs less than the
   cheapest route confined to a corridor around the chord (``BEND_CORRIDOR_M``); the others
   start from hold.
3. **Track** (``route_starts``'s tracking map): the costmap plus ``route_weight`` per metre
   of distance from the route, on which the solver runs ``route_iterations`` MPPI iterations
   from that start (its own model, noise and objective: the slow steer, 0.2 rad/s, makes a
   pure-pursuit drive swing past a bend's exit, which these iterations smooth out).
4. The cheaper (``cheaper_start``, under the solve's own objective) of their nominal and
   holding starts the solve's own ``iterations``.

The guide is a function of the costmap, x0 and the goal only (never the truth or the expert),
so a method is judged by its own costmap; both backends run it alike.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch
from scipy import ndimage

from riskmap.grid import GridSpec
from riskmap.mppi.config import MPPIConfig
from riskmap.mppi.cost import trajectory_cost
from riskmap.mppi.model import P_DMAX, P_VMAX, P_VMIN, kernel_params, rk2_step, rollout_kernel
from riskmap.mppi.routes import grid_route

ROUTE_STEP_M = 0.5
"""Spacing of the resampled route [m]."""
ROUTE_SMOOTHING_M = 8.0
"""Moving-average window of the route [m] (a grid route's 45-degree zigzags are not a drive)."""
BEND_SAVING = 0.1
"""A route bends when it costs less than (1 - this) times the cheapest route from x0's cell to
the goal's (the goal clamped onto the map) that keeps within ``BEND_CORRIDOR_M`` of the chord:
only then does the pursuit drive start the tracking iterations, the others start from hold. On a
flat costmap none bends (the corridor holds the free route), so a costmap that knows no terrain
is planned as without the guide's drive; tuned on held-out seeds 41 + 43 (0.2: headroom 1.71,
0.1: 1.77)."""
BEND_CORRIDOR_M = 2.0
"""Half-width of the corridor around the chord x0 -> goal [m] that the bend test compares the
free route with. Against the straight segment itself (the rule before), a costmap with per-cell
noise made nearly every route "bend": Dijkstra weaves through the cells that drew low and the
segment crosses the others, so the guide committed the solve to noise (per-cell Gaussian noise
of sd 1 on the true cost: MHD 1.13 m, worse than the all-zero costmap's 1.04; README, Table I).
Inside a corridor the route weaves as freely, so only a detour out of it (around a patch that
fills the corridor) is a bend."""
_BLOCKED = 1e9
"""Price of a metre outside the corridor [cost/m]: the corridor search never leaves it."""
LOOKAHEAD_M = 8.0
"""Shortest pure-pursuit lookahead along the route [m]."""
LOOKAHEAD_TIME_S = 1.5
"""Pure-pursuit lookahead per m/s of speed [s]."""


def route_speed(distance_m: float, config: MPPIConfig) -> float:
    """The mean speed [m/s] that covers distance_m [m] in T dt, clipped to [v_min, v_max]: the
    speed at which ``route_price`` prices the objective's per-step terms."""
    model = config.model
    return min(max(distance_m / (config.horizon * config.dt), model.v_min), model.v_max)


def route_price(costmap: np.ndarray, config: MPPIConfig, speed: float) -> np.ndarray:
    """Price of a metre [nx, ny] in each cell of costmap [nx, ny]: ``route_length_cost`` plus
    the objective's step cost C (a + b v) + c v over the step's v dt metres at v = speed [m/s]
    (``MPPIConfig.objective``), with C the costmap less its minimum (>= 0; under the per-step
    objective a constant added to the costmap changes no plan, and no route either)."""
    _, a, b, c, _ = config.objective()
    cost = np.asarray(costmap, np.float64)
    per_step = (cost - cost.min()) * (a + b * speed) + c * speed
    return config.route_length_cost + per_step / (speed * config.dt)


def cheapest_route(
    per_metre: np.ndarray, grid: GridSpec, start: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, float]:
    """The cheapest route [M, 2] [m], M >= 2, from start [2] to goal [2] [m] over per_metre
    [nx, ny] (``route_price``) on ``grid``: start, the centres of the cells between, goal, with
    the goal's cell the in-bounds cell nearest it, and its price (start's cell to goal's cell).
    start off the grid: ([start, goal], inf)."""
    start = np.asarray(start, np.float64)
    goal = np.asarray(goal, np.float64)
    nx, ny = grid.shape
    ij = grid.world_to_cell(np.stack([start, goal]))  # [2, 2]
    if not bool(grid.cell_in_bounds(ij[0])):
        return np.stack([start, goal]), math.inf
    goal_ij = np.clip(ij[1], 0, np.array(grid.shape) - 1)
    source = int(goal_ij[0]) * ny + int(goal_ij[1])
    first = int(ij[0, 0]) * ny + int(ij[0, 1])
    price, nodes = grid_route(per_metre, grid.resolution, source, first)
    cells = np.column_stack(np.unravel_index(nodes, (nx, ny)))  # [M, 2]
    route = np.concatenate([start[None], grid.cell_to_world(cells)[1:-1], goal[None]])
    return route, price


def smoothed(route: np.ndarray) -> np.ndarray:
    """route [M, 2] [m] resampled every ``ROUTE_STEP_M`` and moving-averaged over
    ``ROUTE_SMOOTHING_M`` (the window shrinks near the ends, which stay put)."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    s = np.linspace(0.0, arc[-1], max(math.ceil(arc[-1] / ROUTE_STEP_M) + 1, 2))
    points = np.column_stack([np.interp(s, arc, route[:, k]) for k in range(2)])  # [N, 2]
    half = int(ROUTE_SMOOTHING_M / ROUTE_STEP_M) // 2
    n = len(points)
    csum = np.concatenate([np.zeros((1, 2)), np.cumsum(points, axis=0)])  # [N + 1, 2]
    i = np.arange(n)
    w = np.minimum(np.minimum(i, n - 1 - i), half)  # symmetric window, shrinking at the ends
    return (csum[i + w + 1] - csum[i - w]) / (2 * w + 1)[:, None]


def speed_setpoint(distance_m: float, v0: float, config: MPPIConfig) -> float:
    """The constant setpoint u [m/s] under which v' = K_v (u - v) from v(0) = v0 [m/s] covers
    distance_m [m] in tau = T dt: distance = u tau + (v0 - u)(1 - exp(-K_v tau)) / K_v, solved
    for u, clipped to [v_min, v_max]."""
    model = config.model
    tau = config.horizon * config.dt
    lag = (1.0 - math.exp(-model.k_v * tau)) / model.k_v  # [s]
    u = (distance_m - v0 * lag) / (tau - lag)
    return min(max(u, model.v_min), model.v_max)


def pursuit_controls(x0: np.ndarray, route: np.ndarray, config: MPPIConfig) -> np.ndarray:
    """Controls [T, 2] (v_target [m/s], delta_target [rad]) of a pure-pursuit drive from x0 [5]
    along route [M, 2] [m] (points ``ROUTE_STEP_M`` apart, extended straight past its end) at
    ``speed_setpoint`` of its length, lookahead max(LOOKAHEAD_M, LOOKAHEAD_TIME_S v)."""
    model, T = config.model, config.horizon
    length = float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
    v_cmd = speed_setpoint(length, float(x0[3]), config)
    end = route[-1] - route[-2] if len(route) > 1 else np.array([1.0, 0.0])
    heading = end / max(float(np.linalg.norm(end)), 1e-9)
    reach = max(LOOKAHEAD_M, LOOKAHEAD_TIME_S * model.v_max)  # [m] the longest lookahead
    steps = np.arange(1, int(reach / ROUTE_STEP_M) + 2)[:, None]  # [n, 1]
    path = np.concatenate([route, route[-1] + heading * ROUTE_STEP_M * steps])  # [N, 2]
    params = kernel_params(model, config.dt, np.float64)
    lookahead = np.array([LOOKAHEAD_M, LOOKAHEAD_TIME_S, ROUTE_STEP_M, model.wheelbase])
    controls = np.empty((T, 2))
    _pursue(
        np.ascontiguousarray(path), np.array(x0, np.float64), v_cmd, lookahead, params, controls
    )
    return controls


@numba.njit(cache=True)
def _pursue(path, x0, v_cmd, lookahead, params, controls):  # pragma: no cover - compiled
    """``pursuit_controls``' loop into controls [T, 2]: at each step the nearest point of
    path [N, 2] [m] within 4 lookaheads past the last, the pure-pursuit steer toward the point
    a lookahead (lookahead [4]: shortest [m], per m/s [s], point spacing [m], wheelbase [m])
    ahead of it, clipped; then one ``rk2_step`` of the bicycle (params: ``kernel_params``)."""
    x, y, yaw, v, d = x0[0], x0[1], x0[2], x0[3], x0[4]
    shortest, per_speed, spacing, wheelbase = lookahead[0], lookahead[1], lookahead[2], lookahead[3]
    limit = params[P_DMAX]
    nearest = 0
    for t in range(controls.shape[0]):
        ahead = int(np.rint(max(shortest, per_speed * v) / spacing))  # half to even, as round()
        stop = min(nearest + 4 * ahead, path.shape[0])
        best, best_norm = nearest, np.inf
        for i in range(nearest, stop):  # the first nearest, as np.argmin
            ex, ey = path[i, 0] - x, path[i, 1] - y
            norm = np.sqrt(ex * ex + ey * ey)
            if norm < best_norm:
                best, best_norm = i, norm
        nearest = best
        target = min(nearest + ahead, path.shape[0] - 1)
        dx, dy = path[target, 0] - x, path[target, 1] - y
        alpha = math.atan2(dy, dx) - yaw
        steer = math.atan2(2.0 * wheelbase * math.sin(alpha), max(math.hypot(dx, dy), 1e-6))
        steer = min(max(steer, -limit), limit)
        controls[t, 0], controls[t, 1] = v_cmd, steer
        vt = min(max(v_cmd, params[P_VMIN]), params[P_VMAX])  # as rollout_kernel clips
        x, y, yaw, _, _, v, d = rk2_step(
            x, y, yaw, np.cos(yaw), np.sin(yaw), v, d, vt, steer, params
        )


def route_starts(
    x0: np.ndarray, goal: np.ndarray, costmap: np.ndarray, grid: GridSpec, config: MPPIConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For x0 [B, 5], goal [B, >= 2] (x, y [m], ...), costmap [B, nx, ny] on grid (float64
    NumPy, world frame): the pure-pursuit controls [B, T, 2] along each problem's cheapest
    route and its tracking map [B, nx, ny], costmap + route_weight * (distance [m] from each
    cell's centre to the nearest cell the route passes), and whether it bends [B] bool
    (``BEND_SAVING``)."""
    B = x0.shape[0]
    bends = np.zeros(B, dtype=bool)
    last = np.array(grid.shape) - 1
    maps = np.empty_like(costmap, dtype=np.float64)
    controls = np.empty((B, config.horizon, 2))
    for b in range(B):
        distance = float(np.linalg.norm(goal[b, :2] - x0[b, :2]))
        per_metre = route_price(costmap[b], config, route_speed(distance, config))
        route, price = cheapest_route(per_metre, grid, x0[b, :2], goal[b, :2])
        route = smoothed(route)
        controls[b] = pursuit_controls(x0[b], route, config)
        end = grid.cell_to_world(np.clip(grid.world_to_cell(goal[b, :2]), 0, last))
        bends[b] = corridor_price(per_metre, grid, x0[b, :2], end, price / (1.0 - BEND_SAVING)) > (
            price / (1.0 - BEND_SAVING)
        )
        ij = grid.world_to_cell(route)
        on = np.zeros(grid.shape, dtype=bool)
        inside = grid.cell_in_bounds(ij)
        on[ij[inside, 0], ij[inside, 1]] = True
        off = ndimage.distance_transform_edt(~on) * grid.resolution if on.any() else 0.0
        maps[b] = costmap[b] + config.route_weight * off
    return controls, maps, bends


def corridor_price(
    per_metre: np.ndarray, grid: GridSpec, a: np.ndarray, b: np.ndarray, limit: float = math.inf
) -> float:
    """Price of the cheapest 8-connected route from a's cell to b's cell [2] [m] over per_metre
    [nx, ny] through the cells whose centres lie within ``BEND_CORRIDOR_M`` of the segment a -> b
    (both ends' cells always in), as ``cheapest_route`` prices a route (``grid_route``, which
    stops at a's cell); inf where it exceeds ``limit``."""
    nx, ny = grid.shape
    inside = np.zeros((nx, ny), dtype=bool)
    lo, hi = _corridor_window(grid, a, b)  # cells beyond lie farther than the corridor
    ij = np.indices((hi[0] - lo[0] + 1, hi[1] - lo[1] + 1)).reshape(2, -1).T + lo  # [n, 2]
    centres = grid.cell_to_world(ij)  # [n, 2] [m]
    chord = b - a
    t = np.clip((centres - a) @ chord / max(float(chord @ chord), 1e-12), 0.0, 1.0)  # [n]
    off = np.linalg.norm(centres - (a + t[:, None] * chord), axis=1)  # [n] [m]
    inside[ij[:, 0], ij[:, 1]] = off <= BEND_CORRIDOR_M
    ends = grid.world_to_cell(np.stack([a, b]))  # [2, 2]
    inside[ends[:, 0], ends[:, 1]] = True
    priced = np.where(inside, per_metre, _BLOCKED)
    source, target = int(ends[1, 0]) * ny + int(ends[1, 1]), int(ends[0, 0]) * ny + int(ends[0, 1])
    price, _ = grid_route(priced, grid.resolution, source, target)
    return price if price <= limit else math.inf


def _corridor_window(grid: GridSpec, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest cell (ix, iy) [2] of the window, clipped to the grid, that holds
    every cell whose centre lies within ``BEND_CORRIDOR_M`` of the segment a -> b [2] [m]: the
    segment's bounding box widened by the corridor and one cell more on each side, so a cell
    outside it is more than the corridor plus half a cell away (no rounding can bring it in).
    Its cells' distances are computed as over the whole grid, row by row, so ``corridor_price``
    prices what it priced over every cell (1.1 ms less a problem at 160 x 160 cells)."""
    last = np.array(grid.shape) - 1
    lo = grid.world_to_cell(np.minimum(a, b) - BEND_CORRIDOR_M) - 1
    hi = grid.world_to_cell(np.maximum(a, b) + BEND_CORRIDOR_M) + 1
    return np.clip(lo, 0, last), np.clip(hi, 0, last)


def cheaper_start(
    candidates: list[torch.Tensor],
    x0: torch.Tensor,
    goal: torch.Tensor,
    costmap: torch.Tensor,
    grid: GridSpec,
    config: MPPIConfig,
    out_of_map: torch.Tensor,
) -> torch.Tensor:
    """Per problem, the candidate controls (each [B, T, 2]) whose rollout from x0 [B, 5] costs
    least under the solve's objective (eq. 4 with ``MPPIConfig.objective``; goal [B, 3],
    costmap [B, nx, ny], out_of_map [B]), in float64; ties go to the earlier candidate. The
    rollouts run on the CPU kernel (``rollout_kernel``, float64: the torch ``rollout`` to float
    rounding, without its 2 T small tensor steps per candidate)."""
    kappa, a, b, c, h = config.objective()
    B, n = x0.shape[0], len(candidates)
    stacked = torch.stack([u.to(candidates[0]) for u in candidates])  # [n, B, T, 2]
    controls = stacked.transpose(0, 1).double().cpu().numpy()  # [B, n, T, 2]
    x = np.repeat(x0.double().cpu().numpy(), n, axis=0)  # [B n, 5]
    states = np.empty((B * n, controls.shape[2], 5))  # [B n, T, 5]
    params = kernel_params(config.model, config.dt, np.float64)
    rollout_kernel(x, np.ascontiguousarray(controls.reshape(B * n, -1, 2)), params, states)
    cost = trajectory_cost(
        torch.from_numpy(states.reshape(B, n, -1, 5)).to(x0.device),
        goal[:, :2].double(),
        costmap.double(),
        grid,
        kappa,
        out_of_map.double(),
        (a, b, c),
        h,
        goal[:, 2].double(),
    )  # [B, n]
    pick = cost.argmin(dim=1)  # [B] the first of equal costs
    return stacked[pick, torch.arange(B)]
