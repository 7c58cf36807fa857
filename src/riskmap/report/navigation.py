"""Figures of navigation runs: the routes driven over the world (the paper's Fig. 4 and Fig. 5).

- ``plot_navigation(site, results, out)``: the site from above (class colours, lethal hazard cells
  in red), the course (start = square, waypoints = yellow stars with their 4 m circles) and, per
  result, the trajectory (one colour per method; a gap at every tele-operated move), its end
  (triangle) and its interventions (X, the landing a small dot): the paper's Fig. 5, left column.
- ``plot_scene(site, results, scene, out)``: the paper's Fig. 4: a close-up where the methods'
  routes part, and beside it each method's costmap at that spot with its own route on it (the
  ``CourseScene`` that ``riskmap navigate`` wrote: ``riskmap.eval.scene``).

Only draws: the site (``riskmap.eval.artifacts.Site``) and the scene are read from files, results
are the JSON dicts ``NavigationResult.to_json`` writes (or the results), their trajectory columns
read by name (``NavigationResult.from_json``). Matplotlib's Agg backend.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.eval.artifacts import CourseScene, Site
from riskmap.eval.nav_results import NavigationResult
from riskmap.report.figure import COST_UNIT, agg_pyplot, colour_bar, save_figure
from riskmap.report.names import CODE_NAME_LABELS, model_label, plural
from riskmap.report.world import CLASS_COLOURS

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
HAZARD_RGBA = (0.85, 0.0, 0.0, 1.0)
FIXED_LABELS = CODE_NAME_LABELS
"""Legend names of the methods that ignore nu (``riskmap.report.names``)."""


Drive = NavigationResult | dict[str, Any]
"""A drive as its result or the JSON dict ``NavigationResult.to_json`` wrote."""


def as_result(drive: Drive) -> NavigationResult:
    """The ``NavigationResult`` of a drive (parsed from its JSON if need be)."""
    return drive if isinstance(drive, NavigationResult) else NavigationResult.from_json(drive)


def result_label(result: Drive) -> str:
    """``occupancy``, ``occupancy (0.5 m)``, ``oracle``, ``IRL <model> CVaR <nu>``, or the
    registry label of another method that ignores nu. Reads only the method, nu and settings
    (a partial JSON dict will do)."""
    import riskmap.costmaps.registry as registry

    if isinstance(result, NavigationResult):
        method, nu, settings = result.method, result.nu, result.settings
    else:
        method, nu, settings = str(result["method"]), result["nu"], result.get("settings", {})
    if method in FIXED_LABELS:
        return FIXED_LABELS[method]
    if not registry.uses_nu(method):
        return registry.label(method)
    return f"IRL {model_label(str(settings.get('model', method)))} CVaR {float(nu):g}"


def plot_navigation(
    site: Site, results: Sequence[Drive], out: str | Path, title: str | None = None
) -> Path:
    """Draw ``results`` (same course) over ``site`` into the PNG ``out``; returns its path."""
    plt = agg_pyplot()
    if not results:
        raise ValueError("plot_navigation needs at least one result")
    drives = [as_result(r) for r in results]
    course = drives[0].course
    tracks = [d.xy for d in drives if len(d.xy)]
    xy = np.vstack([course.waypoints, course.start[None], *tracks])
    lo, hi = xy.min(axis=0) - VIEW_MARGIN_M, xy.max(axis=0) + VIEW_MARGIN_M

    fig, ax = plt.subplots(figsize=(12, 9))
    draw_site(ax, site)
    _draw_course(ax, drives[0], numbered=True)
    for k, drive in enumerate(drives):
        _draw_route(ax, drive, METHOD_COLOURS[k % len(METHOD_COLOURS)], legend=True)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"course in world {course.world_seed}")
    routes = ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    _terrain_legend(ax, site)
    ax.add_artist(routes)
    fig.subplots_adjust(left=0.07, right=0.70, top=0.95, bottom=0.07)  # legends on the right
    return save_figure(fig, out, tight=False)


def plot_scene(site: Site, results: Sequence[Drive], scene: CourseScene, out: str | Path) -> Path:
    """The paper's Fig. 4 at ``scene.centre``: a close-up of every route over the site, then per
    result its costmap there (``scene.costmaps``, one per result, same order) with its own route.

    Learned costmaps share one colour scale (so the risk levels compare); occupancy and the true
    cost have their own.
    """
    plt = agg_pyplot()
    drives = [as_result(r) for r in results]
    if len(drives) != len(scene.costmaps):
        raise ValueError(
            f"plot_scene needs one costmap per result: {len(drives)} results, "
            f"{len(scene.costmaps)} costmaps"
        )
    columns = 3
    rows = -(-(len(drives) + 1) // columns)
    fig, grid_axes = plt.subplots(
        rows, columns, figsize=(4.2 * columns, 4.0 * rows + 0.8), squeeze=False
    )
    axes = grid_axes.reshape(-1)
    centre = np.asarray(scene.centre, dtype=np.float64)
    lo, hi = centre - SCENE_HALF_M, centre + SCENE_HALF_M
    ax = axes[0]
    draw_site(ax, site)
    _draw_course(ax, drives[0], numbered=False)
    for k, drive in enumerate(drives):
        _draw_route(ax, drive, METHOD_COLOURS[k % len(METHOD_COLOURS)], legend=True)
    ax.set_title("routes (BEV)", fontsize=9)
    handles, labels = ax.get_legend_handles_labels()
    terrain = _terrain_handles(site)  # the routes panel's colours
    handles, labels = handles + terrain, labels + [str(t.get_label()) for t in terrain]
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, framealpha=0.9)
    learned = [c for c, d in zip(scene.costmaps, drives, strict=True) if d.method == "learned"]
    shared = (
        (min(float(c.min()) for c in learned), max(float(c.max()) for c in learned))
        if learned
        else (None, None)
    )
    for k, (drive, costmap) in enumerate(zip(drives, scene.costmaps, strict=True), start=1):
        ax = axes[k]
        limits = shared if drive.method == "learned" else (None, None)
        shown = ax.imshow(
            np.asarray(costmap).T,
            origin="lower",
            extent=scene.extent,
            cmap="magma",
            vmin=limits[0],
            vmax=limits[1],
        )
        colour_bar(fig, ax, shown, COST_UNIT)
        _draw_course(ax, drive, numbered=False)
        _draw_route(ax, drive, "#4cc9f0", legend=False)
        ax.set_title(result_label(drive), fontsize=9)
    for ax in axes[len(drives) + 1 :]:
        ax.axis("off")
    for ax in axes[: len(drives) + 1]:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("y [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(
        f"where the routes part: ({centre[0]:.0f}, {centre[1]:.0f}) m in world "
        f"{scene.world_seed}\ncostmaps as the vehicle mapped it there "
        "(learned ones on a shared scale), each with its own route (cyan)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0.0, 0.09, 1.0, 1.0))
    return save_figure(fig, out, tight=False)


def draw_site(ax: Any, site: Site) -> None:
    """The site from above on ax: terrain classes, lethal hazard cells in red, equal axes."""
    from matplotlib.colors import ListedColormap

    ax.imshow(
        site.classes.T,
        origin="lower",
        extent=site.extent,
        cmap=ListedColormap(list(CLASS_COLOURS)),
        vmin=-0.5,
        vmax=len(CLASS_COLOURS) - 0.5,
        interpolation="nearest",
    )
    overlay = np.zeros((*site.hazards.T.shape, 4))
    overlay[site.hazards.T] = HAZARD_RGBA
    ax.imshow(overlay, origin="lower", extent=site.extent, interpolation="nearest")
    ax.set_aspect("equal")


def _draw_course(ax: Any, drive: NavigationResult, numbered: bool) -> None:
    from matplotlib.patches import Circle

    waypoints = drive.course.waypoints
    reach = float(drive.settings.get("safety", {}).get("reach_m", 4.0))
    for w in waypoints:
        ax.add_patch(Circle(tuple(w), reach, fill=False, ec="#d4a800", lw=0.8))
    ax.plot(*waypoints.T, "*", color="#ffd700", mec="k", mew=0.5, ms=14, label="waypoint", zorder=5)
    if numbered:
        for i, w in enumerate(waypoints):
            ax.annotate(str(i), tuple(w), xytext=(5, 5), textcoords="offset points", fontsize=7)
    ax.plot(*drive.course.start, "s", color="w", mec="k", ms=9, label="start", zorder=6)


def _draw_route(ax: Any, drive: NavigationResult, colour: str, legend: bool) -> None:
    if not len(drive.times):
        return
    x, y, segments = drive.column("x"), drive.column("y"), drive.column("segment")
    label = f"{result_label(drive)} ({plural(drive.counted, 'intervention')})" if legend else None
    for j, seg in enumerate(np.unique(segments)):
        part = segments == seg
        ax.plot(x[part], y[part], "-", color=colour, lw=1.4, label=label if j == 0 else None)
    ax.plot(x[-1], y[-1], "^", color=colour, mec="k", ms=9, zorder=6)
    for i in drive.interventions:
        ax.plot(*i.xy, "x", color=colour, ms=11, mew=2.5, zorder=7)
        ax.plot(*i.landing_xy, ".", color=colour, ms=6, zorder=7)


def _terrain_handles(site: Site) -> list[Any]:
    """Legend patches of the site's terrain classes and lethal cells."""
    from matplotlib.patches import Patch

    terrain = [
        Patch(color=colour, label=name.replace("_", " "))
        for name, colour in zip(site.class_names, CLASS_COLOURS, strict=False)
    ]
    terrain.append(Patch(color=HAZARD_RGBA, label="lethal (trunk, rock, slope)"))
    return terrain


def _terrain_legend(ax: Any, site: Site) -> None:
    terrain = _terrain_handles(site)
    ax.legend(
        handles=terrain, loc="lower left", bbox_to_anchor=(1.01, 0.0), fontsize=8, title="terrain"
    )


__all__ = [
    "agg_pyplot",
    "as_result",
    "draw_site",
    "plot_navigation",
    "plot_scene",
    "result_label",
    "save_figure",
]
