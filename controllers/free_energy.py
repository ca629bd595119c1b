"""Free energy of a primitive's observation (section II-A-3 of the paper); logs in nats.

Generative model for primitive ``k`` on a ring of ``n`` states:

* prior ``p(s_i) ∝ exp(-beta * dist(k, i))`` (eq 6), with ``dist`` the cyclic
  ring distance by default (paper notes, item 5) or ``|k - i|``;
* likelihood ``p(o | s_i) = prod_l w_il^o_l (1 - w_il)^(1 - o_l)`` (eq 7), the
  Kohonen filters clipped into ``[eps, 1 - eps]`` (notes, item 6);
* posterior ``q(s)`` one-hot at the Kohonen winner ``i_w``.

Then ``F1 = KL(q || p) - E_q[log p(o | s)]`` (eqs 8-10): the *complexity*
``-log p(s_{i_w})`` plus an *inaccuracy*.  As printed (eq 10) the inaccuracy
is ``-log p(o | s_{i_w})`` (``"winner"``); the authors' notebook scores
``-log p(o | s_k)`` under the goal's filter (``"goal"``, the default here;
notes, item 7).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from controllers.errors import ParameterError
from controllers.kohonen import ring_distance

__all__ = [
    "DEFAULT_EPS",
    "INACCURACIES",
    "ring_prior",
    "log_ring_prior",
    "clip_filters",
    "bernoulli_log_likelihood",
    "BernoulliModel",
    "complexity",
    "inaccuracy_winner",
    "inaccuracy_goal",
    "free_energy",
    "log_likelihood_row",
    "row_terms",
]

#: Default clipping margin of the filters (the authors' notebook value).
DEFAULT_EPS: float = 5e-4

#: The inaccuracy forms understood by :func:`free_energy`.
INACCURACIES: frozenset[str] = frozenset({"goal", "winner"})


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


@lru_cache(maxsize=64)
def _linear_distance(n: int) -> np.ndarray:
    i = np.arange(n)
    dist = np.abs(i[:, None] - i[None, :])
    dist.flags.writeable = False
    return dist


def _distances_from(k: int, n: int, cyclic: bool) -> np.ndarray:
    """Row ``k`` of the ring (cyclic) or line distances, shape (n,), int64."""
    if not _is_int(n) or n < 1:
        raise ParameterError(f"free_energy.n must be an integer >= 1, got {n!r}.")
    if not _is_int(k) or not 0 <= k < n:
        raise ParameterError(f"free_energy.k must be an integer in [0, {n}), got {k!r}.")
    return (ring_distance(n) if cyclic else _linear_distance(int(n)))[k]


def _check_beta(beta: float) -> float:
    if not (beta >= 0.0 and math.isfinite(beta)):
        raise ParameterError(f"free_energy.beta must be a finite number >= 0, got {beta!r}.")
    return float(beta)


@lru_cache(maxsize=1024)
def _log_normaliser_cached(k: int, n: int, beta: float, cyclic: bool) -> float:
    dist = (ring_distance(n) if cyclic else _linear_distance(n))[k]
    terms = np.exp(-beta * dist)
    terms[k] = 0.0  # sum the j != k terms alone, so tiny ones are not lost against 1
    return math.log1p(float(terms.sum()))


def _log_normaliser(k: int, n: int, beta: float, cyclic: bool) -> tuple[np.ndarray, float]:
    """Distances from ``k`` and ``log sum_j exp(-beta dist(k, j))``.

    The largest exponent is 0 (at ``j = k``), so the sum is
    ``1 + sum_{j != k} exp(-beta dist)`` and its log is taken with ``log1p``:
    no overflow, and no loss when the other terms are tiny.  Cached per
    ``(k, n, beta, cyclic)``; on the ring it does not depend on ``k``.
    """
    dist = _distances_from(k, n, cyclic)
    beta = _check_beta(beta)
    cyclic = bool(cyclic)
    return dist, _log_normaliser_cached(0 if cyclic else int(k), int(n), beta, cyclic)


def log_ring_prior(k: int, n: int, beta: float, cyclic: bool = True) -> np.ndarray:
    """Log prior over the ``n`` states around the goal ``k`` (eq 6), in nats.

    Parameters
    ----------
    k : int
        Goal state (primitive index), in [0, n).
    n : int
        Number of states (>= 1).
    beta : float
        Inverse temperature (>= 0; 0 gives the uniform prior), per neuron.
    cyclic : bool
        Ring distance ``min(|k - i|, n - |k - i|)`` if True (default),
        ``|k - i|`` as printed in the paper if False.

    Returns
    -------
    np.ndarray, shape (n,), float64
        ``log p(s_i) = -beta * dist(k, i) - log sum_j exp(-beta * dist(k, j))``.
    """
    dist, lse = _log_normaliser(k, n, beta, cyclic)
    return -float(beta) * dist - lse


def ring_prior(k: int, n: int, beta: float, cyclic: bool = True) -> np.ndarray:
    """Prior probabilities ``p(s_i) ∝ exp(-beta * dist(k, i))`` (eq 6).

    Parameters are those of :func:`log_ring_prior`.

    Returns
    -------
    np.ndarray, shape (n,), float64
        Probabilities summing to 1, largest at ``k``.
    """
    return np.exp(log_ring_prior(k, n, beta, cyclic))


def _check_eps(eps: float) -> float:
    if not (0.0 < eps < 0.5):
        raise ParameterError(f"free_energy.eps must be in (0, 0.5), got {eps!r}.")
    return float(eps)


def clip_filters(filters: np.ndarray, eps: float = DEFAULT_EPS) -> np.ndarray:
    """Copy of the filters clipped into ``[eps, 1 - eps]``, so no log is -inf.

    Parameters
    ----------
    filters : array_like, shape (n, d) or (d,)
        Pixel probabilities.
    eps : float
        Margin, in (0, 0.5).

    Returns
    -------
    np.ndarray, same shape, float64
    """
    eps = _check_eps(eps)
    return np.clip(np.asarray(filters, dtype=np.float64), eps, 1.0 - eps)


class BernoulliModel:
    """Cached per-pixel Bernoulli likelihoods of a set of filters (eq 7).

    ``log p(o | s_i) = sum_l o_l log w_il + (1 - o_l) log(1 - w_il)
                     = o . (log w_i - log(1 - w_i)) + sum_l log(1 - w_il)``

    so a likelihood is one matrix(-vector) product with the cached log-odds.

    Parameters
    ----------
    filters : array_like, shape (n, d)
        Pixel probabilities (e.g. Kohonen filters); copied, and clipped into
        ``[eps, 1 - eps]`` when used.
    eps : float
        Clipping margin, in (0, 0.5).

    Attributes
    ----------
    eps : float
        The clipping margin.
    n, d : int
        Number of filters and of pixels.

    Notes
    -----
    Cached, per filter ``i``: the log-odds row ``log w_i - log(1 - w_i)`` and
    the row sums ``sum_l log w_il`` and ``sum_l log(1 - w_il)``.  They are
    filled row by row on first use: building a model costs one copy of the
    filters; :meth:`log_likelihood_of` fills only row ``i`` (two logs over
    ``d`` pixels, once), while :meth:`log_likelihood` fills every row.

    The model is a snapshot of the filters passed in.  To follow filters that
    learn, keep one model and call :meth:`refresh_rows` after each change with
    the rows that changed (``KohonenRing.update`` returns them): that copies
    those rows and marks them stale, with no large allocation (rebuilding a
    model allocates two arrays of shape (n, d), which is slow where fresh
    memory pages are expensive).  Images are expected
    in [0, 1] (binary in practice) and filters finite; neither is checked (a
    NaN propagates into the scores).
    """

    __slots__ = ("eps", "_raw", "_log_odds", "_sum_log_w", "_sum_log_1mw", "_ready", "_all_ready", "_scratch")

    #: Scratch budget of a fill, in bytes per buffer (rows are processed in blocks).
    SCRATCH_BYTES = 1 << 16

    def __init__(self, filters: np.ndarray, eps: float = DEFAULT_EPS) -> None:
        self.eps = _check_eps(eps)
        raw = np.array(filters, dtype=np.float64, copy=True)
        if raw.ndim != 2 or raw.shape[0] < 1 or raw.shape[1] < 1:
            raise ParameterError(f"free_energy.filters must have shape (n, d) with n, d >= 1, got {raw.shape}.")
        n, d = raw.shape
        self._raw = raw
        self._log_odds = np.empty((n, d))
        self._sum_log_w = np.empty(n)
        self._sum_log_1mw = np.empty(n)
        self._ready = np.zeros(n, dtype=bool)
        self._all_ready = False
        block = max(1, min(n, self.SCRATCH_BYTES // (8 * d)))
        self._scratch = np.empty((2, block, d))

    @property
    def n(self) -> int:
        """Number of filters."""
        return self._raw.shape[0]

    @property
    def d(self) -> int:
        """Number of pixels."""
        return self._raw.shape[1]

    def __repr__(self) -> str:
        return f"BernoulliModel(n={self.n}, d={self.d}, eps={self.eps})"

    def _fill(self, rows: np.ndarray) -> None:
        """Compute the caches of ``rows`` (int array) from the raw filters.

        Works through blocks of at most ``_block`` rows in the preallocated
        scratch, so filling never allocates large temporaries.
        """
        eps = self.eps
        w_buf, lw_buf = self._scratch
        block = w_buf.shape[0]
        for start in range(0, rows.size, block):
            sel = rows[start : start + block]
            m = sel.size
            w, lw = w_buf[:m], lw_buf[:m]
            np.take(self._raw, sel, axis=0, out=w)
            np.clip(w, eps, 1.0 - eps, out=w)
            np.log(w, out=lw)
            np.subtract(1.0, w, out=w)
            np.log(w, out=w)  # log(1 - w); np.log is much faster than np.log1p here
            self._sum_log_w[sel] = lw.sum(axis=1)
            self._sum_log_1mw[sel] = w.sum(axis=1)
            np.subtract(lw, w, out=lw)
            self._log_odds[sel] = lw
        self._ready[rows] = True

    def _fill_all(self) -> None:
        if not self._all_ready:
            todo = np.flatnonzero(~self._ready)
            if todo.size:
                self._fill(todo)
            self._all_ready = True

    def _view(self, array: np.ndarray) -> np.ndarray:
        self._fill_all()
        view = array.view()
        view.flags.writeable = False
        return view

    @property
    def filters(self) -> np.ndarray:
        """Clipped filters ``w``, shape (n, d), a new array."""
        return np.clip(self._raw, self.eps, 1.0 - self.eps)

    @property
    def log_w(self) -> np.ndarray:
        """``log w``, shape (n, d), nats, a new array."""
        return np.log(self.filters)

    @property
    def log_1mw(self) -> np.ndarray:
        """``log(1 - w)``, shape (n, d), nats, a new array."""
        return np.log(1.0 - self.filters)

    @property
    def log_odds(self) -> np.ndarray:
        """Cached ``log w - log(1 - w)``, shape (n, d), nats, read-only."""
        return self._view(self._log_odds)

    @property
    def sum_log_w(self) -> np.ndarray:
        """Cached row sums of ``log w``, shape (n,), nats, read-only (log p of an all-ones image)."""
        return self._view(self._sum_log_w)

    @property
    def sum_log_1mw(self) -> np.ndarray:
        """Cached row sums of ``log(1 - w)``, shape (n,), nats, read-only (log p of a blank image)."""
        return self._view(self._sum_log_1mw)

    def refresh_rows(self, filters: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Take new values for some rows of the filters after they changed.

        Parameters
        ----------
        filters : array_like, shape (n, d)
            The full, current filters (unclipped).
        rows : array_like of int, shape (m,), optional
            Indices of the rows to take (default: all); the others are
            assumed unchanged.  Their caches are recomputed on next use.
        """
        filters = np.asarray(filters, dtype=np.float64)
        if filters.shape != self._raw.shape:
            raise ParameterError(f"free_energy.filters must have shape {self._raw.shape}, got {filters.shape}.")
        if rows is None:
            np.copyto(self._raw, filters)
            self._ready[:] = False
        else:
            rows = np.asarray(rows, dtype=np.intp)
            if rows.size == 0:
                return
            self._raw[rows] = filters[rows]
            self._ready[rows] = False
        self._all_ready = False

    def log_likelihood(self, o: np.ndarray) -> np.ndarray:
        """Log-likelihood of images under every filter, nats.

        Parameters
        ----------
        o : np.ndarray, shape (d,) or (B, d)
            Flattened image(s), values in [0, 1].

        Returns
        -------
        np.ndarray, shape (n,) or (B, n), float64
            ``log p(o | s_i)`` for each filter ``i`` (and each image).
        """
        o = np.asarray(o, dtype=np.float64)
        d = self._raw.shape[1]
        self._fill_all()
        if o.ndim == 1 and o.shape[0] == d:
            out = np.dot(self._log_odds, o)
        elif o.ndim == 2 and o.shape[1] == d:
            out = np.dot(o, self._log_odds.T)
        else:
            raise ParameterError(f"free_energy.o must have shape ({d},) or (B, {d}), got {o.shape}.")
        out += self._sum_log_1mw
        return out

    def log_likelihood_of(self, o: np.ndarray, i: int) -> float:
        """Log-likelihood of one image under filter ``i``, nats (one dot product).

        Parameters
        ----------
        o : np.ndarray, shape (d,)
            Flattened image, values in [0, 1].
        i : int
            Filter index, in [0, n).

        Returns
        -------
        float
            ``log p(o | s_i)``.
        """
        o = np.asarray(o, dtype=np.float64)
        n, d = self._raw.shape
        if o.shape != (d,):
            raise ParameterError(f"free_energy.o must have shape ({d},), got {o.shape}.")
        if not _is_int(i) or not 0 <= i < n:
            raise ParameterError(f"free_energy.i must be an integer in [0, {n}), got {i!r}.")
        if not self._ready[i]:
            self._fill(np.array([i], dtype=np.intp))
        return float(np.dot(self._log_odds[i], o) + self._sum_log_1mw[i])


