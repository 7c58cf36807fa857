"""`riskmap bench sim`'s simulate entry: paper-preset samples per CPU second, with and without
world generation."""

from __future__ import annotations

import math

import pytest

from riskmap.bench.sim import TARGET_SAMPLES_PER_S, _time_simulate


def test_simulate_entry_counts_samples_per_cpu_second() -> None:
    entry = _time_simulate(driving_s=12.0, repeats=1)
    assert entry is not None
    (run,) = entry["runs"]
    assert run["samples"] == entry["samples"] > 0
    assert 0 < run["world_cpu_s"] < run["cpu_s"]
    assert math.isclose(run["samples_per_cpu_s"], run["samples"] / run["cpu_s"])
    without = run["samples"] / (run["cpu_s"] - run["world_cpu_s"])
    assert math.isclose(run["samples_per_cpu_s_without_world"], without)
    median = entry["samples_per_cpu_s_without_world"]["median"]
    assert entry["meets_target"] == (median >= TARGET_SAMPLES_PER_S)


def test_simulate_entry_is_skipped_at_zero_and_refuses_bad_settings() -> None:
    assert _time_simulate(driving_s=0.0, repeats=1) is None
    with pytest.raises(ValueError, match="--simulate-driving-s"):
        _time_simulate(driving_s=-1.0, repeats=1)
    with pytest.raises(ValueError, match="--simulate-repeats"):
        _time_simulate(driving_s=5.0, repeats=0)
