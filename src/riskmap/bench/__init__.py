"""Benchmarks behind `riskmap bench NAME`: each module has `configure(parser)` and `run(args)`.

They time real workloads and write JSON (speed and quality together, with the machine and thread
count); the figures quoted in the README come from `benchmarks/*.json`, written by these modules.
"""


def threading_layer() -> str:
    """numba's threading layer ("omp", "tbb", "workqueue"), or "unset" before a parallel run."""
    import numba

    try:
        return str(numba.threading_layer())
    except ValueError:  # no parallel kernel has run yet
        return "unset"


def machine(threads: int) -> dict[str, object]:
    """The machine a benchmark ran on: platform, CPU, core count, thread count, versions, and
    the 1-minute load average now (on a shared machine the wall times move with it; quote the
    CPU times beside them)."""
    import os
    import platform

    import numba
    import numpy as np
    import torch

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "threads": threads,
        "numba_threads": numba.get_num_threads(),
        "numba_threading_layer": threading_layer(),
        "torch_threads": torch.get_num_threads(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "torch": torch.__version__,
        "load_average_1min": os.getloadavg()[0],
    }


def growth_ratio(rows: list[dict[str, float]], size: str, time: str = "median_ms") -> float:
    """(time ratio) / (size ratio) between the last and first rows: 1 for linear growth, below
    1 where a fixed cost is spread over more work, above 1 for worse than linear."""
    return float((rows[-1][time] / rows[0][time]) / (rows[-1][size] / rows[0][size]))
