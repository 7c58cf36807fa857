"""`riskmap bench mppi`: ms per MPPI solve, with solution quality, against pytorch-mppi.

The problem is the paper's inner IRL solve: a 160 x 160 costmap at 0.5 m centred on the vehicle
(a seeded smooth random field in [0, 1] plus solid blobs of cost 10), the vehicle at the centre at
5 m/s, goals 30-40 m away in B directions. Timed, each after warm-up solves (which also compile):

- riskmap, numba backend: the paper's irl solve (``paper_irl_config``: the irl preset without the
  route guide) at B = 1 and B = 16, the mpc preset at B = 1 warm-started, and the irl preset as
  riskmap trains with it (route guide on) at B = 1 (``numba_irl_guided_b1``);
- riskmap, torch backend (the backend for GPUs, here on the CPU): the irl preset at B = 1 and
  B = 16, timed beside pytorch-mppi (target: TARGET_TORCH_SPEEDUP times faster);
- pytorch-mppi (PyPI; the `bench` extra), the irl problem at B = 1 with the same model (riskmap's
  torch ``step``), costmap lookup, goal cost, K, T, iterations, sigma and lambda = 20.

Quality per entry: distance from the plan's final position to the goal [m], mean and min sample
cost of the last iteration, ESS. Medians with min and max of the wall time and of the process
CPU time (at ``--threads 1`` the compute alone, robust to other load); the speed-ups are given
by both; thread counts are set and recorded.

Growth (``growth``): the irl solve at B = 1 over K (512 ... 4096 at T 75) and over T (25 ... 100
at K 2048), each with its time per sample-step-iteration [ns] and the ratio of the largest to
the smallest size's time over their size ratio (1 = linear), so a regression in scaling shows.
The machine block records the CPU, its widest vectors, the vector width numba compiled for
(``--wide-vectors`` turns on 512-bit vectors for the whole process, ``riskmap.simd``), the
width of the MPPI rollout (``kernel_vector_bits``: the CPU's widest, in every run) and the load
average around the run (the machine is shared: the figures are only as quiet as it was).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from typing import Any

from riskmap.bench import threading_layer
from riskmap.io import write_json_atomic

TARGET_IRL_MS = 5.0
"""Target [ms] per irl solve at B = 1 (issue 18; aim 3 ms)."""
TARGET_IRL_B16_MS = 4.0
"""Target [ms] per problem of the irl solve at B = 16 (issue 18)."""
TARGET_MPC_MS = 1.0
"""Target [ms] per mpc solve."""
TARGET_SPEEDUP = 30.0
"""Target speed-up of the irl solve over pytorch-mppi in the same run."""
TARGET_TORCH_SPEEDUP = 3.0
"""Target speed-up of the torch backend's irl solve (B = 1, CPU) over pytorch-mppi, same run."""
SEED = 0
GROWTH_K = (512, 1024, 2048, 4096)
"""Sample counts of the growth sweep (T 75)."""
GROWTH_T = (25, 50, 75, 100)
"""Horizons of the growth sweep (K 2048)."""
BLOB_COST = 10.0
"""Cost of the solid blobs in the benchmark costmap."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/mppi.json", help="JSON result path")
    parser.add_argument("--repeats", type=int, default=20, help="timed irl B=1 solves")
    parser.add_argument("--threads", type=int, default=2, help="numba and torch threads")
    parser.add_argument(
        "--skip-pytorch-mppi", action="store_true", help="do not time the pytorch-mppi baseline"
    )
    parser.add_argument(
        "--skip-growth", action="store_true", help="do not time the growth over K and T"
    )
    parser.add_argument(
        "--wide-vectors",
        action="store_true",
        help="let numba use 512-bit vectors on AVX-512 CPUs (riskmap.simd.use_wide_vectors)",
    )


def run(args: argparse.Namespace) -> int:
    if args.repeats < 1 or args.threads < 1:
        raise ValueError(
            f"--repeats and --threads must be >= 1, got repeats={args.repeats}, "
            f"threads={args.threads}"
        )
    if args.wide_vectors:
        from riskmap.simd import use_wide_vectors_or_restart

        use_wide_vectors_or_restart()  # before numba defines anything, else a restart
    load_before = os.getloadavg()
    import numba
    import torch

    numba.set_num_threads(args.threads)
    torch.set_num_threads(args.threads)
    repeats = int(args.repeats)
    results = {
        "numba_irl_b1": _bench_riskmap("irl", "numba", 1, repeats),
        "numba_irl_b16": _bench_riskmap("irl", "numba", 16, max(repeats // 4, 2)),
        "numba_mpc_b1": _bench_riskmap("mpc", "numba", 1, repeats * 5),
        "numba_irl_guided_b1": _bench_riskmap("irl_guided", "numba", 1, max(repeats // 4, 2)),
        "torch_irl_b1": _bench_riskmap("irl", "torch", 1, max(repeats // 2, 2)),
        "torch_irl_b16": _bench_riskmap("irl", "torch", 16, max(repeats // 8, 2)),
    }
    if not args.skip_pytorch_mppi:
        results["pytorch_mppi_irl_b1"] = _bench_pytorch_mppi(max(repeats // 4, 2))
    growth = None if args.skip_growth else _growth(max(repeats // 4, 3))
    report = _report(results, args.threads)
    if growth is not None:
        report["growth"] = growth
    report["machine"]["load_average_1min"] = {"before": load_before[0], "after": os.getloadavg()[0]}
    _print_table(report)
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


def paper_irl_config() -> Any:
    """The paper's inner IRL solve (K 2048, T 75, 10 iterations): riskmap's irl preset without
    its route guide, so the solve is like for like with pytorch-mppi and earlier figures."""
    from riskmap.mppi import MPPIConfig

    return MPPIConfig.irl().with_(route_guide=False)


def benchmark_problem(B: int) -> dict[str, Any]:
    """The seeded benchmark problem: x0 [B, 5], goal [B, 2], costmap [B, 160, 160], grid."""
    import numpy as np
    from scipy.ndimage import gaussian_filter

    from riskmap.grid import GridSpec

    grid = GridSpec.centered(center=(0.0, 0.0), size_m=(80.0, 80.0), resolution=0.5)
    rng = np.random.default_rng(SEED)
    field = gaussian_filter(rng.normal(size=grid.shape), sigma=6.0)
    field = (field - field.min()) / (field.max() - field.min())
    centres = grid.cell_centers()
    blobs = rng.uniform([-35.0, -35.0, 1.0], [35.0, 35.0, 4.0], size=(25, 3))
    for x, y, r in blobs:
        if np.hypot(x, y) > 6.0:  # keep the start clear
            field[np.hypot(centres[..., 0] - x, centres[..., 1] - y) < r] = BLOB_COST
    bearing = np.linspace(0.0, 2.0 * np.pi, B, endpoint=False) + 0.3
    distance = rng.uniform(30.0, 40.0, B)
    x0 = np.tile([0.0, 0.0, 0.0, 5.0, 0.0], (B, 1))
    x0[:, 2] = bearing
    goal = np.column_stack([distance * np.cos(bearing), distance * np.sin(bearing)])
    return {"x0": x0, "goal": goal, "costmap": np.repeat(field[None], B, axis=0), "grid": grid}


def _bench_riskmap(preset: str, backend: str, B: int, repeats: int) -> dict[str, Any]:
    from riskmap.mppi import MPPI, MPPIConfig

    configs = {"irl": paper_irl_config(), "irl_guided": MPPIConfig.irl(), "mpc": MPPIConfig.mpc()}
    config = configs[preset]
    problem = benchmark_problem(B)
    solver = MPPI(config, backend=backend, seed=SEED)  # type: ignore[arg-type]
    state: dict[str, Any] = {"solution": None}

    def solve() -> Any:
        warm = state["solution"] if preset == "mpc" else None
        state["solution"] = solver.solve(**problem, warm_start=warm)
        return state["solution"]

    warm_ms = _warm_up(solve, SOLVER_WARMUP_CALLS, SOLVER_WARMUP_S)
    times, cpu = _time_wall_and_cpu(solve, repeats, warmup=0)
    entry = _summary(times, B, cpu)
    entry["warmup_ms"] = warm_ms
    entry.update(_quality(state["solution"], problem["goal"]))
    entry.update(
        {
            "preset": preset,
            "backend": backend,
            "B": B,
            "K": config.num_samples,
            "T": config.horizon,
            "iterations": config.iterations,
        }
    )
    return entry


def _growth(repeats: int) -> dict[str, Any]:
    """The irl solve at B = 1 over K and over T (module docstring)."""
    from riskmap.mppi import MPPI

    problem = benchmark_problem(1)

    def sweep(configs: list[Any]) -> list[dict[str, Any]]:
        rows = []
        for config in configs:
            solver = MPPI(config, seed=SEED)

            def solve(solver: MPPI = solver) -> Any:
                return solver.solve(**problem)

            wall, cpu = _time_wall_and_cpu(solve, repeats, warmup=2)
            entry = _summary(wall, 1, cpu)
            steps = config.num_samples * config.horizon * config.iterations
            entry.update(
                {
                    "K": config.num_samples,
                    "T": config.horizon,
                    "ns_per_sample_step": entry["median_ms"] * 1e6 / steps,
                }
            )
            rows.append(entry)
        return rows

    irl = paper_irl_config()
    over_k = sweep([irl.with_(num_samples=k) for k in GROWTH_K])
    over_t = sweep([irl.with_(horizon=t) for t in GROWTH_T])

    def vs_linear(rows: list[dict[str, Any]], key: str) -> float:
        time_ratio = rows[-1]["median_ms"] / rows[0]["median_ms"]
        return float(time_ratio / (rows[-1][key] / rows[0][key]))

    return {
        "over_K": over_k,
        "over_T": over_t,
        "K_time_ratio_over_size_ratio": vs_linear(over_k, "K"),
        "T_time_ratio_over_size_ratio": vs_linear(over_t, "T"),
        "iterations": irl.iterations,
        "B": 1,
    }


def _bench_pytorch_mppi(repeats: int) -> dict[str, Any]:
    import torch
    from pytorch_mppi import MPPI as PYTORCH_MPPI

    from riskmap.mppi.model import step

    config = paper_irl_config()
    problem = benchmark_problem(1)
    grid = problem["grid"]
    costmap = torch.from_numpy(problem["costmap"][0]).float()
    goal = torch.from_numpy(problem["goal"][0]).float()
    x0 = torch.from_numpy(problem["x0"][0]).float()
    nx, ny = grid.shape

    def dynamics(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return step(state, action, config.dt, config.model)

    def running_cost(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        ij = grid.world_to_cell(state[:, :2])
        inside = grid.cell_in_bounds(ij)
        cell = costmap[ij[:, 0].clamp(0, nx - 1), ij[:, 1].clamp(0, ny - 1)]
        return torch.where(inside, cell, costmap.max())

    def terminal_cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return config.goal_weight * torch.linalg.vector_norm(states[..., -1, :2] - goal, dim=-1)

    sigma = torch.tensor(config.noise.sigma)
    state: dict[str, Any] = {}

    def solve() -> Any:
        torch.manual_seed(SEED)
        hold = torch.tensor([x0[3].item(), 0.0])
        controller = PYTORCH_MPPI(
            dynamics,
            running_cost,
            5,
            torch.diag(sigma**2),
            num_samples=config.num_samples,
            horizon=config.horizon,
            lambda_=config.temperature,
            terminal_state_cost=terminal_cost,
            u_min=torch.tensor(config.model.u_min),
            u_max=torch.tensor(config.model.u_max),
            U_init=hold.repeat(config.horizon, 1),
            u_init=hold,
        )
        for _ in range(config.iterations):
            controller.command(x0, shift_nominal_trajectory=False)
        state["controller"] = controller
        return controller

    times, cpu = _time_wall_and_cpu(solve, repeats, warmup=1)
    controller = state["controller"]
    plan = torch.stack(_rollout_list(x0, controller.U, config, step))
    entry = _summary(times, 1, cpu)
    entry.update(
        {
            "final_distance_m": float(torch.linalg.vector_norm(plan[-1, :2] - goal)),
            "mean_cost": float(controller.cost_total.mean()),
            "min_cost": float(controller.cost_total.min()),
            "ess": float(1.0 / (controller.omega**2).sum()),
            "preset": "irl",
            "backend": "pytorch-mppi 0.9.1",
            "B": 1,
            "K": config.num_samples,
            "T": config.horizon,
            "iterations": config.iterations,
        }
    )
    return entry


def _rollout_list(x0: Any, controls: Any, config: Any, step: Callable[..., Any]) -> list[Any]:
    from riskmap.mppi.model import clip_controls

    states, state = [], x0
    for u in clip_controls(controls, config.model):
        state = step(state, u, config.dt, config.model)
        states.append(state)
    return states


SOLVER_WARMUP_CALLS = 3
"""Solves before the timed ones, at least (the first compiles)."""
SOLVER_WARMUP_S = 4.0
"""Wall time [s] the solver rows warm up for, at least: the first solves at B = 16 run 3-10x
slower than the steady state (measured on this project's 2-core machine, 2 threads, nothing
else running: 22-52 ms per problem for about 3 s, then 4.6-5.1 ms; cause not found), and three
calls did not cover that. The warm-up calls' times go into the JSON (``warmup_ms``)."""


