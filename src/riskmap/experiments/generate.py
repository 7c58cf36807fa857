"""`riskmap simulate`: drive the expert through seeded worlds and write the training dataset.

For each run: a world (a new seed every ``runs_per_world`` runs), a start on passable ground at
least ``edge_margin_m`` inside the site, a goal ``goal_distance_m`` away, and the expert's drive
(``riskmap.sim.expert``) on the world's true cost. Runs that enter a lethal cell are discarded and
counted, as are runs whose goal cannot be reached. Along an accepted run the lidar scans at 10 Hz,
``riskmap.mapping`` builds features from the last ``n_scans`` scans (every ``scan_skip``-th), and
once per ``sample_every_s`` seconds a sample is written: the features, the expert's next
``horizon_steps`` states (starting at the current state) and, apart, the true cost and lethal
mask over the same cells.

Only the scans a map uses are simulated (every ``scan_skip``-th of the 10 Hz stream before each
sample time): the others would not change any map. A run is a pure function of (seed, split,
run index), so rerunning the command recomputes the same runs, skips the samples already on disk
and writes the rest: the same dataset as an uninterrupted run. Train worlds have even seeds and
test worlds odd ones (``world_seed``), so the splits never share a world.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.data.splits import SIMULATE_REPORT_FILE
from riskmap.data.writer import DatasetWriter
from riskmap.grid import GridSpec
from riskmap.io import write_text_atomic
from riskmap.mapping.features import FEATURE_NAMES, MapConfig
from riskmap.mapping.rolling import RollingMapper
from riskmap.sim.config import LidarConfig, WorldConfig
from riskmap.sim.expert import ExpertConfig, ExpertRun, drive
from riskmap.sim.lidar import Lidar
from riskmap.sim.world import World

SPLITS = ("train", "test")
PRESETS = ("tiny", "demo", "paper", "heldout")
PLAN_RESOLUTION_M = 1.0
"""Cell of the expert's planning grid over the whole world [m]."""
REPORT_FILE = SIMULATE_REPORT_FILE
"""The split's simulate report (``riskmap.data.splits`` names it)."""
START_ATTEMPTS = 50
"""Tries to draw a start and goal on passable ground before a run is given up."""


