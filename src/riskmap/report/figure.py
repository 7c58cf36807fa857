"""How every report figure is saved: a PNG at ``FIGURE_DPI`` and a vector copy beside it.

``save_figure(fig, "x.png")`` writes ``x.png`` (150 dpi) and ``x.svg`` (the same figure as SVG,
for a paper), closes the figure and returns the PNG's path. ``metre_axes(ax)`` labels a map
panel's axes in metres; ``colour_bar(fig, ax, image, unit)`` adds a colour bar with its unit.
Matplotlib's Agg backend (no display needed), imported here and in the figure modules only.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

FIGURE_DPI = 150
"""Resolution of every report PNG [dots per inch]."""
VECTOR_SUFFIX = ".svg"
"""The vector copy written beside each PNG."""
COST_UNIT = "cost [-]"
"""Colour-bar label of a costmap (a cost has no physical unit)."""


def agg_pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def vector_path(png: str | Path) -> Path:
    """The vector copy's path of the PNG ``png`` (``x.png`` -> ``x.svg``)."""
    return Path(png).with_suffix(VECTOR_SUFFIX)


def save_figure(fig: Any, out: str | Path, tight: bool = True) -> Path:
    """Save ``fig`` as ``out`` (a PNG, or any format matplotlib writes from its suffix) at
    ``FIGURE_DPI`` and as SVG beside it (tight layout first unless told not to), close it and
    return ``out``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if tight:
        fig.tight_layout()
    fig.savefig(out, dpi=FIGURE_DPI)
    if out.suffix.lower() != VECTOR_SUFFIX:
        fig.savefig(vector_path(out))
    agg_pyplot().close(fig)  # a no-op for a Figure made without pyplot
    return out


def metre_axes(ax: Any, fontsize: float = 8) -> None:
    """Label a map panel's axes ``x [m]`` and ``y [m]`` (ticks in world metres, equal scale)."""
    ax.set_xlabel("x [m]", fontsize=fontsize)
    ax.set_ylabel("y [m]", fontsize=fontsize)
    ax.tick_params(labelsize=fontsize - 1)
    ax.set_aspect("equal")


def colour_bar(fig: Any, ax: Any, image: Any, unit: str, fontsize: float = 8) -> Any:
    """A colour bar of ``image`` beside ``ax``, labelled ``unit`` (e.g. ``height [m]``)."""
    bar = fig.colorbar(image, ax=ax, fraction=0.046, pad=0.02)
    bar.set_label(unit, fontsize=fontsize)
    bar.ax.tick_params(labelsize=fontsize - 1)
    return bar


def figure_html(png: str | Path, alt: str, caption: str) -> str:
    """A PNG with a caption and a link to its SVG copy."""
    png = Path(png)
    vector = vector_path(png).name
    note = f"{html.escape(caption)} " if caption else ""
    return (
        f'<figure><img src="{png.name}" alt="{html.escape(alt)}"><figcaption>{note}'
        f'(<a href="{vector}">SVG</a>)</figcaption></figure>'
    )
