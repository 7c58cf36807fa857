"""A rendered expert run: the simulated expert's driving of one world, over that world.

``plot_expert_runs(split, out)`` draws, for the first world of a simulated split, every run of the
expert over the site (class colours, lethal cells in red), each run's path coloured by speed,
its start (square) and end (triangle), and beside it the speed of each run over time. A run's
path is the first second of each of its samples (samples are one second apart) and the whole
window of its last, so it is what the expert drove, not a plan (a run's first second before its
first sample is not shown). Only simulated splits (``source`` ``sim:world=...``) have a world to
draw; for others it returns None. The site is the ``Site`` record ``riskmap dataset stats`` wrote
into the split (``riskmap.eval.scene.write_expert_site``); nothing is generated here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from riskmap.eval.artifacts import Site, expert_runs
from riskmap.report.figure import agg_pyplot, save_figure
from riskmap.report.navigation import VIEW_MARGIN_M, draw_site


def plot_expert_runs(split: Any, site: Site, out: str | Path) -> Path | None:
    """Draw the expert's runs of the first world of ``split`` (a ``DrivingDataset``) over
    ``site`` (that world's) into the PNG ``out``; None when the split is not simulated or the
    site is another world's."""
    found = expert_runs(split)
    if found is None or found[0] != site.world_seed:
        return None
    seed, runs = found
    plt = agg_pyplot()
    fig, (ax, speed_ax) = plt.subplots(
        1, 2, figsize=(15, 7.5), gridspec_kw={"width_ratios": [1.25, 1]}
    )
    draw_site(ax, site)
    v_max = max(float(r[:, 3].max()) for r in runs.values())
    shown = None
    for states in runs.values():
        shown = ax.scatter(
            states[:, 0], states[:, 1], c=states[:, 3], s=3, cmap="plasma", vmin=0, vmax=v_max
        )
        ax.plot(*states[0, :2], "s", color="w", mec="k", ms=7)
        ax.plot(*states[-1, :2], "^", color="w", mec="k", ms=8)
    xy = np.vstack([r[:, :2] for r in runs.values()])
    lo, hi = xy.min(axis=0) - VIEW_MARGIN_M, xy.max(axis=0) + VIEW_MARGIN_M
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"the expert's {len(runs)} runs in world {seed} (start square, end triangle)")
    fig.colorbar(shown, ax=ax, fraction=0.04, pad=0.02, label="speed [m/s]")
    for run, states in sorted(runs.items()):
        t = np.arange(len(states)) * split.manifest.dt_s
        speed_ax.plot(t, states[:, 3], lw=1.0, label=f"run {run}")
    all_v = np.concatenate([r[:, 3] for r in runs.values()])
    speed_ax.set_title(
        f"speed per run: mean {all_v.mean():.1f} m/s, 95th percentile "
        f"{np.percentile(all_v, 95):.1f} m/s, max {all_v.max():.1f} m/s"
    )
    speed_ax.set_xlabel("time along the run [s]")
    speed_ax.set_ylabel("speed [m/s]")
    speed_ax.grid(alpha=0.3)
    if len(runs) <= 12:
        speed_ax.legend(fontsize=7)
    return save_figure(fig, out)
