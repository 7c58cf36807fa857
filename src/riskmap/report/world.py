"""``riskmap sim render``: one picture of a generated world, a lidar scan, the mapper's features and
the hidden true cost of the same cells.

Panels (2 x 3): the site from above (hill shading under the class colours, trails, canopies,
rocks, the map window); one scan's points from above, coloured by height above the vehicle; the
classes of the map window; the mapper's ``diff`` and ``slope`` layers from a few scans along a
trail; the true cost with the lethal cells. It draws a ``riskmap.eval.world_view.WorldView``
(what ``world_view(seed, preset)`` computed). Matplotlib's Agg backend, no display needed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.eval.world_view import N_SCANS, WorldView

CLASS_COLOURS: tuple[str, ...] = ("#b08d57", "#e8dcc0", "#a6c86a", "#4f8a2b", "#1f4d1a")
"""Display colour per terrain class (dirt, trail, low grass, tall grass, bush)."""


@dataclass(frozen=True)
class RenderSummary:
    """What the picture shows, for the command's report."""

    out: str
    """The PNG written."""
    pose: tuple[float, float, float, float]
    """Vehicle pose of the last scan (x [m], y [m], z [m], yaw [rad])."""
    scan_points: int
    """Points in the scan shown."""
    tall_grass_diff_over_half_m: float
    """Share of the known tall-grass cells within 15 m whose mapper diff exceeds 0.5 m."""


def plot_world_view(view: WorldView, out: str | Path) -> RenderSummary:
    """Draw ``view`` into the PNG ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LightSource, ListedColormap, to_rgb
    from matplotlib.patches import Circle, Patch, Rectangle

    names = view.class_names
    fig, axes = plt.subplots(2, 3, figsize=(19, 12.5), constrained_layout=True)
    class_cmap = ListedColormap(CLASS_COLOURS)
    pose = view.pose

    # 1. The site from above.
    ax = axes[0, 0]
    rgb = np.array([to_rgb(col) for col in CLASS_COLOURS])[view.classes]  # [sx, sy, 3]
    shade = LightSource(azdeg=315, altdeg=35).hillshade(
        view.heights.T, vert_exag=3.0, dx=view.site_cell_m
    )
    image = np.clip(rgb.transpose(1, 0, 2) * (0.2 + 1.0 * shade[..., None]), 0, 1)
    ax.imshow(image, origin="lower", extent=view.site_extent, interpolation="bilinear")
    for trail in view.trails:
        ax.plot(trail[:, 0], trail[:, 1], color="#fff3d6", lw=0.6, alpha=0.8)
    for (tx, ty), r in zip(view.tree_xy, view.canopy_radius_m, strict=True):
        ax.add_patch(Circle((tx, ty), r, facecolor="#0b3d0b", edgecolor="black", lw=0.3))
    hidden = view.rock_hidden
    ax.scatter(*view.rock_xy[~hidden].T, s=6, c="#bbbbbb", edgecolors="black", lw=0.3)
    ax.scatter(*view.rock_xy[hidden].T, s=10, c="red", marker="x", lw=0.8)
    gx0, gx1, gy0, gy1 = view.map_extent
    ax.add_patch(Rectangle((gx0, gy0), gx1 - gx0, gy1 - gy0, fill=False, ec="white", lw=1.2))
    ax.set_title(
        f"seed {view.seed}: {view.site_size_m:.0f} m site, {len(view.tree_xy)} trees, "
        f"{len(view.rock_xy)} rocks (red x: hidden)"
    )
    handles = [Patch(color=col, label=name) for col, name in zip(CLASS_COLOURS, names, strict=True)]
    handles.append(Patch(color="#0b3d0b", label="canopy"))
    ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.8)

    def show(axis: Any, layer: np.ndarray, title: str, **kwargs: Any) -> Any:
        im = axis.imshow(layer.T, origin="lower", extent=view.map_extent, **kwargs)
        bar = fig.colorbar(im, ax=axis, shrink=0.8)
        axis.set_title(title)
        axis.plot(pose[0], pose[1], "w*", ms=10, mec="k")
        return bar

    # 2. One scan, from above, coloured by height.
    ax = axes[0, 1]
    pts = view.scan_points
    order = np.argsort(pts[:, 2])
    sc = ax.scatter(
        pts[order, 0], pts[order, 1], c=pts[order, 2] - pose[2],
        s=0.4, cmap="turbo", vmin=-3.0, vmax=6.0, linewidths=0,
    )  # fmt: skip
    fig.colorbar(sc, ax=ax, shrink=0.8, label="z above vehicle [m]")
    ax.set_xlim(gx0, gx1)
    ax.set_ylim(gy0, gy1)
    ax.set_aspect("equal")
    ax.set_facecolor("black")
    ax.set_title(f"one lidar scan: {view.scan_total} points (32 x 1800 rays), by height")
    ax.plot(pose[0], pose[1], "w*", ms=10, mec="k")

    # 3. Classes of the map window.
    bar = show(
        axes[0, 2], view.map_classes, "terrain classes (hidden)", cmap=class_cmap, vmin=-0.5,
        vmax=len(CLASS_COLOURS) - 0.5,
    )  # fmt: skip
    bar.set_ticks(range(len(names)), labels=list(names))

    # 4-5. Mapper features.
    share = view.tall_grass_diff_share
    show(
        axes[1, 0], view.diff, f"mapper diff [m] ({N_SCANS} scans); tall grass < 15 m: "
        f"{100 * share:.0f}% > 0.5 m", cmap="magma", vmin=0.0, vmax=1.5,
    )  # fmt: skip
    show(axes[1, 1], view.slope_deg, "mapper slope [deg]", cmap="viridis", vmin=0.0, vmax=35.0)

    # 6. True cost, lethal in black.
    shown_cost = np.ma.masked_where(view.lethal, view.cost)
    cmap = plt.get_cmap("YlOrRd").with_extremes(bad="black")
    show(
        axes[1, 2], shown_cost, f"true cost (hidden); black: lethal (= {view.lethal_cost:.0f})",
        cmap=cmap, vmin=0.0, vmax=4.0,
    )  # fmt: skip
    for axis in axes.ravel():
        axis.set_xlabel("x [m]")
        axis.set_ylabel("y [m]")
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return RenderSummary(
        out=str(out), pose=pose, scan_points=view.scan_total, tall_grass_diff_over_half_m=share
    )
