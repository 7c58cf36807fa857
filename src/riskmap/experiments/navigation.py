"""One closed-loop drive of one method over one course, as ``riskmap navigate`` runs it.

``navigate_course(NavigateRequest(...))`` builds the method's costmapper (a run's ensemble at
CVaR_nu, the occupancy baseline fit on the run's or the given training split, the authors'
fixed 0.5 m threshold, the oracle, the zero floor), generates course ``course_seed`` (a world
seed no training split used), drives it (``riskmap.eval.navigation.navigate``) and writes
``OUT/nav_<method>_nu<nu>_course<S>.json``. An existing result is rewritten only when it was
made with the same settings (preset, seed, navigation config, model or fitted threshold). The
CLI (``riskmap.cli.navigate``, which also draws the route) and the pipeline both call it.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from riskmap.parallel import Fanout, FanoutConfig

"""What ``navigate --method`` accepts."""
DEFAULT_COURSE_SEED = 1
"""The first test world of dataset seed 0 (odd: never a training world)."""
_WORLD_OF_SAMPLE = re.compile(r"^w(\d+)-")


@dataclass(frozen=True)
class NavigateRequest:
    """One ``riskmap navigate``: which method drives which course with which stack."""

    run: Path | None = None
    """A run folder (``learned``; for the others optional: its training split fits occupancy)."""
    method: str | None = None
    """A method of the registry that navigates (``registry.names(navigates=True)``); None:
    ``learned`` with ``run``."""
    nu: float = 0.0
    """CVaR risk level in [-1, 1]."""
    course_seed: int = DEFAULT_COURSE_SEED
    """World and course seed: odd and unused by training."""
    preset: str = "default"
    """``NavigationConfig`` preset: default, fast, demo or tiny."""
    out: Path | None = None
    """Folder for the JSON (default: ``run``)."""
    train: Path | None = None
    """Training split for the occupancy threshold (default: the run's)."""
    seed: int = 0
    """Seed of the MPPI noise and the scans."""
    force: bool = False
    """Allow a course seed that a training split used."""
    config: Any = None
    """The ``NavigationConfig`` (None: the ``preset``'s; ``preset`` is recorded either way)."""
    device: str = "cpu"
    """Where the ensemble, its CVaR fusion and the MPPI solves run: cpu (the numba kernel),
    cuda or cuda:N (the MPPI torch backend on that GPU). Not recorded in the settings."""


@dataclass(frozen=True)
class NavigationRun:
    """What ``navigate_course`` wrote."""

    path: Path
    """The result JSON."""
    result: Any
    """The ``NavigationResult``."""
    world: Any
    """The course's ``World``."""
    site: Any
    """The course's ``Site`` (``riskmap.eval.artifacts``: what the route figure is drawn on)."""
    summary: dict[str, Any]
    """Method, nu, course seed, the metrics and the path written (what the CLI prints)."""


class NavigationProgress(Protocol):
    """Callbacks of a drive (the CLI draws a tqdm bar over waypoints)."""

    def started(self, waypoints: int, label: str) -> None:
        """The course has ``waypoints`` waypoints."""

    def update(self, progress: Any) -> None:
        """A ``riskmap.eval.navigation.Progress`` report."""

    def finished(self, completed: bool) -> None:
        """The drive ended (``completed``: every waypoint reached)."""


COMPARED_PROVENANCE = ("model", "train_seed", "algo", "members", "height_threshold_m")
"""Keys of a method's provenance an earlier result must share to be replaced (with the preset,
seed and navigation config); a run's newer epoch may replace its result."""


def navigate_course(
    request: NavigateRequest, progress: NavigationProgress | None = None
) -> NavigationRun:
    """Drive one method over one course and write its result JSON (the body of ``riskmap
    navigate``). Every setting is checked before the drive (method and run, nu, seeds, the
    course seed against the training worlds, the output folder, an earlier result's settings);
    ValueError names the ``riskmap navigate`` flag to change."""
    from dataclasses import asdict

    import riskmap.costmaps.registry as registry
    from riskmap.costmaps.cvar import check_nu
    from riskmap.device import resolve_device
    from riskmap.eval.navigation import (
        NavigationConfig,
        navigate,
        result_filename,
        write_result,
    )

    device = resolve_device(request.device)
    method = request.method or ("learned" if request.run is not None else None)
    if method is None:
        others = [m.name for m in registry.methods() if m.navigates and not m.needs_run]
        raise ValueError(f"give --run RUN (a learned run) or --method {'|'.join(others)}")
    if not isinstance(request.nu, float | int) or not -1.0 <= float(request.nu) <= 1.0:
        raise ValueError(f"--nu (the CVaR risk level) must be in [-1, 1], got {request.nu}")
    check_nu(float(request.nu))
    if request.seed < 0 or request.course_seed < 0:
        raise ValueError(
            f"--seed and --course-seed must be integers >= 0, got {request.seed}, "
            f"{request.course_seed}"
        )
    config = request.config or NavigationConfig.from_preset(request.preset)
    run = Path(request.run) if request.run is not None else None
    if run is not None and not run.is_dir():
        raise ValueError(f"run folder {run} does not exist")
    out = _output_folder(request, run)
    train_dir = _train_folder(request, run)
    _check_course_seed(request.course_seed, train_dir, request.force)
    costmapper, extra = _costmapper(method, run, train_dir, device)
    from riskmap.io import check_same_settings

    target = out / result_filename(method, float(request.nu), request.course_seed)
    check_same_settings(
        target,
        {"preset": request.preset, "seed": request.seed, "config": asdict(config)}
        | {k: extra[k] for k in COMPARED_PROVENANCE if k in extra},
        "a navigation result",
        "pass --out ANOTHER_FOLDER to keep both, or remove the file to replace it",
    )

    world, routes, hazards, course, site = course_scene(
        request.course_seed, config.course, config.safety.footprint_m
    )
    uses_nu = registry.get(method).uses_nu
    label = f"navigate {method}" + (f" nu={request.nu:g}" if uses_nu else "")
    if progress is not None:
        progress.started(len(course.waypoints), label)
    result = navigate(
        world,
        course,
        costmapper,
        float(request.nu),
        config,
        seed=request.seed,
        hazards=hazards,
        routes=routes,
        progress=None if progress is None else progress.update,
        device=device,
    )
    if progress is not None:
        progress.finished(result.completed)
    result.settings = _settings(config, request, method, extra)
    out.mkdir(parents=True, exist_ok=True)
    path = write_result(result, target)
    summary = {"method": method, "nu": float(request.nu), "course_seed": request.course_seed}
    summary |= {k: v for k, v in result.metrics().items() if k != "stage_wall_s"}
    summary["written"] = str(path)
    from riskmap.eval.scene import write_course_artifacts

    summary["artifacts"] = str(write_course_artifacts(out, world, site))
    return NavigationRun(path, result, world, site, summary)


SCENE_CACHE_COURSES = 2
"""Courses whose scene ``course_scene`` keeps per process: a worker driving every method over
one course (the pipeline submits a course's drives together) builds its world once, not once
per drive (about 6 s of CPU per demo course: world 2-3 s, course 2-3 s, hazards and site 1 s)."""


@functools.lru_cache(maxsize=SCENE_CACHE_COURSES)
def course_scene(course_seed: int, course: Any, footprint_m: float) -> tuple[Any, ...]:
    """(world, routes, hazards, course, site) of course ``course_seed`` under the
    ``CourseConfig`` ``course`` with the safety driver's footprint [m]: what every method's
    drive of that course shares, built once per process (``SCENE_CACHE_COURSES``). Each is a
    function of these arguments alone (the course's rng is seeded by ``course_seed``) and no
    drive changes them, so a cached scene drives as a fresh one (tested)."""
    import numpy as np

    from riskmap.eval.course import RouteMap, hazard_map, make_course
    from riskmap.eval.scene import site_of
    from riskmap.sim.config import WorldConfig
    from riskmap.sim.world import World

    world = World.generate(course_seed, WorldConfig.from_preset(course.world_preset))
    routes = RouteMap.of(world)
    hazards = hazard_map(world, footprint_m)
    made = make_course(world, course, np.random.default_rng(course_seed), routes)
    site = site_of(world)  # the course's site and where the routes part, for the report
    return world, routes, hazards, made, site


def navigate_courses(
    request: NavigateRequest, course_seeds: Sequence[int], fanout: FanoutConfig | None = None
) -> list[NavigationRun]:
    """``navigate_course`` for ``request`` on each of ``course_seeds``, in that order, spread
    over ``fanout``'s workers (``--workers``, ``--ray-address``; default one at a time here).
    Each drive writes its own result file atomically, so the files are those of drives one
    after another; every course seed is checked (odd, unused by training) before any drive.
    The runs come back without their ``world`` (None: a default world is tens of MB to ship
    back from a worker; ``site`` holds what a figure needs)."""
    from dataclasses import replace

    if not course_seeds:
        raise ValueError("--course-seeds must name at least one course seed")
    if len(set(course_seeds)) != len(course_seeds):
        raise ValueError(f"--course-seeds must not repeat a seed, got {list(course_seeds)}")
    run = Path(request.run) if request.run is not None else None
    for seed in course_seeds:
        if not isinstance(seed, int) or seed < 0:
            raise ValueError(f"--course-seeds must be integers >= 0, got {seed!r}")
        if run is None or run.is_dir():  # a missing run is named by navigate_course
            _check_course_seed(seed, _train_folder(request, run), request.force)
    return navigate_requests([replace(request, course_seed=seed) for seed in course_seeds], fanout)


def navigate_requests(
    requests: Sequence[NavigateRequest], fanout: FanoutConfig | None = None
) -> list[NavigationRun]:
    """``navigate_course`` for each request (already checked: ``navigate_courses``), in that
    order, all of them spread over ``fanout``'s workers at once (several methods' drives, as
    the pipeline's stretch of drives); the runs come back without their ``world``."""
    with Fanout(fanout or FanoutConfig()) as pool:
        return list(pool.map(_drive, requests))


def _drive(request: NavigateRequest) -> NavigationRun:
    """``navigate_course`` (in a worker), its world left out of what comes back."""
    from dataclasses import replace

    return replace(navigate_course(request), world=None)


def _output_folder(request: NavigateRequest, run: Path | None) -> Path:
    """The output folder, checked writable now (it is created only when the result is written)."""
    if request.out is not None:
        out = Path(request.out)
    elif run is not None:
        out = run
    else:
        raise ValueError(f"--method {request.method} without --run needs --out DIR")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    existing = out
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"--out {out}: {existing} is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(dir=existing, prefix=".riskmap-write-test.")
        os.close(fd)
        os.unlink(tmp)
    except OSError as error:
        raise ValueError(f"cannot write to --out {out} ({existing}: {error.strerror})") from error
    return out


def _train_folder(request: NavigateRequest, run: Path | None) -> Path | None:
    """--train, else the run's training split (config.yaml's data), else None."""
    if request.train is not None:
        train = Path(request.train)
        if not train.is_dir():
            raise ValueError(f"--train {train} is not a folder")
        return train
    if run is None:
        return None
    from riskmap.costmaps.costmapper import training_split

    return training_split(run)


def training_world_seeds(train_dir: Path | None) -> set[int]:
    """World seeds of a training split's samples (their ids begin ``w<seed>-``) and of its
    simulate report; empty if the folder is missing."""
    from riskmap.data.format import list_sample_ids

    if train_dir is None or not train_dir.is_dir():
        return set()
    seeds = set()
    for sample_id in list_sample_ids(train_dir):
        match = _WORLD_OF_SAMPLE.match(sample_id)
        if match:
            seeds.add(int(match.group(1)))
    report = train_dir / "simulate_report.json"
    if report.is_file():
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            seeds.update(int(s) for s in json.loads(report.read_text(encoding="utf-8"))["worlds"])
    return seeds


def _check_course_seed(seed: int, train_dir: Path | None, force: bool) -> None:
    if force:
        return
    used = training_world_seeds(train_dir)
    if seed in used:
        raise ValueError(
            f"--course-seed {seed} is a world of the training split {train_dir} (worlds "
            f"{sorted(used)}); pick an odd seed it did not use, or pass --force"
        )
    if seed % 2 == 0:
        raise ValueError(
            f"--course-seed {seed} is even: even world seeds are training worlds "
            f"(riskmap simulate's world_seed); pick an odd seed, or pass --force"
        )


def _costmapper(
    method: str, run: Path | None, train_dir: Path | None, device: Any = None
) -> tuple[Any, dict[str, Any]]:
    """The registry method's costmapper (a learned one on ``device``) and provenance
    (``riskmap.costmaps.registry``)."""
    import riskmap.costmaps.registry as registry
    from riskmap.mapping.features import FEATURE_NAMES

    def open_train(purpose: str, with_truth: bool) -> Any:
        if train_dir is None or not train_dir.is_dir():
            raise ValueError(
                f"--method {method} fits its {purpose} on a training split: give --train "
                "TRAIN (or --run RUN), or use --method occupancy_fixed for the authors' fixed "
                "0.5 m"
            )
        from riskmap.data.dataset import DrivingDataset

        return DrivingDataset(train_dir, normalize=False, with_truth=with_truth)

    context = registry.MethodContext(
        feature_names=tuple(FEATURE_NAMES),
        features_from="the navigation mapper",
        run=run,
        open_train=open_train,
        device=device,
    )
    costmapper, provenance = registry.get(method).build(context)
    if "git_revision" in provenance:  # a run's checkpoint revision, beside the drive's own
        provenance["checkpoint_git_revision"] = provenance.pop("git_revision")
    return costmapper, provenance


def _settings(
    config: Any, request: NavigateRequest, method: str, extra: dict[str, Any]
) -> dict[str, Any]:
    from dataclasses import asdict

    from riskmap.provenance import git_revision

    return {
        "method": method,
        "preset": request.preset,
        "course_seed": request.course_seed,
        "seed": request.seed,
        "forced": bool(request.force),
        "config": json.loads(json.dumps(asdict(config))),
        "safety": asdict(config.safety),
        "git_revision": git_revision(),
        **extra,
    }


__all__ = [
    "NavigateRequest",
    "NavigationProgress",
    "NavigationRun",
    "navigate_course",
    "navigate_courses",
    "navigate_requests",
    "training_world_seeds",
]
