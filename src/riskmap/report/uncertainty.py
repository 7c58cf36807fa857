"""Figure of where an ensemble disagrees: member std beside terrain class and true cost.

``plot_member_spread(members, truth_cost, terrain, out)`` draws one scene in four panels (terrain
class with the novel class named, the hidden true cost, the members' std on the scale the planner
fuses them, and the mean member std of each class over the interior cells,
``riskmap.eval.uncertainty.spread_by_class``, so a reader sees whether the spread follows the
classes) with the interior frame the uncertainty metrics use outlined. Matplotlib's Agg backend,
imported here only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from riskmap.eval.uncertainty import spread_by_class
from riskmap.report.figure import COST_UNIT, agg_pyplot, colour_bar, metre_axes, save_figure
from riskmap.report.world import CLASS_COLOURS

NOVEL_COLOUR = "#d7301f"
"""Display colour of the novel terrain class (rubble)."""
OTHER_COLOUR = "#808080"
"""Display colour of a class id without its own colour (outside the site, future classes)."""


STD_COLOUR_PERCENTILE = 99.0
"""The member-std panel's colour scale ends at this percentile of its cells (a few cells far
outside the training data, priced by the novelty prior, would otherwise flatten the rest)."""


def plot_member_spread(
    members: np.ndarray,
    truth_cost: np.ndarray,
    terrain: np.ndarray | None,
    out: str | Path,
    resolution_m: float,
    title: str = "",
    border: int = 10,
    terrain_names: dict[int, str] | None = None,
    novel_class: int = -1,
) -> Path:
    """members: [E, nx, ny] anchored member costmaps; truth_cost: [nx, ny]; terrain: uint8 class
    ids [nx, ny] or None (a split made before truth carried terrain); resolution_m [m/cell];
    terrain_names: the name of each class id (``riskmap.sim.config.terrain_class_names`` and
    "outside", as the scene record holds them); novel_class: the id shown as "(novel)"."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch, Rectangle

    plt = agg_pyplot()
    members = np.asarray(members, dtype=np.float64)
    nx, ny = truth_cost.shape
    extent = (0.0, nx * resolution_m, 0.0, ny * resolution_m)
    fig, axes = plt.subplots(1, 4, figsize=(17.5, 4.3))
    names = terrain_names or {}
    if terrain is not None:
        ids = sorted(int(c) for c in np.unique(terrain))
        colours = [_class_colour(c, novel_class) for c in ids]
        index = np.searchsorted(ids, np.asarray(terrain, dtype=np.int64))
        axes[0].imshow(
            index.T,
            origin="lower",
            extent=extent,
            cmap=ListedColormap(colours),
            vmin=-0.5,
            vmax=len(ids) - 0.5,
            interpolation="nearest",
        )
        handles = [
            Patch(
                color=colour,
                label=names.get(c, f"class {c}").replace("_", " ")
                + (" (novel)" if c == novel_class else ""),
            )
            for c, colour in zip(ids, colours, strict=True)
        ]
        axes[0].legend(handles=handles, fontsize=7, loc="upper left", framealpha=0.8)
        axes[0].set_title("terrain class (truth)", fontsize=10)
    else:
        axes[0].text(0.5, 0.5, "no terrain in this split's truth", ha="center", va="center")
        axes[0].set_title("terrain class", fontsize=10)
    shown = axes[1].imshow(np.asarray(truth_cost).T, origin="lower", extent=extent, cmap="magma")
    colour_bar(fig, axes[1], shown, COST_UNIT)
    axes[1].set_title("true cost (hidden)", fontsize=10)
    std = members.std(axis=0)
    top = max(float(np.percentile(std, STD_COLOUR_PERCENTILE)), 1e-12)
    shown = axes[2].imshow(std.T, origin="lower", extent=extent, cmap="viridis", vmin=0.0, vmax=top)
    colour_bar(fig, axes[2], shown, f"member std of {COST_UNIT}")
    axes[2].set_title(
        f"member std (E = {members.shape[0]}; colour to "
        f"p{STD_COLOUR_PERCENTILE:g}, max {float(std.max()):.3g})",
        fontsize=10,
    )
    _class_bars(axes[3], std, terrain, border, names, novel_class)
    frame = border * resolution_m
    for ax in axes[:3]:
        ax.add_patch(
            Rectangle(
                (frame, frame),
                extent[1] - 2 * frame,
                extent[3] - 2 * frame,
                fill=False,
                ec="white",
                ls="--",
                lw=0.8,
            )
        )
        metre_axes(ax)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, out)


def _class_bars(
    ax: Any,
    std: np.ndarray,
    terrain: np.ndarray | None,
    border: int,
    names: dict[int, str],
    novel_class: int,
) -> None:
    """Bars: mean member std [cost] of each terrain class over the interior cells, in the map
    panel's class colours, each labelled with its cell count."""
    ax.set_title("mean member std by class (interior)", fontsize=10)
    if terrain is None:
        ax.text(0.5, 0.5, "no terrain in this split's truth", ha="center", va="center")
        return
    by_class = spread_by_class(std, np.asarray(terrain), border)
    ids = list(by_class)
    means = [by_class[c][0] for c in ids]
    ax.bar(range(len(ids)), means, color=[_class_colour(c, novel_class) for c in ids])
    for i, c in enumerate(ids):
        ax.text(i, means[i], f"{by_class[c][1]}", ha="center", va="bottom", fontsize=6)
    labels = [
        names.get(c, f"class {c}").replace("_", " ") + (" (novel)" if c == novel_class else "")
        for c in ids
    ]
    ax.set_xticks(range(len(ids)), labels, rotation=35, ha="right", fontsize=7)
    ax.set_ylabel(f"member std of {COST_UNIT}", fontsize=8)


def _class_colour(class_id: int, novel_class: int) -> Any:
    if class_id == novel_class:
        return NOVEL_COLOUR
    if 0 <= class_id < len(CLASS_COLOURS):
        return CLASS_COLOURS[class_id]
    return OTHER_COLOUR
