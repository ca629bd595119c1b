"""One-dimensional cyclic Kohonen map (self-organising map) over flattened images.

Section II-A-2 of Annabi, Pitti & Quoy (2020).  The winner is the filter
closest to the observation in squared Euclidean distance (eq 4).  Learning
uses the standard Kohonen rule::

    W_i <- W_i + lr * N(i, i_w) * (o - W_i),   N(i, i_w) = exp(-d(i, i_w)^2 / width_sq)

with ``d`` the cyclic distance on the ring.  The rule printed as eq (5) of the
paper, ``W <- (1 - lr) W + lr N(i_w) * o``, shrinks every filter at every step
whatever its distance to the winner; it is not used (see the project's
paper notes, item 3).

Images are flattened to ``d`` pixels with values in [0, 1].
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from controllers.errors import ParameterError
from controllers.kernels import kohonen_move

__all__ = ["UPDATE_SKIP_BELOW", "ring_distance", "KohonenRing"]

#: Rows whose update coefficient ``lr * N(i, i_w)`` is below this value are
#: left untouched by :meth:`KohonenRing.update`.  For ``o`` and ``W`` in [0, 1]
#: the skipped change is then below 1e-16 in absolute value per update.
UPDATE_SKIP_BELOW: float = 1e-16


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


@lru_cache(maxsize=64)
def _ring_distance_cached(n: int) -> np.ndarray:
    i = np.arange(n)
    diff = np.abs(i[:, None] - i[None, :])
    dist = np.minimum(diff, n - diff).astype(np.int64)
    dist.flags.writeable = False
    return dist


@lru_cache(maxsize=64)
def _ring_distance_sq_cached(n: int) -> np.ndarray:
    dist_sq = _ring_distance_cached(n).astype(np.float64) ** 2
    dist_sq.flags.writeable = False
    return dist_sq


def ring_distance(n: int) -> np.ndarray:
    """Cyclic distances between the ``n`` neurons of a ring.

    Parameters
    ----------
    n : int
        Number of neurons (>= 1).

    Returns
    -------
    np.ndarray, shape (n, n), int64, read-only
        ``D[i, j] = min(|i - j|, n - |i - j|)``, in neurons.  Cached per ``n``.

    Raises
    ------
    ParameterError
        If ``n`` < 1.
    """
    if not _is_int(n) or n < 1:
        raise ParameterError(f"kohonen.n must be an integer >= 1, got {n!r}.")
    return _ring_distance_cached(int(n))


class KohonenRing:
    """A ring of ``n`` filters over images of ``d`` pixels.

    Parameters
    ----------
    filters : array_like, shape (n, d)
        Initial filters, one per row; copied to float64.

    Raises
    ------
    ParameterError
        If ``filters`` is not a non-empty 2-D array of finite values.

    Notes
    -----
    The half squared norms ``0.5 * ||W_i||^2`` are cached so that a winner is
    one matrix-vector product away; :meth:`update` refreshes the rows it
    changes.  The filters are exposed read-only so the cache cannot go stale.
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
        self._dist_sq = _ring_distance_sq_cached(n)

    @classmethod
    def restore(cls, filters: np.ndarray, half_sq: np.ndarray) -> KohonenRing:
        """Ring rebuilt from a checkpoint: filters and their cached half squared norms.

        Restoring the cache as saved (rather than recomputing it) keeps a resumed
        run bit-identical to an uninterrupted one.
        """
        ring = cls(filters)
        half_sq = np.asarray(half_sq, dtype=np.float64)
        if half_sq.shape != (ring.n,):
            raise ParameterError(f"kohonen.half_sq must have shape ({ring.n},), got {half_sq.shape}.")
        ring._half_sq[...] = half_sq
        return ring

    @property
    def half_sq(self) -> np.ndarray:
        """Cached ``0.5 * ||W_i||^2`` (read-only view), for checkpoints."""
        v = self._half_sq.view()
        v.flags.writeable = False
        return v

    @classmethod
    def random(
        cls, n: int, d: int, rng: np.random.Generator, low: float = 0.0, high: float = 0.1
    ) -> KohonenRing:
        """Ring with filters drawn uniformly in [low, high).

        The paper only says "random initialisation"; small values (default
        U(0, 0.1)) suit mostly-blank binary images.

        Parameters
        ----------
        n : int
            Number of filters (>= 1).
        d : int
            Number of pixels per image (>= 1).
        rng : np.random.Generator
            Source of the draw: ``rng.uniform(low, high, size=(n, d))``.
        low, high : float
            Bounds of the uniform law, ``low <= high``, pixel intensity units.

        Returns
        -------
        KohonenRing
        """
        if not _is_int(n) or n < 1:
            raise ParameterError(f"kohonen.n must be an integer >= 1, got {n!r}.")
        if not _is_int(d) or d < 1:
            raise ParameterError(f"kohonen.d must be an integer >= 1, got {d!r}.")
        if not (math.isfinite(low) and math.isfinite(high)) or high < low:
            raise ParameterError(f"kohonen.high must be finite and >= low={low!r}, got {high!r}.")
        if not isinstance(rng, np.random.Generator):
            raise ParameterError(f"kohonen.rng must be a numpy.random.Generator, got {type(rng).__name__}.")
        return cls(rng.uniform(low, high, size=(int(n), int(d))))

    @property
    def filters(self) -> np.ndarray:
        """The filters, shape (n, d), float64, a read-only view (copy it to keep a snapshot)."""
        view = self._W.view()
        view.flags.writeable = False
        return view

    @property
    def n(self) -> int:
        """Number of filters (neurons on the ring)."""
        return self._W.shape[0]

    @property
    def d(self) -> int:
        """Number of pixels per filter."""
        return self._W.shape[1]

    def __repr__(self) -> str:
        return f"KohonenRing(n={self.n}, d={self.d})"

    def winner(self, o: np.ndarray) -> int:
        """Index of the filter closest to one image (paper eq 4).

        Parameters
        ----------
        o : np.ndarray, shape (d,)
            Flattened image.

        Returns
        -------
        int
            ``argmin_i ||W_i - o||^2``; ties go to the lowest index.

        Notes
        -----
        Computed as ``argmin_i (0.5 ||W_i||^2 - W_i . o)``, which drops the
        constant ``0.5 ||o||^2``.  Exact ties (e.g. identical filters) resolve
        to the lowest index; two filters whose distances differ by less than
        rounding (~1e-12 relative) may be ranked either way.
        """
        o = np.asarray(o, dtype=np.float64)
        if o.shape != (self._W.shape[1],):
            raise ParameterError(f"kohonen.o must have shape ({self._W.shape[1]},), got {o.shape}.")
        s = self._scores
        np.dot(self._W, o, out=s)
        np.subtract(self._half_sq, s, out=s)
        return int(s.argmin())

    def winners(self, O: np.ndarray) -> np.ndarray:
        """Winners of a batch of images.

        Parameters
        ----------
        O : np.ndarray, shape (B, d)
            Flattened images, one per row.

        Returns
        -------
        np.ndarray, shape (B,), int64
            Winner index of each image, as :meth:`winner`.
        """
        O = np.asarray(O, dtype=np.float64)
        if O.ndim != 2 or O.shape[1] != self._W.shape[1]:
            raise ParameterError(f"kohonen.O must have shape (B, {self._W.shape[1]}), got {O.shape}.")
        scores = O @ self._W.T
        np.subtract(self._half_sq, scores, out=scores)
        return scores.argmin(axis=1)

    def _check_index(self, i_w: int) -> int:
        if not _is_int(i_w) or not 0 <= i_w < self._W.shape[0]:
            raise ParameterError(f"kohonen.i_w must be an integer in [0, {self._W.shape[0]}), got {i_w!r}.")
        return int(i_w)

    @staticmethod
    def _check_width_sq(width_sq: float) -> float:
        if not (width_sq >= 0.0 and math.isfinite(width_sq)):
            raise ParameterError(f"kohonen.width_sq must be a finite number >= 0, got {width_sq!r}.")
        return float(width_sq)

    def neighbourhood(self, i_w: int, width_sq: float) -> np.ndarray:
        """Neighbourhood function around the winner.

        Parameters
        ----------
        i_w : int
            Winner index, in [0, n).
        width_sq : float
            Squared width ``sigma_k^2``, in neurons^2 (>= 0).

        Returns
        -------
        np.ndarray, shape (n,), float64
            ``N(i) = exp(-d(i, i_w)^2 / width_sq)`` with ``d`` the ring
            distance; a one-hot vector at ``i_w`` when ``width_sq == 0``.
        """
        i_w = self._check_index(i_w)
        width_sq = self._check_width_sq(width_sq)
        if width_sq == 0.0:
            N = np.zeros(self._W.shape[0])
            N[i_w] = 1.0
            return N
        N = self._dist_sq[i_w] / (-width_sq)
        return np.exp(N, out=N)

    def update(self, o: np.ndarray, i_w: int, width_sq: float, lr: float) -> np.ndarray:
        """Move the filters towards an image, in place (standard Kohonen rule).

        ``W_i += lr * N(i, i_w) * (o - W_i)`` for every ``i``.

        Parameters
        ----------
        o : np.ndarray, shape (d,)
            Flattened image, values in [0, 1].
        i_w : int
            Winner index, in [0, n) (usually ``winner(o)``).
        width_sq : float
            Squared neighbourhood width, in neurons^2 (>= 0; 0 updates the
            winner only).
        lr : float
            Learning rate ``lambda_k``, in [0, 1].

        Returns
        -------
        np.ndarray, shape (m,), int64
            Indices of the rows that were changed (empty when ``lr == 0``),
            e.g. to refresh a cached likelihood model.

        Raises
        ------
        ParameterError
            If ``lr`` is outside [0, 1], ``width_sq`` < 0, ``i_w`` is out of
            range or ``o`` has the wrong shape.

        Notes
        -----
        Rows whose coefficient ``lr * N(i, i_w)`` is below
        :data:`UPDATE_SKIP_BELOW` are skipped; with a narrow neighbourhood this
        restricts the work to a few rows around the winner.  The changed rows
        always form one arc of the ring, updated through at most two slices.
        The rows are moved by ``controllers.kernels.kohonen_move`` (compiled
        with numba when installed, bit-identical to numpy otherwise).
        """
        if not (0.0 <= lr <= 1.0):
            raise ParameterError(f"kohonen.lr must be in [0, 1], got {lr!r}.")
        i_w = self._check_index(i_w)
        width_sq = self._check_width_sq(width_sq)
        W = self._W
        n, d = W.shape
        o = np.asarray(o, dtype=np.float64)
        if o.shape != (d,):
            raise ParameterError(f"kohonen.o must have shape ({d},), got {o.shape}.")
        if lr == 0.0:
            return np.empty(0, dtype=np.int64)
        coef = self.neighbourhood(i_w, width_sq)
        coef *= lr
        # Radius of the arc of rows whose coefficient reaches the threshold:
        # N decreases with the ring distance, so the kept rows are contiguous.
        kept = self._dist_sq[i_w][coef >= UPDATE_SKIP_BELOW]
        radius = int(round(math.sqrt(kept.max()))) if kept.size else 0
        if 2 * radius + 1 >= n:
            segments = [(0, n)]
        else:
            start, stop = i_w - radius, i_w + radius + 1
            if start < 0:
                segments = [(0, stop), (start + n, n)]
            elif stop > n:
                segments = [(start, n), (0, stop - n)]
            else:
                segments = [(start, stop)]
        buf = self._buf
        if not o.flags.c_contiguous:
            o = np.ascontiguousarray(o)
        for a, b in segments:
            kohonen_move(W, o, coef, a, b, buf)
            rows = W[a:b]
            # Row-wise dot products as a batched matmul (faster than einsum here).
            sq = np.matmul(rows[:, None, :], rows[:, :, None])
            np.multiply(sq[:, 0, 0], 0.5, out=self._half_sq[a:b])
        return np.concatenate([np.arange(a, b) for a, b in segments])
