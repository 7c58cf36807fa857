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

from riskmap.experiments.navigation import DEFAULT_COURSE_SEED

NAV_HELP = "drive a course of waypoints closed-loop on one method's costmaps (Table III)"
DEFAULT_PRESET = "default"
"""``navigate --preset`` when none is given (the paper's 1.6 km course)."""
NAV_EPILOG = """\
examples:
  riskmap navigate --run runs/r0 --nu 0.9 --course-seed 1 --preset demo
  riskmap navigate --method oracle --out nav/ --preset tiny --mppi.num_samples 1024
  riskmap navigate --method zero --out nav/ --preset tiny --safety.footprint_m 0.8
  riskmap navigate --method oracle --out nav/ --preset tiny --course-seeds 1 3 5 7 --workers 2
"""


NAV_TABLE_HELP = "mean and spread of navigation metrics per method over courses"


def add_nav_commands(commands: Any) -> None:
    """Add navigate (parsed by ``navigate_parser`` when it runs) and nav-table."""
    nav = commands.add_parser("navigate", help=NAV_HELP, add_help=False, prefix_chars="\x00")
    nav.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    nav.set_defaults(handler=_navigate)

    table = commands.add_parser(
        "nav-table", help=NAV_TABLE_HELP, add_help=False, prefix_chars="\x00"
    )
    table.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    table.set_defaults(handler=_nav_table)


