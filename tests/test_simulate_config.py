"""`riskmap simulate`'s config: the preset is the starting point, every field a flag on top."""

from __future__ import annotations

from dataclasses import replace

import pytest

from riskmap.cli import main
from riskmap.cli.simulate import parse_simulate
from riskmap.experiments.generate import SimulationConfig


def test_the_preset_is_the_default_and_fields_override_it() -> None:
    config, run = parse_simulate(["--out", "d", "--preset", "tiny"])
    assert config == SimulationConfig.tiny()
    assert (run.preset, run.split, run.seed, run.world, run.driving_s) == (
        "tiny",
        "train",
        0,
        "standard",
        None,
    )
    argv = ["--out", "d", "--preset", "tiny", "--runs_per_world", "3", "--expert.dt", "0.1"]
    config, _ = parse_simulate([*argv, "--expert.cruise_speed", "4.5"])
    tiny = SimulationConfig.tiny()
    assert config == replace(tiny, runs_per_world=3, expert=replace(tiny.expert, cruise_speed=4.5))


def test_the_old_flags_keep_their_meaning() -> None:
    argv = ["--out", "d", "--preset", "tiny", "--split", "test", "--world", "novel"]
    config, run = parse_simulate([*argv, "--driving-s", "30", "--seed", "1"])
    assert (run.world, run.driving_s, run.split, run.seed) == ("novel", 30.0, "test", 1)
    assert config.world == SimulationConfig.tiny().world  # --world novel is not the WorldConfig


def test_simulate_help_lists_the_expert_fields_with_defaults(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    expert = SimulationConfig.demo().expert
    assert "--expert.cruise_speed CRUISE_SPEED" in text
    assert f"default: {expert.cruise_speed})" in text
    assert "--runs_per_world" in text and "--world.extent_m" in text
