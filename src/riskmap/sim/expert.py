"""The expert driver: routes on the hidden true cost, drives them with pure pursuit.

The expert must not share the learner's solver (riskmap's MPPI), so a learner cannot win by
reproducing its optimiser. It works like a careful human with a map:

1. **Route** (``plan_route``): the cheapest 8-connected path over the planning grid from start to
   goal, minimising sum over the path of (length_cost + route_cost) per metre, where route_cost is
   the true cost times a smooth log-normal "taste" field drawn per run (so when two routes cost
   about the same, runs pick either). The price of a metre, ``length_cost`` (0.3), is small
   against the true cost's contrast between classes (trail 0, dirt 0.15, bush 4), so detours
   around costly ground and onto trails pay within a window. Lethal cells, grown by
   ``lethal_margin_m``, are impassable. Dijkstra runs in scipy's compiled ``csgraph``. The path is
   resampled every metre and smoothed by a moving average (kept only if it stays off the grown
   lethal cells).
2. **Speed** (``speed_profile``): per point, v_terrain = v_min + (cruise_speed - v_min)
   exp(-cost / speed_cost_scale) (8 m/s on a straight trail, about 6 on dirt, 5 in low grass,
   2-5 in tall grass, 2 in bushes and on steep slopes, whose true cost is higher), capped by
   sqrt(lateral_accel_max / curvature) and by the steer rate, scaled by a per-run jitter, then
   limited by forward (accel_max) and backward (brake_max) passes.
3. **Tracking** (``drive``): pure pursuit on the same kinematic bicycle as the planner
   (``riskmap.mppi.model``) at dt, lookahead max(lookahead_min_m, lookahead_time_s v), plus small
   process noise on speed and heading. The run ends at the goal (within ``goal_tolerance_m``),
   after ``max_time_s``, or as soon as the vehicle enters a lethal cell (reported, so the caller
   discards the run and counts it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from riskmap.grid import GridSpec
from riskmap.mppi.config import BicycleConfig
from riskmap.mppi.model import kernel_params, rollout_kernel

FACE_ROUTE_M = 10
"""With ``face_route`` the start faces the route point this far ahead [m] (points 1 m apart)."""
_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True)
class ExpertConfig:
    """How the expert plans and drives."""

    model: BicycleConfig = field(default_factory=BicycleConfig)
    """The vehicle (the planner's bicycle; v limits are the expert's speed range)."""
    dt: float = 0.1
    """Control and logging step [s]."""
    lethal_margin_m: float = 2.0
    """Lethal cells are grown by this much before routing [m]: half the vehicle's width plus the
    tracking error of pure pursuit with the paper's slow steering (0.2 rad/s; measured <= 2.6 m)."""
    length_cost: float = 0.3
    """Price of a metre of route [cost per metre], added to the true cost: small against the
    classes' contrast, so the terrain decides the route (1.0 makes nearly straight routes)."""
    cruise_speed: float = 8.0
    """Speed on cost-0 ground [m/s] (a straight trail; the paper's trail speeds are 8-10 m/s);
    in (v_min, v_max] of ``model``."""
    exposure_weighting: bool = True
    """Price the true cost per second spent on it rather than per metre (``route_cost``)."""
    taste_sigma: float = 0.15
    """Std of the log of the per-run multiplicative route-cost noise."""
    taste_length_m: float = 15.0
    """Correlation length of that noise [m]."""
    speed_cost_scale: float = 0.5
    """Cost at which the terrain speed falls to 1/e of the way from cruise_speed to v_min."""
    lateral_accel_max: float = 2.5
    """Lateral acceleration limit of the speed profile [m/s^2]."""
    accel_max: float = 2.0
    """Longitudinal acceleration limit of the speed profile [m/s^2]."""
    brake_max: float = 3.0
    """Deceleration limit of the speed profile [m/s^2]."""
    speed_jitter: float = 0.15
    """Per-run speed factor drawn uniformly from [1 - jitter, 1]."""
    smoothing_m: float = 11.0
    """Moving-average window of the route [m]."""
    curvature_scale_m: float = 10.0
    """The speed profile reads the curvature of circles through route points this far apart [m]
    (the tracker does not follow the 1 m wiggles of a grid route; they must not slow it)."""
    lookahead_time_s: float = 1.5
    """Pure-pursuit lookahead per m/s of speed [s]."""
    lookahead_min_m: float = 8.0
    """Shortest lookahead [m]."""
    speed_noise: float = 0.05
    """Std of the process noise on speed per step [m/s]."""
    yaw_noise: float = 0.002
    """Std of the process noise on heading per step [rad]."""
    goal_tolerance_m: float = 3.0
    """Distance at which the goal counts as reached [m]."""
    max_time_s: float = 120.0
    """Longest run [s]."""
    sighted: bool = False
    """Price the terrain as a driver who sees only what is in view (``drive``'s ``observe``):
    the true cost on the cells the vehicle's registered scans hold, ``unknown_cost`` elsewhere,
    replanned every ``replan_s``; off, the expert routes on the true cost everywhere."""
    unknown_cost: float = 1.9
    """With ``sighted``: the true cost the expert expects of ground it has not seen (the mean
    true cost of passable ground over the heldout worlds, 1.86-1.88 on two of them)."""
    replan_s: float = 1.0
    """With ``sighted``: the time between two routes planned on what is in view [s] (one map
    buffer; a whole number of dt)."""

    def __post_init__(self) -> None:
        positive = (
            "curvature_scale_m",
            "dt",
            "speed_cost_scale",
            "lateral_accel_max",
            "accel_max",
            "brake_max",
            "smoothing_m",
            "lookahead_time_s",
            "lookahead_min_m",
            "goal_tolerance_m",
            "max_time_s",
            "taste_length_m",
            "length_cost",
            "replan_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ExpertConfig.{name} must be a finite number > 0, got {value}")
        if not self.model.v_min < self.cruise_speed <= self.model.v_max:
            raise ValueError(
                f"cruise_speed must be in (v_min, v_max] = ({self.model.v_min}, "
                f"{self.model.v_max}] m/s, got {self.cruise_speed}"
            )
        if not 0.0 <= self.speed_jitter < 1.0:
            raise ValueError(f"speed_jitter must be in [0, 1), got {self.speed_jitter}")
        if not (math.isfinite(self.unknown_cost) and self.unknown_cost >= 0):
            raise ValueError(f"unknown_cost must be a finite number >= 0, got {self.unknown_cost}")
        if abs(self.replan_s / self.dt - round(self.replan_s / self.dt)) > 1e-9:
            raise ValueError(
                f"replan_s must be a whole number of dt ({self.dt} s), got {self.replan_s}"
            )

    @property
    def replan_steps(self) -> int:
        """``replan_s`` in control steps."""
        return max(round(self.replan_s / self.dt), 1)


