"""``riskmap sim render``: one picture of a generated world, a lidar scan, the mapper's features and
the hidden true cost of the same cells.

Panels (2 x 3): the site from above (hill shading under the class colours, trails, canopies,
rocks, the map window); one scan's points from above, coloured by height above the vehicle; the
classes of the map window; the mapper's ``diff`` and ``slope`` layers from a few scans along a
trail; the true cost with the lethal cells. Matplotlib's Agg backend, no display needed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from riskmap.sim.config import CLASS_NAMES, WorldConfig

CLASS_COLOURS: tuple[str, ...] = ("#b08d57", "#e8dcc0", "#a6c86a", "#4f8a2b", "#1f4d1a")
"""Display colour per terrain class (dirt, trail, low grass, tall grass, bush)."""
N_SCANS = 5
"""Scans the mapper aggregates for the feature panels."""
SCAN_SPACING_M = 2.0
"""Distance between consecutive scan poses along the trail [m]."""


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


def pick_pose(world: Any, radius_m: float = 30.0) -> tuple[np.ndarray, int]:
    """A trail point (and its index on trail 0) with much tall grass within ``radius_m``, at least
    45 m inside the site so the 80 m map fits."""
    line = world.trails[0]
    x0, x1, y0, y1 = world.extent
    margin = 45.0
    step = max(1, len(line) // 60)
    best, best_i = -1.0, len(line) // 2
    centres = world.grid.cell_centers()[::8, ::8]
    tall = world.classes[::8, ::8] == CLASS_NAMES.index("tall_grass")
    for i in range(step * 3, len(line) - step * 3, step):
        x, y = line[i]
        if not (x0 + margin < x < x1 - margin and y0 + margin < y < y1 - margin):
            continue
        near = np.hypot(centres[..., 0] - x, centres[..., 1] - y) < radius_m
        share = float(tall[near].mean()) if near.any() else 0.0
        if share > best:
            best, best_i = share, i
    return line[best_i], best_i


def render_world(seed: int, out: str, preset: str = "default") -> RenderSummary:
    """Generate the world of ``seed`` and ``preset``, scan it, map it, and save the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LightSource, ListedColormap, to_rgb
    from matplotlib.patches import Circle, Patch, Rectangle

    from riskmap.mapping import MapConfig, RollingMapper
    from riskmap.sim import World
    from riskmap.sim.lidar import Lidar
    from riskmap.sim.truth import LETHAL_COST

    world = World.generate(seed, WorldConfig.from_preset(preset))
    lidar = Lidar()
    mapper = RollingMapper(MapConfig.paper(), n_scans=N_SCANS)
    line = world.trails[0]
    _, i_end = pick_pose(world)
    spacing = max(1, round(SCAN_SPACING_M / 0.1))  # trail points are about 0.1 m apart
    scan = None
    for k in range(N_SCANS):
        i = max(0, i_end - (N_SCANS - 1 - k) * spacing)
        p, q = line[i], line[min(i + 5, len(line) - 1)]
        yaw = float(np.arctan2(q[1] - p[1], q[0] - p[0]))
        scan = lidar.scan(world, (p[0], p[1], None, yaw), k)
        mapper.add(scan.points, scan.pose)
    assert scan is not None
    features = mapper.features()
    grid = features.grid
    cost, lethal = world.truth(grid)
    classes = world.classes_on(grid)
    z_ref = scan.pose[2]

    fig, axes = plt.subplots(2, 3, figsize=(19, 12.5), constrained_layout=True)
    class_cmap = ListedColormap(CLASS_COLOURS)

    # 1. The site from above.
    ax = axes[0, 0]
    stride = max(1, world.grid.shape[0] // 800)
    h = world.heights[:-1:stride, :-1:stride]
    c = world.classes[::stride, ::stride]
    rgb = np.array([to_rgb(col) for col in CLASS_COLOURS])[c]  # [nx, ny, 3]
    shade = LightSource(azdeg=315, altdeg=35).hillshade(h.T, vert_exag=3.0, dx=stride * 0.25)
    image = np.clip(rgb.transpose(1, 0, 2) * (0.2 + 1.0 * shade[..., None]), 0, 1)
    x0, x1, y0, y1 = world.extent
    ax.imshow(image, origin="lower", extent=(x0, x1, y0, y1), interpolation="bilinear")
    for trail in world.trails:
        ax.plot(trail[:, 0], trail[:, 1], color="#fff3d6", lw=0.6, alpha=0.8)
    trees = world.trees
    for (tx, ty), r in zip(trees.xy, trees.canopy_radius, strict=True):
        ax.add_patch(Circle((tx, ty), r, facecolor="#0b3d0b", edgecolor="black", lw=0.3))
    rocks = world.rocks
    ax.scatter(*rocks.xy[~rocks.hidden].T, s=6, c="#bbbbbb", edgecolors="black", lw=0.3)
    ax.scatter(*rocks.xy[rocks.hidden].T, s=10, c="red", marker="x", lw=0.8)
    gx0, gx1, gy0, gy1 = grid.extent
    ax.add_patch(Rectangle((gx0, gy0), gx1 - gx0, gy1 - gy0, fill=False, ec="white", lw=1.2))
    ax.set_title(
        f"seed {seed}: {world.config.extent_m:.0f} m site, {len(trees)} trees, "
        f"{len(rocks)} rocks (red x: hidden)"
    )
    handles = [
        Patch(color=col, label=name) for col, name in zip(CLASS_COLOURS, CLASS_NAMES, strict=True)
    ]
    handles.append(Patch(color="#0b3d0b", label="canopy"))
    ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.8)

    extent_map = (gx0, gx1, gy0, gy1)

    def show(axis: Any, layer: np.ndarray, title: str, **kwargs: Any) -> Any:
        im = axis.imshow(layer.T, origin="lower", extent=extent_map, **kwargs)
        bar = fig.colorbar(im, ax=axis, shrink=0.8)
        axis.set_title(title)
        axis.plot(scan.pose[0], scan.pose[1], "w*", ms=10, mec="k")
        return bar

    # 2. One scan, from above, coloured by height.
    ax = axes[0, 1]
    pts = scan.points
    in_map = grid.contains(pts[:, :2])
    order = np.argsort(pts[in_map, 2])
    sc = ax.scatter(
        pts[in_map, 0][order], pts[in_map, 1][order], c=pts[in_map, 2][order] - z_ref,
        s=0.4, cmap="turbo", vmin=-3.0, vmax=6.0, linewidths=0,
    )  # fmt: skip
    fig.colorbar(sc, ax=ax, shrink=0.8, label="z above vehicle [m]")
    ax.set_xlim(gx0, gx1)
    ax.set_ylim(gy0, gy1)
    ax.set_aspect("equal")
    ax.set_facecolor("black")
    ax.set_title(f"one lidar scan: {len(scan)} points (32 x 1800 rays), by height")
    ax.plot(scan.pose[0], scan.pose[1], "w*", ms=10, mec="k")

    # 3. Classes of the map window.
    shown = np.where(classes < 0, 0, classes)
    bar = show(axes[0, 2], shown, "terrain classes (hidden)", cmap=class_cmap, vmin=-0.5, vmax=4.5)
    bar.set_ticks(range(len(CLASS_NAMES)), labels=list(CLASS_NAMES))

    # 4-5. Mapper features.
    known = features.known
    diff = np.where(known, features.layer("diff"), np.nan)
    tall = (classes == CLASS_NAMES.index("tall_grass")) & known
    centres = grid.cell_centers()
    near = np.hypot(*(centres - np.asarray(scan.pose[:2])).transpose(2, 0, 1)) < 15.0
    share = float(np.mean(diff[tall & near] > 0.5)) if (tall & near).any() else float("nan")
    show(
        axes[1, 0], diff, f"mapper diff [m] ({N_SCANS} scans); tall grass < 15 m: "
        f"{100 * share:.0f}% > 0.5 m", cmap="magma", vmin=0.0, vmax=1.5,
    )  # fmt: skip
    slope = np.degrees(np.arctan(np.where(known, features.layer("slope"), np.nan)))
    show(axes[1, 1], slope, "mapper slope [deg]", cmap="viridis", vmin=0.0, vmax=35.0)

    # 6. True cost, lethal in black.
    shown_cost = np.ma.masked_where(lethal, cost)
    cmap = plt.get_cmap("YlOrRd").with_extremes(bad="black")
    show(
        axes[1, 2], shown_cost, f"true cost (hidden); black: lethal (= {LETHAL_COST:.0f})",
        cmap=cmap, vmin=0.0, vmax=4.0,
    )  # fmt: skip
    for axis in axes.ravel():
        axis.set_xlabel("x [m]")
        axis.set_ylabel("y [m]")
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return RenderSummary(
        out=out,
        pose=scan.pose,
        scan_points=len(scan),
        tall_grass_diff_over_half_m=share,
    )
