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