@dataclass(frozen=True)
class ExpertRun:
    """One drive of the expert."""

    states: np.ndarray
    """float64 [N, 5] states (x, y, yaw, v, delta) every dt, starting at the start state."""
    route: np.ndarray
    """float64 [M, 2] the smoothed route it tracked [m]."""
    reached: bool
    """Whether it came within goal_tolerance_m of the goal."""
    entered_lethal: bool
    """Whether it entered a lethal cell (the run stops there; callers discard such runs)."""


def plan_route(
    grid: GridSpec,
    cost: np.ndarray,
    lethal: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    config: ExpertConfig,
    rng: np.random.Generator,
    taste: np.ndarray | None = None,
) -> np.ndarray | None:
    """Smoothed route [M, 2] [m] from start [2] to goal [2], or None if the goal is unreachable.

    cost: float [nx, ny] true cost (finite, >= 0); lethal: bool [nx, ny]; both on ``grid``.
    taste: float [nx, ny] the run's multiplicative route-cost noise (``taste_field``), or None
    to draw it from rng.
    """
    grid.check_array(cost, "cost")
    grid.check_array(lethal, "lethal")
    blocked = _grow(lethal, config.lethal_margin_m / grid.resolution)
    ij = grid.world_to_cell(np.stack([start, goal]))
    if not np.all(grid.cell_in_bounds(ij)):
        raise ValueError(f"start {start} or goal {goal} lies outside the grid {grid.extent}")
    blocked[tuple(ij[0])] = False  # the vehicle is where it is
    if blocked[tuple(ij[1])]:
        return None
    if taste is None:
        taste = taste_field(grid, config, rng)
    node_cost = config.length_cost + route_cost(np.maximum(cost, 0.0), config) * taste  # per m
    graph = _grid_graph(node_cost, blocked, grid.resolution)
    flat = ij[:, 0] * grid.shape[1] + ij[:, 1]
    distance, predecessors = csgraph.dijkstra(graph, indices=int(flat[0]), return_predecessors=True)
    if not np.isfinite(distance[flat[1]]):
        return None
    path = _backtrack(predecessors, int(flat[0]), int(flat[1]))
    cells = np.column_stack(np.unravel_index(path, grid.shape))
    route = grid.cell_to_world(cells)
    route[0], route[-1] = start, goal
    return _smoothed(route, blocked, grid, config.smoothing_m)


