"""Figures of navigation runs: the routes driven over the world (the paper's Fig. 5, left column).

``plot_navigation(world, results, out)`` draws the site from above (class colours, trails, lethal
hazard cells in red), the course (start = square, waypoints = yellow stars with their 4 m circles)
and, per result, the trajectory (one colour per method; a gap at every tele-operated move), its
end (triangle) and its interventions (X, with the landing marked by a small dot). Results are the
JSON dicts ``riskmap.eval.navigation.NavigationResult.to_json`` writes. Matplotlib's Agg backend.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from riskmap.report.world import CLASS_COLOURS

METHOD_COLOURS: tuple[str, ...] = ("#e41a1c", "#377eb8", "#984ea3", "#ff7f00", "#000000")
"""Trajectory colour of the 1st, 2nd, ... result."""
VIEW_MARGIN_M = 15.0
"""The view extends this far beyond the course and trajectories [m]."""


def result_label(result: dict[str, Any]) -> str:
    """``occupancy``, ``oracle`` or ``IRL <model> CVaR <nu>``."""
    method = str(result["method"])
    if method in ("occupancy", "oracle"):
        return method
    model = result.get("settings", {}).get("model", method)
    return f"IRL {model} CVaR {float(result['nu']):g}"


def plot_navigation(
    world: Any, results: Sequence[dict[str, Any]], out: str | Path, title: str | None = None
) -> Path:
    """Draw ``results`` (same course) over ``world`` into the PNG ``out``; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Circle

    from riskmap.eval.course import hazard_map

    if not results:
        raise ValueError("plot_navigation needs at least one result")
    course = results[0]["course"]
    waypoints = np.asarray(course["waypoints"], dtype=np.float64)  # [W, 2]
    start = np.asarray(course["start"], dtype=np.float64)
    rows = [np.asarray(r["trajectory"]["rows"], dtype=np.float64) for r in results]
    xy = np.vstack([waypoints, start[None], *[r[:, 1:3] for r in rows if len(r)]])
    lo, hi = xy.min(axis=0) - VIEW_MARGIN_M, xy.max(axis=0) + VIEW_MARGIN_M
    x0, x1, y0, y1 = world.extent

    fig, ax = plt.subplots(figsize=(9, 9), dpi=120)
    extent = (x0, x1, y0, y1)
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
    overlay[hazards.T] = (0.85, 0.0, 0.0, 1.0)
    ax.imshow(overlay, origin="lower", extent=extent, interpolation="nearest")
    reach = float(results[0].get("settings", {}).get("safety", {}).get("reach_m", 4.0))
    for w in waypoints:
        ax.add_patch(Circle(tuple(w), reach, fill=False, ec="#d4a800", lw=0.8))
    ax.plot(*waypoints.T, "*", color="#ffd700", mec="k", mew=0.5, ms=14, label="waypoint", zorder=5)
    for i, w in enumerate(waypoints):
        ax.annotate(str(i), tuple(w), xytext=(5, 5), textcoords="offset points", fontsize=7)
    ax.plot(*start, "s", color="w", mec="k", ms=9, label="start", zorder=6)
    for k, (result, r) in enumerate(zip(results, rows, strict=True)):
        colour = METHOD_COLOURS[k % len(METHOD_COLOURS)]
        n = sum(1 for i in result["interventions"] if i["counted"])
        label = f"{result_label(result)} ({n} interventions)"
        for j, seg in enumerate(np.unique(r[:, 6])):
            part = r[r[:, 6] == seg]
            ax.plot(
                part[:, 1], part[:, 2], "-", color=colour, lw=1.4, label=label if j == 0 else None
            )
        ax.plot(r[-1, 1], r[-1, 2], "^", color=colour, mec="k", ms=9, zorder=6)
        for i in result["interventions"]:
            ax.plot(*i["xy"], "x", color=colour, ms=11, mew=2.5, zorder=7)
            ax.plot(*i["landing_xy"], ".", color=colour, ms=6, zorder=7)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"course in world {course['world_seed']}")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    out = Path(out)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