def bernoulli_log_likelihood(o: np.ndarray, filters: np.ndarray, eps: float = DEFAULT_EPS) -> np.ndarray:
    """Log-likelihood of images under every (clipped) filter (eq 7), nats.

    Builds a :class:`BernoulliModel` each call; build one yourself to score
    several images against the same filters.

    Parameters
    ----------
    o : np.ndarray, shape (d,) or (B, d)
        Flattened image(s), values in [0, 1].
    filters : array_like, shape (n, d)
        Pixel probabilities, clipped into ``[eps, 1 - eps]``.
    eps : float
        Clipping margin, in (0, 0.5).

    Returns
    -------
    np.ndarray, shape (n,) or (B, n), float64
    """
    return BernoulliModel(filters, eps).log_likelihood(o)


def complexity(i_w: int, k: int, n: int, beta: float, cyclic: bool = True) -> float:
    """Complexity ``KL(q || p) = -log p(s_{i_w})`` for the one-hot ``q`` at ``i_w``, nats.

    Parameters
    ----------
    i_w : int
        Winner state, in [0, n).
    k, n, beta, cyclic
        As in :func:`log_ring_prior`.

    Returns
    -------
    float
        ``beta * dist(k, i_w) + log sum_j exp(-beta * dist(k, j))`` (>= 0 up to rounding).
    """
    dist, lse = _log_normaliser(k, n, beta, cyclic)
    if not _is_int(i_w) or not 0 <= i_w < n:
        raise ParameterError(f"free_energy.i_w must be an integer in [0, {n}), got {i_w!r}.")
    return float(beta) * float(dist[i_w]) + lse


