"""The closed loop's settings: ``NavigationConfig`` (course, sensor, map, planner, clock, safety
driver), its presets, and ``Progress``, what a drive's progress callback sees.

``NavigationConfig.from_json`` rebuilds a config from the ``settings["config"]`` a navigation
result saved (``dataclasses.asdict``), so a drive is redrawn or re-mapped with the settings it
ran with, not with its preset's.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from riskmap.eval.course import CourseConfig
from riskmap.eval.safety import SafetyConfig
from riskmap.mapping.features import MapConfig
from riskmap.mppi import MPPIConfig
from riskmap.sim.config import LidarConfig

LOG_EVERY_STEPS = 2
"""The trajectory is logged every this many sim steps (0.1 s at sim_dt 0.05 s)."""
SCAN_INDEX_STRIDE = 10_000_000
"""Scan indices of the run with seed s start at s * this (keys the lidar's random draws)."""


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
    """The on-board planner (the mpc preset). Its goal weight 10 (the paper's MPC) is kept
    though IRL trains with 20: measured offline with this planner's dynamics (K 512, T 60, dt
    0.15 s, 1.5-3.5 m/s, 10 iterations) on the demo's test windows (n 48), the learned costmap
    (trained at 20) gives MHD 0.944 m at 10 and 0.979 m at 20 (paired -0.035 [-0.098, +0.007]
    m), the oracle 0.779 and 0.795 (-0.016 [-0.084, +0.042]): no difference resolved, and
    none in 20's favour (README, Table III)."""
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    """The safety driver."""
    oracle_lethal_cost: float = 1000.0
    """The cost the oracle's costmap gives a lethal cell; its other cells are the true cost. The
    true cost's own lethal value (``LETHAL_COST``, 10) is one metre of goal progress to the
    planner (goal weight 10 per m), so on it the oracle cut through slope and trunk cells (most
    of its interventions, README: Table III); the ceiling knows what is lethal and treats it as a
    wall."""
    costmap_scale: float = 1.0
    """Factor the planner's costmap of a trained method (``Method.needs_run``: ``learned``) is
    multiplied by before the footprint, the gate, the cost-to-go goal and MPPI. A learned
    costmap's unit is whatever IRL's objective gave it (trained at goal weight 20, driven at
    10), and on the demo its obstacles cost about 1% of the goal term per step more than the
    ground around them (README, Table III); this sets its contrast against the goal term. The
    other methods are not scaled: their costs have fixed units and their own knobs (the zero
    costmap is 0 at any scale; occupancy's obstacles cost ``OccupancyConfig.obstacle_cost``;
    the oracle is the true cost with walls at ``oracle_lethal_cost``), and scaling the ceiling
    or a baseline would change what the learned row is compared with. 1 leaves every drive as
    it was, bit for bit. ``riskmap.eval.nav_scale.spread_scale`` gives a scale from a
    training split instead of a hand-tuned number."""
    pass_through_goal: bool = True
    """Give the planner a goal beyond a near waypoint (``planner_goal``): its horizon at its
    lowest speed covers v_min T dt (13.5 m with the mpc preset), so a waypoint nearer than that
    is otherwise best reached by circling back to it, which drives past it."""
    plan_footprint_m: float = 1.0
    """Radius [m] of the disc the planner takes each cell's costmap maximum over (0: plan on the
    costmap as it is): the safety driver's 0.6 m footprint plus half a 0.5 m map cell's diagonal
    (0.35 m), the most a lethal world cell (0.25 m) can lie past the map cell that samples it."""
    carrot_m: float = 25.0
    """How far [m] along the cheapest path to the waypoint on the planner's costmap the planner's
    goal lies (``riskmap.eval.cost_to_go``; 0: the waypoint itself). Between the plan's reach at
    v_min (13.5 m) and at v_max (31.5 m): a goal on the path, so a wall between the vehicle and
    the waypoint is driven around, not circled in front of (the demo's stuck take-overs)."""
    gate_cost: float = 100.0
    """Cost per plan step [cost/step] of the waypoint's gate (``waypoint_gate``; 0: no gate):
    the band just past the line through the current waypoint square to its approach, outside
    ``gate_hole_m`` of it, where crossing is the safety driver's missed waypoint. 100 is ten
    metres of goal progress (goal weight 10 per m) per step, so a plan goes through the hole
    rather than arcing around the waypoint to the goal beyond it (both misses measured on the
    demo's courses 21 and 23 were such arcs, 4.8 and 4.4 m from the waypoint)."""
    gate_hole_m: float = 3.5
    """Radius [m] of the gate's opening around the waypoint: the driver's ``reach_m`` (4 m)
    less a margin for the re-planning between the plan and the driven path."""
    gate_band_m: float = 1.5
    """Depth [m] of the gate's band past the line: at least two plan steps at the top speed
    (3.5 m/s x 0.15 s = 0.53 m per step)."""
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
        if not (math.isfinite(self.oracle_lethal_cost) and self.oracle_lethal_cost > 0):
            raise ValueError(
                f"oracle_lethal_cost must be a finite number > 0, got {self.oracle_lethal_cost}"
            )
        if not (math.isfinite(self.costmap_scale) and self.costmap_scale > 0):
            raise ValueError(
                f"NavigationConfig.costmap_scale must be a finite number > 0, got "
                f"{self.costmap_scale}"
            )
        if not (math.isfinite(self.plan_footprint_m) and self.plan_footprint_m >= 0):
            raise ValueError(
                f"plan_footprint_m must be a finite number >= 0 [m], got {self.plan_footprint_m}"
            )
        for name in ("carrot_m", "gate_cost", "gate_hole_m", "gate_band_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"NavigationConfig.{name} must be a finite number >= 0, got {value}"
                )
        if self.gate_hole_m > self.safety.reach_m:
            raise ValueError(
                f"gate_hole_m ({self.gate_hole_m} m) must be <= safety.reach_m "
                f"({self.safety.reach_m} m): a plan through the gate must reach the waypoint"
            )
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
    def from_json(cls, data: Any) -> NavigationConfig:
        """The config ``dataclasses.asdict(config)`` (or its JSON) describes; ValueError naming
        the field that is missing or unknown."""
        built = dataclass_from_json(cls, data, "NavigationConfig")
        assert isinstance(built, NavigationConfig)
        return built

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


def dataclass_from_json(cls: type, data: Any, where: str) -> Any:
    """An instance of the dataclass ``cls`` from the dict ``dataclasses.asdict`` made of one:
    nested dataclass fields are rebuilt, lists become tuples where the field is a tuple. ``where``
    names the value in errors (``NavigationConfig.mppi.model``)."""
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a JSON object, got {type(data).__name__}")
    known = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{where} has unknown fields {unknown}; allowed: {sorted(known)}")
    hints = typing.get_type_hints(cls)
    values = {name: _field_value(hints[name], data[name], f"{where}.{name}") for name in data}
    try:
        return cls(**values)
    except TypeError as error:
        raise ValueError(f"{where}: {error}") from error


def _field_value(hint: Any, value: Any, where: str) -> Any:
    """value converted to the field type ``hint`` (dataclass, tuple, optional of one)."""
    options = typing.get_args(hint) if _is_union(hint) else (hint,)
    if value is None:
        return None
    for option in options:
        if dataclasses.is_dataclass(option) and isinstance(value, dict):
            return dataclass_from_json(option, value, where)  # type: ignore[arg-type]
        if typing.get_origin(option) is tuple and isinstance(value, list | tuple):
            return tuple(value)
    return value


def _is_union(hint: Any) -> bool:
    return typing.get_origin(hint) in (typing.Union, types.UnionType)
