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
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from riskmap.data.splits import SIMULATE_REPORT_FILE
from riskmap.data.writer import DatasetWriter
from riskmap.experiments.sim_runs import (  # noqa: F401 - re-exported: the names simulate had
    PLAN_RESOLUTION_M,
    START_ATTEMPTS,
    ExpertOutcome,
    SimulationReport,
    _trail_start_and_goal,
    chunks,
    expert_run,
    expert_task,
    run_samples,
    sample_id,
    scan_task,
    sim_world,
    world_and_plan,
)
from riskmap.io import write_text_atomic
from riskmap.mapping.features import FEATURE_NAMES, MapConfig
from riskmap.parallel import Fanout, FanoutConfig, Task
from riskmap.sim.config import LidarConfig, WorldConfig
from riskmap.sim.expert import ExpertConfig

SPLITS = ("train", "test")
PRESETS = ("tiny", "demo", "paper", "heldout")
REPORT_FILE = SIMULATE_REPORT_FILE
"""The split's simulate report (``riskmap.data.splits`` names it)."""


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
    pool: Fanout | None = None,
) -> SimulationReport:
    """Generate (or resume) one split into ``out``; returns the report. progress(seconds driven).

    pool: where the runs run (``riskmap.parallel``; default: in this process, one at a time);
    the files are the same for any pool.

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
    if pool is None:
        with Fanout() as sequential:
            return _simulate_runs(out, writer, config, split, seed, variant, progress, sequential)
    return _simulate_runs(out, writer, config, split, seed, variant, progress, pool)


def _simulate_runs(
    out: str | Path,
    writer: DatasetWriter,
    config: SimulationConfig,
    split: str,
    seed: int,
    variant: str,
    progress: Callable[[float], None] | None,
    pool: Fanout,
) -> SimulationReport:
    """The runs of a split in order until its driving time is reached, on ``pool``: each
    run's expert drive an ``expert_task`` (up to ``2 * workers`` submitted ahead: cheap, and
    the only work that may go unused), then, for the runs the split needs, its samples not on
    disk yet as ``scan_task`` chunks (up to ``2 * workers`` in flight). The sequential pool runs
    a task only when its result is asked for. Everything is written here in run and time
    order, so every worker count writes the same files; then the normalization and the
    report."""
    manifest = pool.share(writer.manifest)  # sent to the workers once
    existing = frozenset(writer.existing_ids())
    report = SimulationReport()
    split_index = SPLITS.index(split)
    window = 2 * pool.workers
    worlds: dict[int, Task] = {}  # world seed -> its sim_world task (the ones in use)
    experts: deque[tuple[int, Task]] = deque()  # (world seed, expert task) in run order
    scans: deque[tuple[int, Task | None, float]] = deque()  # (world seed, chunk, 0) or a
    # run's end marker (world seed, None, its driving time [s]), in run and time order
    next_run = 0
    in_flight = 0  # chunks in ``scans``
    needed = True  # the runs consumed so far have not reached the driving time
    while needed or scans:
        while needed and in_flight < window:
            while len(experts) < window:
                w_seed = world_seed(seed, split, next_run // config.runs_per_world)
                if w_seed not in worlds:
                    worlds[w_seed] = pool.submit(sim_world, w_seed, config.world, variant)
                task = pool.submit(expert_task, worlds[w_seed], config, seed, split_index, next_run)
                experts.append((w_seed, task))
                next_run += 1
            w_seed, task = experts.popleft()
            if not report.worlds or report.worlds[-1] != w_seed:
                report.worlds.append(w_seed)
            outcome: ExpertOutcome = pool.result(task)
            _add_counts(report, outcome.report)
            run = outcome.run_index
            todo = [t for t in outcome.steps if sample_id(w_seed, run, t) not in existing]
            report.samples_skipped_existing += len(outcome.steps) - len(todo)
            for piece in chunks(todo):
                scan = pool.submit(scan_task, worlds[w_seed], task, config, piece, manifest)
                scans.append((w_seed, scan, 0.0))
                in_flight += 1
            if outcome.report.runs_accepted:
                scans.append((w_seed, None, outcome.duration_s))
            needed = report.driving_s < config.driving_s[split]
        if scans:
            _, chunk, duration = scans.popleft()
            if chunk is None:
                if progress is not None:
                    progress(duration)
            else:
                in_flight -= 1
                for encoded in pool.result(chunk):
                    writer.write_encoded(encoded)
                    report.samples_written += 1
        live = {w for w, _ in experts} | {w for w, _, _ in scans}
        for old in [k for k in worlds if k not in live]:
            pool.release(worlds.pop(old))  # only the worlds still in use stay in memory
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
    fanout: FanoutConfig | None = None,
) -> SimulationReport:
    """``riskmap simulate``: ``fanout`` (``--workers``, ``--ray-address``) started first (a
    refusal writes nothing), ``config`` (default: the ``preset``'s ``SimulationConfig``; the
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
    with Fanout(fanout or FanoutConfig()) as pool:
        Path(out).mkdir(parents=True, exist_ok=True)  # an unusable --out fails here, named
        return simulate(
            out,
            config,
            split,
            seed=seed,
            progress=progress,
            settings_extra={"preset": preset},
            variant=variant,
            pool=pool,
        )


def _add_counts(report: SimulationReport, run: SimulationReport) -> None:
    """Add one run's counts (``run_task``'s report) to the split's, as the sequential loop
    counted them."""
    report.runs_accepted += run.runs_accepted
    report.runs_discarded_lethal += run.runs_discarded_lethal
    report.runs_unreachable += run.runs_unreachable
    report.runs_goal_missed += run.runs_goal_missed
    report.samples_written += run.samples_written
    report.samples_skipped_existing += run.samples_skipped_existing
    report.driving_s += run.driving_s


def _write_run(
    writer: DatasetWriter,
    existing: set[str],
    world: Any,
    lidar: Any,
    run: Any,
    run_index: int,
    config: SimulationConfig,
    report: SimulationReport,
) -> None:
    """Scan along the run and write its samples that are not on disk yet (``run_samples``)."""
    for sample, truth in run_samples(world, lidar, run, run_index, config, existing, report):
        writer.write(sample, truth)
        report.samples_written += 1


def _jsonable(value: Any) -> Any:
    """Tuples -> lists, recursively (the manifest's settings are JSON)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value
