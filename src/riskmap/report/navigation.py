"""Figures of navigation runs: the routes driven over the world (the paper's Fig. 4 and Fig. 5).

- ``plot_navigation(world, results, out)``: the site from above (class colours, lethal hazard cells
  in red), the course (start = square, waypoints = yellow stars with their 4 m circles) and, per
  result, the trajectory (one colour per method; a gap at every tele-operated move), its end
  (triangle) and its interventions (X, the landing a small dot): the paper's Fig. 5, left column.
- ``plot_scene(world, results, costmaps, centre, out)``: the paper's Fig. 4: a close-up where the
  methods' routes part, and beside it each method's costmap at that spot with its own route on it.
  ``divergence_point(results)`` finds the spot; ``scene_features`` builds the map there from
  scans taken along one drive, as the vehicle saw it.

Results are the JSON dicts ``riskmap.eval.navigation.NavigationResult.to_json`` writes.
Matplotlib's Agg backend.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from riskmap.report.world import CLASS_COLOURS
from riskmap.sim.config import CLASS_NAMES

METHOD_COLOURS: tuple[str, ...] = (
    "#e41a1c",
    "#f781bf",
    "#377eb8",
    "#984ea3",
    "#ff7f00",
    "#000000",
    "#4daf4a",
    "#a65628",
    "#999999",
)
"""Trajectory colour of the 1st, 2nd, ... result."""
VIEW_MARGIN_M = 15.0
"""The view extends this far beyond the course and trajectories [m]."""
SCENE_HALF_M = 25.0
"""Half the side of the close-up of ``plot_scene`` [m]."""
DIVERGENCE_CAP_M = 20.0
"""``divergence_point`` caps each route-to-route distance here [m] (a route that skipped a stretch
by tele-operation does not dominate)."""
HAZARD_RGBA = (0.85, 0.0, 0.0, 1.0)
FIXED_LABELS: dict[str, str] = {
    "zero": "zero costmap",
    "occupancy": "occupancy",
    "occupancy_fixed": "occupancy (0.5 m)",
    "oracle": "oracle",
}
"""Legend names of the methods that ignore nu."""


def result_label(result: dict[str, Any]) -> str:
    """``occupancy``, ``occupancy (0.5 m)``, ``oracle``, ``IRL <model> CVaR <nu>``, or the
    registry label of another method that ignores nu."""
    from riskmap.costmaps import registry

    method = str(result["method"])
    if method in FIXED_LABELS:
        return FIXED_LABELS[method]
    if not registry.uses_nu(method):
        return registry.label(method)
    model = result.get("settings", {}).get("model", method)
    return f"IRL {model} CVaR {float(result['nu']):g}"


def plot_navigation(
    world: Any, results: Sequence[dict[str, Any]], out: str | Path, title: str | None = None
) -> Path:
    """Draw ``results`` (same course) over ``world`` into the PNG ``out``; returns its path."""
    plt = agg_pyplot()
    if not results:
        raise ValueError("plot_navigation needs at least one result")
    course = results[0]["course"]
    waypoints = np.asarray(course["waypoints"], dtype=np.float64)  # [W, 2]
    start = np.asarray(course["start"], dtype=np.float64)
    rows = [_rows(r) for r in results]
    xy = np.vstack([waypoints, start[None], *[r[:, 1:3] for r in rows if len(r)]])
    lo, hi = xy.min(axis=0) - VIEW_MARGIN_M, xy.max(axis=0) + VIEW_MARGIN_M

    fig, ax = plt.subplots(figsize=(12, 9), dpi=120)
    draw_site(ax, world)
    _draw_course(ax, results[0], numbered=True)
    for k, result in enumerate(results):
        _draw_route(ax, result, METHOD_COLOURS[k % len(METHOD_COLOURS)], legend=True)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"course in world {course['world_seed']}")
    routes = ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    _terrain_legend(ax)
    ax.add_artist(routes)
    fig.subplots_adjust(left=0.07, right=0.70, top=0.95, bottom=0.07)  # legends on the right
    return save_figure(fig, out, tight=False)


def divergence_point(results: Sequence[dict[str, Any]], reference: int = 0) -> np.ndarray:
    """xy [2] [m] on result ``reference``'s route where the other routes lie farthest from it:
    per point, the mean over the others of the distance to their nearest point (each capped at
    ``DIVERGENCE_CAP_M``); the point with the largest mean."""
    ref = _rows(results[reference])[:, 1:3]
    others = [_rows(r)[:, 1:3] for k, r in enumerate(results) if k != reference]
    others = [o for o in others if len(o)]
    if not others or not len(ref):
        return ref[len(ref) // 2] if len(ref) else np.zeros(2)
    gaps = np.mean([np.minimum(cKDTree(o).query(ref)[0], DIVERGENCE_CAP_M) for o in others], axis=0)
    return ref[int(np.argmax(gaps))]


def scene_features(world: Any, result: dict[str, Any], centre: np.ndarray, config: Any) -> Any:
    """The feature map the vehicle of ``result`` built at its closest point to ``centre``: the
    navigation config's mapper over scans at its logged states of the second before."""
    from riskmap.mapping.rolling import RollingMapper
    from riskmap.sim.lidar import Lidar

    rows = _rows(result)
    k = int(np.argmin(np.linalg.norm(rows[:, 1:3] - centre, axis=1)))
    states = rows[max(0, k - 2 * (config.n_scans - 1)) : k + 1 : 2, 1:4]  # every 0.2 s
    lidar = Lidar(config.lidar)
    mapper = RollingMapper(config.map, n_scans=len(states), skip=1)
    x, y, yaw = rows[k, 1:4]
    pose = (x, y, float(world.height_at(np.array([x, y]))), yaw)
    for index, (sx, sy, syaw) in enumerate(states):
        mapper.add(lidar.scan(world, (sx, sy, None, syaw), index=index).points, pose)
    return mapper.features()