def navigate_parser(preset: str) -> Any:
    """The jsonargparse parser of ``riskmap navigate``: the request's flags and every field of
    ``NavigationConfig``, its defaults those of ``preset``."""
    import riskmap.costmaps.registry as registry
    from riskmap.cli.config import add_dataclass, config_parser, real_number
    from riskmap.eval.navigation import NavigationConfig
    from riskmap.parallel import FanoutConfig

    parser = config_parser("riskmap navigate", NAV_HELP + ".", NAV_EPILOG)
    parser.add_argument("--run", type=str | None, default=None, help="a run folder (learned)")
    parser.add_argument(
        "--method",
        type=str | None,
        default=None,
        choices=(*registry.names(navigates=True), None),
        help="a method of riskmap.costmaps.registry (default: learned with --run)",
    )
    parser.add_argument("--nu", type=real_number, default=0.0, help="CVaR risk level in [-1, 1]")
    parser.add_argument(
        "--course_seed",
        type=int,
        default=DEFAULT_COURSE_SEED,
        help=f"world and course seed, odd and unused by training (default {DEFAULT_COURSE_SEED})",
    )
    parser.add_argument(
        "--preset",
        type=str,
        default=preset,
        help="default (1.6 km, ultrapuck lidar), fast (coarse lidar), demo (fast, 800 m), tiny: "
        "the NavigationConfig the fields start from",
    )
    parser.add_argument("--out", type=str | None, default=None, help="folder for the JSON")
    parser.add_argument(
        "--train", type=str | None, default=None, help="training split for the occupancy threshold"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the MPPI noise and scans")
    parser.add_argument(
        "--force", action="store_true", help="allow a course seed that a training split used"
    )
    parser.add_argument("--no_figure", action="store_true", help="do not write the PNG")
    parser.add_argument(
        "--device",
        type=str,
        default="cpu",
        help="where the ensemble, its CVaR fusion and the MPPI solves run: cpu (the numba "
        "kernel), cuda or cuda:N (the MPPI torch backend on that GPU)",
    )
    parser.add_argument(
        "--tensorboard",
        action="store_true",
        help="also log the summary into RUN/tensorboard/navigate (needs --run)",
    )
    parser.add_argument(
        "--course_seeds",
        type=int,
        nargs="+",
        default=None,
        help="alias --course-seeds: drive these courses (world seeds, odd and unused by "
        "training) instead of --course-seed, one result file each, spread over --workers",
    )
    add_dataclass(parser, NavigationConfig, None, default=NavigationConfig.from_preset(preset))
    add_dataclass(parser, FanoutConfig, None)  # --workers N, --ray-address ADDR
    return parser


def parse_navigate(argv: list[str]) -> tuple[Any, bool]:
    """(``NavigateRequest`` with its ``NavigationConfig``, whether to skip the figure)."""
    request, no_figure, _, _ = parse_navigate_drives(argv)
    return request, no_figure


def parse_navigate_drives(argv: list[str]) -> tuple[Any, bool, list[int] | None, Any]:
    """(``NavigateRequest``, whether to skip the figure, the ``--course-seeds`` or None, the
    ``FanoutConfig`` of ``--workers`` and ``--ray-address``)."""
    from riskmap.cli.config import LegacyFlag, build_dataclass, translate_legacy
    from riskmap.eval.navigation import NavigationConfig
    from riskmap.experiments.navigation import NavigateRequest
    from riskmap.parallel import FanoutConfig

    translated, legacy = translate_legacy(
        "riskmap navigate", argv, (LegacyFlag("--preset", "preset"),)
    )
    parser = navigate_parser(str(legacy.get("--preset", DEFAULT_PRESET)))
    values = parser.instantiate(parser.parse_args(translated))

    def path(value: str | None) -> Path | None:
        return None if value is None else Path(value)

    request = NavigateRequest(
        run=path(values.run),
        method=values.method,
        nu=values.nu,
        course_seed=values.course_seed,
        preset=values.preset,
        out=path(values.out),
        train=path(values.train),
        seed=values.seed,
        force=bool(values.force),
        config=build_dataclass(NavigationConfig, values),
        device=values.device,
    )
    seeds = None if values.course_seeds is None else list(values.course_seeds)
    return request, bool(values.no_figure), seeds, build_dataclass(FanoutConfig, values)


def _navigate(args: argparse.Namespace) -> int:
    from riskmap.experiments.navigation import navigate_course

    if any(a in ("-h", "--help") for a in args.argv):  # help needs no valid preset
        navigate_parser(DEFAULT_PRESET).parse_args(["--help"])
    request, no_figure, seeds, fanout = parse_navigate_drives(list(args.argv))
    tensorboard = "--tensorboard" in args.argv  # parsed (and so valid) by navigate_parser
    if tensorboard and request.run is None:
        raise ValueError("--tensorboard logs into a run's folder: give --run RUN")
    if seeds is not None or fanout.uses_ray:
        from riskmap.experiments.navigation import navigate_courses

        drives = navigate_courses(request, seeds or [request.course_seed], fanout)
        summaries = [_finish(d, request, no_figure, tensorboard) for d in drives]
        print(json.dumps(summaries if seeds is not None else summaries[0], indent=2))
        return 0
    drive = navigate_course(request, progress=_Bar())
    print(json.dumps(_finish(drive, request, no_figure, tensorboard), indent=2))
    return 0


def _finish(drive: Any, request: Any, no_figure: bool, tensorboard: bool) -> dict[str, Any]:
    """A drive's summary, after its figure and TensorBoard record (drawn here, not in a
    worker)."""
    summary = dict(drive.summary)
    if not no_figure:
        from riskmap.report.navigation import plot_navigation

        figure = plot_navigation(drive.site, [drive.result], drive.path.with_suffix(".png"))
        summary["figure"] = str(figure)
    if tensorboard:
        from riskmap.irl.tensorboard_log import log_summary

        summary["tensorboard"] = str(log_summary(request.run, "navigate", drive.summary))
    return summary


class _Bar:
    """``NavigationProgress`` as a bar over the course's waypoints (``progress_bar``: tqdm on a
    terminal, plain lines otherwise)."""

    def __init__(self) -> None:
        self.bar: Any = None

    def started(self, waypoints: int, label: str) -> None:
        from riskmap.cli.progress import progress_bar

        self.bar = progress_bar(total=waypoints, unit="wp", desc=label)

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


def nav_table_parser() -> Any:
    """The jsonargparse parser of ``riskmap nav-table``: the fields of ``NavTableRequest``."""
    from riskmap.cli.config import config_parser
    from riskmap.experiments.tables import NavTableRequest

    parser = config_parser("riskmap nav-table", NAV_TABLE_HELP + ".")
    parser.add_argument("paths", nargs="*", type=str, help="nav_*.json files or their folders")
    parser.add_class_arguments(NavTableRequest, nested_key=None, fail_untyped=True, skip={"paths"})
    return parser


def parse_nav_table(argv: list[str]) -> Any:
    """The ``NavTableRequest`` of ``riskmap nav-table`` arguments."""
    from riskmap.cli.config import translate_legacy
    from riskmap.experiments.tables import NavTableRequest

    translated, _ = translate_legacy("riskmap nav-table", argv, ())
    parser = nav_table_parser()
    values = parser.instantiate(parser.parse_args(translated))
    if not values.paths:
        parser.error("PATHS are required (nav_*.json files or their folders)")
    return NavTableRequest(paths=tuple(Path(p) for p in values.paths), out=values.out)


def _nav_table(args: argparse.Namespace) -> int:
    from riskmap.experiments.tables import write_nav_table

    request = parse_nav_table(list(args.argv))
    markdown, _ = write_nav_table(list(request.paths), request.out)
    print(markdown)
    return 0


__all__ = ["add_nav_commands"]
