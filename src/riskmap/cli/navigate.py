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
import json
from pathlib import Path
from typing import Any

from riskmap.experiments.navigation import DEFAULT_COURSE_SEED, NAV_METHODS


def add_nav_commands(commands: Any) -> None:
    """Add navigate and nav-table to the `riskmap` subparsers."""
    nav = commands.add_parser(
        "navigate",
        help="drive a course of waypoints closed-loop on one method's costmaps (Table III)",
    )
    nav.add_argument("--run", type=Path, default=None, help="a run folder (learned; optional else)")
    nav.add_argument(
        "--method", default=None, choices=NAV_METHODS, help="default: learned with --run"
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


def _navigate(args: argparse.Namespace) -> int:
    from riskmap.experiments.navigation import NavigateRequest, navigate_course

    request = NavigateRequest(
        run=args.run,
        method=args.method,
        nu=args.nu,
        course_seed=args.course_seed,
        preset=args.preset,
        out=args.out,
        train=args.train,
        seed=args.seed,
        force=args.force,
    )
    drive = navigate_course(request, progress=_Bar())
    summary = dict(drive.summary)
    if not args.no_figure:
        from riskmap.report.navigation import plot_navigation

        figure = plot_navigation(
            drive.world, [drive.result.to_json()], drive.path.with_suffix(".png")
        )
        summary["figure"] = str(figure)
    print(json.dumps(summary, indent=2))
    return 0


class _Bar:
    """``NavigationProgress`` as a tqdm bar over the course's waypoints."""

    def __init__(self) -> None:
        self.bar: Any = None

    def started(self, waypoints: int, label: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=waypoints, unit="wp", desc=label)

    def update(self, p: Any) -> None:
        self.bar.update(p.target - self.bar.n)
        rtf = p.time_s / p.wall_s if p.wall_s > 0 else 0.0
        self.bar.set_postfix(
            sim=f"{p.time_s:.0f}s", rtf=f"{rtf:.1f}x", interventions=p.interventions, refresh=False
        )

    def finished(self, completed: bool) -> None:
        if completed:
            self.bar.update(self.bar.total - self.bar.n)
        self.bar.close()


def _nav_table(args: argparse.Namespace) -> int:
    from riskmap.experiments.tables import write_nav_table

    markdown, _ = write_nav_table(list(args.paths), args.out)
    print(markdown)
    return 0


__all__ = ["add_nav_commands"]
