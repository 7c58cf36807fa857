"""The closed loop of Table III: lidar -> mapper -> costmap -> MPPI -> vehicle, watched by a driver.

``navigate(world, course, costmapper, nu, config, seed)`` drives the simulated vehicle through the
course's waypoints. Every method runs the same stack; only the costmap differs:

- **Clock**: the vehicle is stepped every ``sim_dt`` = 0.05 s, the greatest common step of the
  lidar's 0.1 s and the MPC's 0.15 s.
- **Lidar** at 10 Hz -> **mapper**: each 0.1 s slot is one scan at the vehicle's pose (instant,
  level sensor). The map is refreshed at ``map_refresh_hz`` (2 Hz by default: a feature map, a
  costmap and, for the oracle, the true cost every 0.5 s) from the last ``n_scans`` slots, every
  ``scan_skip``-th counted back from the newest (``RollingMapper``). Only slots some refresh
  uses are ray-cast. Map and costmap take no simulated time (no latency).
- **Oracle**: the true cost on the map's cells, lethal cells raised to ``oracle_lethal_cost``
  (walls: at the true cost's 10 the planner trades a lethal cell for one metre of progress). A
  map cell is lethal when any of the world's 0.25 m cells in it is (``HazardMap.lethal_on``): the
  truth at the 0.5 m cells' centres missed single 0.25 m cells of slope past the limit, which the
  safety driver counts (the demo's course 23: a slope obstacle under a plan priced at most 3.1).
  Computed once on the maps' world-wide lattice and sliced per map (``OracleWalls``).
- **Costmap** -> **planner's footprint** -> **MPPI**: the planner scores a trajectory by the cost
  under its reference point, but the vehicle is 1.2 m wide, so it plans on the costmap's maximum
  over a disc of ``plan_footprint_m`` (its half width plus the map cell's quantization) around
  each cell (``footprint_costmap``; the same for every method), a trained method's costmap first
  multiplied by ``costmap_scale`` (``riskmap.eval.nav_scale``). MPPI runs the mpc preset (K 512,
  T 60, dt 0.15 s, 1.5-3.5 m/s), warm-started, goal = the next waypoint (moved beyond it when
  nearer than the plan's shortest reach, ``planner_goal``), solved every 0.15 s on the latest
  costmap; its first control is held for 0.15 s (three sim steps), so the warm start's one-step
  shift is exact.
- **Goal on the cost-to-go path** (``riskmap.eval.cost_to_go``): with ``carrot_m`` > 0 the
  planner's goal is the point ``carrot_m`` along the cheapest path to the waypoint on the
  planner's own (footprint, gated) costmap, recomputed with each map and waypoint, so a wall
  between the vehicle and the waypoint is driven around (the straight-line goal left the vehicle
  circling in front of it: "stuck").
- **Waypoint gate** (``waypoint_gate``): MPPI scores only where a plan ends, so near a waypoint
  the cheapest plan to the goal beyond it may arc around it outside the driver's 4 m, which the
  driver counts as a missed waypoint. The planner's costmap gets ``gate_cost`` per step on the
  band just past the driver's own line (through the waypoint, square to the leg's approach),
  outside ``gate_hole_m`` of the waypoint: the rule the driver checks, as a cost the planner
  sees. The same for every method, like the footprint.
- **Vehicle**: the planner's own kinematic bicycle (``rollout_kernel`` at sim_dt, float64), no
  process noise. A waypoint counts when the vehicle comes within ``reach_m`` (4 m) of it.
- **Safety driver** (``riskmap.eval.safety``, checked at every solve): a proxy of a human one
  (what it sees, its reaction distance, the ATV's 1.2 m footprint, the events it counts). An
  intervention moves the vehicle past the trouble as tele-operation would: for an obstacle, a
  hidden rock or stuck, ``skip_m`` (10 m) along the safe route on the true cost to the waypoint
  (``RouteMap.route``) onto a cell clear of hazards, or onto the waypoint if that is nearer; for a
  missed waypoint, onto the waypoint, facing its next leg's route. The teleport takes no time and
  its distance is not autonomous. After it the mapper is refilled with scans at the new pose and
  MPPI starts cold.
- **Metrics**: interventions by cause (and where), autonomous distance and time, mean speed, the
  risk exposure along the autonomous path (``riskmap.eval.exposure``: true cost per km, tall
  grass, hidden-risk cells, closest approach to lethal), waypoints reached, the trajectory every
  0.1 s, and the wall time per stage with the real-time factor (simulated s per wall s). The
  stages: lidar, mapping, costmap (with the oracle's truth and the planner's footprint), goal
  (the waypoint's gate and the cost-to-go path of the carrot), mppi (the solve), vehicle (the
  steps and their exposure), teleop.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from scipy import ndimage

from riskmap.costmaps.costmapper import Costmapper
from riskmap.eval.cost_to_go import carrot, cost_to_go_path
from riskmap.eval.course import NONE, Course, HazardMap, RouteMap
from riskmap.eval.exposure import Exposure, ExposureMap
from riskmap.eval.nav_config import (
    LOG_EVERY_STEPS,
    NAVIGATION_PRESETS,
    SCAN_INDEX_STRIDE,
    NavigationConfig,
    Progress,
)
from riskmap.eval.nav_results import NavigationResult
from riskmap.eval.nav_scale import scaled_costmap_factor
from riskmap.eval.oracle_walls import OracleWalls
from riskmap.eval.safety import Intervention, SafetyDriver
from riskmap.grid import GridSpec
from riskmap.mapping.rolling import RollingMapper
from riskmap.mppi import MPPI
from riskmap.mppi.model import kernel_params, rollout_kernel
from riskmap.sim.lidar import Lidar
from riskmap.sim.world import World

__all__ = [
    "LOG_EVERY_STEPS",
    "NAVIGATION_PRESETS",
    "SCAN_INDEX_STRIDE",
    "NavigationConfig",
    "Progress",
    "footprint_costmap",
    "navigate",
    "planner_goal",
    "waypoint_gate",
]


def navigate(
    world: World,
    course: Course,
    costmapper: Costmapper,
    nu: float,
    config: NavigationConfig,
    seed: int = 0,
    hazards: HazardMap | None = None,
    routes: RouteMap | None = None,
    progress: Callable[[Progress], None] | None = None,
    device: torch.device | str | None = None,
) -> NavigationResult:
    """Drive ``course`` in ``world`` on ``costmapper``'s costmaps at CVaR level ``nu``.

    seed: the MPPI noise and the lidar's scan indices. hazards, routes: the world's
    ``hazard_map`` (with ``config.safety.footprint_m``) and ``RouteMap`` if already built (a
    hazard map of another footprint is refused). progress: called once per map refresh.
    device: where the MPPI solves run (default the CPU's numba kernel; elsewhere the torch
    backend on that device).
    """
    from riskmap.eval.course import hazard_map

    t0 = time.perf_counter()
    if hazards is None:
        hazards = hazard_map(world, config.safety.footprint_m)
    if abs(hazards.footprint_m - config.safety.footprint_m) > 1e-9:
        raise ValueError(
            f"hazards were grown by a {hazards.footprint_m} m footprint; the safety driver's is "
            f"{config.safety.footprint_m} m (build them with hazard_map(world, "
            "config.safety.footprint_m))"
        )
    if routes is None:
        routes = RouteMap.of(world)
    exposure = ExposureMap.of(world, hazards.distance)
    loop = _Loop(world, course, costmapper, nu, config, seed, hazards, routes, exposure, device)
    wall0 = time.perf_counter()
    loop.stage["setup"] = wall0 - t0
    with _threads(config.threads):
        return loop.run(progress, wall0)


@contextmanager
def _threads(n: int | None) -> Iterator[None]:
    """numba's and torch's thread counts set to n inside the block (unchanged for None)."""
    if n is None:
        yield
        return
    import numba

    saved = (numba.get_num_threads(), torch.get_num_threads())
    numba.set_num_threads(min(n, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    torch.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(saved[0])
        torch.set_num_threads(saved[1])


class _Loop:
    """The state of one drive (kept out of ``navigate`` so each stage is a short method)."""

    def __init__(
        self,
        world: World,
        course: Course,
        costmapper: Costmapper,
        nu: float,
        config: NavigationConfig,
        seed: int,
        hazards: HazardMap,
        routes: RouteMap,
        exposure: ExposureMap,
        device: torch.device | str | None = None,
    ) -> None:
        self.world, self.course, self.costmapper, self.nu = world, course, costmapper, float(nu)
        self.config, self.seed, self.hazards, self.routes = config, int(seed), hazards, routes
        self.lidar = Lidar(config.lidar)
        self.mppi = MPPI.on_device(config.mppi, device, seed=self.seed)
        self.params = kernel_params(config.mppi.model, config.sim_dt, np.float64)
        self.needs_truth = costmapper.needs_truth
        self.scale = np.float32(scaled_costmap_factor(costmapper.method, config.costmap_scale))
        reach = 0.5 * max(config.map.size_m) + config.map.resolution  # [m] past the world
        self.walls = OracleWalls(world, hazards, config.oracle_lethal_cost, reach)
        self.exposure_map = exposure
        m = config.mppi
        self.min_travel_m = m.model.v_min * m.horizon * m.dt if config.pass_through_goal else 0.0
        self.exposure = Exposure()
        self.slots: deque[tuple[int, np.ndarray | None]] = deque(maxlen=config.n_scans)
        stages = ("lidar", "mapping", "costmap", "goal", "mppi", "vehicle", "teleop")
        self.stage = {k: 0.0 for k in stages}
        v0 = config.mppi.model.v_min
        self.state = np.array([*course.start, course.start_yaw, v0, 0.0], dtype=np.float64)
        self.driver = SafetyDriver(
            hazards, course.waypoints, course.start, config.safety, routes=routes
        )
        self.costmap: np.ndarray | None = None  # [1, nx, ny]
        self.grid: Any = None
        self.solution: Any = None
        self.control = np.zeros(2)
        self.scan_count = 0
        self.gated: tuple[int, np.ndarray] | None = None  # (target, costmap with its gate)
        self.path: tuple[int, np.ndarray] | None = None  # (target, cost-to-go path [M, 2])
        m = config.mppi
        self.step_m = 0.5 * (m.model.v_min + m.model.v_max) * m.dt  # [m/step] at mid speed

    def run(self, progress: Callable[[Progress], None] | None, wall0: float) -> NavigationResult:
        c = self.config
        log_t: list[float] = []
        log_s: list[np.ndarray] = []
        log_g: list[int] = []
        segment, teleop = 0, 0.0
        self._refill(0)
        self._refresh_map()
        max_steps = round(c.max_time_s / c.sim_dt)
        step = 0
        while step < max_steps and not self.driver.done:
            t = step * c.sim_dt
            if step % c.steps_per_scan == 0:
                slot = step // c.steps_per_scan
                if step > 0:
                    self._scan(slot)
                    if slot % c.slots_per_map == 0:
                        self._refresh_map()
                        if progress is not None:
                            progress(self._progress(t, wall0))
            if step % c.steps_per_control == 0:
                predicted = self._solve()
                intervention = self.driver.observe(t, self.state[:2], predicted)
                if intervention is not None:
                    before = self.state[:2].copy()
                    self._teleport(intervention)
                    teleop += float(np.linalg.norm(self.state[:2] - before))
                    segment += 1
                    self._refill(step // c.steps_per_scan)
                    self._refresh_map()
                    self.driver.resume(t, self.state[:2])
                    if self.driver.done:
                        break
                    predicted = self._solve()
            if step % LOG_EVERY_STEPS == 0:
                log_t.append(t)
                log_s.append(self.state.copy())
                log_g.append(segment)
            self._step_vehicle()
            step += 1
        log_t.append(step * c.sim_dt)
        log_s.append(self.state.copy())
        log_g.append(segment)
        return NavigationResult(
            method=self.costmapper.method,
            nu=self.nu,
            course=self.course,
            completed=self.driver.done,
            interventions=list(self.driver.interventions),
            waypoints_reached=sum(1 for _, _, auto in self.driver.reached if auto),
            autonomous_distance_m=self.exposure.distance_m,
            autonomous_time_s=step * c.sim_dt,
            tall_grass_distance_m=self.exposure.tall_grass_m,
            hidden_risk_distance_m=self.exposure.hidden_risk_m,
            true_cost_integral=self.exposure.true_cost_integral,
            min_lethal_distance_m=self.exposure.min_lethal_m,
            teleop_distance_m=teleop,
            wall_s=time.perf_counter() - wall0,
            stage_wall_s=dict(self.stage),
            times=np.asarray(log_t),
            states=np.asarray(log_s),
            segments=np.asarray(log_g, dtype=np.int32),
        )

    def _progress(self, t: float, wall0: float) -> Progress:
        return Progress(
            time_s=t,
            target=self.driver.target,
            waypoints=len(self.course.waypoints),
            interventions=len(self.driver.counted),
            wall_s=time.perf_counter() - wall0,
        )

    def _needed(self, slot: int) -> bool:
        """Whether a regular map refresh uses scan slot ``slot``."""
        c = self.config
        return any((slot + j * c.scan_skip) % c.slots_per_map == 0 for j in range(c.scans_per_map))

    def _scan(self, slot: int) -> None:
        points = self._cast() if self._needed(slot) else None
        self.slots.append((slot, points))

    def _cast(self) -> np.ndarray:
        t0 = time.perf_counter()
        pose = (self.state[0], self.state[1], None, self.state[2])
        index = self.seed * SCAN_INDEX_STRIDE + self.scan_count
        self.scan_count += 1
        points = self.lidar.scan_points(self.world, pose, index=index)  # scan(...).points
        self.stage["lidar"] += time.perf_counter() - t0
        return points

    def _refill(self, slot: int) -> None:
        """Fill every buffer slot with a scan at the current pose (start, after a teleport)."""
        self.slots.clear()
        for k in range(self.config.n_scans):
            self.slots.append((slot - self.config.n_scans + 1 + k, self._cast()))
        self.solution = None

    def _refresh_map(self) -> None:
        c = self.config
        t0 = time.perf_counter()
        used = list(self.slots)[::-1][:: c.scan_skip]  # newest first
        mapper = RollingMapper(c.map, n_scans=len(used), skip=1)
        z = float(self.world.height_at(self.state[:2]))
        pose = (self.state[0], self.state[1], z, self.state[2])
        for _, points in reversed(used):
            if points is None:
                raise AssertionError("a map used a scan slot that was not cast")
            mapper.add(points, pose)
        features = mapper.features()
        t1 = time.perf_counter()
        self.stage["mapping"] += t1 - t0
        costmapper = self.costmapper
        if self.needs_truth:  # the oracle: made for this map's true cost, lethal cells walls
            truth = torch.from_numpy(self.walls.on(features.grid)[None])  # [1, nx, ny]
            costmapper = costmapper.with_truth(truth)
        with torch.inference_mode():
            raw = torch.from_numpy(np.ascontiguousarray(features.data[None], dtype=np.float32))
            costmap = costmapper.costmap(raw, self.nu)
        costmap_np = np.asarray(costmap.detach().cpu().numpy(), dtype=np.float32)
        if not np.all(np.isfinite(costmap_np)):
            raise ValueError(f"the {self.costmapper.name} costmap holds non-finite values")
        if self.scale != 1:  # a trained method's costmap against the goal term (costmap_scale)
            costmap_np = costmap_np * self.scale
        self.costmap = footprint_costmap(costmap_np, features.grid, c.plan_footprint_m)
        self.grid = features.grid
        self.gated = self.path = None
        self.stage["costmap"] += time.perf_counter() - t1

    def _solve(self) -> np.ndarray:
        """Re-plan from the current state; returns the plan's xy [T, 2] [m]."""
        t0 = time.perf_counter()
        waypoint = self.course.waypoints[min(self.driver.target, len(self.course.waypoints) - 1)]
        costmap = self._gated_costmap()
        goal = self._carrot(waypoint, costmap)
        goal = planner_goal(goal, self.state[:2], self.min_travel_m)
        t1 = time.perf_counter()
        self.stage["goal"] += t1 - t0
        self.solution = self.mppi.solve(
            self.state[None],
            goal[None],
            costmap,
            self.grid,
            warm_start=self.solution,
        )
        self.control = np.asarray(self.solution.controls[0, 0], dtype=np.float64)
        predicted = np.asarray(self.solution.trajectory[0, :, :2], np.float64)
        self.stage["mppi"] += time.perf_counter() - t1
        return predicted

    def _carrot(self, waypoint: np.ndarray, costmap: np.ndarray) -> np.ndarray:
        """The planner's goal [2] [m] on the cost-to-go path (the path cached per map and
        waypoint); the waypoint itself with ``carrot_m`` 0."""
        c = self.config
        if c.carrot_m <= 0 or self.costmap is None:
            return waypoint
        if self.path is None or self.path[0] != self.driver.target:
            path = cost_to_go_path(
                costmap[0], self.grid, self.state[:2], waypoint, c.mppi.goal_weight, self.step_m
            )
            self.path = (self.driver.target, path)
        return carrot(self.path[1], self.state[:2], waypoint, c.carrot_m)

    def _gated_costmap(self) -> np.ndarray:
        """The planner's costmap [1, nx, ny] with the current waypoint's gate (cached per map
        and waypoint)."""
        c, target = self.config, self.driver.target
        if c.gate_cost <= 0 or self.driver.done or self.costmap is None:
            return self.costmap  # type: ignore[return-value]
        if self.gated is None or self.gated[0] != target:
            band = waypoint_gate(
                self.grid,
                self.course.waypoints[target],
                self.driver.leg_start,
                c.gate_hole_m,
                c.gate_band_m,
                c.safety.pass_zone_m,
            )
            gate = np.where(band, np.float32(c.gate_cost), np.float32(0.0))
            self.gated = (target, (self.costmap + gate[None]).astype(np.float32))
        return self.gated[1]

    def _step_vehicle(self) -> None:
        """One sim step under the held control; its exposure is added."""
        t0 = time.perf_counter()
        out = np.empty((1, 1, 5))
        rollout_kernel(self.state[None], self.control[None, None], self.params, out)
        self.exposure_map.segment(self.exposure, np.stack([self.state[:2], out[0, 0, :2]]))
        self.state = out[0, 0].copy()
        self.stage["vehicle"] += time.perf_counter() - t0

    def _teleport(self, intervention: Intervention) -> None:
        """Move the vehicle past the trouble (see the module docstring); records the landing."""
        t0 = time.perf_counter()
        waypoints, s = self.course.waypoints, self.config.safety
        if intervention.cause == "missed_waypoint":
            i = intervention.waypoint
            landing = waypoints[i]
            nxt = self.course.routes[i + 1] if i + 1 < len(waypoints) else None
            yaw = _route_heading(nxt, 0) if nxt is not None else float(self.state[2])
        else:
            goal = waypoints[intervention.waypoint]
            route = self.routes.route(self.state[:2], goal)
            landing, yaw = goal, float(self.state[2])
            if route is not None:
                k = _landing_index(route, self.hazards, s.skip_m)
                landing, yaw = route[k], _route_heading(route, k)
        self.state = np.array([landing[0], landing[1], yaw, self.config.mppi.model.v_min, 0.0])
        self.driver.interventions[-1] = replace(
            intervention, landing_xy=(float(landing[0]), float(landing[1]))
        )
        self.stage["teleop"] += time.perf_counter() - t0