def taste_field(grid: GridSpec, config: ExpertConfig, rng: np.random.Generator) -> np.ndarray:
    """A run's taste: exp(taste_sigma * a unit smooth Gaussian field) [nx, ny] on ``grid``."""
    return np.exp(config.taste_sigma * _smooth_noise(grid, config.taste_length_m, rng))


def sighted_cost(cost: np.ndarray, known: np.ndarray, unknown_cost: float) -> np.ndarray:
    """The cost a sighted expert routes on: cost [nx, ny] where known [nx, ny] (bool: the cells
    its scans hold), ``unknown_cost`` elsewhere."""
    if known.shape != cost.shape:
        raise ValueError(f"known must have the cost's shape {cost.shape}, got {known.shape}")
    return np.where(known, cost, unknown_cost)


Observer = Callable[[list[np.ndarray]], "np.ndarray | None"]
"""A sighted expert's eyes: given its states so far (each [5], the last the current one), the
bool [nx, ny] cells of the planning grid in view now, or None where it does not replan."""


def terrain_speed(cost: np.ndarray, config: ExpertConfig) -> np.ndarray:
    """The speed [m/s] the expert picks on ground of true cost [...] (before curvature limits):
    v_min + (cruise_speed - v_min) exp(-cost / speed_cost_scale)."""
    v_min = config.model.v_min
    return np.asarray(
        v_min + (config.cruise_speed - v_min) * np.exp(-cost / config.speed_cost_scale)
    )


def route_cost(cost: np.ndarray, config: ExpertConfig) -> np.ndarray:
    """The route's price of a metre on ground of true cost [...], beyond ``length_cost``.

    With ``exposure_weighting`` the cost is paid per second spent on the ground, as the planner
    that scores it sums cost per step: cost * cruise_speed / terrain_speed(cost), so slow, costly
    ground weighs more than its cost says; otherwise the cost itself.
    """
    if not config.exposure_weighting:
        return cost
    return np.asarray(cost * config.cruise_speed / terrain_speed(cost, config))


def speed_profile(
    route: np.ndarray, point_cost: np.ndarray, config: ExpertConfig, jitter: float
) -> np.ndarray:
    """Target speed [M] [m/s] along a route [M, 2] with per-point true cost [M]."""
    model = config.model
    top = config.cruise_speed
    v = terrain_speed(point_cost, config)
    # Curvature at the scale the vehicle drives (the 1 m wiggles of a grid route do not count).
    curvature = _curvature(route, stride=max(round(config.curvature_scale_m), 1))
    v = np.minimum(v, np.sqrt(config.lateral_accel_max / np.maximum(curvature, 1e-9)))
    # The steer can only turn at steer_rate_limit: v <= rate / |d delta / ds|, delta = atan(L k).
    steer = np.arctan(model.wheelbase * curvature)
    arc = np.maximum(np.linalg.norm(np.gradient(route, axis=0), axis=1), 1e-9)
    steer_per_m = np.abs(np.gradient(steer)) / arc
    v = np.minimum(v, model.steer_rate_limit / np.maximum(steer_per_m, 1e-9))
    v = np.clip(v * jitter, model.v_min, top)
    step = np.linalg.norm(np.diff(route, axis=0), axis=1)
    for i in range(1, len(v)):  # accelerate no harder than accel_max
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * config.accel_max * step[i - 1]))
    for i in range(len(v) - 2, -1, -1):  # brake no harder than brake_max
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * config.brake_max * step[i]))
    return v


