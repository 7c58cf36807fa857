"""A PNG (and SVG) of one feature map's layers (the ``riskmap map`` figure)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from riskmap.report.figure import agg_pyplot, colour_bar, metre_axes, save_figure

if TYPE_CHECKING:
    from riskmap.mapping.features import Features

LAYER_UNITS: dict[str, str] = {
    "height_low": "height [m]",
    "height_mean": "height [m]",
    "height_high": "height [m]",
    "height_max": "height [m]",
    "terrain": "height [m]",
    "slope": "slope [m/m]",
    "diff": "diff [m]",
    "svd1": "linearity [-]",
    "svd2": "planarity [-]",
    "svd3": "scattering [-]",
    "roughness": "curvature change [-]",
    "unknown": "unknown [0/1]",
}
"""Colour-bar label of each layer (``riskmap.mapping.features.FEATURE_NAMES``; heights above the
vehicle's z; the shape features are eigenvalue ratios in [0, 1])."""


def plot_features(path: str | Path, features: Features, title: str = "") -> None:
    """A PNG of the 12 layers (3 x 4 panels, x right, y up, world metres), named by
    ``features.names``, each with a colour bar in its unit; an SVG beside it."""
    plt = agg_pyplot()
    x0, x1, y0, y1 = features.grid.extent
    fig, axes = plt.subplots(3, 4, figsize=(16, 11), constrained_layout=True)
    for ax, name, layer in zip(axes.ravel(), features.names, features.data, strict=True):
        im = ax.imshow(layer.T, origin="lower", extent=(x0, x1, y0, y1), cmap="viridis")
        ax.set_title(name)
        metre_axes(ax)
        colour_bar(fig, ax, im, LAYER_UNITS.get(name, name))
    if title:
        fig.suptitle(title)
    save_figure(fig, Path(path), tight=False)
