"""A rendered expert run: the simulated expert's driving of one world, over that world.

``plot_expert_runs(split, out)`` draws, for the first world of a simulated split, every run of the
expert over the site (class colours, lethal cells in red), each run's path coloured by speed,
its start (square) and end (triangle), and beside it the speed of each run over time. A run's
path is the first second of each of its samples (samples are one second apart) and the whole
window of its last, so it is what the expert drove, not a plan (a run's first second before its
first sample is not shown). Only simulated splits (``source`` ``sim:world=...``) have a world to
draw; for others it returns None.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.report.navigation import VIEW_MARGIN_M, agg_pyplot, draw_site, save_figure


def expert_runs(split: Any) -> tuple[int, dict[int, np.ndarray]] | None:
    """(world seed, run -> states [N, 5] (x, y, yaw, v, delta) every dt) of the first world of
    ``split`` (a ``DrivingDataset``), or None when its samples are not simulated. Samples must be
    one second apart (``riskmap simulate``'s default)."""
    steps = round(1.0 / split.manifest.dt_s)  # states per second
    parts: dict[int, list[tuple[float, np.ndarray]]] = defaultdict(list)
    seed = None
    for info in split.infos():
        world, run = info.world_seed, info.run_index
        if world is None or run is None:
            return None
        seed = world if seed is None else seed
        if world == seed:
            parts[run].append((float(info.time_s), np.asarray(info.expert)))
    if seed is None:
        return None
    runs = {}
    for run, samples in parts.items():
        windows = [states for _, states in sorted(samples, key=lambda x: x[0])]
        runs[run] = np.vstack([w[:steps] for w in windows[:-1]] + [windows[-1]])
    return seed, runs


def plot_expert_runs(split: Any, out: str | Path) -> Path | None:
    """Draw the expert's runs of the first world of ``split`` into the PNG ``out``."""
    from riskmap.experiments.generate import SimulationConfig
    from riskmap.sim.world import World

    found = expert_runs(split)
    settings = split.manifest.settings
    preset = settings.get("preset") if isinstance(settings, dict) else None
    if found is None or preset is None:
        return None
    seed, runs = found
    world = World.generate(seed, SimulationConfig.from_preset(str(preset)).world)
    plt = agg_pyplot()
    fig, (ax, speed_ax) = plt.subplots(
        1, 2, figsize=(15, 7.5), dpi=110, gridspec_kw={"width_ratios": [1.25, 1]}
    )
    draw_site(ax, world)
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
