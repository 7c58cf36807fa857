"""Isolated CPU time of ``NoveltyPrior.score`` per drive map, the 552d7ee path against this one
(issue 18), alternating in one process at 1 thread; bit equality on every map. Writes JSON.

    python benchmarks/novelty_score.py RUN MAPS.npy OLD_NOVELTY.py OUT.json

RUN: a trained run folder; MAPS.npy: recorded drive maps [N, C, nx, ny] (raw features, as the
rolling mapper gives them); OLD_NOVELTY.py: ``git show 552d7ee:src/riskmap/costmaps/novelty.py``.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from riskmap.bench import machine
from riskmap.costmaps.costmapper import load_run
from riskmap.costmaps.distinct import distinct_columns, distinct_rows
from riskmap.costmaps.novelty import smooth_over_known
from riskmap.mapping.features import FEATURE_NAMES

ROUNDS = 2
"""Passes over the maps per variant (each map timed once per pass, the variants alternating)."""


def stats_ms(values: list[float]) -> dict[str, float]:
    """Median, min and max [ms] of CPU times [s], and their count."""
    ms = np.asarray(values) * 1e3
    return {
        "median_ms": round(float(np.median(ms)), 3),
        "min_ms": round(float(ms.min()), 3),
        "max_ms": round(float(ms.max()), 3),
        "n": len(ms),
    }


def cpu(fn, *args):  # type: ignore[no-untyped-def]
    """fn's result and the CPU time [s] it took."""
    start = time.process_time()
    out = fn(*args)
    return out, time.process_time() - start


def old_parts(prior, x):  # type: ignore[no-untyped-def]
    """CPU time [s] of each part of the 552d7ee score on map x [1, C, nx, ny]."""
    B, C, nx, ny = x.shape
    t = {}
    cells, t["permute"] = cpu(lambda: x.permute(0, 2, 3, 1).reshape(B * nx * ny, C))
    derived, t["derived_features"] = cpu(lambda: (prior._raw(cells) - prior.center) / prior.spread)
    (rows, inverse), t["distinct_rows"] = cpu(distinct_rows, derived)
    per_row, t["distances_bound_min"] = cpu(prior._score_rows, rows)
    score, t["gather"] = cpu(lambda: per_row[inverse].reshape(B, nx, ny))
    pick = prior.unknown_pick[None, :, None, None]
    known, t["known_mask"] = cpu(lambda: (x * pick).sum(1) < prior.unknown_below)
    _, t["window_3"] = cpu(smooth_over_known, score, known, 3)
    _, t["bound_tanh_slopes"] = cpu(
        lambda: prior.slopes[None, :, None, None] * prior.bounded(24.0 * score)[:, None]
    )
    return t


def main(run: str, maps_path: str, old_path: str, out: str) -> None:
    torch.set_num_threads(1)
    spec = importlib.util.spec_from_file_location("novelty_old", old_path)
    assert spec is not None and spec.loader is not None
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)
    cm, _ = load_run(Path(run), tuple(FEATURE_NAMES), "nav")
    torch.set_num_threads(1)  # after load_run, which sets its own
    new = cm.net.novelty
    maps = np.load(maps_path)
    xs = [cm.stats.apply(torch.from_numpy(m[None].astype(np.float32))) for m in maps]
    result: dict[str, object] = {"benchmark": "novelty_score", "run": run, "maps": len(xs)}
    result["machine_before"] = machine(1)
    known = [float((x[0, -1] < new.unknown_below).float().mean()) for x in xs]
    result["known_cell_fraction_median"] = round(float(np.median(known)), 3)
    result["distinct_cells_median"] = int(
        np.median([len(distinct_columns(x[0].reshape(x.shape[1], -1))[0]) for x in xs])
    )
    for window in (1, 3):
        new.window = window
        before = old.NoveltyPrior(
            new.basis.shape[0],
            len(new.slopes),
            new.centroids.shape[0],
            new.quantile,
            new.max_std,
            window,
        )
        before.load_state_dict(new.state_dict())
        equal = all(
            torch.equal(new.score(x).view(torch.int32), before.score(x).view(torch.int32))
            for x in xs
        )
        times: dict[str, list[float]] = {"before_552d7ee": [], "after": []}
        for r in range(ROUNDS):
            for x in xs:
                order = [("before_552d7ee", before), ("after", new)]
                for name, prior in order if r % 2 == 0 else order[::-1]:
                    times[name].append(cpu(prior.score, x)[1])
        entry: dict[str, object] = {k: stats_ms(v) for k, v in times.items()}
        entry["speedup_median"] = round(
            float(np.median(times["before_552d7ee"]) / np.median(times["after"])), 2
        )
        entry["bit_equal_on_every_map"] = equal
        result[f"window_{window}"] = entry
    parts: dict[str, list[float]] = {}
    for x in xs:
        for k, v in old_parts(before, x).items():
            parts.setdefault(k, []).append(v)
    result["profile_before_552d7ee_parts"] = {k: stats_ms(v) for k, v in parts.items()}
    result["machine_after"] = machine(1)
    Path(out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:5])