def _warm_up(fn: Callable[[], Any], calls: int, seconds: float) -> list[float]:
    """Call fn at least ``calls`` times and for at least ``seconds`` [s] of wall time; returns
    each call's wall time [ms], so the transient the timed calls leave out is on record."""
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < calls or time.perf_counter() - start < seconds:
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def _time(fn: Callable[[], Any], repeats: int, warmup: int) -> list[float]:
    return _time_wall_and_cpu(fn, repeats, warmup)[0]


def _time_wall_and_cpu(
    fn: Callable[[], Any], repeats: int, warmup: int
) -> tuple[list[float], list[float]]:
    """Wall-clock and process CPU times [ms] of ``repeats`` calls after ``warmup`` calls.

    At one thread the CPU time is the compute alone, robust to the other processes of a shared
    machine (the wall time is not); with more threads it also counts spin-waiting.
    """
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - start) * 1e3)
        cpu.append((time.process_time() - start_cpu) * 1e3)
    return wall, cpu


def _summary(times_ms: list[float], B: int, cpu_ms: list[float] | None = None) -> dict[str, Any]:
    import numpy as np

    median = float(np.median(times_ms))
    entry = {
        "median_ms": median,
        "min_ms": float(np.min(times_ms)),
        "max_ms": float(np.max(times_ms)),
        "median_ms_per_problem": median / B,
        "repeats": len(times_ms),
    }
    if cpu_ms is not None:
        entry["cpu_median_ms"] = float(np.median(cpu_ms))
        entry["cpu_min_ms"] = float(np.min(cpu_ms))
        entry["cpu_max_ms"] = float(np.max(cpu_ms))
    return entry