def planner_goal(waypoint: np.ndarray, xy: np.ndarray, min_travel_m: float) -> np.ndarray:
    """The planner's goal [2] [m] for a waypoint [2] seen from the vehicle at xy [2]: the
    waypoint itself when at least min_travel_m [m] away, else the point min_travel_m from xy on
    the ray from xy through the waypoint (so the straight plan runs through the waypoint)."""
    offset = np.asarray(waypoint, np.float64) - np.asarray(xy, np.float64)
    d = float(np.hypot(offset[0], offset[1]))
    if d >= min_travel_m or d < 1e-9:
        return np.asarray(waypoint, np.float64)
    return np.asarray(xy, np.float64) + offset * (min_travel_m / d)


def waypoint_gate(
    grid: GridSpec,
    waypoint: np.ndarray,
    leg_start: np.ndarray,
    hole_m: float,
    band_m: float,
    zone_m: float,
) -> np.ndarray:
    """bool [nx, ny]: the cells of ``grid`` whose centres lie past the line through waypoint [2]
    [m] square to the approach leg_start [2] -> waypoint, by at most band_m [m], within zone_m
    [m] of the waypoint and more than hole_m [m] from it: where a vehicle crossing the line
    drives past the waypoint (``riskmap.eval.safety.passed_waypoint``). All False when
    leg_start is the waypoint (no approach)."""
    waypoint = np.asarray(waypoint, np.float64)
    approach = waypoint - np.asarray(leg_start, np.float64)
    norm = float(np.hypot(approach[0], approach[1]))
    if norm < 1e-9:
        return np.zeros(grid.shape, dtype=bool)
    offset = grid.cell_centers() - waypoint  # [nx, ny, 2] [m]
    along = offset @ (approach / norm)  # [nx, ny] [m] past the line
    distance = np.hypot(offset[..., 0], offset[..., 1])  # [nx, ny] [m]
    return (along > 0.0) & (along <= band_m) & (distance > hole_m) & (distance <= zone_m)


