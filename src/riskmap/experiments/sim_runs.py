"""The runs of `riskmap simulate` as pure tasks, for the fan-out (``riskmap.parallel``).

``sim_world(seed, ...)`` makes a world, its planning grid and its packed lidar scene once;
``expert_task(world, config, seed, split_index, run_index)`` drives the expert from a seeded
start to a seeded goal (``expert_run``) and says whether the run is kept, how long it drove and
at which steps its samples lie; ``scan_task(world, expert, config, steps, manifest)`` scans along
a kept run at some of those steps and encodes their samples (``scan_samples``,
``riskmap.data.writer.encode_sample``). The expert's drive is cheap (a few percent of a run) and
tells the writer how much driving a run adds before any of it is scanned, so only the runs a
split needs are scanned, in chunks of ``SCAN_CHUNK_SAMPLES`` samples (a run holds 5-40), which
keeps every worker busy to the end. Nothing here writes a file: the split's one writer
(``riskmap.experiments.generate.simulate``) writes what the tasks return, in run and time order,
so a task in a worker process gives the same bytes as one in the writer's own process.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from riskmap.data.format import Manifest
from riskmap.data.writer import EncodedSample, encode_sample
from riskmap.grid import GridSpec
from riskmap.mapping.features import FEATURE_NAMES, MapConfig, map_grid
from riskmap.mapping.rolling import RollingMapper
from riskmap.sim.config import WorldConfig
from riskmap.sim.expert import ExpertRun, Observer, drive
from riskmap.sim.lidar import Lidar, Scene
from riskmap.sim.world import World

if TYPE_CHECKING:
    from riskmap.data.format import Sample, Truth
    from riskmap.experiments.generate import SimulationConfig

PLAN_RESOLUTION_M = 1.0
"""Cell of the expert's planning grid over the whole world [m]."""
START_ATTEMPTS = 50
"""Tries to draw a start and goal on passable ground before a run is given up."""
SCAN_CHUNK_SAMPLES = 4
"""Samples per ``scan_task`` (about 0.5 s of one core on the demo world: small enough that
two workers finish a split together, large enough that Ray's few ms per task do not count)."""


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
    observe: Observer | None = None,
) -> ExpertRun | None:
    """One expert drive from a random start to a random goal, or None (counted in report);
    ``observe``: a sighted expert's eyes (``sight``), required with ``config.expert.sighted``."""
    if rng.uniform() < config.trail_run_share:
        points = _trail_start_and_goal(world, plan_grid, lethal, config, rng)
    else:
        points = _start_and_goal(plan_grid, lethal, config, rng)
    if points is None:
        report.runs_unreachable += 1
        return None
    start_xy, goal = points
    start = np.array([*start_xy, 0.0, config.expert.model.v_min, 0.0])
    run = drive(
        plan_grid, cost, lethal, start, goal, config.expert, rng, face_route=True, observe=observe
    )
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


def run_samples(
    world: World,
    lidar: Lidar,
    run: ExpertRun,
    run_index: int,
    config: SimulationConfig,
    existing: Collection[str],
    report: SimulationReport,
) -> Iterator[tuple[Sample, Truth]]:
    """Scan along the run and yield its samples (with their truth) that are not in
    ``existing`` yet, in time order; counts the skipped ones in ``report``."""
    times = sample_steps(len(run.states), config)
    todo = [t for t in times if sample_id(world.seed, run_index, t) not in existing]
    report.samples_skipped_existing += len(times) - len(todo)
    yield from scan_samples(world, lidar, run.states, run_index, config, todo)


def sample_steps(n_states: int, config: SimulationConfig) -> list[int]:
    """The steps of a run of ``n_states`` states that get a sample: one per ``sample_every_s``
    once the mapper's scans are there, while the expert's ``horizon_steps`` still fit."""
    every = round(config.sample_every_s * config.lidar_hz)
    first = (_scans_used(config) - 1) * config.scan_skip
    return list(range(first, n_states - config.horizon_steps + 1, every))


def _scans_used(config: SimulationConfig) -> int:
    """Scans a sample's map is built from: every ``scan_skip``-th of the last ``n_scans``."""
    return config.n_scans // config.scan_skip + (config.n_scans % config.scan_skip > 0)