def drive(
    grid: GridSpec,
    cost: np.ndarray,
    lethal: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    config: ExpertConfig,
    rng: np.random.Generator,
    face_route: bool = False,
    observe: Observer | None = None,
) -> ExpertRun | None:
    """Plan and drive from start state [5] to goal [2]; None if no route exists.

    face_route: start heading along the route (toward its point ``FACE_ROUTE_M`` ahead) instead
    of start[2], as a driver who has just set off does; no run then begins with a U-turn.
    observe: with ``config.sighted`` (required then), called before every step; where it
    returns the cells in view, the expert replans from where it is on ``sighted_cost`` (the
    first route, on the true cost, only says the goal is reachable and where to face). Its
    speed reads the true cost of the ground it is on (a driver feels the ground it drives).
    """
    if config.sighted and observe is None:
        raise ValueError("a sighted expert (ExpertConfig.sighted) needs observe, got None")
    start = np.array(start, dtype=np.float64)
    goal = np.asarray(goal, float)
    route = plan_route(grid, cost, lethal, start[:2], goal, config, rng)
    if route is None:
        return None
    if face_route:
        ahead = route[min(FACE_ROUTE_M, len(route) - 1)] - route[0]
        start[2] = math.atan2(ahead[1], ahead[0])
    jitter = 1.0 - rng.uniform(0, config.speed_jitter)
    speeds = _route_speeds(grid, cost, route, config, jitter)
    replan = None
    if config.sighted and observe is not None:
        replan = _replanner(grid, cost, lethal, goal, config, rng, jitter, observe)
    states, entered_lethal, route = _track(grid, lethal, route, speeds, start, config, rng, replan)
    reached = bool(np.linalg.norm(states[-1, :2] - route[-1]) <= config.goal_tolerance_m)
    return ExpertRun(states=states, route=route, reached=reached, entered_lethal=entered_lethal)


Replan = Callable[[list[np.ndarray]], "tuple[np.ndarray, np.ndarray] | None"]
"""Given the states so far, a new (route [M, 2], speeds [M]) or None (keep the current one)."""


def _route_speeds(
    grid: GridSpec, cost: np.ndarray, route: np.ndarray, config: ExpertConfig, jitter: float
) -> np.ndarray:
    """``speed_profile`` of route [M, 2] on the true cost of its cells [M] [m/s]."""
    route_ij = np.clip(grid.world_to_cell(route), 0, np.array(grid.shape) - 1)
    return speed_profile(route, cost[route_ij[:, 0], route_ij[:, 1]], config, jitter)


