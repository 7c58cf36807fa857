"""The offline scene's figures: one test scene's costmaps by risk level, the CVaR sweep and the
members' spread (what ``riskmap evaluate --run`` wrote as ``RUN/scene.*``, an
``riskmap.eval.artifacts.OfflineScene`` per seed-0 learned run). Every map panel has its axes in
metres and a colour bar with its unit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from riskmap.eval.artifacts import OfflineScene
from riskmap.report.figure import (
    COST_UNIT,
    agg_pyplot,
    colour_bar,
    figure_html,
    metre_axes,
    save_figure,
)
from riskmap.report.names import row_label, run_label


def scene_figures(scenes: list[OfflineScene], out: Path) -> str:
    """Draw the scene, CVaR-sweep and member-spread figures of ``scenes`` (at least one) into
    ``out``; returns their HTML."""
    plt = agg_pyplot()
    first = scenes[0]
    columns = max(len(first.nus) + 1, 4)
    fig, axes = plt.subplots(
        len(scenes) + 1, columns, figsize=(3.3 * columns, 3.3 * (len(scenes) + 1)), squeeze=False
    )

    def show(
        ax: Any,
        scene: OfflineScene,
        image: Any,
        title: str,
        unit: str,
        plan: Any = None,
        limits: Any = None,
    ) -> None:
        lo, hi = limits if limits is not None else (None, None)
        extent = (0.0, scene.size_m[0], 0.0, scene.size_m[1])
        shown = ax.imshow(
            np.asarray(image).T, origin="lower", extent=extent, cmap="magma", vmin=lo, vmax=hi
        )
        colour_bar(fig, ax, shown, unit)
        expert = scene.expert_xy
        ax.plot(expert[:, 0], expert[:, 1], color="#4cc9f0", lw=2, label="expert")
        if plan is not None:
            ax.plot(plan[:, 0], plan[:, 1], color="#80ff80", lw=1.5, ls="--", label="MPPI plan")
        ax.set_title(title, fontsize=9)
        metre_axes(ax)

    show(axes[0, 0], first, first.layers["height_high"], "height_high (BEV)", "height [m]")
    occupancy, occupancy_plan = first.baselines["occupancy"]
    show(axes[0, 1], first, occupancy, row_label("occupancy"), COST_UNIT, occupancy_plan)
    oracle, oracle_plan = first.baselines["oracle"]
    show(axes[0, 2], first, oracle, "true cost (hidden)", COST_UNIT, oracle_plan)
    show(axes[0, 3], first, first.layers["diff"], "diff layer", "diff [m]")
    axes[0, 1].legend(fontsize=7, loc="lower left")
    for ax in axes[0, 4:]:
        ax.axis("off")
    for row, scene in enumerate(scenes, start=1):
        name = run_label(scene.run)
        show(axes[row, 0], scene, scene.layers["terrain"], f"{name}: terrain", "terrain height [m]")
        limits = (float(scene.costmaps.min()), float(scene.costmaps.max()))
        for col, (nu, costmap, plan) in enumerate(
            zip(scene.nus, scene.costmaps, scene.plans, strict=True), start=1
        ):
            label = f"{name}: CVaR nu = {nu:g} (shared scale)"
            show(axes[row, col], scene, costmap, label, COST_UNIT, plan, limits)
        for ax in axes[row, len(scene.nus) + 1 :]:
            ax.axis("off")
    size = f"{first.size_m[0]:.0f} m x {first.size_m[1]:.0f} m"
    fig.suptitle(f"test sample {first.sample_id} ({size} map, vehicle at the centre)")
    figure = save_figure(fig, out / "scene.png")
    caption = (
        "One test scene: top, the map's height and diff layers, the occupancy baseline and the "
        "hidden true cost; below, per learned run (seed 0), its terrain layer and its costmap at "
        "each risk level nu on one colour scale. Cyan: the expert; dashed green: MPPI's plan."
    )
    body = figure_html(figure, "scene", caption) + _cvar_spread_figure(scenes, out)
    return body + _member_spread(scenes, out)


def _member_spread(scenes: list[OfflineScene], out: Path) -> str:
    """Per learned run, the scene's member std beside its terrain class and true cost."""
    from riskmap.report.uncertainty import plot_member_spread

    images = []
    for scene in scenes:
        if scene.members.shape[0] < 2:
            continue
        path = plot_member_spread(
            scene.members,
            scene.truth_cost,
            scene.truth_terrain,
            out / f"member_spread_{scene.run}.png",
            scene.resolution_m,
            title=f"{run_label(scene.run)}: where the members disagree, test sample "
            f"{scene.sample_id}",
            terrain_names=scene.terrain_names,
            novel_class=scene.novel_class,
        )
        caption = (
            f"{run_label(scene.run)}: terrain class, hidden true cost and the std of the "
            f"{scene.members.shape[0]} members' costmaps; dashed: the frame the uncertainty "
            "metrics use."
        )
        images.append(figure_html(path, f"member spread {scene.run}", caption))
    return "".join(images)


def _cvar_spread_figure(scenes: list[OfflineScene], out: Path) -> str:
    plt = agg_pyplot()
    """Mean cost of the fused costmap over test maps vs nu, per run: how much risk moves cost."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for scene in scenes:
        ax.plot(scene.sweep_nus, scene.sweep_means, marker="o", label=run_label(scene.run))
    ax.set_xlabel("risk level nu (CVaR)")
    ax.set_ylabel("mean cost over the map [-]")
    ax.set_title("CVaR sweep: mean cost of the fused costmap vs nu", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    figure = save_figure(fig, out / "cvar_sweep.png")
    caption = f"Mean cost of each run's fused costmap over {scenes[0].sweep_samples} test maps."
    return figure_html(figure, "CVaR sweep", caption)