def plot_scene(
    world: Any,
    results: Sequence[dict[str, Any]],
    costmaps: Sequence[tuple[np.ndarray, Any]],
    centre: np.ndarray,
    out: str | Path,
) -> Path:
    """The paper's Fig. 4 at ``centre`` [2] [m]: a close-up of every route over the site, then
    per result its costmap ([nx, ny] on the GridSpec given with it) with its own route.

    costmaps: one (costmap, grid) per result, same order. Learned costmaps share one colour scale
    (so the risk levels compare); occupancy and the true cost have their own.
    """
    plt = agg_pyplot()
    columns = 3
    rows = -(-(len(results) + 1) // columns)
    fig, grid_axes = plt.subplots(
        rows, columns, figsize=(4.2 * columns, 4.0 * rows + 0.8), dpi=110, squeeze=False
    )
    axes = grid_axes.reshape(-1)
    lo, hi = np.asarray(centre) - SCENE_HALF_M, np.asarray(centre) + SCENE_HALF_M
    ax = axes[0]
    draw_site(ax, world)
    _draw_course(ax, results[0], numbered=False)
    for k, result in enumerate(results):
        _draw_route(ax, result, METHOD_COLOURS[k % len(METHOD_COLOURS)], legend=True)
    ax.set_title("routes (BEV)", fontsize=9)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, framealpha=0.9)
    learned = [c for (c, _), r in zip(costmaps, results, strict=True) if r["method"] == "learned"]
    shared = (min(float(c.min()) for c in learned), max(float(c.max()) for c in learned))
    for k, (result, (costmap, grid)) in enumerate(zip(results, costmaps, strict=True), start=1):
        ax = axes[k]
        limits = shared if result["method"] == "learned" else (None, None)
        shown = ax.imshow(
            np.asarray(costmap).T,
            origin="lower",
            extent=grid.extent,
            cmap="magma",
            vmin=limits[0],
            vmax=limits[1],
        )
        fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
        _draw_course(ax, result, numbered=False)
        _draw_route(ax, result, "#4cc9f0", legend=False)
        ax.set_title(result_label(result), fontsize=9)
    for ax in axes[len(results) + 1 :]:
        ax.axis("off")
    for ax in axes[: len(results) + 1]:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(
        f"where the routes part: ({centre[0]:.0f}, {centre[1]:.0f}) m in world "
        f"{results[0]['course']['world_seed']}\ncostmaps as the vehicle mapped it there "
        "(learned ones on a shared scale), each with its own route (cyan)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0.0, 0.06, 1.0, 1.0))
    return save_figure(fig, out, tight=False)


def agg_pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rows(result: dict[str, Any]) -> np.ndarray:
    """[N, 7] t, x, y, yaw, v, delta, segment."""
    return np.asarray(result["trajectory"]["rows"], dtype=np.float64).reshape(-1, 7)


def draw_site(ax: Any, world: Any) -> None:
    """The site from above on ax: terrain classes, lethal hazard cells in red, equal axes."""
    from matplotlib.colors import ListedColormap

    from riskmap.eval.course import hazard_map

    extent = world.extent
    ax.imshow(
        world.classes.T,
        origin="lower",
        extent=extent,
        cmap=ListedColormap(list(CLASS_COLOURS)),
        vmin=-0.5,
        vmax=len(CLASS_COLOURS) - 0.5,
        interpolation="nearest",
    )
    hazards = hazard_map(world, 0.0).kind != 0
    overlay = np.zeros((*hazards.T.shape, 4))
    overlay[hazards.T] = HAZARD_RGBA
    ax.imshow(overlay, origin="lower", extent=extent, interpolation="nearest")
    ax.set_aspect("equal")


def _draw_course(ax: Any, result: dict[str, Any], numbered: bool) -> None:
    from matplotlib.patches import Circle

    course = result["course"]
    waypoints = np.asarray(course["waypoints"], dtype=np.float64)
    reach = float(result.get("settings", {}).get("safety", {}).get("reach_m", 4.0))
    for w in waypoints:
        ax.add_patch(Circle(tuple(w), reach, fill=False, ec="#d4a800", lw=0.8))
    ax.plot(*waypoints.T, "*", color="#ffd700", mec="k", mew=0.5, ms=14, label="waypoint", zorder=5)
    if numbered:
        for i, w in enumerate(waypoints):
            ax.annotate(str(i), tuple(w), xytext=(5, 5), textcoords="offset points", fontsize=7)
    ax.plot(*course["start"], "s", color="w", mec="k", ms=9, label="start", zorder=6)


def _draw_route(ax: Any, result: dict[str, Any], colour: str, legend: bool) -> None:
    r = _rows(result)
    if not len(r):
        return
    n = sum(1 for i in result["interventions"] if i["counted"])
    label = f"{result_label(result)} ({n} interventions)" if legend else None
    for j, seg in enumerate(np.unique(r[:, 6])):
        part = r[r[:, 6] == seg]
        ax.plot(part[:, 1], part[:, 2], "-", color=colour, lw=1.4, label=label if j == 0 else None)
    ax.plot(r[-1, 1], r[-1, 2], "^", color=colour, mec="k", ms=9, zorder=6)
    for i in result["interventions"]:
        ax.plot(*i["xy"], "x", color=colour, ms=11, mew=2.5, zorder=7)
        ax.plot(*i["landing_xy"], ".", color=colour, ms=6, zorder=7)


def _terrain_legend(ax: Any) -> None:
    from matplotlib.patches import Patch

    terrain = [
        Patch(color=colour, label=name.replace("_", " "))
        for name, colour in zip(CLASS_NAMES, CLASS_COLOURS, strict=True)
    ]
    terrain.append(Patch(color=HAZARD_RGBA, label="lethal (trunk, rock, slope)"))
    ax.legend(
        handles=terrain, loc="lower left", bbox_to_anchor=(1.01, 0.0), fontsize=8, title="terrain"
    )


def save_figure(fig: Any, out: str | Path, tight: bool = True) -> Path:
    """Save fig as the PNG out (tight layout first unless told not to), close it, return out."""
    import matplotlib.pyplot as plt

    out = Path(out)
    if tight:
        fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
