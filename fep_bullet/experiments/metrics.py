"""Measures of a repertoire: mapping to the ring, diversity, topology."""

from __future__ import annotations

import math

import numpy as np

from controllers.kohonen import ring_distance


def mean_pairwise_iou(images: np.ndarray) -> float:
    """Mean intersection over union of the binary images (n, d) over all pairs i < j."""
    B = (np.asarray(images) > 0.5).astype(np.float64)
    n = B.shape[0]
    if n < 2:
        return float("nan")
    inter = B @ B.T
    area = B.sum(axis=1)
    union = area[:, None] + area[None, :] - inter
    iu = np.triu_indices(n, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union[iu] > 0, inter[iu] / np.maximum(union[iu], 1e-300), 1.0)
    return float(iou.mean())


def stroke_angles(paths: np.ndarray) -> np.ndarray:
    """Direction (rad) from the start to the end of each pen path (n, T + 1, 2)."""
    d = paths[:, -1, :] - paths[:, 0, :]
    return np.arctan2(d[:, 1], d[:, 0])


def direction_spread(angles: np.ndarray) -> float:
    """Mean resultant length of the directions: 1 when all go the same way, ~0 when spread."""
    return float(np.abs(np.mean(np.exp(1j * np.asarray(angles)))))


def circular_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Circular-circular correlation (Jammalamadaka & SenGupta) of two angle samples, in [-1, 1].

    Its sign says whether ``b`` turns with ``a`` (+) or against it (-).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ma = math.atan2(np.sin(a).sum(), np.cos(a).sum())
    mb = math.atan2(np.sin(b).sum(), np.cos(b).sum())
    sa, sb = np.sin(a - ma), np.sin(b - mb)
    den = math.sqrt(float((sa ** 2).sum() * (sb ** 2).sum()))
    return float((sa * sb).sum() / den) if den > 0 else float("nan")


def mean_stroke_length(paths: np.ndarray, size: int, extent: float) -> float:
    """Mean length, in canvas pixels, of pen paths (n, T + 1, 2) given in canvas metres."""
    steps = np.linalg.norm(np.diff(np.asarray(paths, dtype=float), axis=1), axis=2)
    return float(steps.sum(axis=1).mean() * size / extent)


def repertoire_metrics(winners: np.ndarray, complexity: np.ndarray, inaccuracy: np.ndarray,
                       images: np.ndarray, paths: np.ndarray) -> dict[str, float]:
    """The ``initial``/``final`` block of ``metrics.json`` (means over k)."""
    n = winners.shape[0]
    k = np.arange(n)
    angles = stroke_angles(paths)
    return {
        "mean_index_error": float(ring_distance(n)[k, winners].mean()),
        "complexity": float(np.mean(complexity)),
        "inaccuracy": float(np.mean(inaccuracy)),
        "free_energy": float(np.mean(complexity + inaccuracy)),
        "distinct_winners": int(np.unique(winners).size),
        "mean_pairwise_iou": mean_pairwise_iou(images),
        "direction_spread": direction_spread(angles),
        "topology_correlation": circular_correlation(2 * np.pi * k / n, angles),
    }