def row_terms(w: np.ndarray, eps: float = DEFAULT_EPS) -> tuple[np.ndarray, float]:
    """The two terms of one filter row's log-likelihood: ``log p(o | s) = o . a + b``.

    With ``w`` (d,) clipped into ``[eps, 1 - eps]``: ``a = log w - log(1 - w)``
    (d,) and ``b = sum log(1 - w)``, in nats.  The learner keeps them per row
    and recomputes a row only after the Kohonen map has changed it.
    """
    w = np.clip(w, eps, 1.0 - eps)
    l1 = np.log1p(-w)
    return np.log(w) - l1, l1.sum()


def log_likelihood_row(o: np.ndarray, w: np.ndarray, eps: float = DEFAULT_EPS) -> float:
    """``log p(o | s)`` for one filter row ``w`` (d,), clipped into ``[eps, 1 - eps]``, in nats.

    The same arithmetic as :func:`row_terms` followed by ``o . a + b``, so the
    two give bit-identical results.
    """
    a, b = row_terms(w, eps)
    return float(o @ a + b)


def inaccuracy_winner(o: np.ndarray, model: BernoulliModel, i_w: int) -> float:
    """Inaccuracy under the winner's filter, ``-log p(o | s_{i_w})`` (eq 10 as printed), nats.

    Parameters
    ----------
    o : np.ndarray, shape (d,)
        Flattened image, values in [0, 1].
    model : BernoulliModel
        Likelihood model of the current filters.
    i_w : int
        Kohonen winner index.

    Returns
    -------
    float
    """
    return -model.log_likelihood_of(o, i_w)


