"""Closed-loop navigation over a course (the paper's Table III), one stack for every method.

``navigate(world, course, costmapper, nu, config, seed)`` drives the simulated vehicle through the
course's waypoints. Every method runs the same stack; only the costmap differs:

- **Clock**: the vehicle is stepped every ``sim_dt`` = 0.05 s, the greatest common step of the
  lidar's 0.1 s and the MPC's 0.15 s.
- **Lidar** at 10 Hz -> **mapper**: each 0.1 s slot is one scan at the vehicle's pose (instant,
  level sensor). The map is refreshed at ``map_refresh_hz`` (2 Hz by default: a feature map, a
  costmap and, for the oracle, the true cost every 0.5 s, which an on-board computer affords: the
  README's benchmarks put a map at ~11 ms and a 16-member resnet costmap at ~23 ms) from the last
  ``n_scans`` slots, every ``scan_skip``-th counted back from the newest (``RollingMapper``).
  Only slots some refresh uses are ray-cast; the others could not change any map. Map and costmap
  take no simulated time (no latency).
- **Costmap** -> **MPPI** with the mpc preset (K 512, T 60, dt 0.15 s, 1 iteration, 1.5-3.5 m/s),
  warm-started, goal = the next waypoint, solved every 0.15 s on the latest costmap. Its first
  control is held for 0.15 s (three sim steps), so the warm start's one-step shift is exact.
- **Vehicle**: the planner's own kinematic bicycle (``rollout_kernel`` at sim_dt, float64), no
  process noise. A waypoint counts when the vehicle comes within ``reach_m`` (4 m) of it.
- **Safety driver** (``SafetyDriver``, checked at every solve): intervenes (1) *obstacle* when
  the vehicle, or the MPPI plan over the next ``lookahead_s`` (about 1 s), would touch a lethal
  cell (its footprint, a disc of ``footprint_m`` around the reference point, on a trunk, a rock
  above the clearance, a slope past the limit or the site's fence); (2) *missed_waypoint* when it
  drives past the current waypoint (crosses, within ``pass_zone_m`` of it, the line through it
  square to the approach from where the leg began) without having come within 4 m; and, beyond
  the paper, (3) *stuck* when it has not got 1 m closer to the waypoint for ``stuck_s`` (so a
  circling vehicle cannot run out the clock). An intervention moves the vehicle past the trouble
  as tele-operation would: for an obstacle or stuck, ``skip_m`` (10 m) along the safe route on
  the true cost to the waypoint (``RouteMap.route``) onto a cell clear of hazards, or onto the
  waypoint if that is nearer; for a missed waypoint, onto the waypoint, facing its next leg's
  route. The teleport takes no time and its distance is not autonomous. One trouble spot counts
  once: an obstacle within ``same_spot_m`` of an earlier counted one is handled but not counted.
  After a teleport the mapper is refilled with scans at the new pose and MPPI starts cold.
- **Metrics**: interventions by cause (and where), autonomous distance and time, mean speed, the
  distance driven with the vehicle over tall grass (the world cell under it), waypoints reached,
  the trajectory every 0.1 s, and the wall time per stage with the real-time factor
  (simulated seconds per wall second).
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from riskmap.costmaps.costmapper import Costmapper, OracleCostmapper
from riskmap.eval.course import HAZARD_NAMES, NONE, Course, CourseConfig, HazardMap, RouteMap
from riskmap.io import write_text_atomic
from riskmap.mapping.features import MapConfig
from riskmap.mapping.rolling import RollingMapper
from riskmap.mppi import MPPI, MPPIConfig
from riskmap.mppi.model import kernel_params, rollout_kernel
from riskmap.sim import config as cfg
from riskmap.sim.config import LidarConfig
from riskmap.sim.lidar import Lidar
from riskmap.sim.world import World

CAUSES: tuple[str, ...] = ("obstacle", "missed_waypoint", "stuck")
"""Why the safety driver intervened."""
NAVIGATION_FORMAT = 1
"""Version of the JSON ``write_result`` writes."""
LOG_EVERY_STEPS = 2
"""The trajectory is logged every this many sim steps (0.1 s at sim_dt 0.05 s)."""
SCAN_INDEX_STRIDE = 10_000_000
"""Scan indices of the run with seed s start at s * this (keys the lidar's random draws)."""


@dataclass(frozen=True)
class SafetyConfig:
    """When the simulated safety driver takes over, and how far it moves the vehicle."""

    reach_m: float = 4.0
    """A waypoint is reached within this distance [m] (the paper: 4 m)."""
    lookahead_s: float = 1.0
    """How far ahead along the MPPI plan the driver looks for lethal cells [s]."""
    footprint_m: float = 0.5
    """Radius of the vehicle's footprint [m] (about half an ATV's width): the vehicle touches a
    lethal cell when one lies within this of its reference point."""
    pass_zone_m: float = 20.0
    """A waypoint is driven past when the approach line is crossed this close to it [m]."""
    same_spot_m: float = 5.0
    """An obstacle within this of an earlier counted one is the same trouble spot [m]."""
    skip_m: float = 10.0
    """An intervention moves the vehicle this far along the safe route [m]."""
    stuck_s: float = 30.0
    """Time without getting ``progress_m`` closer to the waypoint before "stuck" [s]."""
    progress_m: float = 1.0
    """Progress toward the waypoint that resets the stuck clock [m]."""

    def __post_init__(self) -> None:
        for f in ("reach_m", "lookahead_s", "pass_zone_m", "skip_m", "stuck_s", "progress_m"):
            value = getattr(self, f)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SafetyConfig.{f} must be a finite number > 0, got {value}")
        for f in ("footprint_m", "same_spot_m"):
            value = getattr(self, f)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SafetyConfig.{f} must be a finite number >= 0, got {value}")
        if self.pass_zone_m < self.reach_m:
            raise ValueError(
                f"pass_zone_m ({self.pass_zone_m}) must be >= reach_m ({self.reach_m})"
            )


@dataclass(frozen=True)
class Intervention:
    """One take-over by the safety driver."""

    cause: str
    """One of ``CAUSES``."""
    xy: tuple[float, float]
    """Where the trouble is [m]: the lethal point ahead, the missed waypoint, or the vehicle."""
    time_s: float
    """Simulated time [s]."""
    waypoint: int
    """Index of the waypoint the vehicle was heading for."""
    hazard: str = "none"
    """For an obstacle: the hazard's kind (``HAZARD_NAMES``)."""
    counted: bool = True
    """False for a trouble spot already counted (handled again, not counted again)."""
    vehicle_xy: tuple[float, float] = (0.0, 0.0)
    """The vehicle's position when the driver took over [m]."""
    landing_xy: tuple[float, float] = (0.0, 0.0)
    """Where the tele-operation left the vehicle [m] (set by ``navigate``)."""


def first_hazard(hazards: HazardMap, xy: np.ndarray) -> tuple[int, int] | None:
    """(index, kind) of the first point of a path xy [P, 2] [m] whose footprint touches a
    hazard, or None."""
    kinds = hazards.danger_at(xy)  # [P]
    hit = np.flatnonzero(kinds != NONE)
    return (int(hit[0]), int(kinds[hit[0]])) if len(hit) else None


def passed_waypoint(
    waypoint: np.ndarray, leg_start: np.ndarray, xy: np.ndarray, pass_zone_m: float
) -> bool:
    """Whether a vehicle at xy [2] has driven past ``waypoint`` [2]: it lies beyond the line
    through the waypoint square to the approach leg_start -> waypoint, within pass_zone_m of it."""
    approach = waypoint - leg_start
    norm = float(np.linalg.norm(approach))
    if norm < 1e-9:
        return False
    along = float(np.dot(xy - waypoint, approach)) / norm  # [m] past the line
    return along > 0.0 and float(np.linalg.norm(xy - waypoint)) <= pass_zone_m


class SafetyDriver:
    """Watches the vehicle along a course; says when it reaches a waypoint or must take over.

    Holds only what persists between observations: the current waypoint, where its leg began,
    the closest approach so far, the stuck clock, and the interventions made.
    """

    def __init__(
        self,
        hazards: HazardMap,
        waypoints: np.ndarray,
        start_xy: np.ndarray,
        config: SafetyConfig,
        start_time_s: float = 0.0,
    ) -> None:
        waypoints = np.asarray(waypoints, dtype=np.float64)
        if waypoints.ndim != 2 or waypoints.shape[1] != 2 or len(waypoints) < 1:
            raise ValueError(f"waypoints must have shape [W >= 1, 2], got {list(waypoints.shape)}")
        self.hazards = hazards
        self.waypoints = waypoints
        self.config = config
        self.target = 0
        self.reached: list[tuple[int, float, bool]] = []
        """(waypoint, time [s], autonomously) per waypoint done."""
        self.interventions: list[Intervention] = []
        self._leg_start = np.zeros(2)
        self._progress_time = 0.0
        self._closest = 0.0
        self._start_leg(np.asarray(start_xy, np.float64), start_time_s)

    @property
    def done(self) -> bool:
        """Whether every waypoint has been reached (or handled by an intervention)."""
        return self.target >= len(self.waypoints)

    @property
    def counted(self) -> list[Intervention]:
        return [i for i in self.interventions if i.counted]

    def observe(
        self, time_s: float, xy: np.ndarray, predicted: np.ndarray | None = None
    ) -> Intervention | None:
        """One look at the vehicle at xy [2] [m] with its predicted path [P, 2] [m] (or None).

        Advances the waypoint when reached. Returns the intervention if the driver takes over
        (recorded in ``interventions``; the caller moves the vehicle and calls ``resume``).
        """
        if self.done:
            return None
        xy = np.asarray(xy, dtype=np.float64)
        c = self.config
        goal = self.waypoints[self.target]
        distance = float(np.linalg.norm(xy - goal))
        if distance <= c.reach_m:
            self._advance(time_s, autonomously=True)
            self._start_leg(xy, time_s)
            return None
        if distance < self._closest - c.progress_m:
            self._closest, self._progress_time = distance, time_s
        path = xy[None] if predicted is None else np.vstack([xy[None], predicted])
        hit = first_hazard(self.hazards, path)
        if hit is not None:
            spot = path[hit[0]]
            same = any(
                i.cause == "obstacle" and np.hypot(*(np.asarray(i.xy) - spot)) <= c.same_spot_m
                for i in self.counted
            )
            return self._record("obstacle", spot, time_s, xy, HAZARD_NAMES[hit[1]], not same)
        if passed_waypoint(goal, self._leg_start, xy, c.pass_zone_m):
            intervention = self._record("missed_waypoint", goal, time_s, xy, "none", True)
            self._advance(time_s, autonomously=False)
            return intervention
        if time_s - self._progress_time > c.stuck_s:
            return self._record("stuck", xy, time_s, xy, "none", True)
        return None

    def resume(self, time_s: float, xy: np.ndarray) -> None:
        """The vehicle is back under autonomy at xy [2] [m] after an intervention; a landing
        within reach of the current waypoint reaches it (not autonomously)."""
        xy = np.asarray(xy, dtype=np.float64)
        if (
            not self.done
            and np.linalg.norm(xy - self.waypoints[self.target]) <= self.config.reach_m
        ):
            self._advance(time_s, autonomously=False)
        self._start_leg(xy, time_s)

    def _advance(self, time_s: float, autonomously: bool) -> None:
        self.reached.append((self.target, time_s, autonomously))
        self.target += 1

    def _start_leg(self, xy: np.ndarray, time_s: float) -> None:
        self._leg_start = xy.copy()
        self._progress_time = time_s
        self._closest = (
            float(np.linalg.norm(xy - self.waypoints[self.target])) if not self.done else 0.0
        )

    def _record(
        self,
        cause: str,
        spot: np.ndarray,
        time_s: float,
        xy: np.ndarray,
        hazard: str,
        counted: bool,
    ) -> Intervention:
        intervention = Intervention(
            cause=cause,
            xy=(float(spot[0]), float(spot[1])),
            time_s=float(time_s),
            waypoint=self.target,
            hazard=hazard,
            counted=counted,
            vehicle_xy=(float(xy[0]), float(xy[1])),
        )
        self.interventions.append(intervention)
        return intervention


@dataclass(frozen=True)
class NavigationConfig:
    """The whole closed-loop experiment: course, sensor, map, planner, clock, safety driver."""

    course: CourseConfig = field(default_factory=CourseConfig.default)
    """The course and its world preset."""
    lidar: LidarConfig = field(default_factory=LidarConfig.ultrapuck)
    """The sensor (ultrapuck: the paper's; tiny: 360 columns, a cheaper option)."""
    map: MapConfig = field(default_factory=MapConfig.paper)
    """The feature map (80 m at 0.5 m/cell)."""
    mppi: MPPIConfig = field(default_factory=MPPIConfig.mpc)
    """The on-board planner (the mpc preset)."""
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    """The safety driver."""
    lidar_hz: float = 10.0
    """Scan rate [1/s]."""
    map_refresh_hz: float = 2.0
    """Feature map + costmap refreshes per second [1/s]."""
    n_scans: int = 10
    """Scan slots the mapper buffers (1 s at 10 Hz)."""
    scan_skip: int = 2
    """The paper's point-cloud skip k_p: the map uses every scan_skip-th slot."""
    sim_dt: float = 0.05
    """Vehicle integration step [s]; the lidar period and the MPPI dt must be whole multiples."""
    max_time_s: float = 1800.0
    """Longest autonomous time before the run stops unfinished [s]."""
    threads: int | None = 1
    """CPU threads of numba and torch during the drive (restored after); None leaves them as
    they are. One: a single MPC problem (K 512) or one costmap is too small to share, and on a
    busy 2-core machine the parallel kernels' barriers cost 20-50x (measured: an mpc solve 23 ms
    on 2 threads vs 0.6 ms on 1; an 80 x 80 linear costmap 19 ms vs 0.4 ms)."""

    def __post_init__(self) -> None:
        for name in ("lidar_hz", "map_refresh_hz", "sim_dt", "max_time_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"NavigationConfig.{name} must be a finite number > 0, got {value}"
                )
        if self.threads is not None and (
            isinstance(self.threads, bool) or not isinstance(self.threads, int) or self.threads < 1
        ):
            raise ValueError(f"threads must be None or an integer >= 1, got {self.threads!r}")
        for name in ("n_scans", "scan_skip"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"NavigationConfig.{name} must be an integer >= 1, got {value!r}")
        for name, period in (
            ("1 / lidar_hz", 1.0 / self.lidar_hz),
            ("mppi.dt", self.mppi.dt),
            ("1 / map_refresh_hz", 1.0 / self.map_refresh_hz),
        ):
            ratio = period / self.sim_dt
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise ValueError(
                    f"{name} = {period:g} s must be a whole number of sim steps of {self.sim_dt} s"
                )
        slots = (1.0 / self.map_refresh_hz) * self.lidar_hz
        if abs(slots - round(slots)) > 1e-6:
            raise ValueError(
                f"a map refresh every {1 / self.map_refresh_hz:g} s must fall on a lidar scan "
                f"({1 / self.lidar_hz:g} s apart)"
            )

    @property
    def steps_per_scan(self) -> int:
        return round(1.0 / (self.lidar_hz * self.sim_dt))

    @property
    def steps_per_control(self) -> int:
        return round(self.mppi.dt / self.sim_dt)

    @property
    def slots_per_map(self) -> int:
        """R, scan slots between map refreshes."""
        return round(self.lidar_hz / self.map_refresh_hz)

    @property
    def scans_per_map(self) -> int:
        """Slots one map uses: ceil(n_scans / scan_skip)."""
        return -(-self.n_scans // self.scan_skip)

    @classmethod
    def default(cls) -> NavigationConfig:
        """The paper's course (1.6 km, 50 m legs) with the ultrapuck lidar, 2 Hz costmaps."""
        return cls()

    @classmethod
    def fast(cls) -> NavigationConfig:
        """The default course with the coarse 360-column lidar (cheaper scans)."""
        return cls(lidar=LidarConfig.tiny())

    @classmethod
    def demo(cls) -> NavigationConfig:
        """``fast`` on a half-length course (16 waypoints, 800 m), for ``riskmap demo``."""
        return cls(
            course=replace(CourseConfig.default(), total_length_m=800.0), lidar=LidarConfig.tiny()
        )

    @classmethod
    def tiny(cls) -> NavigationConfig:
        """For tests: the tiny course and lidar, a 40 m map, 4 scan slots, 120 s at most."""
        return cls(
            course=CourseConfig.tiny(),
            lidar=LidarConfig.tiny(),
            map=replace(MapConfig.paper(), size_m=(40.0, 40.0)),
            n_scans=4,
            max_time_s=120.0,
        )

    @classmethod
    def from_preset(cls, name: str) -> NavigationConfig:
        if name not in NAVIGATION_PRESETS:
            raise ValueError(f"unknown navigation preset {name!r}; valid: {NAVIGATION_PRESETS}")
        preset: Callable[[], NavigationConfig] = getattr(cls, name)
        return preset()


NAVIGATION_PRESETS: tuple[str, ...] = ("default", "fast", "demo", "tiny")
"""Names accepted by ``NavigationConfig.from_preset``."""


@dataclass(frozen=True)
class Progress:
    """What a progress callback sees, once per map refresh."""

    time_s: float
    """Simulated time [s]."""
    target: int
    """Waypoints done so far."""
    waypoints: int
    """W."""
    interventions: int
    """Counted interventions so far."""
    wall_s: float
    """Wall time so far [s]."""


@dataclass
class NavigationResult:
    """One method's drive over one course."""

    method: str
    """The costmapper's name (occupancy, oracle, or the learned model kind)."""
    nu: float
    """The CVaR risk level given to the costmapper."""
    course: Course
    """The course driven."""
    completed: bool
    """Whether every waypoint was reached or handled before max_time_s."""
    interventions: list[Intervention]
    """Every take-over (``counted`` marks the ones the metric counts)."""
    waypoints_reached: int
    """Waypoints reached autonomously."""
    autonomous_distance_m: float
    """Distance driven under autonomy [m]."""
    autonomous_time_s: float
    """Time under autonomy [s] (teleports take none)."""
    tall_grass_distance_m: float
    """Autonomous distance with the vehicle over a tall-grass cell [m]."""
    teleop_distance_m: float
    """Straight-line distance of the tele-operated moves [m]."""
    wall_s: float
    """Wall time of the drive [s], without the setup (hazard and route maps)."""
    stage_wall_s: dict[str, float]
    """Wall time per stage (setup, lidar, mapping, costmap, mppi, vehicle, teleop) [s]."""
    times: np.ndarray
    """float64 [N] simulated time of each logged state [s]."""
    states: np.ndarray
    """float64 [N, 5] the vehicle's states (x, y, yaw, v, delta), every 0.1 s."""
    segments: np.ndarray
    """int32 [N]: autonomous stretch of each state (increments after every intervention)."""
    settings: dict[str, Any] = field(default_factory=dict)
    """The resolved config, seeds and provenance (set by the caller)."""

    @property
    def counted(self) -> int:
        return sum(1 for i in self.interventions if i.counted)

    @property
    def by_cause(self) -> dict[str, int]:
        return {c: sum(1 for i in self.interventions if i.counted and i.cause == c) for c in CAUSES}

    @property
    def autonomous_speed_mps(self) -> float:
        return (
            self.autonomous_distance_m / self.autonomous_time_s if self.autonomous_time_s else 0.0
        )

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second (> 1: faster than real time)."""
        return self.autonomous_time_s / self.wall_s if self.wall_s > 0 else math.inf

    def metrics(self) -> dict[str, Any]:
        """The scalar metrics (Table III's columns and more)."""
        return {
            "interventions": self.counted,
            "interventions_by_cause": self.by_cause,
            "autonomous_distance_m": self.autonomous_distance_m,
            "autonomous_speed_mps": self.autonomous_speed_mps,
            "autonomous_time_s": self.autonomous_time_s,
            "tall_grass_distance_m": self.tall_grass_distance_m,
            "teleop_distance_m": self.teleop_distance_m,
            "waypoints_reached": self.waypoints_reached,
            "waypoints": len(self.course.waypoints),
            "completed": self.completed,
            "wall_s": self.wall_s,
            "real_time_factor": self.real_time_factor,
            "stage_wall_s": self.stage_wall_s,
        }

    def to_json(self) -> dict[str, Any]:
        return {
            "format": NAVIGATION_FORMAT,
            "method": self.method,
            "nu": self.nu,
            "metrics": self.metrics(),
            "course": self.course.to_json(),
            "interventions": [asdict(i) for i in self.interventions],
            "trajectory": {
                "columns": ["t", "x", "y", "yaw", "v", "delta", "segment"],
                "rows": [
                    [round(float(t), 3), *(round(float(v), 4) for v in s), int(g)]
                    for t, s, g in zip(self.times, self.states, self.segments, strict=True)
                ],
            },
            "settings": self.settings,
        }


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
) -> NavigationResult:
    """Drive ``course`` in ``world`` on ``costmapper``'s costmaps at CVaR level ``nu``.

    seed: the MPPI noise and the lidar's scan indices. hazards, routes: the world's
    ``hazard_map`` (with ``config.safety.footprint_m``) and ``RouteMap`` if already built.
    progress: called once per map refresh.
    """
    from riskmap.eval.course import hazard_map

    t0 = time.perf_counter()
    if hazards is None:
        hazards = hazard_map(world, config.safety.footprint_m)
    if routes is None:
        routes = RouteMap.of(world)
    loop = _Loop(world, course, costmapper, nu, config, seed, hazards, routes)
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
    ) -> None:
        self.world, self.course, self.costmapper, self.nu = world, course, costmapper, float(nu)
        self.config, self.seed, self.hazards, self.routes = config, int(seed), hazards, routes
        self.lidar = Lidar(config.lidar)
        self.mppi = MPPI(config.mppi, seed=self.seed)
        self.params = kernel_params(config.mppi.model, config.sim_dt, np.float64)
        self.needs_truth = isinstance(costmapper, OracleCostmapper)
        self.lookahead = max(1, math.ceil(config.safety.lookahead_s / config.mppi.dt))
        self.slots: deque[tuple[int, np.ndarray | None]] = deque(maxlen=config.n_scans)
        self.stage = {k: 0.0 for k in ("lidar", "mapping", "costmap", "mppi", "vehicle", "teleop")}
        v0 = config.mppi.model.v_min
        self.state = np.array([*course.start, course.start_yaw, v0, 0.0], dtype=np.float64)
        self.driver = SafetyDriver(hazards, course.waypoints, course.start, config.safety)
        self.costmap: np.ndarray | None = None  # [1, nx, ny]
        self.grid: Any = None
        self.solution: Any = None
        self.control = np.zeros(2)
        self.scan_count = 0

    def run(self, progress: Callable[[Progress], None] | None, wall0: float) -> NavigationResult:
        c = self.config
        log_t: list[float] = []
        log_s: list[np.ndarray] = []
        log_g: list[int] = []
        segment, distance, grass, teleop = 0, 0.0, 0.0, 0.0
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
            moved = self._step_vehicle()
            distance += moved
            ix, iy = self.world.cells_of(self.state[:2])
            if self.world.classes[ix, iy] == cfg.TALL_GRASS:
                grass += moved
            step += 1
        log_t.append(step * c.sim_dt)
        log_s.append(self.state.copy())
        log_g.append(segment)
        return NavigationResult(
            method=self.costmapper.name,
            nu=self.nu,
            course=self.course,
            completed=self.driver.done,
            interventions=list(self.driver.interventions),
            waypoints_reached=sum(1 for _, _, auto in self.driver.reached if auto),
            autonomous_distance_m=distance,
            autonomous_time_s=step * c.sim_dt,
            tall_grass_distance_m=grass,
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
        scan = self.lidar.scan(self.world, pose, index=index)
        self.stage["lidar"] += time.perf_counter() - t0
        return scan.points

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
        truth = None
        if self.needs_truth:
            truth = torch.from_numpy(self.world.truth(features.grid)[0][None])
        with torch.no_grad():
            raw = torch.from_numpy(np.ascontiguousarray(features.data[None], dtype=np.float32))
            costmap = self.costmapper.costmap(raw, self.nu, truth=truth)
        self.costmap = np.asarray(costmap.detach().cpu().numpy(), dtype=np.float32)
        if not np.all(np.isfinite(self.costmap)):
            raise ValueError(f"the {self.costmapper.name} costmap holds non-finite values")
        self.grid = features.grid
        self.stage["costmap"] += time.perf_counter() - t1

    def _solve(self) -> np.ndarray:
        """Re-plan from the current state; returns the plan's next ~lookahead_s of xy [P, 2]."""
        t0 = time.perf_counter()
        goal = self.course.waypoints[min(self.driver.target, len(self.course.waypoints) - 1)]
        self.solution = self.mppi.solve(
            self.state[None],
            goal[None],
            self.costmap,
            self.grid,
            warm_start=self.solution,
        )
        self.control = np.asarray(self.solution.controls[0, 0], dtype=np.float64)
        predicted = np.asarray(self.solution.trajectory[0, : self.lookahead, :2], np.float64)
        self.stage["mppi"] += time.perf_counter() - t0
        return predicted

    def _step_vehicle(self) -> float:
        t0 = time.perf_counter()
        out = np.empty((1, 1, 5))
        rollout_kernel(self.state[None], self.control[None, None], self.params, out)
        moved = float(np.hypot(*(out[0, 0, :2] - self.state[:2])))
        self.state = out[0, 0].copy()
        self.stage["vehicle"] += time.perf_counter() - t0
        return moved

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


def write_result(result: NavigationResult, path: str | Path) -> Path:
    """Write ``result.to_json()`` to path atomically; returns the path."""
    path = Path(path)
    write_text_atomic(path, json.dumps(result.to_json(), indent=1) + "\n")
    return path


def result_filename(method: str, nu: float, course_seed: int) -> str:
    """``nav_<method>_nu<nu>_course<seed>.json`` (nu as ``%g``)."""
    return f"nav_{method}_nu{nu:g}_course{course_seed}.json"


SUMMARY_METRICS: tuple[str, ...] = (
    "interventions",
    "autonomous_distance_m",
    "autonomous_speed_mps",
    "tall_grass_distance_m",
    "autonomous_time_s",
    "real_time_factor",
)
"""The metrics ``summarize`` averages over courses."""


def summarize(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean and spread over courses per (method, nu) of result JSONs (``to_json`` dicts).

    Returns one row per method with n (courses), the course seeds, and per metric its mean and
    sample standard deviation (0 for one course), plus the mean interventions per cause.
    """
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for r in results:
        key = (str(r["method"]), float(r["nu"]) if r["method"] not in _NU_FREE else 0.0)
        groups.setdefault(key, []).append(r)
    rows = []
    for (method, nu), rs in sorted(groups.items()):
        row: dict[str, Any] = {
            "method": method,
            "nu": None if method in _NU_FREE else nu,
            "n": len(rs),
            "course_seeds": sorted(int(r["course"]["world_seed"]) for r in rs),
        }
        for name in SUMMARY_METRICS:
            values = np.array([float(r["metrics"][name]) for r in rs])
            row[name] = {
                "mean": float(values.mean()),
                "std": float(values.std(ddof=1)) if len(values) > 1 else 0.0,
            }
        row["interventions_by_cause"] = {
            c: float(np.mean([r["metrics"]["interventions_by_cause"][c] for r in rs]))
            for c in CAUSES
        }
        rows.append(row)
    return rows


_NU_FREE = ("occupancy", "occupancy_fixed", "oracle")
"""Methods that ignore nu."""


PAPER_TABLE_III: dict[str, tuple[float, float, int]] = {
    "Baseline": (1465.0, 3.21, 7),
    "IRL (CVaR -0.9)": (1482.0, 3.25, 4),
    "IRL (CVaR 0.0)": (1498.0, 3.29, 3),
    "IRL (CVaR 0.9)": (1592.0, 3.14, 4),
}
"""The paper's Table III on its 1.6 km course: (autonomous distance [m], speed [m/s],
interventions) per method, on its real ATV."""
PAPER_INTERVENTION_REDUCTION = 1.0 - 3.0 / 7.0
"""IRL at CVaR 0 vs the occupancy baseline in the paper: 3 interventions vs 7 (57% fewer)."""


BASELINES: dict[str, str] = {
    "occupancy": "Baseline (occupancy, fitted)",
    "occupancy_fixed": "Baseline (occupancy, 0.5 m)",
}
"""The occupancy baselines (threshold fit on the training split; the authors' fixed 0.5 m) and
their Table III names."""


def method_order(row: dict[str, Any]) -> tuple[int, float]:
    """Table III's order (rows or result JSONs): the baselines, learned by rising nu, oracle."""
    ranks = {"occupancy": 0, "occupancy_fixed": 1, "learned": 2, "oracle": 3}
    return ranks.get(str(row["method"]), 2), float(row["nu"] or 0.0)


def navigation_findings(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The paper's claims checked on ``summarize`` rows: IRL at CVaR 0 has >= 57% fewer
    interventions than each occupancy baseline present (``BASELINES``); tall-grass distance falls
    and autonomous distance grows as nu rises over the learned rows. Each claim's numbers are
    given with whether it holds; a trend whose rows are missing is None."""
    by_key = {(r["method"], r["nu"]): r for r in rows}
    irl0 = by_key.get(("learned", 0.0))
    reductions = {}
    for baseline in BASELINES:
        row = by_key.get((baseline, None))
        if row is None or irl0 is None:
            continue
        base, ours = row["interventions"]["mean"], irl0["interventions"]["mean"]
        fraction = (base - ours) / base if base > 0 else None
        reductions[baseline] = {
            "baseline": base,
            "irl_cvar0": ours,
            "fewer_fraction": fraction,
            "target_fraction": PAPER_INTERVENTION_REDUCTION,
            "met": fraction is not None and fraction >= PAPER_INTERVENTION_REDUCTION - 1e-9,
        }
    learned = sorted((r for r in rows if r["method"] == "learned"), key=method_order)

    def trend(metric: str, rising: bool) -> dict[str, Any] | None:
        if len(learned) < 2:
            return None
        values = [r[metric]["mean"] for r in learned]
        steps = np.diff(values)
        return {
            "nu": [r["nu"] for r in learned],
            "mean": values,
            "met": bool(np.all(steps > 0) if rising else np.all(steps < 0)),
        }

    return {
        "interventions_cvar0_vs_baseline": reductions,
        "tall_grass_falls_with_nu": trend("tall_grass_distance_m", rising=False),
        "distance_grows_with_nu": trend("autonomous_distance_m", rising=True),
    }


TABLE_III_HEADER: tuple[str, ...] = (
    "Method",
    "courses",
    "Auto. dist. [m]",
    "Auto. speed [m/s]",
    "Interventions",
    "obstacle / missed / stuck",
    "Tall grass [m]",
)


def method_label(row: dict[str, Any]) -> str:
    """The paper's names: Baseline (occupancy), IRL (CVaR nu), Oracle (true cost)."""
    if row["method"] in BASELINES:
        return BASELINES[row["method"]]
    if row["method"] == "oracle":
        return "Oracle (true cost)"
    return f"IRL (CVaR {float(row['nu']):g})"


def table_three(rows: Sequence[dict[str, Any]]) -> list[list[str]]:
    """Table III's cells (``TABLE_III_HEADER``), mean +- std over courses, in the paper's order."""

    def ms(row: dict[str, Any], key: str, digits: int) -> str:
        return f"{row[key]['mean']:.{digits}f} ± {row[key]['std']:.{digits}f}"

    cells = []
    for r in sorted(rows, key=method_order):
        causes = r["interventions_by_cause"]
        cells.append(
            [
                method_label(r),
                str(r["n"]),
                ms(r, "autonomous_distance_m", 0),
                ms(r, "autonomous_speed_mps", 2),
                ms(r, "interventions", 1),
                f"{causes['obstacle']:.1f} / {causes['missed_waypoint']:.1f} / "
                f"{causes['stuck']:.1f}",
                ms(r, "tall_grass_distance_m", 0),
            ]
        )
    return cells


def findings_text(findings: dict[str, Any]) -> list[str]:
    """One sentence per claim of ``navigation_findings``, with its numbers."""
    lines = []
    for baseline, reduction in findings["interventions_cvar0_vs_baseline"].items():
        if reduction["fewer_fraction"] is None:
            continue
        verdict = "met" if reduction["met"] else "NOT met"
        lines.append(
            f"IRL (CVaR 0) {reduction['irl_cvar0']:.1f} vs {BASELINES[baseline]} "
            f"{reduction['baseline']:.1f} interventions: {100 * reduction['fewer_fraction']:.0f}% "
            f"fewer (paper: {100 * reduction['target_fraction']:.0f}%; target {verdict})"
        )
    for key, what in (
        ("tall_grass_falls_with_nu", "tall-grass distance falls as nu rises"),
        ("distance_grows_with_nu", "autonomous distance grows as nu rises"),
    ):
        trend = findings[key]
        if trend is not None:
            values = ", ".join(
                f"{v:.1f} m (nu {nu:g})" for v, nu in zip(trend["mean"], trend["nu"], strict=True)
            )
            lines.append(f"{what}: {'yes' if trend['met'] else 'no'} ({values})")
    return lines


def render_markdown(rows: Sequence[dict[str, Any]], findings: dict[str, Any]) -> str:
    """Table III in Markdown, the paper's numbers beside it, and the findings."""
    lines = [
        "| " + " | ".join(TABLE_III_HEADER) + " |",
        "|" + "---|" * len(TABLE_III_HEADER),
        *("| " + " | ".join(cells) + " |" for cells in table_three(rows)),
        "",
        "Paper (real ATV, one 1.6 km course): "
        + "; ".join(
            f"{name} {d:.0f} m, {v:.2f} m/s, {n} interventions"
            for name, (d, v, n) in PAPER_TABLE_III.items()
        ),
        "",
        *(f"- {line}" for line in findings_text(findings)),
    ]
    return "\n".join(lines)
