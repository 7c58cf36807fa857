"""The navigation subcommands of `riskmap`: navigate (one method over one course) and nav-table.

``add_nav_commands(subparsers)`` registers them; each handler imports its stage when it runs.

- ``riskmap navigate --run RUN --nu 0.9 [--course-seed S] [--preset default|fast|tiny]``: the run's
  ensemble at CVaR_nu drives course S (world seed S); writes
  ``RUN/nav_learned_nu0.9_course<S>.json`` (metrics, interventions, trajectory) and a PNG of the
  route beside it. The occupancy baseline's threshold is fit on the run's training split.
- ``riskmap navigate --method occupancy --train TRAIN --out DIR``: the baseline, its threshold fit
  on TRAIN (or on the training split of ``--run``); ``--method occupancy_fixed``: the baseline at
  the authors' fixed 0.5 m lethal height; ``--method oracle``: the true cost; ``--method zero``:
  the all-zero costmap (the goal cost only, the floor). Writes into DIR.
- ``riskmap nav-table FILES_OR_DIRS... [--out DIR]``: Table III, each column's mean with its 95%
  CI over courses, paired differences against each baseline (``riskmap.eval.nav_table``); drives
  of different course or stack settings are refused, not mixed.

An existing result file is rewritten only when it was made with the same settings (preset, seed,
navigation config, model or fitted threshold); otherwise it is refused with the differences named.

A course seed is a world seed and must be one no training split used: even seeds are training
worlds by construction (``riskmap.experiments.generate.world_seed``), and so are the worlds of
the run's training split; both are refused unless ``--force``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any

NAV_PATTERN = "nav_*.json"
"""Navigation results in a folder."""
NAV_TABLE_FILE = "nav_table.json"
"""What nav-table writes (matches NAV_PATTERN, so a folder's own table is not read as a drive)."""
DEFAULT_COURSE_SEED = 1
"""The first test world of dataset seed 0 (odd: never a training world)."""
_WORLD_OF_SAMPLE = re.compile(r"^w(\d+)-")


def add_nav_commands(commands: Any) -> None:
    """Add navigate and nav-table to the `riskmap` subparsers."""
    nav = commands.add_parser(
        "navigate",
        help="drive a course of waypoints closed-loop on one method's costmaps (Table III)",
    )
    nav.add_argument("--run", type=Path, default=None, help="a run folder (learned; optional else)")
    from riskmap.costmaps import registry

    nav.add_argument(
        "--method",
        default=None,
        choices=registry.names(navigates=True),
        help="a method of riskmap.costmaps.registry (default: learned with --run)",
    )
    nav.add_argument("--nu", type=float, default=0.0, help="CVaR risk level in [-1, 1]")
    nav.add_argument(
        "--course-seed",
        type=int,
        default=DEFAULT_COURSE_SEED,
        help=f"world and course seed, odd and unused by training (default {DEFAULT_COURSE_SEED})",
    )
    nav.add_argument(
        "--preset",
        default="default",
        help="default (1.6 km, ultrapuck lidar), fast (coarse lidar), demo (fast, 800 m), tiny",
    )
    nav.add_argument("--out", type=Path, default=None, help="folder for the JSON (default RUN)")
    nav.add_argument(
        "--train", type=Path, default=None, help="training split for the occupancy threshold"
    )
    nav.add_argument("--seed", type=int, default=0, help="seed of the MPPI noise and scans")
    nav.add_argument(
        "--force", action="store_true", help="allow a course seed that a training split used"
    )
    nav.add_argument("--no-figure", action="store_true", help="do not write the PNG")
    nav.set_defaults(handler=_navigate)

    table = commands.add_parser(
        "nav-table", help="mean and spread of navigation metrics per method over courses"
    )
    table.add_argument("paths", nargs="+", type=Path, help="nav_*.json files or their folders")
    table.add_argument("--out", type=Path, default=None, help="folder for nav_table.json")
    table.set_defaults(handler=_nav_table)


COMPARED_PROVENANCE = ("model", "train_seed", "algo", "members", "height_threshold_m")
"""Keys of a method's provenance an earlier result must share to be replaced (with the preset,
seed and navigation config); a run's newer epoch may replace its result."""


def _navigate(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    import numpy as np
    from tqdm import tqdm

    from riskmap.costmaps import registry
    from riskmap.costmaps.cvar import check_nu
    from riskmap.eval.course import RouteMap, hazard_map, make_course
    from riskmap.eval.navigation import (
        NavigationConfig,
        Progress,
        navigate,
        result_filename,
        write_result,
    )
    from riskmap.sim.config import WorldConfig
    from riskmap.sim.world import World

    method = args.method or ("learned" if args.run is not None else None)
    if method is None:
        others = [m.name for m in registry.methods() if m.navigates and not m.needs_run]
        raise ValueError(f"give --run RUN (a learned run) or --method {'|'.join(others)}")
    if not isinstance(args.nu, float | int) or not -1.0 <= float(args.nu) <= 1.0:
        raise ValueError(f"--nu (the CVaR risk level) must be in [-1, 1], got {args.nu}")
    check_nu(float(args.nu))
    if args.seed < 0 or args.course_seed < 0:
        raise ValueError(
            f"--seed and --course-seed must be integers >= 0, got {args.seed}, {args.course_seed}"
        )
    config = NavigationConfig.from_preset(args.preset)
    run = Path(args.run) if args.run is not None else None
    if run is not None and not run.is_dir():
        raise ValueError(f"run folder {run} does not exist")
    out = _output_folder(args, run)
    train_dir = _train_folder(args, run)
    _check_course_seed(args.course_seed, train_dir, args.force)
    costmapper, extra = _costmapper(method, run, train_dir)
    uses_nu = registry.get(method).uses_nu
    from riskmap.io import check_same_settings

    target = out / result_filename(method, float(args.nu), args.course_seed)
    check_same_settings(
        target,
        {"preset": args.preset, "seed": args.seed, "config": asdict(config)}
        | {k: extra[k] for k in COMPARED_PROVENANCE if k in extra},
        "a navigation result",
        "pass --out ANOTHER_FOLDER to keep both, or remove the file to replace it",
    )

    world = World.generate(args.course_seed, WorldConfig.from_preset(config.course.world_preset))
    routes = RouteMap.of(world)
    hazards = hazard_map(world, config.safety.footprint_m)
    course = make_course(world, config.course, np.random.default_rng(args.course_seed), routes)
    desc = f"navigate {method}" + (f" nu={args.nu:g}" if uses_nu else "")
    with tqdm(total=len(course.waypoints), unit="wp", desc=desc) as bar:

        def advance(p: Progress) -> None:
            bar.update(p.target - bar.n)
            rtf = p.time_s / p.wall_s if p.wall_s > 0 else 0.0
            bar.set_postfix(
                sim=f"{p.time_s:.0f}s",
                rtf=f"{rtf:.1f}x",
                interventions=p.interventions,
                refresh=False,
            )

        result = navigate(
            world,
            course,
            costmapper,
            float(args.nu),
            config,
            seed=args.seed,
            hazards=hazards,
            routes=routes,
            progress=advance,
        )
        if result.completed:
            bar.update(len(course.waypoints) - bar.n)
    result.settings = _settings(config, args, method, extra)
    out.mkdir(parents=True, exist_ok=True)
    path = write_result(result, target)
    summary = {"method": method, "nu": float(args.nu), "course_seed": args.course_seed}
    summary |= {k: v for k, v in result.metrics().items() if k != "stage_wall_s"}
    summary["written"] = str(path)
    from riskmap.eval.scene import site_of, write_course_artifacts

    site = site_of(world)  # the course's site and where the routes part, for the report
    summary["artifacts"] = str(write_course_artifacts(out, world, site))
    if not args.no_figure:
        from riskmap.report.navigation import plot_navigation

        figure = plot_navigation(site, [result], path.with_suffix(".png"))
        summary["figure"] = str(figure)
    print(json.dumps(summary, indent=2))
    return 0


def _nav_table(args: argparse.Namespace) -> int:
    from riskmap.eval.navigation import nav_table, render_markdown
    from riskmap.io import write_text_atomic

    files: list[Path] = []
    for p in args.paths:
        if p.is_dir():
            files.extend(f for f in sorted(p.glob(NAV_PATTERN)) if f.name != NAV_TABLE_FILE)
        elif p.is_file():
            files.append(p)
        else:
            raise ValueError(f"{p} does not exist (expected a nav_*.json file or its folder)")
    if not files:
        raise ValueError(f"no navigation results ({NAV_PATTERN}) in {[str(p) for p in args.paths]}")
    results = []
    for f in files:
        try:
            results.append(json.loads(f.read_text(encoding="utf-8")))
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"cannot read navigation result {f}: {error}") from error
    try:
        table = nav_table(results)
    except ValueError as error:
        raise ValueError(f"{error} (files, in order: {[str(f) for f in files]})") from error
    markdown = render_markdown(table)
    print(markdown)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        table["sources"] = [str(f) for f in files]
        write_text_atomic(args.out / NAV_TABLE_FILE, json.dumps(table, indent=2) + "\n")
        write_text_atomic(args.out / "nav_table.md", markdown + "\n")
    return 0


def _output_folder(args: argparse.Namespace, run: Path | None) -> Path:
    """The output folder, checked writable now (it is created only when the result is written)."""
    if args.out is not None:
        out = Path(args.out)
    elif run is not None:
        out = run
    else:
        raise ValueError(f"--method {args.method} without --run needs --out DIR")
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


def _train_folder(args: argparse.Namespace, run: Path | None) -> Path | None:
    """--train, else the run's training split (config.yaml's data), else None."""
    if args.train is not None:
        train = Path(args.train)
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
    method: str, run: Path | None, train_dir: Path | None
) -> tuple[Any, dict[str, Any]]:
    """The registry method's costmapper and provenance (``riskmap.costmaps.registry``)."""
    from riskmap.costmaps import registry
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
    )
    costmapper, provenance = registry.get(method).build(context)
    if "git_revision" in provenance:  # a run's checkpoint revision, beside the drive's own
        provenance["checkpoint_git_revision"] = provenance.pop("git_revision")
    return costmapper, provenance


def _settings(
    config: Any, args: argparse.Namespace, method: str, extra: dict[str, Any]
) -> dict[str, Any]:
    from dataclasses import asdict

    from riskmap.provenance import git_revision

    return {
        "method": method,
        "preset": args.preset,
        "course_seed": args.course_seed,
        "seed": args.seed,
        "forced": bool(args.force),
        "config": json.loads(json.dumps(asdict(config))),
        "safety": asdict(config.safety),
        "git_revision": git_revision(),
        **extra,
    }