def footprint_costmap(costmap: np.ndarray, grid: GridSpec, radius_m: float) -> np.ndarray:
    """The costmap [B, nx, ny] on ``grid`` as a vehicle of ``radius_m`` [m] feels it: each cell
    takes the maximum over the cells whose centres lie within radius_m of its centre (the cell
    itself only, for radius_m below one cell)."""
    r = int(radius_m / grid.resolution + 1e-9)
    if r < 1:
        return costmap
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = (xx * xx + yy * yy) * grid.resolution**2 <= radius_m**2 + 1e-9
    return np.stack(
        [ndimage.maximum_filter(c, footprint=disc, mode="nearest") for c in costmap]
    ).astype(costmap.dtype)


def _landing_index(route: np.ndarray, hazards: HazardMap, skip_m: float) -> int:
    """The first point of route [M, 2] at least skip_m along it whose footprint is clear of
    hazards; the route's end (the waypoint) if none."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    clear = hazards.danger_at(route) == NONE
    ok = np.flatnonzero((arc >= skip_m) & clear)
    return int(ok[0]) if len(ok) else len(route) - 1


def _route_heading(route: np.ndarray, k: int, ahead: int = 3) -> float:
    """Heading [rad] of route [M, 2] at point k (toward the point ``ahead`` further)."""
    j = min(k + ahead, len(route) - 1)
    i = max(min(k, j - 1), 0)
    d = route[j] - route[i]
    return float(math.atan2(d[1], d[0])) if np.any(d) else 0.0
