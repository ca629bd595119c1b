"""The paper's figures, rebuilt from a run's data."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..plots import _pyplot, save_figure


def plot_training_curves(learner, path: Path, bins: int = 100) -> None:
    """Paper's fig. 5: inaccuracy and complexity against the iteration, with 95% bands.

    Each point is the mean over a bin of consecutive iterations (each iteration
    trains one primitive, so a bin of E/100 iterations averages over primitives).
    The search std and Kohonen width are drawn on twin axes.
    """
    from .learn import binned

    plt = _pyplot()
    h = learner.history
    E = learner.e
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, series, label, colour in ((axes[0], h.inaccuracy[:E], "inaccuracy (nats)", "tab:blue"),
                                      (axes[1], h.complexity[:E], "complexity (nats)", "tab:red")):
        c, m, w = binned(series, bins)
        ax.plot(c, m, color=colour, lw=1.5)
        ax.fill_between(c, m - w, m + w, color=colour, alpha=0.25, lw=0)
        ax.set_xlabel("iteration e")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        tw = ax.twinx()
        tw.plot(np.arange(E), h.sigma[:E], color="0.4", lw=0.8, ls="--", label="search std σ")
        tw.plot(np.arange(E), h.sigma_k[:E] / learner.search.primitives, color="0.6", lw=0.8, ls=":",
                label="Kohonen width / n")
        tw.set_ylabel("schedules")
        tw.legend(loc="upper right", fontsize=7)
    fe = learner.fe
    fig.suptitle(f"Training curves: n = {learner.search.primitives}, E = {learner.search.iterations}, "
                 f"β = {fe.beta:g}, inaccuracy = {fe.inaccuracy}, {learner.search.pairs} pair(s)", fontsize=10)
    save_figure(fig, path)


def plot_primitives(detail: dict[str, np.ndarray], filters: np.ndarray, size: int, final: dict[str, Any],
                    path: Path) -> None:
    """Paper's fig. 7: each primitive's drawing (blue) over its Kohonen filter k (red)."""
    from .learn import chance_index_error

    plt = _pyplot()
    images = detail["images"]
    winners = detail["winners"]
    paths = detail["paths"]
    n = images.shape[0]
    cols = min(10, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(1.3 * cols, 1.45 * rows + 0.9), squeeze=False)
    # Every panel shows the same square window: the pixels inked by any primitive or held by any
    # filter, with a margin (strokes of 1 s cover a small part of the canvas).
    norm = filters / np.maximum(filters.max(axis=1, keepdims=True), 1e-12)
    used = ((images > 0.5) | (norm > 0.1)).any(axis=0).reshape(size, size)
    rs, cs = np.nonzero(used) if used.any() else (np.array([0, size - 1]), np.array([0, size - 1]))
    half = max(rs.max() - rs.min(), cs.max() - cs.min()) / 2 + 3
    r_mid, c_mid = (rs.max() + rs.min()) / 2, (cs.max() + cs.min()) / 2
    half = min(half, size / 2)
    r_mid = min(max(r_mid, half - 0.5), size - 0.5 - half)
    c_mid = min(max(c_mid, half - 0.5), size - 0.5 - half)
    for k in range(rows * cols):
        ax = axes[k // cols, k % cols]
        ax.set_xticks([])
        ax.set_yticks([])
        if k >= n:
            ax.axis("off")
            continue
        f = filters[k].reshape(size, size)
        f = f / max(f.max(), 1e-12)
        rgb = np.ones((size, size, 3))
        rgb[..., 1] -= 0.8 * f
        rgb[..., 2] -= 0.8 * f
        ink = images[k].reshape(size, size) > 0.5
        rgb[ink] = (0.1, 0.2, 0.95)
        ax.imshow(rgb, interpolation="nearest")
        ax.set_xlim(c_mid - half, c_mid + half)
        ax.set_ylim(r_mid + half, r_mid - half)
        d = paths[k, -1] - paths[k, 0]
        ang = np.degrees(np.arctan2(d[1], d[0]))
        colour = "black" if winners[k] == k else "darkorange"
        ax.set_title(f"primitive {k}: filter {winners[k]}\nstroke {ang:+.0f}°", fontsize=6, color=colour)
    fig.suptitle(f"{final['distinct_winners']}/{n} filters won a primitive, mean index error "
                 f"{final['mean_index_error']:.2f} (chance {chance_index_error(n):.1f})\n"
                 f"Panel k: primitive k's drawing (blue) over Kohonen filter k (red); its title names the filter "
                 f"the drawing matches best (orange when not k).\nShown: {2 * half:.0f} of the canvas's {size} px. "
                 f"Stroke direction against ring position: R = {final['topology_alignment']:.2f} "
                 f"(s = {final['topology_direction']:+d}, permutation p = {final['topology_p_value']:.3g})",
                 fontsize=7)
    save_figure(fig, path)
