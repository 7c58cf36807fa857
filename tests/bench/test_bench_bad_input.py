"""Benchmarks refuse settings that would silently measure something else."""

from __future__ import annotations

import pytest

from riskmap.cli import main


@pytest.mark.parametrize("flags", [["--repeats", "0"], ["--repeats", "-3"], ["--threads", "0"]])
def test_bench_mppi_refuses_no_repeats(flags: list[str], capsys: pytest.CaptureFixture) -> None:
    assert main(["bench", "mppi", *flags]) == 2
    assert "--repeats and --threads must be >= 1" in capsys.readouterr().err


@pytest.mark.parametrize("flags", [["--repeats", "0"], ["--threads", "0"]])
def test_bench_costmap_refuses_no_repeats(flags: list[str], capsys: pytest.CaptureFixture) -> None:
    from riskmap.bench.costmap import main as costmap_main

    assert costmap_main(flags) == 2
    assert "--repeats and --threads must be >= 1" in capsys.readouterr().err