def _replanner(
    grid: GridSpec,
    cost: np.ndarray,
    lethal: np.ndarray,
    goal: np.ndarray,
    config: ExpertConfig,
    rng: np.random.Generator,
    jitter: float,
    observe: Observer,
) -> Replan:
    """The sighted expert's replanning: where ``observe`` gives the cells in view, the route
    from the current xy to the goal on ``sighted_cost`` (the run's one taste field; lethal
    cells stay impassable everywhere), or None where none exists."""
    taste = taste_field(grid, config, rng)

    def replan(states: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
        known = observe(states)
        if known is None:
            return None
        seen = sighted_cost(cost, known, config.unknown_cost)
        here = states[-1][:2]
        route = plan_route(grid, seen, lethal, here, goal, config, rng, taste=taste)
        if route is None:
            return None
        return route, _route_speeds(grid, cost, route, config, jitter)

    return replan


def _track(
    grid: GridSpec,
    lethal: np.ndarray,
    route: np.ndarray,
    speeds: np.ndarray,
    start: np.ndarray,
    config: ExpertConfig,
    rng: np.random.Generator,
    replan: Replan | None = None,
) -> tuple[np.ndarray, bool, np.ndarray]:
    """Pure pursuit along route at speeds, switching to replan's routes where it gives one;
    returns (states [N, 5], entered_lethal, the last route [M, 2])."""
    model, dt = config.model, config.dt
    params = kernel_params(model, dt, np.float64)
    state = start.copy()
    states = [state.copy()]
    control = np.empty((1, 1, 2))
    out = np.empty((1, 1, 5))
    nearest = 0
    for _ in range(int(config.max_time_s / dt)):
        if replan is not None:
            new = replan(states)
            if new is not None:
                (route, speeds), nearest = new, 0
        window = route[nearest : nearest + 50]
        nearest += int(np.argmin(np.linalg.norm(window - state[:2], axis=1)))
        if np.linalg.norm(state[:2] - route[-1]) <= config.goal_tolerance_m:
            break
        lookahead = max(config.lookahead_min_m, config.lookahead_time_s * state[3])
        target = _lookahead_point(route, nearest, state[:2], lookahead)
        alpha = math.atan2(target[1] - state[1], target[0] - state[0]) - state[2]
        steer = math.atan2(2.0 * model.wheelbase * math.sin(alpha), lookahead)
        control[0, 0] = (speeds[nearest], steer)
        rollout_kernel(state[None], control, params, out)
        state = out[0, 0].copy()
        state[2] += config.yaw_noise * rng.standard_normal()
        state[3] = max(0.0, state[3] + config.speed_noise * rng.standard_normal())
        states.append(state.copy())
        ij = grid.world_to_cell(state[:2])
        if not grid.cell_in_bounds(ij) or lethal[ij[0], ij[1]]:
            return np.array(states), True, route
    return np.array(states), False, route


def _lookahead_point(route: np.ndarray, start: int, xy: np.ndarray, lookahead: float) -> np.ndarray:
    """The first route point at least ``lookahead`` metres from xy after index start."""
    ahead = route[start:]
    far = np.nonzero(np.linalg.norm(ahead - xy, axis=1) >= lookahead)[0]
    return ahead[far[0]] if len(far) else route[-1]


def _grow(mask: np.ndarray, cells: float) -> np.ndarray:
    """mask dilated by a disc of radius ``cells``."""
    r = math.ceil(cells)
    if r <= 0:
        return mask.copy()
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return ndimage.binary_dilation(mask, structure=(xx * xx + yy * yy) <= cells * cells)


def _smooth_noise(grid: GridSpec, length_m: float, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance Gaussian random field [nx, ny] with correlation length ~ length_m."""
    sigma = max(length_m / grid.resolution / 2.0, 0.5)
    field = ndimage.gaussian_filter(rng.standard_normal(grid.shape), sigma, mode="wrap")
    return field / max(float(field.std()), 1e-12)


def _grid_graph(node_cost: np.ndarray, blocked: np.ndarray, resolution: float) -> sparse.csr_matrix:
    """8-connected graph over free cells; edge weight = length [m] x mean of the two node costs."""
    nx, ny = node_cost.shape
    ids = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, weights = [], [], []
    for di, dj in _NEIGHBOURS:
        src = ids[max(0, -di) : nx - max(0, di), max(0, -dj) : ny - max(0, dj)]
        dst = ids[max(0, di) : nx - max(0, -di), max(0, dj) : ny - max(0, -dj)]
        src, dst = src.ravel(), dst.ravel()
        free = ~blocked.ravel()[src] & ~blocked.ravel()[dst]
        src, dst = src[free], dst[free]
        length = resolution * math.hypot(di, dj)
        weights.append(length * 0.5 * (node_cost.ravel()[src] + node_cost.ravel()[dst]))
        rows.append(src)
        cols.append(dst)
    return sparse.csr_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
        shape=(nx * ny, nx * ny),
    )


def _backtrack(predecessors: np.ndarray, start: int, goal: int) -> np.ndarray:
    path = [goal]
    while path[-1] != start:
        path.append(int(predecessors[path[-1]]))
    return np.array(path[::-1])


def _smoothed(
    route: np.ndarray, blocked: np.ndarray, grid: GridSpec, window_m: float
) -> np.ndarray:
    """Route resampled every metre and moving-averaged, unless that touches a blocked cell."""
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    s = np.linspace(0.0, length[-1], max(int(length[-1]) + 1, 2))
    resampled = np.column_stack([np.interp(s, length, route[:, k]) for k in range(2)])
    window = max(int(window_m), 1) | 1
    pad = window // 2
    padded = np.pad(resampled, ((pad, pad), (0, 0)), mode="edge")
    kernel = np.ones(window) / window
    smooth = np.column_stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(2)])
    smooth[0], smooth[-1] = route[0], route[-1]
    ij = np.clip(grid.world_to_cell(smooth), 0, np.array(grid.shape) - 1)
    return resampled if blocked[ij[:, 0], ij[:, 1]].any() else smooth


def _curvature(route: np.ndarray, stride: int = 1) -> np.ndarray:
    """Unsigned curvature [1/m] at each point of a route resampled every metre: the circle
    through the points ``stride`` before and after it (0 within ``stride`` of the ends)."""
    curvature = np.zeros(len(route))
    if len(route) < 2 * stride + 1:
        return curvature
    a, b, c = route[: -2 * stride], route[stride:-stride], route[2 * stride :]
    ab, bc, ca = (np.linalg.norm(u, axis=1) for u in (b - a, c - b, a - c))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    curvature[stride:-stride] = 2.0 * cross / np.maximum(ab * bc * ca, 1e-12)
    return curvature
