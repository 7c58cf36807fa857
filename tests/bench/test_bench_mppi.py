"""`riskmap bench mppi` times the paper's irl solve, like for like with pytorch-mppi."""

from __future__ import annotations

import dataclasses

import pytest

from riskmap.bench.mppi import paper_irl_config
from riskmap.mppi import MPPIConfig


def test_the_paper_solve_is_the_irl_preset_without_the_route_guide() -> None:
    paper, preset = paper_irl_config(), MPPIConfig.irl()
    assert preset.route_guide and not paper.route_guide
    assert dataclasses.replace(paper, route_guide=True) == preset
    assert (paper.num_samples, paper.horizon, paper.iterations) == (2048, 75, 10)


def test_the_report_holds_issue_18s_targets_with_cpu_times() -> None:
    """B = 1 against 5 ms, B = 16 against 4 ms per problem, each with its CPU time beside."""
    from riskmap.bench.mppi import _report, kernel_vector_bits
    from riskmap.simd import host_vector_bits

    def entry(B: int, median: float, cpu: float) -> dict[str, float]:
        return {
            "B": B,
            "median_ms": median,
            "median_ms_per_problem": median / B,
            "cpu_median_ms": cpu,
        }

    results = {
        "numba_irl_b1": entry(1, 4.8, 9.0),
        "numba_irl_b16": entry(16, 72.0, 144.0),  # 4.5 ms per problem, 9 ms CPU per problem
        "numba_mpc_b1": entry(1, 0.5, 0.5),
    }
    report = _report(results, threads=2)
    b1, b16 = report["targets"]["irl_b1_ms"], report["targets"]["irl_b16_ms_per_problem"]
    assert (b1["target"], b1["got"], b1["met"], b1["cpu_got"]) == (5.0, 4.8, True, 9.0)
    assert (b16["target"], b16["got"], b16["met"], b16["cpu_got"]) == (4.0, 4.5, False, 9.0)
    assert report["machine"]["kernel_vector_bits"] == kernel_vector_bits() == host_vector_bits()


def test_the_solver_rows_warm_up_for_a_number_of_calls_and_a_time_both(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """At least ``calls`` calls and at least ``seconds`` of wall time (a fake clock: 1 s a
    call), each call's time returned in ms."""
    import riskmap.bench.mppi as bench

    clock = {"t": 0.0}
    calls: list[int] = []

    def tick() -> float:
        return clock["t"]

    def fn() -> None:
        calls.append(1)
        clock["t"] += 1.0

    monkeypatch.setattr(bench.time, "perf_counter", tick)
    assert bench._warm_up(fn, calls=3, seconds=0.0) == [1000.0, 1000.0, 1000.0]
    calls.clear()
    assert len(bench._warm_up(fn, calls=2, seconds=4.5)) == 5  # 5 s > 4.5 s after 5 calls
    assert len(calls) == 5
