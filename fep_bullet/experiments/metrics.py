"""Measures of a repertoire: mapping to the ring, diversity, topology."""

from __future__ import annotations

import numpy as np

from controllers.kohonen import ring_distance


def chance_index_error(n: int) -> float:
    """Mean index error of winners drawn at random: the mean ring distance from a neuron (2.5 for n = 10)."""
    return float(ring_distance(n)[0].mean())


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
    iou = np.where(union[iu] > 0, inter[iu] / np.maximum(union[iu], 1e-300), 1.0)  # two blank images: IoU 1
    return float(iou.mean())


def stroke_angles(paths: np.ndarray) -> np.ndarray:
    """Direction (rad) from the start to the end of each pen path (n, T + 1, 2)."""
    d = paths[:, -1, :] - paths[:, 0, :]
    return np.arctan2(d[:, 1], d[:, 0])


def direction_spread(angles: np.ndarray) -> float:
    """Mean resultant length of the directions: 1 when all go the same way, ~0 when spread."""
    return float(np.abs(np.mean(np.exp(1j * np.asarray(angles)))))


def _turning(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean resultant lengths of ``theta_k - 2 pi k / n`` and ``theta_k + 2 pi k / n`` over the last axis."""
    phase = 2 * np.pi * np.arange(theta.shape[-1]) / theta.shape[-1]
    return (np.abs(np.mean(np.exp(1j * (theta - phase)), axis=-1)),
            np.abs(np.mean(np.exp(1j * (theta + phase)), axis=-1)))


def ring_alignment(angles: np.ndarray) -> tuple[float, int]:
    """How well stroke direction follows ring position: ``(R, s)``.

    ``R`` is the mean resultant length of ``theta_k - s * 2 pi k / n`` over the ``n`` primitives, for the
    better turning direction ``s = +1`` (with k; ties) or ``-1``.  A perfect ring scores 1 at any offset;
    directions unrelated to k score about ``1.29 sqrt(pi / (4 n))``, the larger of two Rayleigh lengths."""
    plus, minus = _turning(np.asarray(angles, dtype=float).reshape(-1))
    return (float(plus), 1) if plus >= minus else (float(minus), -1)


def ring_alignment_test(angles: np.ndarray, rng: np.random.Generator, permutations: int = 999) -> dict[str, float]:
    """:func:`ring_alignment` with a permutation p-value (the R3 test): ``alignment`` (R), ``direction`` (s),
    ``p_value`` and ``null_mean`` (the chance level).

    Each of ``permutations`` shuffles of the ring positions is scored like the data, the better direction
    included; ``p = (1 + #{R_perm >= R}) / (1 + permutations)``."""
    theta = np.asarray(angles, dtype=float).reshape(-1)
    R, s = ring_alignment(theta)
    null = np.maximum(*_turning(np.stack([theta[rng.permutation(theta.size)] for _ in range(permutations)])))
    p = (1 + int(np.sum(null >= R - 1e-12))) / (1 + permutations)
    return {"alignment": R, "direction": s, "p_value": float(p), "null_mean": float(null.mean())}


def mean_stroke_length(paths: np.ndarray, size: int, extent: float) -> float:
    """Mean length, in canvas pixels, of pen paths (n, T + 1, 2) given in canvas metres."""
    steps = np.linalg.norm(np.diff(np.asarray(paths, dtype=float), axis=1), axis=2)
    return float(steps.sum(axis=1).mean() * size / extent)


def repertoire_metrics(winners: np.ndarray, complexity: np.ndarray, inaccuracy: np.ndarray,
                       images: np.ndarray, paths: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
    """The ``initial``/``final`` block of ``metrics.json`` (means over k; ``rng``: the R3 permutations)."""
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
    } | {f"topology_{key}": v for key, v in ring_alignment_test(angles, rng).items()}
