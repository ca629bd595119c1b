"""Figures, drawn with matplotlib's Agg backend (no display) and saved atomically."""

from __future__ import annotations

import os

import numpy as np

from .io import atomic_path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> None:
    """Save a matplotlib figure as PNG atomically and close it."""
    plt = _pyplot()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def save_image(path: str | os.PathLike, image: np.ndarray, upscale: int = 4) -> None:
    """Save a canvas image (ink = dark) as a PNG, enlarged ``upscale`` times."""
    plt = _pyplot()
    img = np.kron(1.0 - np.asarray(image, dtype=float), np.ones((upscale, upscale)))
    with atomic_path(path) as tmp:
        plt.imsave(tmp, img, cmap="gray", vmin=0.0, vmax=1.0, format="png")