@dataclass(frozen=True)
class SimulationConfig:
    """What `riskmap simulate` generates."""

    world: WorldConfig = field(default_factory=WorldConfig.default)
    """The test sites."""
    lidar: LidarConfig = field(default_factory=LidarConfig.ultrapuck)
    """The sensor."""
    map: MapConfig = field(default_factory=MapConfig.paper)
    """The feature map of each sample."""
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    """The driver."""
    driving_s: dict[str, float] = field(default_factory=lambda: {"train": 3600.0, "test": 900.0})
    """Accepted driving time per split [s] (the paper: about an hour and 15 minutes)."""
    runs_per_world: int = 20
    """Runs before the next world seed."""
    goal_distance_m: tuple[float, float] = (50.0, 150.0)
    """Range of start-to-goal distances [m]."""
    trail_run_share: float = 0.5
    """Share of runs that ride a trail: start and goal on one trail's centre line, the goal
    ``goal_distance_m`` along it (the rest start anywhere passable, the goal in any direction);
    in [0, 1]. Riders spend much of their time on trails; a trail's bends are its decisions."""
    edge_margin_m: float = 45.0
    """Starts and goals stay this far inside the site [m] (so the map mostly lies on it)."""
    sample_every_s: float = 1.0
    """One sample per this much driving [s]."""
    horizon_steps: int = 75
    """T, expert states per sample (7.5 s at dt 0.1)."""
    n_scans: int = 10
    """Scans the mapper buffers (1 s at 10 Hz)."""
    scan_skip: int = 2
    """The paper's point-cloud skip k_p."""
    lidar_hz: float = 10.0
    """Scan rate [1/s]."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.trail_run_share <= 1.0:
            raise ValueError(f"trail_run_share must be in [0, 1], got {self.trail_run_share}")
        lo, hi = self.goal_distance_m
        reach = self.world.extent_m - 2.0 * self.edge_margin_m
        if not 0 < lo <= hi:
            raise ValueError(f"goal_distance_m must be 0 < lo <= hi, got {self.goal_distance_m}")
        if reach < lo:
            raise ValueError(
                f"goal spacing {self.goal_distance_m} m does not fit a {self.world.extent_m} m "
                f"world with {self.edge_margin_m} m margins (at most {max(reach, 0):.0f} m)"
            )
        if self.world.extent_m < self.map.size_m[0]:
            raise ValueError(
                f"a {self.world.extent_m} m world is too small for a {self.map.size_m[0]} m map"
            )
        if set(self.driving_s) != set(SPLITS) or min(self.driving_s.values()) <= 0:
            raise ValueError(f"driving_s must give a time > 0 for {SPLITS}, got {self.driving_s}")
        steps_per_sample = self.sample_every_s * self.lidar_hz
        if abs(steps_per_sample - round(steps_per_sample)) > 1e-9 or steps_per_sample < 1:
            raise ValueError(
                f"sample_every_s * lidar_hz must be a whole number of scans, got {steps_per_sample}"
            )
        if abs(self.expert.dt * self.lidar_hz - 1.0) > 1e-9:
            raise ValueError(
                f"the expert's dt ({self.expert.dt} s) must be one lidar period (1 / lidar_hz)"
            )

    @classmethod
    def tiny(cls) -> SimulationConfig:
        """Seconds, for tests: the tiny world and lidar, a 40 m map, about 40 s of driving."""
        return cls(
            world=WorldConfig.tiny(),
            lidar=LidarConfig.tiny(),
            map=replace(MapConfig.paper(), size_m=(40.0, 40.0)),
            driving_s={"train": 30.0, "test": 12.0},
            runs_per_world=4,
            goal_distance_m=(25.0, 40.0),
            edge_margin_m=20.0,
            horizon_steps=40,
            n_scans=4,
        )

    @classmethod
    def demo(cls) -> SimulationConfig:
        """The demo: the default world and sensor, 4 minutes of training driving, 1 of test."""
        return cls(driving_s={"train": 240.0, "test": 60.0}, runs_per_world=6)

    @classmethod
    def heldout(cls) -> SimulationConfig:
        """Held-out test splits that can tell costmaps apart: the demo's worlds, sensor, map and
        expert, but a new world every run (``runs_per_world`` 1), a window every 3 s and 8
        minutes of test driving (about 20 runs in as many worlds, 150 windows). A demo test split
        is 60 s of driving, 2-4 runs of one world: its windows overlap (one per second, 7.5 s
        long) and its headroom is that of the one or two runs that fill it. Bootstrap such a
        split over runs (``riskmap.eval.informativeness.run_of``), not over windows."""
        return cls(driving_s={"train": 240.0, "test": 480.0}, runs_per_world=1, sample_every_s=3.0)

    @classmethod
    def paper(cls) -> SimulationConfig:
        """Like the paper: an hour of training driving, 15 minutes of test driving."""
        return cls()

    @classmethod
    def from_preset(cls, name: str) -> SimulationConfig:
        if name not in PRESETS:
            raise ValueError(f"unknown simulate preset {name!r}; valid: {', '.join(PRESETS)}")
        preset: Callable[[], SimulationConfig] = getattr(cls, name)
        return preset()


@dataclass
class SimulationReport:
    """What a `simulate` call did (also written to the split's simulate_report.json)."""

    runs_accepted: int = 0
    runs_discarded_lethal: int = 0
    runs_unreachable: int = 0
    runs_goal_missed: int = 0
    samples_written: int = 0
    samples_skipped_existing: int = 0
    driving_s: float = 0.0
    worlds: list[int] = field(default_factory=list)


def world_seed(seed: int, split: str, world_index: int) -> int:
    """Seed of a split's world: even for train, odd for test, so the splits never share one."""
    return 2 * (seed * 100_000 + world_index) + SPLITS.index(split)


def simulate(
    out: str | Path,
    config: SimulationConfig,
    split: str,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
    settings_extra: dict[str, Any] | None = None,
    variant: str = "standard",
) -> SimulationReport:
    """Generate (or resume) one split into ``out``; returns the report. progress(seconds driven).

    variant: ``"standard"`` (the preset's worlds) or ``"novel"`` (with rubble, a class no training
    split holds: ``riskmap.sim.novel``; test splits only). The manifest's settings name it and
    list the terrain classes; truth files carry each cell's class (``terrain``).
    """
    from riskmap.sim.config import terrain_class_names
    from riskmap.sim.novel import WORLD_VARIANTS

    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if variant not in WORLD_VARIANTS:
        raise ValueError(f"world must be one of {', '.join(WORLD_VARIANTS)}, got {variant!r}")
    if variant == "novel" and split != "test":
        raise ValueError("--world novel makes test splits only: training never sees its rubble")
    classes = {str(k): v for k, v in terrain_class_names().items()}
    settings = {"simulation": _jsonable(asdict(config)), "seed": seed, **(settings_extra or {})}
    if variant != "standard":  # a standard split's settings (and fingerprint) stay as they were
        settings |= {"world": variant, "terrain_classes": classes}
    writer = DatasetWriter(
        out,
        split,
        settings,
        dt_s=config.expert.dt,
        horizon_steps=config.horizon_steps,
        feature_names=FEATURE_NAMES,
    )
    existing = writer.existing_ids()
    report = SimulationReport()
    lidar = Lidar(config.lidar)
    worlds: dict[int, tuple[World, GridSpec, np.ndarray, np.ndarray]] = {}
    run_index = 0
    while report.driving_s < config.driving_s[split]:
        w_seed = world_seed(seed, split, run_index // config.runs_per_world)
        if w_seed not in worlds:
            worlds.clear()  # one world in memory at a time
            worlds[w_seed] = world_and_plan(w_seed, config.world, variant)
            report.worlds.append(w_seed)
        world, plan_grid, cost, lethal = worlds[w_seed]
        rng = np.random.default_rng([seed, SPLITS.index(split), run_index])
        run = expert_run(world, plan_grid, cost, lethal, config, rng, report)
        if run is not None:
            duration = (len(run.states) - 1) * config.expert.dt
            _write_run(writer, existing, world, lidar, run, run_index, config, report)
            report.runs_accepted += 1
            report.driving_s += duration
            if progress is not None:
                progress(duration)
        run_index += 1
    writer.finalize()
    path = Path(out) / REPORT_FILE
    text = json.dumps(asdict(report), indent=2) + "\n"
    write_text_atomic(path, text)
    return report


def simulate_split(
    out: str | Path,
    preset: str,
    split: str = "train",
    seed: int = 0,
    driving_s: float | None = None,
    variant: str = "standard",
    progress: Callable[[float], None] | None = None,
    config: SimulationConfig | None = None,
) -> SimulationReport:
    """``riskmap simulate``: ``config`` (default: the ``preset``'s ``SimulationConfig``; the
    manifest names ``preset`` either way), ``driving_s`` [s], if given, replacing the split's
    driving time, ``out`` created, then ``simulate``. ValueError names the flag for a negative
    seed or a driving time that is not > 0."""
    if config is None:
        config = SimulationConfig.from_preset(preset)
    if seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {seed}")
    if driving_s is not None:
        if not (math.isfinite(driving_s) and driving_s > 0):
            raise ValueError(f"--driving-s must be a time > 0 [s], got {driving_s}")
        config = replace(config, driving_s=config.driving_s | {split: driving_s})
    Path(out).mkdir(parents=True, exist_ok=True)  # an unusable --out fails here, named
    return simulate(
        out,
        config,
        split,
        seed=seed,
        progress=progress,
        settings_extra={"preset": preset},
        variant=variant,
    )


def world_and_plan(
    seed: int, config: WorldConfig, variant: str = "standard"
) -> tuple[World, GridSpec, np.ndarray, np.ndarray]:
    """(world, planning grid at PLAN_RESOLUTION_M over the whole world, true cost [nx, ny],
    lethal mask [nx, ny]) of world ``seed`` in ``variant`` (standard or novel)."""
    from riskmap.sim.novel import make_variant

    world = make_variant(World.generate(seed, config), variant)
    x0, x1, y0, _ = world.extent
    n = round((x1 - x0) / PLAN_RESOLUTION_M)
    plan_grid = GridSpec(origin=(x0, y0), resolution=PLAN_RESOLUTION_M, shape=(n, n))
    cost, lethal = world.truth(plan_grid)
    return world, plan_grid, cost, lethal


def expert_run(
    world: World,
    plan_grid: GridSpec,
    cost: np.ndarray,
    lethal: np.ndarray,
    config: SimulationConfig,
    rng: np.random.Generator,
    report: SimulationReport,
) -> ExpertRun | None:
    """One expert drive from a random start to a random goal, or None (counted in report)."""
    if rng.uniform() < config.trail_run_share:
        points = _trail_start_and_goal(world, plan_grid, lethal, config, rng)
    else:
        points = _start_and_goal(plan_grid, lethal, config, rng)
    if points is None:
        report.runs_unreachable += 1
        return None
    start_xy, goal = points
    start = np.array([*start_xy, 0.0, config.expert.model.v_min, 0.0])
    run = drive(plan_grid, cost, lethal, start, goal, config.expert, rng, face_route=True)
    if run is None:
        report.runs_unreachable += 1
        return None
    if run.entered_lethal:
        report.runs_discarded_lethal += 1
        return None
    if not run.reached:
        report.runs_goal_missed += 1
        return None
    return run


def _start_and_goal(
    grid: GridSpec, lethal: np.ndarray, config: SimulationConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray] | None:
    x0, x1, y0, y1 = grid.extent
    m = config.edge_margin_m
    lo, hi = config.goal_distance_m
    for _ in range(START_ATTEMPTS):
        start = rng.uniform([x0 + m, y0 + m], [x1 - m, y1 - m])
        bearing, distance = rng.uniform(-math.pi, math.pi), rng.uniform(lo, hi)
        goal = start + distance * np.array([math.cos(bearing), math.sin(bearing)])
        inside = (x0 + m <= goal[0] <= x1 - m) and (y0 + m <= goal[1] <= y1 - m)
        ij = grid.world_to_cell(np.stack([start, goal]))
        if inside and not lethal[ij[:, 0], ij[:, 1]].any():
            return start, goal
    return None


def _trail_start_and_goal(
    world: World,
    grid: GridSpec,
    lethal: np.ndarray,
    config: SimulationConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray] | None:
    """A start on a random trail's centre line and a goal ``goal_distance_m`` along it (either
    way), both ``edge_margin_m`` inside the site and off lethal cells; None after
    ``START_ATTEMPTS`` tries."""
    x0, x1, y0, y1 = grid.extent
    m = config.edge_margin_m
    lo, hi = config.goal_distance_m
    for _ in range(START_ATTEMPTS):
        line = world.trails[int(rng.integers(len(world.trails)))]  # [P, 2], ~0.1 m apart
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        s0 = rng.uniform(0.0, arc[-1])
        s1 = s0 + rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi)
        if not 0.0 <= s1 <= arc[-1]:
            continue
        start, goal = (
            np.array([np.interp(s, arc, line[:, 0]), np.interp(s, arc, line[:, 1])])
            for s in (s0, s1)
        )
        inside = all(x0 + m <= p[0] <= x1 - m and y0 + m <= p[1] <= y1 - m for p in (start, goal))
        ij = grid.world_to_cell(np.stack([start, goal]))
        if inside and not lethal[ij[:, 0], ij[:, 1]].any():
            return start, goal
    return None


def _write_run(
    writer: DatasetWriter,
    existing: set[str],
    world: World,
    lidar: Lidar,
    run: ExpertRun,
    run_index: int,
    config: SimulationConfig,
    report: SimulationReport,
) -> None:
    """Scan along the run and write its samples that are not on disk yet."""
    from riskmap.data.format import Sample, Truth
    from riskmap.data.item import sim_source
    from riskmap.sim.novel import terrain_ids

    states = run.states
    every = round(config.sample_every_s * config.lidar_hz)
    used = config.n_scans // config.scan_skip + (config.n_scans % config.scan_skip > 0)
    first = (used - 1) * config.scan_skip
    times = list(range(first, len(states) - config.horizon_steps + 1, every))
    todo = [t for t in times if _sample_id(world.seed, run_index, t) not in existing]
    report.samples_skipped_existing += len(times) - len(todo)
    for t in todo:
        mapper = RollingMapper(config.map, n_scans=used, skip=1)
        for step in range(t - (used - 1) * config.scan_skip, t + 1, config.scan_skip):
            pose = (states[step, 0], states[step, 1], None, states[step, 2])
            scan = lidar.scan(world, pose, index=run_index * 100_000 + step)
            mapper.add(scan.points, scan.pose)
        features = mapper.features()
        expert = states[t : t + config.horizon_steps]
        inside = np.clip(expert[:, :2], *_inner_bounds(world))
        cost, lethal = world.truth(features.grid)
        sample = Sample(
            sample_id=_sample_id(world.seed, run_index, t),
            features=features.data,
            feature_names=FEATURE_NAMES,
            grid=features.grid,
            expert=expert,
            pose=np.array(scan.pose, dtype=np.float64),
            source=sim_source(world.seed, run_index),
            time_s=t * config.expert.dt,
            expert_z=world.height_at(inside),
        )
        terrain = terrain_ids(world, features.grid)
        writer.write(sample, Truth(cost=cost, lethal=lethal, terrain=terrain))
        report.samples_written += 1


def _sample_id(world_seed_: int, run_index: int, step: int) -> str:
    return f"w{world_seed_:07d}-r{run_index:05d}-s{step:05d}"


def _inner_bounds(world: World) -> tuple[np.ndarray, np.ndarray]:
    x0, x1, y0, y1 = world.extent
    return np.array([x0, y0]), np.array([x1, y1])


def _jsonable(value: Any) -> Any:
    """Tuples -> lists, recursively (the manifest's settings are JSON)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value
