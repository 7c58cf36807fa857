"""The pipeline's closed-loop drives (Table III) as ``Step``s: every method on every course."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from riskmap.experiments.layout import ExperimentLayout
from riskmap.experiments.steps import Step


def navigation_steps(
    at: ExperimentLayout,
    nav_run: Path,
    course_seeds: Sequence[int],
    nav_nus: Sequence[float],
    preset: str,
    device: str = "cpu",
) -> list[Step]:
    """One drive per method per course, all on the same course seed and MPPI seed 0 with the
    ``NavigationConfig`` preset ``preset``: the zero costmap, occupancy (threshold fit on the
    training split), occupancy at the authors' fixed 0.5 m, the learned run ``nav_run`` at each
    risk level of ``nav_nus`` (each needs ``nav_run``: ``Step.needs``), and the oracle. Course
    by course, so a worker's drives of one course share its scene (``course_scene``'s cache)."""
    from riskmap.eval.navigation import result_filename
    from riskmap.experiments.navigation import NavigateRequest, navigate_course

    steps = []
    on = [] if device == "cpu" else ["--device", device]

    def drive(argv: list[str], request: NavigateRequest) -> Step:
        method = request.method or "learned"
        done = at.navigation / result_filename(method, request.nu, request.course_seed)
        request = replace(request, device=device)
        needs = (nav_run,) if request.run is not None else ()
        call = lambda: navigate_course(request)  # noqa: E731
        return Step((*argv, *on), call, done, independent=True, needs=needs)

    for course in course_seeds:
        common = ["--preset", preset, "--course-seed", str(course), "--seed", "0"]
        common += ["--no-figure", "--out", str(at.navigation)]
        base = NavigateRequest(preset=preset, course_seed=course, seed=0, out=at.navigation)
        for method in ("zero", "occupancy", "occupancy_fixed"):
            fit = ["--train", str(at.train)] if method == "occupancy" else []
            request = replace(base, method=method, train=at.train if fit else None)
            steps.append(drive(["navigate", "--method", method, *fit, *common], request))
        for nu in nav_nus:
            argv = ["navigate", "--run", str(nav_run), "--nu", f"{nu:g}", *common]
            steps.append(drive(argv, replace(base, run=nav_run, nu=nu)))
        steps.append(
            drive(["navigate", "--method", "oracle", *common], replace(base, method="oracle"))
        )
    return steps


__all__ = ["navigation_steps"]