def scan_samples(
    world: World,
    lidar: Lidar,
    states: np.ndarray,
    run_index: int,
    config: SimulationConfig,
    steps: Collection[int],
) -> Iterator[tuple[Sample, Truth]]:
    """The samples (with their truth) of a run at ``steps`` (from ``sample_steps``), in that
    order. Each is a pure function of (world, states, run index, step): its own mapper and
    scans keyed by (run index, step), so any split of the steps gives the same samples.
    states: [S, 5] the expert's run."""
    from riskmap.data.format import Sample, Truth
    from riskmap.data.item import sim_source
    from riskmap.sim.novel import terrain_ids

    used = _scans_used(config)
    for t in steps:
        mapper = RollingMapper(config.map, n_scans=used, skip=1)
        crop = map_crop(config.map, states[t])
        for step in range(t - (used - 1) * config.scan_skip, t + 1, config.scan_skip):
            pose = (states[step, 0], states[step, 1], None, states[step, 2])
            scan = lidar.scan(world, pose, index=run_index * 100_000 + step, crop=crop)
            mapper.add(scan.points, scan.pose)
        features = mapper.features()
        expert = states[t : t + config.horizon_steps]
        inside = np.clip(expert[:, :2], *_inner_bounds(world))
        cost, lethal = world.truth(features.grid)
        sample = Sample(
            sample_id=sample_id(world.seed, run_index, t),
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
        yield sample, Truth(cost=cost, lethal=lethal, terrain=terrain)


def map_crop(config: MapConfig, state: np.ndarray) -> tuple[float, float, float, float]:
    """The lidar crop of a sample's scans: the extent of its map (``map_grid`` at the state's
    xy) grown by a cell each way [m] (x_min, x_max, y_min, y_max). The mapper drops every point
    outside the map, so cropped scans give the same features, bit for bit (tested), while rays
    stop marching where the map ends. state: [>= 3] (x [m], y [m], yaw [rad], ...)."""
    grid = map_grid(config, (float(state[0]), float(state[1]), 0.0, float(state[2])))
    x0, x1, y0, y1 = grid.extent
    cell = grid.resolution
    return (x0 - cell, x1 + cell, y0 - cell, y1 + cell)


@dataclass(frozen=True, eq=False)
class SimWorld:
    """A split's world as its runs use it (``sim_world``): made once, sent to the workers
    once (Ray's object store), shared by every task of its runs."""

    world: World
    """The site."""
    plan_grid: GridSpec
    """The expert's planning grid over the whole site (``PLAN_RESOLUTION_M``)."""
    cost: np.ndarray
    """float32 [nx, ny] true cost on ``plan_grid``."""
    lethal: np.ndarray
    """bool [nx, ny] lethal mask on ``plan_grid``."""
    scene: Scene
    """The site packed for the ray caster (``Scene.from_world``; packed here, not per task)."""


def sim_world(seed: int, config: WorldConfig, variant: str = "standard") -> SimWorld:
    """World ``seed`` in ``variant`` with its planning grid, truth and lidar scene."""
    world, plan_grid, cost, lethal = world_and_plan(seed, config, variant)
    return SimWorld(world, plan_grid, cost, lethal, Scene.from_world(world))


@dataclass(frozen=True)
class ExpertOutcome:
    """One run's expert drive (``expert_task``): kept or why not, and where its samples lie."""

    run_index: int
    """The run's index in the split."""
    report: SimulationReport
    """This run's counts alone (accepted or why not, and its driving time)."""
    states: np.ndarray | None
    """float64 [S, 5] the expert's states (None unless the run is kept)."""
    steps: tuple[int, ...]
    """The steps that get a sample (``sample_steps``; empty unless kept)."""

    @property
    def duration_s(self) -> float:
        """Driving time of the run [s] (0 unless kept)."""
        return self.report.driving_s


def expert_task(
    world: SimWorld, config: SimulationConfig, seed: int, split_index: int, run_index: int
) -> ExpertOutcome:
    """The expert's drive of run ``run_index`` of a split, a pure function of (world, config,
    seed, split, index); ``split_index``: 0 train, 1 test. Runs in a worker or here."""
    report = SimulationReport()
    rng = np.random.default_rng([seed, split_index, run_index])
    observe = sight(world, config, run_index) if config.expert.sighted else None
    run = expert_run(
        world.world, world.plan_grid, world.cost, world.lethal, config, rng, report, observe
    )
    if run is None:
        return ExpertOutcome(run_index, report, None, ())
    report.runs_accepted = 1
    report.driving_s = (len(run.states) - 1) * config.expert.dt
    steps = tuple(sample_steps(len(run.states), config))
    return ExpertOutcome(run_index, report, run.states, steps)


def sight(world: SimWorld, config: SimulationConfig, run_index: int) -> Observer:
    """A sighted expert's eyes on run ``run_index`` (``riskmap.sim.expert.drive``'s observe):
    at the run's first step and every ``config.expert.replan_steps`` from the first sample step
    (so on every sample's step), the planning-grid cells that hold a point of the scans a
    sample's map at that step is built from (``seen_cells``: the same scans, keyed alike)."""
    lidar = Lidar(config.lidar)
    lidar.prime(world.world, world.scene)
    first = (_scans_used(config) - 1) * config.scan_skip
    every = config.expert.replan_steps

    def observe(states: list[np.ndarray]) -> np.ndarray | None:
        t = len(states) - 1
        if t != 0 and (t < first or (t - first) % every):
            return None
        return seen_cells(world, lidar, states, run_index, config)

    return observe


def seen_cells(
    world: SimWorld,
    lidar: Lidar,
    states: list[np.ndarray] | np.ndarray,
    run_index: int,
    config: SimulationConfig,
) -> np.ndarray:
    """bool [nx, ny] on ``world.plan_grid``: the cells holding a point of the map a sample at
    the last of ``states`` (each [5]) would be built from: the scans at its steps (every
    ``scan_skip``-th of the last ``n_scans``; those before the run's start are missing),
    cropped to that map, each point inside the map's grid."""
    t = len(states) - 1
    used = _scans_used(config)
    crop = map_crop(config.map, states[t])
    now = states[t]
    grid = map_grid(config.map, (float(now[0]), float(now[1]), 0.0, float(now[2])))
    known = np.zeros(world.plan_grid.shape, dtype=bool)
    for step in range(
        max(t - (used - 1) * config.scan_skip, t % config.scan_skip), t + 1, config.scan_skip
    ):
        pose = (states[step][0], states[step][1], None, states[step][2])
        scan = lidar.scan(world.world, pose, index=run_index * 100_000 + step, crop=crop)
        xy = scan.points[:, :2]
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        xy = xy[grid.cell_in_bounds(grid.world_to_cell(xy))]
        ij = world.plan_grid.world_to_cell(xy)
        ij = ij[world.plan_grid.cell_in_bounds(ij)]
        known[ij[:, 0], ij[:, 1]] = True
    return known


def scan_task(
    world: SimWorld,
    expert: ExpertOutcome,
    config: SimulationConfig,
    steps: tuple[int, ...],
    manifest: Manifest,
) -> tuple[EncodedSample, ...]:
    """The encoded samples of a kept run (``expert``) at ``steps`` (some of ``expert.steps``),
    in that order; the same bytes for any split of a run's steps into tasks."""
    if expert.states is None:
        raise ValueError(f"run {expert.run_index} was not kept: it has no samples to scan")
    lidar = Lidar(config.lidar)
    lidar.prime(world.world, world.scene)
    samples = scan_samples(world.world, lidar, expert.states, expert.run_index, config, steps)
    return tuple(encode_sample(manifest, sample, truth) for sample, truth in samples)


def chunks(steps: list[int], size: int = SCAN_CHUNK_SAMPLES) -> list[tuple[int, ...]]:
    """``steps`` in consecutive pieces of ``size`` (the last may be shorter)."""
    if size < 1:
        raise ValueError(f"size must be an integer >= 1, got {size}")
    return [tuple(steps[i : i + size]) for i in range(0, len(steps), size)]


def sample_id(world_seed_: int, run_index: int, step: int) -> str:
    """The id of a sample: its world seed, run index and step."""
    return f"w{world_seed_:07d}-r{run_index:05d}-s{step:05d}"


def _inner_bounds(world: World) -> tuple[np.ndarray, np.ndarray]:
    x0, x1, y0, y1 = world.extent
    return np.array([x0, y0]), np.array([x1, y1])
