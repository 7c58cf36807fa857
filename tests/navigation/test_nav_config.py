"""`riskmap navigate`'s config: the preset is the starting point, every field a flag on top."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from riskmap.cli.navigate import parse_navigate
from riskmap.eval.navigation import NavigationConfig


def test_the_preset_is_the_default_and_fields_override_it() -> None:
    request, no_figure = parse_navigate(["--method", "zero", "--preset", "tiny", "--out", "n"])
    assert request.config == NavigationConfig.from_preset("tiny") and not no_figure
    assert (request.method, request.preset, request.out) == ("zero", "tiny", Path("n"))
    argv = ["--run", "r", "--nu", "-0.9", "--preset", "tiny", "--course-seed", "3", "--no-figure"]
    request, no_figure = parse_navigate([*argv, "--mppi.num_samples", "64", "--max_time_s", "60"])
    tiny = NavigationConfig.from_preset("tiny")
    assert request.config == replace(tiny, mppi=replace(tiny.mppi, num_samples=64), max_time_s=60)
    assert (request.run, request.nu, request.course_seed, no_figure) == (Path("r"), -0.9, 3, True)
