"""A PNG of one feature map's layers (the ``riskmap map`` figure)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from riskmap.mapping.features import Features


def plot_features(path: str | Path, features: Features, title: str = "") -> None:
    """A PNG of the 12 layers (3 x 4 panels, x right, y up, world metres), named by
    ``features.names``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x0, x1, y0, y1 = features.grid.extent
    fig, axes = plt.subplots(3, 4, figsize=(16, 11), constrained_layout=True)
    for ax, name, layer in zip(axes.ravel(), features.names, features.data, strict=True):
        im = ax.imshow(layer.T, origin="lower", extent=(x0, x1, y0, y1), cmap="viridis")
        ax.set_title(name)
        fig.colorbar(im, ax=ax, shrink=0.8)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=80)
    plt.close(fig)
