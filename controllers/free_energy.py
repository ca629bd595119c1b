"""Free energy of a primitive's observation (paper section II-A-3, eqs 6-10); logs in nats.

Generative model for primitive ``k`` on a ring of ``n`` states:

* prior ``p(s_i) ∝ exp(-beta dist(k, i))`` (eq 6), ``dist`` cyclic by default
  (docs/FAITHFULNESS.md row 5) or ``|k - i|``;
* likelihood ``p(o | s_i) = prod_l w_il^o_l (1 - w_il)^(1 - o_l)`` (eq 7), the
  filters clipped into ``[eps, 1 - eps]`` (row 6);
* posterior ``q(s)`` one-hot at the Kohonen winner ``i_w``.

``F1 = KL(q || p) - E_q[log p(o | s)]`` (eqs 8-10) is the :func:`complexity` ``-log p(s_{i_w})`` plus an
:func:`inaccuracy`: under the winner's filter as eq 10 prints it (``"winner"``), or under the goal's filter
``k`` as the authors' notebook scores it (``"goal"``, the default; row 7).

Preconditions (checked once, in :class:`FreeEnergyConfig`): ``0 <= k, i_w < n``,
``beta > 0`` finite, ``0 < eps < 0.5``, images of ``d`` pixels in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.errors import ParameterError, check_interval, check_number
from controllers.kohonen import ring_distance

__all__ = ["DEFAULT_EPS", "FreeEnergyConfig", "log_ring_prior", "ring_prior", "complexity", "clip_filters",
           "bernoulli_terms", "inaccuracy", "Likelihood"]

#: Default clipping margin of the filters (the authors' notebook value).
DEFAULT_EPS: float = 5e-4


@dataclass(frozen=True)
class FreeEnergyConfig:
    """The free energy F1 (eqs 6-10; docs/FAITHFULNESS.md rows 5-7).

    ``beta``: prior precision (paper's full protocol: 8); ``inaccuracy``: -log p(o | s_k)
    (``"goal"``, the authors' notebook) or -log p(o | s_iw) (``"winner"``, eq 10 as printed);
    ``cyclic``: the prior's ring distance is cyclic, else |k - i|; ``eps``: filter clipping margin.
    """

    beta: float = 8.0
    inaccuracy: str = "goal"
    cyclic: bool = True
    eps: float = DEFAULT_EPS

    def __post_init__(self) -> None:
        check_number("free_energy.beta", self.beta, strict=True)
        if self.inaccuracy not in ("goal", "winner"):
            raise ParameterError(f"free_energy.inaccuracy must be 'goal' or 'winner', got {self.inaccuracy!r}.")
        if not isinstance(self.cyclic, bool):
            raise ParameterError(f"free_energy.cyclic must be true or false, got {self.cyclic!r}.")
        check_interval("free_energy.eps", self.eps, 0.0, 0.5, open_low=True, open_high=True)


def log_ring_prior(k: int, n: int, beta: float, cyclic: bool = True) -> np.ndarray:
    """``log p(s_i) = -beta dist(k, i) - log sum_j exp(-beta dist(k, j))`` (eq 6), shape (n,), nats.

    ``dist`` is ``min(|k - i|, n - |k - i|)`` if ``cyclic`` else ``|k - i|``.
    The largest exponent is 0 (at ``j = k``), so the log of the sum is taken as
    ``log1p`` of the ``j != k`` terms: no overflow, no loss of tiny terms.
    """
    beta = float(beta)
    dist = ring_distance(n)[k] if cyclic else np.abs(np.arange(n) - k)
    centre = 0 if cyclic else k  # on the ring every row sums alike: sum row 0's terms, in its order
    terms = np.exp(-beta * (ring_distance(n)[0] if cyclic else dist))
    terms[centre] = 0.0
    return -beta * dist - math.log1p(float(terms.sum()))


def ring_prior(k: int, n: int, beta: float, cyclic: bool = True) -> np.ndarray:
    """Prior probabilities ``p(s_i)`` (eq 6), shape (n,), summing to 1."""
    return np.exp(log_ring_prior(k, n, beta, cyclic))


def complexity(log_prior: np.ndarray, i_w: int | np.ndarray) -> float | np.ndarray:
    """``KL(q || p) = -log p(s_{i_w})`` for ``q`` one-hot at the winner ``i_w`` (eqs 8-9), nats.

    ``log_prior`` is :func:`log_ring_prior` of the goal, shape (n,) (or rows of
    several goals, shape (B, n), with ``i_w`` of shape (B,)).
    """
    return -log_prior[np.arange(len(i_w)), i_w] if np.ndim(log_prior) == 2 else -log_prior[i_w]


def clip_filters(filters: np.ndarray, eps: float = DEFAULT_EPS) -> np.ndarray:
    """Copy of the filters (any shape) clipped into ``[eps, 1 - eps]``, float64, so no log is -inf."""
    return np.clip(np.asarray(filters, dtype=np.float64), eps, 1.0 - eps)


def bernoulli_terms(w: np.ndarray, eps: float = DEFAULT_EPS, log1p: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The terms of eq 7 as ``log p(o | s) = o . a + b``, for filter row(s) ``w`` of shape (d,) or (n, d).

    With ``w`` clipped into ``[eps, 1 - eps]``: ``a = log w - log(1 - w)`` (same shape as ``w``) and ``b =
    sum_l log(1 - w_l)`` (shape () or (n,)), nats.  ``log(1 - w)`` is ``np.log1p(-w)`` (training's history)
    or, with ``log1p=False``, ``np.log(1 - w)`` (the end-of-run metrics and the letter classifier); the two
    differ in the last bits, and each output keeps its own.
    """
    w = clip_filters(w, eps)
    l1 = np.log1p(-w) if log1p else np.log(1.0 - w)
    return np.log(w) - l1, l1.sum(axis=-1)


def inaccuracy(o: np.ndarray, a: np.ndarray, b: float) -> float:
    """``-log p(o | s) = -(o . a + b)`` (eq 10) for one image ``o`` (d,) and one row's :func:`bernoulli_terms`."""
    return -float(o @ a + b)


class Likelihood:
    """Eq 7 over the rows of some filters (n, d), with each row's :func:`bernoulli_terms` cached.

    The filters are held by reference (e.g. the read-only view of a learning Kohonen ring): after rows change,
    :meth:`stale` marks them and their terms are recomputed on next use.
    """

    def __init__(self, filters: np.ndarray, eps: float = DEFAULT_EPS, log1p: bool = True) -> None:
        self.filters, self.eps, self.log1p = filters, eps, log1p
        n, d = filters.shape
        self.a, self.b, self.ok = np.empty((n, d)), np.empty(n), np.zeros(n, dtype=bool)

    def stale(self, rows: np.ndarray) -> None:
        """Forget the terms of ``rows`` (int array or mask)."""
        self.ok[rows] = False

    def _fill(self, i: int) -> None:
        self.a[i], self.b[i] = bernoulli_terms(self.filters[i], self.eps, self.log1p)
        self.ok[i] = True

    def row(self, o: np.ndarray, i: int) -> float:
        """``log p(o | s_i)`` of one image (d,), nats: minus :func:`inaccuracy` under row ``i``'s cached terms."""
        if not self.ok[i]:
            self._fill(i)
        return -inaccuracy(o, self.a[i], self.b[i])

    def __call__(self, o: np.ndarray) -> np.ndarray:
        """``log p(o | s_i)`` under every row, shape (n,) for ``o`` (d,), (B, n) for ``O`` (B, d), nats."""
        for i in np.flatnonzero(~self.ok):
            self._fill(i)
        out = np.dot(o, self.a.T) if o.ndim == 2 else np.dot(self.a, o)
        out += self.b
        return out