def _quality(solution: Any, goal: Any) -> dict[str, Any]:
    import numpy as np

    final = np.linalg.norm(solution.trajectory[:, -1, :2] - goal, axis=1)
    return {
        "final_distance_m": float(final.mean()),
        "mean_cost": float(solution.costs.mean()),
        "min_cost": float(solution.best_cost.mean()),
        "ess": float(solution.ess.mean()),
    }


def _report(results: dict[str, Any], threads: int) -> dict[str, Any]:
    import numba
    import numpy as np
    import torch

    irl, irl16, mpc = results["numba_irl_b1"], results["numba_irl_b16"], results["numba_mpc_b1"]
    targets = {
        "irl_b1_ms": {
            "target": TARGET_IRL_MS,
            "got": irl["median_ms"],
            "met": irl["median_ms"] <= TARGET_IRL_MS,
            "cpu_got": irl["cpu_median_ms"],
        },
        "irl_b16_ms_per_problem": {
            "target": TARGET_IRL_B16_MS,
            "got": irl16["median_ms_per_problem"],
            "met": irl16["median_ms_per_problem"] <= TARGET_IRL_B16_MS,
            "cpu_got": irl16["cpu_median_ms"] / irl16["B"],
        },
        "mpc_b1_ms": {
            "target": TARGET_MPC_MS,
            "got": mpc["median_ms"],
            "met": mpc["median_ms"] < TARGET_MPC_MS,
        },
    }
    if "pytorch_mppi_irl_b1" in results:
        baseline = results["pytorch_mppi_irl_b1"]
        ratio = baseline["median_ms"] / irl["median_ms"]
        targets["speedup_over_pytorch_mppi"] = {
            "target": TARGET_SPEEDUP,
            "got": ratio,
            "met": ratio >= TARGET_SPEEDUP,
        }
        torch_irl = results["torch_irl_b1"]
        torch_ratio = baseline["median_ms"] / torch_irl["median_ms"]
        targets["torch_speedup_over_pytorch_mppi"] = {
            "target": TARGET_TORCH_SPEEDUP,
            "got": torch_ratio,
            "met": torch_ratio >= TARGET_TORCH_SPEEDUP,
            "cpu_time_ratio": baseline["cpu_median_ms"] / torch_irl["cpu_median_ms"],
        }
    import llvmlite.binding as llvm

    from riskmap.simd import compiled_vector_bits, host_vector_bits

    return {
        "benchmark": "mppi",
        "results": results,
        "targets": targets,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_name": str(llvm.get_host_cpu_name()),
            "host_vector_bits": host_vector_bits(),
            "vector_bits": compiled_vector_bits(),
            "kernel_vector_bits": kernel_vector_bits(),
            "cpu_count": os.cpu_count(),
            "threads": threads,
            "numba_threading_layer": threading_layer(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "torch": torch.__version__,
        },
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def kernel_vector_bits() -> int:
    """The vector width [bits] of the MPPI rollout: the CPU's widest, since the kernel marks its
    rollout ``prefer_wide_vectors`` (``riskmap.mppi.intrinsics``) whatever width the rest of the
    process's numba code uses (``vector_bits``)."""
    from riskmap.simd import host_vector_bits

    return host_vector_bits()


def _print_table(report: dict[str, Any]) -> None:
    header = f"{'solver':<24}{'B':>4}{'median ms':>11}{'min':>9}{'max':>9}{'ms/prob':>9}"
    header += f"{'goal dist m':>13}{'mean cost':>11}{'ESS':>8}{'cpu ms':>9}"
    print(header)
    for name, r in report["results"].items():
        cpu = f"{r['cpu_median_ms']:>9.2f}" if "cpu_median_ms" in r else f"{'-':>9}"
        print(
            f"{name:<24}{r['B']:>4}{r['median_ms']:>11.2f}{r['min_ms']:>9.2f}{r['max_ms']:>9.2f}"
            f"{r['median_ms_per_problem']:>9.2f}{r['final_distance_m']:>13.2f}"
            f"{r['mean_cost']:>11.1f}{r['ess']:>8.1f}{cpu}"
        )
    for name, t in report["targets"].items():
        print(f"target {name}: got {t['got']:.2f}, target {t['target']}, met: {t['met']}")
    for axis in ("K", "T"):
        if "growth" in report:
            rows = report["growth"][f"over_{axis}"]
            cells = ", ".join(f"{r[axis]}: {r['median_ms']:.2f} ms" for r in rows)
            ratio = report["growth"][f"{axis}_time_ratio_over_size_ratio"]
            print(f"growth over {axis}: {cells} (time ratio / size ratio {ratio:.2f})")
    machine = report["machine"]
    print(
        f"threads: {machine['threads']}, vectors: {machine['vector_bits']} of "
        f"{machine['host_vector_bits']} bits (the MPPI rollout: {machine['kernel_vector_bits']})"
    )
