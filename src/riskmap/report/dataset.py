"""``riskmap dataset stats``: a split folder's counts and its dataset-difficulty figure.

The figure follows the appendix of Triest et al. (ICRA 2023, "Comparison of Dataset Difficulty"):
histograms of speed, yaw rate and integrated height change over the expert windows (see
``riskmap.data.difficulty`` for the definitions).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from riskmap.data.dataset import DrivingDataset
from riskmap.data.format import NORMALIZATION_FILE, truth_path
from riskmap.report.figure import FIGURE_DPI, save_figure

HISTOGRAM_BINS = 40
"""Most bins of a difficulty histogram (fewer when there are few values: n // 2)."""
MIN_BINS = 5
"""Fewest bins of a difficulty histogram."""
FIGURE_SIZE_IN = (12.0, 3.6)
"""Width, height of the difficulty figure [inches]."""


def dataset_stats(root: str | Path) -> dict[str, Any]:
    """Counts of split folder ``root`` (reads every sample's small members, not its features).

    Returns a JSON-friendly dict: ``root``, ``split``, ``samples``, ``samples_with_truth``,
    ``sources`` (distinct sources), ``driving_time_s`` (per source, from its first map to the end
    of its last expert window, summed [s]), ``dt_s``, ``horizon_steps``, ``window_s``
    (horizon_steps * dt_s [s]), ``grid_shapes`` (distinct (nx, ny), sorted), ``feature_names``,
    ``has_normalization``, ``format_version`` and ``settings``.
    """
    dataset = DrivingDataset(root, normalize=False)
    m = dataset.manifest
    window_s = m.horizon_steps * m.dt_s
    times: dict[str, list[float]] = defaultdict(list)
    shapes: set[tuple[int, int]] = set()
    for info in dataset.infos():
        times[info.source].append(info.time_s)
        shapes.add(info.grid.shape)
    driving_time_s = sum(max(t) - min(t) + window_s for t in times.values())
    with_truth = sum(truth_path(dataset.root, i).is_file() for i in dataset.sample_ids)
    return {
        "root": str(dataset.root),
        "split": m.split,
        "samples": len(dataset),
        "samples_with_truth": with_truth,
        "sources": len(times),
        "driving_time_s": float(driving_time_s),
        "dt_s": m.dt_s,
        "horizon_steps": m.horizon_steps,
        "window_s": window_s,
        "grid_shapes": [list(s) for s in sorted(shapes)],
        "feature_names": list(m.feature_names),
        "has_normalization": (dataset.root / NORMALIZATION_FILE).is_file(),
        "format_version": m.format_version,
        "settings": m.settings,
    }


def format_stats(stats: dict[str, Any]) -> str:
    """``dataset_stats``'s counts as the lines ``riskmap dataset stats`` prints."""
    shapes = ", ".join(f"{nx} x {ny}" for nx, ny in stats["grid_shapes"]) or "-"
    lines = [
        f"dataset         {stats['root']} ({stats['split']} split, format "
        f"{stats['format_version']})",
        f"samples         {stats['samples']} ({stats['samples_with_truth']} with ground truth)",
        f"sources         {stats['sources']}",
        f"driving time    {stats['driving_time_s']:.1f} s ({stats['driving_time_s'] / 60:.1f} min)",
        f"expert window   {stats['horizon_steps']} states at dt {stats['dt_s']:g} s "
        f"({stats['window_s']:g} s)",
        f"map cells       {shapes}, {len(stats['feature_names'])} layers",
        f"normalization   {'yes' if stats['has_normalization'] else 'no'}",
    ]
    return "\n".join(lines)


def _histogram(ax: Any, values: np.ndarray, unit: str, title: str, empty_note: str) -> None:
    """One normalized histogram on ``ax``, its x axis from 0 (or below, for negative values)."""
    ax.set_title(title)
    ax.set_ylabel("fraction of values")
    ax.grid(True, alpha=0.3)
    if values.size == 0:
        ax.text(0.5, 0.5, empty_note, ha="center", va="center", transform=ax.transAxes)
        ax.set_yticks([])
        return
    bins = int(np.clip(values.size // 2, MIN_BINS, HISTOGRAM_BINS))
    weights = np.full(values.shape, 1.0 / values.size)
    low = min(0.0, float(values.min()))
    high = max(float(values.max()), low + 1e-9)
    ax.hist(values, bins=bins, range=(low, high), weights=weights, color="tab:blue", alpha=0.85)
    ax.set_xlim(low, high * 1.05 if high > 0 else high)
    mean, p95 = float(np.mean(values)), float(np.percentile(values, 95))
    ax.axvline(mean, color="tab:red", linestyle="-", label=f"mean {mean:.2f} {unit}")
    ax.axvline(p95, color="tab:orange", linestyle="--", label=f"95th pct {p95:.2f} {unit}")
    ax.legend(loc="best", fontsize="small", framealpha=0.9, title=f"n = {values.size}")


def plot_difficulty(stats: dict[str, Any], out_png: str | Path, title: str | None = None) -> Path:
    """Write the dataset-difficulty figure: three histograms, as a PNG and an SVG beside it
    (``riskmap.report.figure.save_figure``); return the PNG's path.

    stats: ``riskmap.data.dataset_difficulty``'s dict (``speed`` [m/s], ``yaw_rate`` [rad/s],
    ``height_change`` [m]). The yaw rate is shown as its magnitude. title: figure title.
    """
    for key in ("speed", "yaw_rate", "height_change"):
        if key not in stats:
            raise ValueError(f"stats lacks {key!r}; pass riskmap.data.dataset_difficulty's dict")
    out_png = Path(out_png)
    fig = Figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    windows = int(stats.get("num_windows", 0))
    _histogram(axes[0], np.asarray(stats["speed"]), "m/s", "Speed (every state)", "no states")
    axes[0].set_xlabel("speed [m/s]")
    _histogram(
        axes[1],
        np.abs(np.asarray(stats["yaw_rate"])),
        "rad/s",
        "Yaw rate (every step)",
        "no steps",
    )
    axes[1].set_xlabel("|yaw rate| [rad/s]")
    _histogram(
        axes[2],
        np.asarray(stats["height_change"]),
        "m",
        "Integrated height change (per window)",
        "no ground heights stored\n(Sample.expert_z)",
    )
    axes[2].set_xlabel("sum of |dz| over the window [m]")
    if title is None:
        span = f" of {float(stats['window_s']):g} s" if "window_s" in stats else ""
        title = f"Dataset difficulty: {windows} expert windows{span}"
    fig.suptitle(title)
    return save_figure(fig, out_png, tight=False)
