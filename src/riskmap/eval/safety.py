"""The simulated safety driver: a documented proxy of the human who rides along (Table III).

What it stands for, and so what it may know:

- **Footprint**: the vehicle is an ATV about ``2 * footprint_m`` = 1.2 m wide; it touches a
  hazard when a lethal cell lies within ``footprint_m`` of its reference point (a disc, the
  ``HazardMap``'s ``danger``).
- **What it sees**: trunks, rocks standing clear of the grass, slopes past the limit and the
  site's fence (``VISIBLE_KINDS``): a human sees them from afar. A rock hidden in tall grass
  (``HIDDEN_ROCK``) is seen only on contact: it counts when the footprint touches it, never from
  the plan ahead. The driver does not see the true cost, only where lethal things are.
- **Reaction distance**: it takes over when the vehicle's own predicted path (the planner's plan,
  which is where the vehicle is about to go) would bring the footprint onto a visible hazard
  within ``reaction_m`` of path ahead (at 3.5 m/s, 3 m is 0.85 s: the time to grab the controls
  and brake), or when the footprint already touches one.
- **Events, counted separately** (``CAUSES``): ``obstacle`` (a visible hazard ahead or under
  the footprint; its kind is kept), ``hidden_rock`` (contact with a hidden rock),
  ``missed_waypoint`` (the vehicle crosses the line through the waypoint square to the
  approach, forward, at a point within ``pass_zone_m`` of the waypoint, without having come
  within ``reach_m``: it drove by the flag; a crossing farther out is a detour on the way to the
  waypoint, which ``stuck`` bounds), ``stuck`` (no ``progress_m`` closer to the waypoint than
  its best for ``stuck_s``, so a circling vehicle cannot run out the clock, unless it is closing
  in right now: ``progress_m`` closer than ``closing_s`` ago). One trouble spot counts once: an
  obstacle or hidden rock within ``same_spot_m`` of an earlier counted one of the same cause is
  handled but not counted.
- **Distance to the waypoint, as the driver judges it**: along the way there (``route_distance``:
  the shortest 8-connected path on the site's route grid that keeps off lethal cells), not as
  the crow flies, when the driver is given the site's ``RouteMap``: a human who knows the site
  sees a vehicle going round a wall toward the flag as making progress. The reach (``reach_m``)
  stays the straight distance.

Why the stuck rule waits for a vehicle closing in: the vehicle cannot reverse (v >= 1.5 m/s) and
turns no tighter than 5.2 m, so after a waypoint at a hairpin, or one it passed 6 m off, it loops
back. On the demo's course 1 the old rule took over 15 m from waypoint 3 with the vehicle driving
straight at it at 3.4 m/s and its plan ending 1.7 m from it (30 s after its best, 6.4 m, before
the loop): no human takes the controls from a vehicle seconds from the flag and heading for it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from riskmap.eval.course import (
    FENCE,
    HAZARD_NAMES,
    HIDDEN_ROCK,
    ROCK,
    SLOPE,
    TRUNK,
    HazardMap,
    RouteMap,
)
from riskmap.grid import GridSpec
from riskmap.mppi.routes import grid_edges

CAUSES: tuple[str, ...] = ("obstacle", "hidden_rock", "missed_waypoint", "stuck")
"""Why the safety driver intervened, each counted on its own."""
VISIBLE_KINDS: tuple[int, ...] = (TRUNK, ROCK, SLOPE, FENCE)
"""Hazard kinds a human sees ahead (a hidden rock is felt only on contact)."""


@dataclass(frozen=True)
class SafetyConfig:
    """When the simulated safety driver takes over, and how far it moves the vehicle."""

    reach_m: float = 4.0
    """A waypoint is reached within this distance [m] (the paper: 4 m)."""
    reaction_m: float = 3.0
    """How far ahead along the vehicle's predicted path the driver reacts to a visible hazard
    [m] (about 0.85 s at the planner's top speed of 3.5 m/s)."""
    footprint_m: float = 0.6
    """Radius of the vehicle's footprint [m], half an ATV's 1.2 m width: the vehicle touches a
    lethal cell when one lies within this of its reference point."""
    pass_zone_m: float = 10.0
    """A waypoint is driven past when the line through it square to the approach is crossed
    (forward) at most this far from it [m]: a vehicle that goes by the flag within a few
    vehicle lengths (2.5 x ``reach_m``). A crossing farther out is a detour around something
    between the vehicle and the waypoint, which it still drives toward (stuck counts one that
    never gets there): with 20 m, course 1 of the demo counted a miss where the vehicle, after
    turning back, crossed the line 19.8 m out on its loop back to the waypoint."""
    same_spot_m: float = 5.0
    """An obstacle within this of an earlier counted one is the same trouble spot [m]."""
    skip_m: float = 10.0
    """An intervention moves the vehicle this far along the safe route [m]."""
    stuck_s: float = 30.0
    """Time without getting ``progress_m`` closer to the waypoint before "stuck" [s]."""
    progress_m: float = 1.0
    """Progress toward the waypoint that resets the stuck clock [m]."""
    closing_s: float = 3.0
    """A vehicle whose distance to the waypoint fell by ``progress_m`` over the last this many
    seconds [s] is closing in and not stuck (at the planner's 1.5 m/s floor, 4.5 m of driving)."""

    def __post_init__(self) -> None:
        for f in ("reach_m", "pass_zone_m", "skip_m", "stuck_s", "progress_m", "closing_s"):
            value = getattr(self, f)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SafetyConfig.{f} must be a finite number > 0, got {value}")
        for f in ("reaction_m", "footprint_m", "same_spot_m"):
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
    """For an obstacle or hidden rock: the hazard's kind (``HAZARD_NAMES``)."""
    counted: bool = True
    """False for a trouble spot already counted (handled again, not counted again)."""
    vehicle_xy: tuple[float, float] = (0.0, 0.0)
    """The vehicle's position when the driver took over [m]."""
    landing_xy: tuple[float, float] = (0.0, 0.0)
    """Where the tele-operation left the vehicle [m] (set by ``navigate``)."""


def first_hazard(
    hazards: HazardMap, xy: np.ndarray, kinds: tuple[int, ...] = VISIBLE_KINDS
) -> tuple[int, int] | None:
    """(index, kind) of the first point of a path xy [P, 2] [m] whose footprint touches a
    hazard of one of ``kinds``, or None."""
    danger = hazards.danger_at(xy)  # [P]
    hit = np.flatnonzero(np.isin(danger, kinds))
    return (int(hit[0]), int(danger[hit[0]])) if len(hit) else None


def within_reach(xy: np.ndarray, predicted: np.ndarray, reach_m: float) -> np.ndarray:
    """The vehicle at xy [2] then the points of predicted [P, 2] [m] up to ``reach_m`` of path
    length from xy: [Q, 2], Q >= 1 (the vehicle itself is always in)."""
    path = np.vstack([np.asarray(xy, np.float64)[None], np.asarray(predicted, np.float64)])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return path[arc <= reach_m + 1e-9]


def passed_waypoint(
    waypoint: np.ndarray,
    leg_start: np.ndarray,
    xy: np.ndarray,
    pass_zone_m: float,
    previous: np.ndarray | None = None,
) -> bool:
    """Whether a vehicle has driven past ``waypoint`` [2] [m]: the line through the waypoint
    square to the approach leg_start [2] -> waypoint is crossed forward (from the near side to
    the far side) within pass_zone_m [m] of the waypoint.

    previous [2] [m]: the vehicle's last observed position; the crossing is the step previous ->
    xy, and pass_zone_m bounds the distance from the waypoint to where that step meets the line.
    None: xy alone, beyond the line and within pass_zone_m of the waypoint.
    """
    waypoint = np.asarray(waypoint, np.float64)
    approach = waypoint - np.asarray(leg_start, np.float64)
    norm = float(np.linalg.norm(approach))
    if norm < 1e-9:
        return False
    unit = approach / norm
    xy = np.asarray(xy, np.float64)
    along = float(np.dot(xy - waypoint, unit))  # [m] past the line
    if along <= 0.0:
        return False
    if previous is None:
        return float(np.linalg.norm(xy - waypoint)) <= pass_zone_m
    previous = np.asarray(previous, np.float64)
    before = float(np.dot(previous - waypoint, unit))
    if before > 0.0:
        return False  # already on the far side: no crossing in this step
    crossing = previous + (xy - previous) * (-before / (along - before))  # on the line
    return float(np.linalg.norm(crossing - waypoint)) <= pass_zone_m


def route_graph(lethal: np.ndarray, resolution: float) -> sparse.csr_matrix:
    """The 8-connected graph [nx ny, nx ny] of a route grid's cells (node ix * ny + iy), each
    edge its length [m] (``resolution`` [m/cell], or sqrt(2) times it diagonally), with no edge
    into a cell of lethal (bool [nx, ny])."""
    nx, ny = lethal.shape
    rows, cols, length = grid_edges(np.ones((nx, ny)), resolution)
    free = ~np.asarray(lethal, dtype=bool).ravel()
    keep = free[rows] & free[cols]
    return sparse.coo_matrix(
        (length[keep], (rows[keep], cols[keep])), shape=(nx * ny, nx * ny)
    ).tocsr()


def route_distance(graph: sparse.csr_matrix, grid: GridSpec, goal: np.ndarray) -> np.ndarray:
    """float64 [nx, ny]: each cell's distance [m] to goal [2] [m] along ``graph`` (``route_graph``
    on ``grid``), from the cell holding the goal; inf where no path keeps off lethal cells (and
    on lethal cells), the straight distance to the cell's centre when the goal is off the grid."""
    ij = grid.world_to_cell(np.asarray(goal, np.float64))
    if not bool(grid.cell_in_bounds(ij)):
        return np.linalg.norm(grid.cell_centers() - np.asarray(goal, np.float64), axis=-1)
    source = int(ij[0]) * grid.shape[1] + int(ij[1])
    distance = csgraph.dijkstra(graph, directed=False, indices=source)
    return np.asarray(distance, np.float64).reshape(grid.shape)


class SafetyDriver:
    """Watches the vehicle along a course; says when it reaches a waypoint or must take over.

    Holds only what persists between observations: the current waypoint, where its leg began,
    the closest approach so far, the recent distances (``closing_s``), the stuck clock, the
    interventions made, and with ``routes`` the distance field of the current waypoint.
    """

    def __init__(
        self,
        hazards: HazardMap,
        waypoints: np.ndarray,
        start_xy: np.ndarray,
        config: SafetyConfig,
        start_time_s: float = 0.0,
        routes: RouteMap | None = None,
    ) -> None:
        """routes: the site's ``RouteMap``; progress is then judged along the way to the
        waypoint (``route_distance`` on its lethal cells), else as the crow flies."""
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
        self._last_xy = np.zeros(2)
        self._progress_time = 0.0
        self._closest = 0.0
        self._recent: deque[tuple[float, float]] = deque()  # (time [s], distance [m])
        self._routes = routes
        self._graph = None if routes is None else route_graph(routes.lethal, routes.grid.resolution)
        self._field: tuple[int, np.ndarray] | None = None  # (waypoint, route_distance)
        self._start_leg(np.asarray(start_xy, np.float64), start_time_s)

    @property
    def done(self) -> bool:
        """Whether every waypoint has been reached (or handled by an intervention)."""
        return self.target >= len(self.waypoints)

    @property
    def leg_start(self) -> np.ndarray:
        """[2] [m] where the current leg began (the approach of ``passed_waypoint``)."""
        return self._leg_start.copy()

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
        previous, self._last_xy = self._last_xy, xy.copy()
        c = self.config
        goal = self.waypoints[self.target]
        distance = float(np.linalg.norm(xy - goal))
        if distance <= c.reach_m:
            self._advance(time_s, autonomously=True)
            self._start_leg(xy, time_s)
            return None
        way = self._way_to_goal(xy)
        if way < self._closest - c.progress_m:
            self._closest, self._progress_time = way, time_s
        closing = self._closing(time_s, way)
        if int(self.hazards.danger_at(xy)) == HIDDEN_ROCK:
            return self._record("hidden_rock", xy, time_s, xy, HAZARD_NAMES[HIDDEN_ROCK])
        ahead = xy[None] if predicted is None else within_reach(xy, predicted, c.reaction_m)
        hit = first_hazard(self.hazards, ahead)
        if hit is not None:
            spot = ahead[hit[0]]
            return self._record("obstacle", spot, time_s, xy, HAZARD_NAMES[hit[1]])
        if passed_waypoint(goal, self._leg_start, xy, c.pass_zone_m, previous):
            intervention = self._record("missed_waypoint", goal, time_s, xy)
            self._advance(time_s, autonomously=False)
            return intervention
        if time_s - self._progress_time > c.stuck_s and not closing:
            return self._record("stuck", xy, time_s, xy)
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
        self._last_xy = xy.copy()
        self._progress_time = time_s
        self._recent.clear()
        self._closest = self._way_to_goal(xy) if not self.done else 0.0

    def _way_to_goal(self, xy: np.ndarray) -> float:
        """Distance [m] from xy [2] to the current waypoint as the driver judges it (module
        docstring): along the way there with ``routes`` (from a lethal cell, via its nearest
        neighbour off it); else, and where no way keeps off lethal cells, the straight one."""
        goal = self.waypoints[self.target]
        straight = float(np.linalg.norm(xy - goal))
        if self._routes is None or self._graph is None:
            return straight
        if self._field is None or self._field[0] != self.target:
            self._field = (self.target, route_distance(self._graph, self._routes.grid, goal))
        grid, field = self._routes.grid, self._field[1]
        i, j = (int(v) for v in grid.world_to_cell(xy))
        nx, ny = grid.shape
        if not (0 <= i < nx and 0 <= j < ny):
            return straight
        if np.isfinite(field[i, j]):
            return float(field[i, j])
        around = field[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2]  # a cell by a wall
        finite = around[np.isfinite(around)]
        return float(finite.min()) + math.sqrt(2.0) * grid.resolution if len(finite) else straight

    def _closing(self, time_s: float, way: float) -> bool:
        """Whether the vehicle is closing in: ``way`` [m] at least ``progress_m`` below its
        distance ``closing_s`` ago (the oldest kept observation at most that old); records
        (time_s, way)."""
        c = self.config
        self._recent.append((time_s, way))
        while len(self._recent) > 1 and self._recent[1][0] <= time_s - c.closing_s + 1e-9:
            self._recent.popleft()
        then, before = self._recent[0]
        return time_s - then >= c.closing_s - 1e-9 and way <= before - c.progress_m

    def _record(
        self, cause: str, spot: np.ndarray, time_s: float, xy: np.ndarray, hazard: str = "none"
    ) -> Intervention:
        """Record an intervention; an obstacle or hidden rock near a counted one of its cause
        is the same trouble spot (handled, not counted)."""
        counted = cause not in ("obstacle", "hidden_rock") or not any(
            i.cause == cause
            and np.hypot(i.xy[0] - spot[0], i.xy[1] - spot[1]) <= self.config.same_spot_m
            for i in self.counted
        )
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