def inaccuracy_goal(o: np.ndarray, model: BernoulliModel, k: int) -> float:
    """Inaccuracy under the goal's filter, ``-log p(o | s_k)`` (authors' notebook), nats.

    Parameters
    ----------
    o : np.ndarray, shape (d,)
        Flattened image, values in [0, 1].
    model : BernoulliModel
        Likelihood model of the current filters.
    k : int
        Goal (primitive) index.

    Returns
    -------
    float
    """
    return -model.log_likelihood_of(o, k)


def free_energy(
    o: np.ndarray,
    model: BernoulliModel,
    i_w: int,
    k: int,
    n: int,
    beta: float,
    inaccuracy: str = "goal",
    cyclic: bool = True,
) -> tuple[float, float, float]:
    """Free energy ``F1`` of one observation and its two terms, nats.

    Parameters
    ----------
    o : np.ndarray, shape (d,)
        Flattened image, values in [0, 1].
    model : BernoulliModel
        Likelihood model of the current filters; ``model.n`` must equal ``n``.
    i_w : int
        Kohonen winner of ``o``.
    k : int
        Goal (primitive) index.
    n : int
        Number of states.
    beta : float
        Prior inverse temperature (>= 0).
    inaccuracy : str
        ``"goal"`` (default, ``-log p(o | s_k)``) or ``"winner"``
        (``-log p(o | s_{i_w})``, eq 10 as printed).
    cyclic : bool
        Cyclic (default) or linear prior distance.

    Returns
    -------
    tuple of float
        ``(F1, complexity, inaccuracy)`` with ``F1 = complexity + inaccuracy``.

    Raises
    ------
    ParameterError
        If ``inaccuracy`` is not ``"goal"`` or ``"winner"``, if ``model.n != n``,
        or an index or ``beta`` is out of range.
    """
    if inaccuracy == "goal":
        index = k
    elif inaccuracy == "winner":
        index = i_w
    else:
        raise ParameterError(f"free_energy.inaccuracy must be 'goal' or 'winner', got {inaccuracy!r}.")
    if model.n != n:
        raise ParameterError(f"free_energy.n must equal the model's {model.n} filters, got {n!r}.")
    c = complexity(i_w, k, n, beta, cyclic)
    a = -model.log_likelihood_of(o, index)
    return c + a, c, a
