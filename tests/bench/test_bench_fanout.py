"""`riskmap bench fanout`'s accounting: the CPU of a process tree read from /proc, and the
summary's per-unit figures and speed-ups, on hand-made numbers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from riskmap.bench import fanout


def _stat(proc: Path, pid: int, comm: str, ppid: int, ticks: tuple[int, int, int, int]) -> None:
    """A /proc/<pid>/stat line: pid (comm) state ppid ... utime stime cutime cstime ..."""
    (proc / str(pid)).mkdir(parents=True)
    middle = " ".join(["0"] * 9)  # pgrp .. cmajflt: fields 5-13
    line = f"{pid} ({comm}) S {ppid} {middle} {' '.join(map(str, ticks))} 20 0 1 0\n"
    (proc / str(pid) / "stat").write_text(line)


def test_tree_cpu_adds_a_process_and_all_its_descendants(tmp_path: Path) -> None:
    proc = tmp_path / "proc"
    _stat(proc, 100, "python", 1, (100, 20, 0, 0))
    _stat(proc, 101, "raylet", 100, (5, 5, 10, 0))  # 10 ticks of reaped children
    _stat(proc, 102, "ray::IDLE ) x", 101, (200, 0, 0, 0))  # ")" in the name: cut at the last
    _stat(proc, 200, "other", 1, (999, 999, 0, 0))  # not ours
    (proc / "self").mkdir()
    (proc / "self" / "stat").write_text("")
    tick = os.sysconf("SC_CLK_TCK")
    # 120 + 20 + 200 ticks
    assert fanout.tree_cpu_s(100, proc) == pytest.approx(340 / tick)
    assert fanout.tree_cpu_s(101, proc) == pytest.approx(220 / tick)


def test_without_proc_the_tree_is_this_process(tmp_path: Path) -> None:
    assert fanout.tree_cpu_s(1, tmp_path / "nowhere") <= __import__("time").process_time()


def test_the_summary_gives_per_unit_cpu_and_the_speedups(tmp_path: Path) -> None:
    stage = fanout.Stage(
        unit="samples",
        work=lambda out, pool, warm: None,
        count=lambda out: 100,
        job=lambda out: {"samples": 100},
        same=lambda a, b: True,
    )
    timed = {
        "one": {"wall": [10.0, 12.0, 11.0], "cpu": [15.0, 16.0, 17.0], "load": [0.5] * 3},
        "one_thread": {"wall": [16.0], "cpu": [16.0], "load": [0.5]},
        "many": {"wall": [8.0, 10.0, 9.0], "cpu": [16.0, 18.0, 17.0], "load": [1.0] * 3},
    }
    for path, (workers, threads) in {"one": (1, 2), "one_thread": (1, 1), "many": (2, 1)}.items():
        timed[path] |= {"workers": workers, "threads": threads}
    r = fanout._summary(tmp_path, stage, timed, workers=2)
    assert r["one"]["per_s"]["median"] == pytest.approx(100 / 11)
    assert r["one"]["cpu_s_per_unit"] == pytest.approx({"median": 0.16, "min": 0.15, "max": 0.17})
    assert r["one"]["cores_busy"]["median"] == pytest.approx(1.5)  # 1.5, 1.333, 1.545
    assert r["speedup"] == pytest.approx((100 / 9) / (100 / 11))  # 11 / 9
    assert r["speedup_vs_one_thread"] == pytest.approx(16 / 9)
    assert r["thread_speedup_one"] == pytest.approx(16 / 11)
    assert r["speedup_if_cpu_bound"] == pytest.approx(11 / (17 / 2))  # one's wall / (cpu / N)
    assert r["many"]["workers"] == 2 and r["identical_outputs"] is True
    assert r["job"] == {"samples": 100}


def test_cpu_between_counts_new_processes_whole_and_names_the_ended_ones() -> None:
    before = {1: 10.0, 2: 5.0, 3: 7.0}  # 3 is killed before the second reading
    after = {1: 12.5, 2: 5.0, 4: 1.5}  # 4 started in between
    assert fanout.cpu_between(before, after) == (pytest.approx(4.0), 1)  # 2.5 + 0 + 1.5
