"""One drive's result (``NavigationResult``): its metrics, its JSON, and where it is written.

The JSON (``NavigationResult.to_json``, format ``NAVIGATION_FORMAT``) holds the scalar metrics
(Table III's columns: interventions by cause, autonomous distance and speed, risk exposure), the
course, every intervention, the trajectory every 0.1 s and the settings it ran with.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.eval.course import Course
from riskmap.eval.safety import CAUSES, Intervention
from riskmap.io import write_text_atomic

NAVIGATION_FORMAT = 2
"""Version of the JSON ``write_result`` writes."""
TRAJECTORY_COLUMNS: tuple[str, ...] = ("t", "x", "y", "yaw", "v", "delta", "segment")
"""Columns of the JSON's ``trajectory.rows``: time [s], x [m], y [m], yaw [rad], speed [m/s],
steering [rad], autonomous stretch (``from_json`` reads them by these names, in any order)."""
STATE_COLUMNS: tuple[str, ...] = ("x", "y", "yaw", "v", "delta")
"""The columns of ``NavigationResult.states``, in order."""


@dataclass
class NavigationResult:
    """One method's drive over one course."""

    method: str
    """The registry method driven (``Costmapper.method``: zero, occupancy, learned, oracle, ...)."""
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
    hidden_risk_distance_m: float
    """Autonomous distance over hidden-risk cells [m] (``riskmap.eval.exposure``)."""
    true_cost_integral: float
    """The true cost integrated along the autonomous path [cost m]."""
    min_lethal_distance_m: float
    """Closest approach of the reference point to a lethal cell centre [m] (inf: none seen)."""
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
    def true_cost_per_km(self) -> float:
        """true_cost_integral per km of autonomous distance [cost]."""
        d = self.autonomous_distance_m
        return 1000.0 * self.true_cost_integral / d if d > 0 else 0.0

    @property
    def distance_per_intervention_m(self) -> float:
        """Autonomous distance per counted intervention [m] (the whole distance if none)."""
        return self.autonomous_distance_m / max(self.counted, 1)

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
            "hidden_risk_distance_m": self.hidden_risk_distance_m,
            "true_cost_integral": self.true_cost_integral,
            "true_cost_per_km": self.true_cost_per_km,
            "min_lethal_distance_m": (
                self.min_lethal_distance_m if math.isfinite(self.min_lethal_distance_m) else None
            ),
            "distance_per_intervention_m": self.distance_per_intervention_m,
            "teleop_distance_m": self.teleop_distance_m,
            "waypoints_reached": self.waypoints_reached,
            "waypoints": len(self.course.waypoints),
            "completed": self.completed,
            "wall_s": self.wall_s,
            "real_time_factor": self.real_time_factor,
            "stage_wall_s": self.stage_wall_s,
        }

    def column(self, name: str) -> np.ndarray:
        """One trajectory column [N] by name (``TRAJECTORY_COLUMNS``: t, x, y, yaw, v, delta,
        segment)."""
        if name == "t":
            return self.times
        if name == "segment":
            return self.segments
        if name not in STATE_COLUMNS:
            raise ValueError(f"unknown trajectory column {name!r}; valid: {TRAJECTORY_COLUMNS}")
        return self.states[:, STATE_COLUMNS.index(name)]

    @property
    def xy(self) -> np.ndarray:
        """float64 [N, 2] the logged positions [m]."""
        return self.states[:, :2]

    @classmethod
    def from_json(cls, data: Any) -> NavigationResult:
        """The result ``to_json`` wrote (format ``NAVIGATION_FORMAT``). The trajectory's columns
        are read by name; the course comes back without its routes (the JSON keeps none) and the
        timing from the saved metrics. ValueError naming what is missing or malformed."""
        if not isinstance(data, dict):
            kind = type(data).__name__
            raise ValueError(f"a navigation result must be a JSON object, got {kind}")
        missing = [k for k in ("method", "nu", "course", "metrics", "trajectory") if k not in data]
        if missing:
            raise ValueError(f"navigation result lacks {missing} (rerun riskmap navigate)")
        if data.get("format", NAVIGATION_FORMAT) != NAVIGATION_FORMAT:
            raise ValueError(
                f"navigation result format {data.get('format')!r}; this riskmap reads "
                f"{NAVIGATION_FORMAT} (rerun riskmap navigate)"
            )
        columns = list(data["trajectory"].get("columns", []))
        absent = [c for c in TRAJECTORY_COLUMNS if c not in columns]
        if absent:
            raise ValueError(f"navigation trajectory lacks columns {absent} (has {columns})")
        rows = np.asarray(data["trajectory"]["rows"], dtype=np.float64).reshape(-1, len(columns))
        by_name = {name: rows[:, columns.index(name)] for name in TRAJECTORY_COLUMNS}
        m = data["metrics"]
        course = data["course"]
        lethal = m.get("min_lethal_distance_m")
        return cls(
            method=str(data["method"]),
            nu=float(data["nu"]),
            course=Course(
                world_seed=int(course["world_seed"]),
                start=np.asarray(course["start"], dtype=np.float64),
                start_yaw=float(course["start_yaw"]),
                waypoints=np.asarray(course["waypoints"], dtype=np.float64).reshape(-1, 2),
                routes=(),
                mix=dict(course.get("mix", {})),
            ),
            completed=bool(m["completed"]),
            interventions=[_intervention(i) for i in data.get("interventions", [])],
            waypoints_reached=int(m["waypoints_reached"]),
            autonomous_distance_m=float(m["autonomous_distance_m"]),
            autonomous_time_s=float(m["autonomous_time_s"]),
            tall_grass_distance_m=float(m["tall_grass_distance_m"]),
            hidden_risk_distance_m=float(m["hidden_risk_distance_m"]),
            true_cost_integral=float(m["true_cost_integral"]),
            min_lethal_distance_m=math.inf if lethal is None else float(lethal),
            teleop_distance_m=float(m["teleop_distance_m"]),
            wall_s=float(m["wall_s"]),
            stage_wall_s={k: float(v) for k, v in m.get("stage_wall_s", {}).items()},
            times=by_name["t"],
            states=np.stack([by_name[c] for c in STATE_COLUMNS], axis=1),
            segments=by_name["segment"].astype(np.int32),
            settings=dict(data.get("settings", {})),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "format": NAVIGATION_FORMAT,
            "method": self.method,
            "nu": self.nu,
            "metrics": self.metrics(),
            "course": self.course.to_json(),
            "interventions": [asdict(i) for i in self.interventions],
            "trajectory": {
                "columns": list(TRAJECTORY_COLUMNS),
                "rows": [
                    [round(float(t), 3), *(round(float(v), 4) for v in s), int(g)]
                    for t, s, g in zip(self.times, self.states, self.segments, strict=True)
                ],
            },
            "settings": self.settings,
        }


def _intervention(data: dict[str, Any]) -> Intervention:
    """An ``Intervention`` from its ``asdict`` (xy pairs back to tuples)."""
    pairs = ("xy", "vehicle_xy", "landing_xy")
    fields: dict[str, Any] = {k: (tuple(v) if k in pairs else v) for k, v in data.items()}
    return Intervention(**fields)


def read_result(path: str | Path) -> NavigationResult:
    """The ``NavigationResult`` in the JSON file ``path``; ValueError naming the file."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        return NavigationResult.from_json(data)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as error:
        raise ValueError(f"cannot read navigation result {path}: {error}") from error
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from error


def write_result(result: NavigationResult, path: str | Path) -> Path:
    """Write ``result.to_json()`` to path atomically; returns the path."""
    path = Path(path)
    write_text_atomic(path, json.dumps(result.to_json(), indent=1) + "\n")
    return path


def result_filename(method: str, nu: float, course_seed: int) -> str:
    """``nav_<method>_nu<nu>_course<seed>.json`` (nu as ``%g``)."""
    return f"nav_{method}_nu{nu:g}_course{course_seed}.json"
