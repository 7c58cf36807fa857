"""The costmap of one closed-loop refresh: the learned ensemble + CVaR, network vs inference path.

``riskmap bench costmap [--out benchmarks/costmap.json]`` (or ``python -m
riskmap.bench.costmap``). What a drive's ``costmap`` stage runs per
map refresh, on the default resnet_sigmoid ensemble (E 16, H 8, the default prior_scale, median
anchor) with seeded weights and seeded standardized features (12 channels), CVaR at nu = 0.9:

- ``network``: ``cvar(net(features))``, the ensemble module itself (before issue 18);
- ``inference``: ``LearnedCostmapper.costmap``'s path (``costmaps.inference``: channels-last,
  BatchNorm folded, dense head, in place).

Each on a 160 x 160 map (the paper's 80 m at 0.5 m) and an 80 x 80 one (the tiny preset), at 1
thread (what ``NavigationConfig.threads`` sets for a drive) and at ``--threads``; medians with
min and max (wall and process CPU time), the largest |difference| between the two paths, the
machine and its load.

``stage_160_t1``: the whole ``costmap`` stage of one refresh as the closed loop runs it (raw
features -> ``LearnedCostmapper.costmap`` at nu 0 -> finite check -> ``footprint_costmap``), at
1 thread, with its parts (standardization, the members with their median anchor, CVaR, the
footprint filter) timed one by one: the benchmark's network figure is not the stage's.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from typing import Any

from riskmap.bench.mppi import _summary, _time_wall_and_cpu
from riskmap.io import write_json_atomic

MAP_CELLS = (160, 80)
"""Map sides [cells] timed."""
CHANNELS = 12
"""Feature channels (the mapper's layers)."""
NU = 0.9
"""CVaR level of the timed fusion."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/costmap.json", help="JSON result path")
    parser.add_argument("--repeats", type=int, default=20, help="timed forwards per entry")
    parser.add_argument("--threads", type=int, default=2, help="torch threads of the 2nd set")


def run(args: argparse.Namespace) -> int:
    import torch

    from riskmap.costmaps.cvar import cvar
    from riskmap.costmaps.inference import InferenceEnsemble
    from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net

    if args.repeats < 1 or args.threads < 1:
        raise ValueError(
            f"--repeats and --threads must be >= 1, got repeats={args.repeats}, "
            f"threads={args.threads}"
        )
    load_before = os.getloadavg()[0]
    torch.manual_seed(0)
    model = CostmapNetConfig(kind="resnet_sigmoid")
    net = build_costmap_net(model, in_channels=CHANNELS).eval()
    fast = InferenceEnsemble(net)
    results: dict[str, Any] = {}
    saved_threads = torch.get_num_threads()
    for threads in sorted({1, int(args.threads)}):
        torch.set_num_threads(threads)
        for cells in MAP_CELLS:
            features = torch.randn(1, CHANNELS, cells, cells)

            def network(x: torch.Tensor = features) -> torch.Tensor:
                with torch.no_grad():
                    return torch.as_tensor(cvar(net(x)[0], NU))

            def inference(x: torch.Tensor = features) -> torch.Tensor:
                with torch.inference_mode():
                    return torch.as_tensor(cvar(fast(x)[0], NU))

            difference = float((network() - inference()).abs().max())
            for name, fn in (("network", network), ("inference", inference)):
                entry = _summary(*_wall_cpu(fn, args.repeats))
                entry.update({"threads": threads, "map": [CHANNELS, cells, cells]})
                results[f"{name}_{cells}_t{threads}"] = entry
            results[f"max_abs_difference_{cells}_t{threads}"] = difference
    torch.set_num_threads(1)
    results["stage_160_t1"] = _stage(net, args.repeats)
    torch.set_num_threads(saved_threads)
    report = {
        "benchmark": "costmap",
        "results": results,
        "model": {
            "kind": model.kind,
            "members": model.members,
            "hidden": model.hidden,
            "prior_scale": model.prior_scale,
            "novelty_scale": model.novelty_scale,
            "novelty_fitted": net.novelty is not None and bool(net.novelty.fitted),
        },
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "threads": [1, int(args.threads)],
            "torch": torch.__version__,
            "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
        },
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    for name, entry in results.items():
        if name == "stage_160_t1":
            parts = ", ".join(f"{k} {v['cpu_median_ms']:.2f}" for k, v in entry["parts"].items())
            print(f"{name:<22} cpu median {entry['cpu_median_ms']:8.2f} ms  (parts: {parts})")
        elif isinstance(entry, dict):
            print(
                f"{name:<22} median {entry['median_ms']:8.2f} ms  (min {entry['min_ms']:.2f}, "
                f"max {entry['max_ms']:.2f})"
            )
        else:
            print(f"{name:<22} {entry:.2e}")
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


def _wall_cpu(fn: Any, repeats: int) -> tuple[list[float], int, list[float]]:
    """``_summary``'s arguments (wall ms, B = 1, CPU ms) for ``repeats`` calls after 2."""
    wall, cpu = _time_wall_and_cpu(fn, repeats, warmup=2)
    return wall, 1, cpu


def _stage(net: Any, repeats: int) -> dict[str, Any]:
    """The closed loop's costmap stage on one 160 x 160 map, whole and by part (docstring)."""
    import numpy as np
    import torch

    from riskmap.costmaps.costmapper import LearnedCostmapper
    from riskmap.costmaps.cvar import cvar
    from riskmap.costmaps.inference import InferenceEnsemble
    from riskmap.data.normalization import NormalizationStats
    from riskmap.eval.closed_loop import footprint_costmap
    from riskmap.eval.nav_config import NavigationConfig
    from riskmap.grid import GridSpec
    from riskmap.mapping import MapConfig

    config = MapConfig.paper()
    grid = GridSpec.centered(center=(0.0, 0.0), size_m=config.size_m, resolution=config.resolution)
    names = tuple(f"f{c}" for c in range(CHANNELS))
    stats = NormalizationStats(names, (0.5,) * CHANNELS, (2.0,) * CHANNELS)
    costmapper = LearnedCostmapper(net, stats, name="resnet_sigmoid")
    raw = torch.randn(1, CHANNELS, *grid.shape) * 2.0 + 0.5
    footprint_m = NavigationConfig().plan_footprint_m  # [m]

    def whole() -> Any:
        costmap = costmapper.costmap(raw, 0.0).numpy()
        if not np.all(np.isfinite(costmap)):
            raise AssertionError("non-finite costmap")
        return footprint_costmap(costmap, grid, footprint_m)

    standardized = stats.apply(raw)
    members = costmapper.members(raw)
    fused = torch.stack([torch.as_tensor(cvar(m, 0.0)) for m in members]).numpy()

    forward = InferenceEnsemble(net)  # what the costmapper runs (costmaps.inference)

    def members_of() -> Any:
        with torch.inference_mode():
            return forward(standardized)

    def fuse() -> Any:
        return torch.stack([torch.as_tensor(cvar(m, 0.0)) for m in members])

    parts = {
        "standardize": lambda: stats.apply(raw),
        "members_with_median_anchor": members_of,
        "cvar": fuse,
        "footprint": lambda: footprint_costmap(fused, grid, footprint_m),
    }
    entry = _summary(*_wall_cpu(whole, repeats))
    entry["parts"] = {k: _summary(*_wall_cpu(fn, repeats)) for k, fn in parts.items()}
    entry.update({"threads": 1, "map": [CHANNELS, *grid.shape], "nu": 0.0})
    return entry


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m riskmap.bench.costmap", description=__doc__)
    configure(parser)
    try:
        return run(parser.parse_args(argv))
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
