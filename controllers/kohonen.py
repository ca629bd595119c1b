"""One-dimensional cyclic Kohonen map (section II-A-2 of the paper) over flattened images.

The winner is the filter closest to the image in squared Euclidean distance
(eq 4).  Learning uses the standard Kohonen rule::

    W_i <- W_i + lr N(i, i_w) (o - W_i),   N(i, i_w) = exp(-d(i, i_w)^2 / width_sq)

with ``d`` the cyclic ring distance in neurons, not eq 5 as printed, which
shrinks every filter at every step (docs/FAITHFULNESS.md row 3).

Preconditions (checked once, in :class:`KohonenConfig` and at the ring's
construction): images of ``d`` pixels in [0, 1], ``0 <= i_w < n``,
``width_sq >= 0`` in neurons^2, ``0 <= lr <= 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from controllers import schedules
from controllers.errors import ParameterError, check_interval, check_number
from controllers.kernels import kohonen_move

__all__ = ["UPDATE_SKIP_BELOW", "KohonenConfig", "ring_distance", "KohonenRing"]

#: Rows whose coefficient ``lr N(i, i_w)`` is below this are left untouched by
#: :meth:`KohonenRing.update` (a change below 1e-16 per pixel for o, W in [0, 1]).
UPDATE_SKIP_BELOW: float = 1e-16


@dataclass(frozen=True)
class KohonenConfig:
    """The Kohonen ring and its schedules (docs/FAITHFULNESS.md rows 3, 4 and 9).

    ``learning_rate``: lambda_k (paper: 0.01), until the fraction ``freeze_at`` of E (notebook:
    0.7); the width is ``width_start * n * exp(-width_decay * e/E)`` neurons (notebook: 10 of 50 at
    the start); filters start uniform in [init_low, init_high] (paper: "random initialisation").
    """

    learning_rate: float = 0.01
    freeze_at: float = 0.7
    width_start: float = 0.2
    width_decay: float = 6.0
    init_low: float = 0.0
    init_high: float = 0.1

    def __post_init__(self) -> None:
        check_interval("kohonen.learning_rate", self.learning_rate, 0.0, 1.0)
        check_interval("kohonen.freeze_at", self.freeze_at, 0.0, 1.0)
        check_number("kohonen.width_start", self.width_start, strict=True)
        check_number("kohonen.width_decay", self.width_decay, strict=False)
        if not (isinstance(self.init_low, (int, float)) and isinstance(self.init_high, (int, float))
                and 0.0 <= self.init_low <= self.init_high <= 1.0):
            raise ParameterError(f"kohonen.init_low/init_high must satisfy 0 <= low <= high <= 1, "
                                 f"got {self.init_low!r}, {self.init_high!r}.")

    def width(self, f: float, n: int) -> float:
        """Neighbourhood width (neurons) at training fraction ``f``."""
        return schedules.kohonen_width(f, n, start_fraction=self.width_start, decay=self.width_decay)

    def rate(self, f: float) -> float:
        """Kohonen learning rate at training fraction ``f``."""
        return schedules.kohonen_learning_rate(f, lr=self.learning_rate, freeze_at=self.freeze_at)


@lru_cache(maxsize=64)
def ring_distance(n: int) -> np.ndarray:
    """``D[i, j] = min(|i - j|, n - |i - j|)`` between the ``n`` neurons, shape (n, n), int64, read-only."""
    i = np.arange(n)
    diff = np.abs(i[:, None] - i[None, :])
    dist = np.minimum(diff, n - diff).astype(np.int64)
    dist.flags.writeable = False
    return dist


class KohonenRing:
    """A ring of ``n`` filters (rows of ``filters``, shape (n, d), copied to float64) over images of ``d`` pixels.

    The half squared norms ``0.5 ||W_i||^2`` are cached, so a winner is one
    matrix-vector product; :meth:`update` refreshes the rows it changes.  The
    filters are exposed read-only so the cache cannot go stale.
    """

    __slots__ = ("_W", "_half_sq", "_scores", "_buf", "_dist_sq")

    def __init__(self, filters: np.ndarray) -> None:
        W = np.array(filters, dtype=np.float64, copy=True)
        if W.ndim != 2 or W.shape[0] < 1 or W.shape[1] < 1:
            raise ParameterError(f"kohonen.filters must have shape (n, d) with n, d >= 1, got {W.shape}.")
        if not np.isfinite(W).all():
            raise ParameterError("kohonen.filters must be finite, got a NaN or infinite value.")
        n, d = W.shape
        self._W = W
        self._half_sq = 0.5 * np.matmul(W[:, None, :], W[:, :, None])[:, 0, 0]
        self._scores = np.empty(n)
        self._buf = np.empty((n, d))
        self._dist_sq = ring_distance(n).astype(np.float64) ** 2

    @classmethod
    def restore(cls, filters: np.ndarray, half_sq: np.ndarray) -> KohonenRing:
        """Ring from a checkpoint: restoring the cached norms as saved keeps a resumed run bit-identical."""
        ring = cls(filters)
        ring._half_sq[...] = half_sq
        return ring

    @classmethod
    def random(cls, n: int, d: int, rng: np.random.Generator, low: float = 0.0, high: float = 0.1) -> KohonenRing:
        """Filters ``rng.uniform(low, high, size=(n, d))``; the paper says only "random initialisation"."""
        return cls(rng.uniform(low, high, size=(int(n), int(d))))

    @property
    def half_sq(self) -> np.ndarray:
        """Cached ``0.5 ||W_i||^2``, shape (n,), read-only view (for checkpoints)."""
        v = self._half_sq.view()
        v.flags.writeable = False
        return v

    @property
    def filters(self) -> np.ndarray:
        """The filters, shape (n, d), float64, a read-only view (copy it to keep a snapshot)."""
        view = self._W.view()
        view.flags.writeable = False
        return view

    @property
    def n(self) -> int:
        return self._W.shape[0]

    @property
    def d(self) -> int:
        return self._W.shape[1]

    def winner(self, o: np.ndarray) -> int:
        """``argmin_i ||W_i - o||^2`` for one image (d,) (eq 4), as ``argmin (0.5 ||W_i||^2 - W_i . o)``.

        Exact ties go to the lowest index; distances closer than rounding
        (~1e-12 relative) may be ranked either way.
        """
        s = self._scores
        np.dot(self._W, o, out=s)
        np.subtract(self._half_sq, s, out=s)
        return int(s.argmin())

    def winners(self, O: np.ndarray) -> np.ndarray:
        """Winner of each image of ``O`` (B, d), as :meth:`winner`; shape (B,), int64."""
        scores = O @ self._W.T
        np.subtract(self._half_sq, scores, out=scores)
        return scores.argmin(axis=1)

    def neighbourhood(self, i_w: int, width_sq: float) -> np.ndarray:
        """``N(i) = exp(-d(i, i_w)^2 / width_sq)``, shape (n,); one-hot at ``i_w`` when ``width_sq == 0``."""
        if width_sq == 0.0:
            N = np.zeros(self._W.shape[0])
            N[i_w] = 1.0
            return N
        N = self._dist_sq[i_w] / (-width_sq)
        return np.exp(N, out=N)

    def update(self, o: np.ndarray, i_w: int, width_sq: float, lr: float) -> np.ndarray:
        """Move the filters towards image ``o`` (d,) in place: ``W_i += lr N(i, i_w) (o - W_i)``.

        Returns the indices (int64) of the rows changed (empty when ``lr == 0``), e.g. to mark cached
        likelihood rows stale.  Rows whose coefficient is below :data:`UPDATE_SKIP_BELOW` are skipped, so the
        changed rows form one arc of the ring, moved through at most two slices by
        ``controllers.kernels.kohonen_move`` (numba or its bit-identical numpy twin).
        """
        W = self._W
        n = W.shape[0]
        if lr == 0.0:
            return np.empty(0, dtype=np.int64)
        coef = self.neighbourhood(i_w, width_sq)
        coef *= lr
        # N decreases with the ring distance, so the kept rows are contiguous.
        kept = self._dist_sq[i_w][coef >= UPDATE_SKIP_BELOW]
        radius = int(round(math.sqrt(kept.max()))) if kept.size else 0
        start, stop = i_w - radius, i_w + radius + 1
        if 2 * radius + 1 >= n:
            segments = [(0, n)]
        elif start < 0:
            segments = [(0, stop), (start + n, n)]
        elif stop > n:
            segments = [(start, n), (0, stop - n)]
        else:
            segments = [(start, stop)]
        o = np.ascontiguousarray(o, dtype=np.float64)
        for a, b in segments:
            kohonen_move(W, o, coef, a, b, self._buf)
            rows = W[a:b]
            sq = np.matmul(rows[:, None, :], rows[:, :, None])  # row-wise dot products, faster than einsum
            np.multiply(sq[:, 0, 0], 0.5, out=self._half_sq[a:b])
        return np.concatenate([np.arange(a, b) for a, b in segments])
