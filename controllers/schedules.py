"""Training schedules and the normalised random-search step.

Every schedule is a function of the training fraction ``f = e / E`` in
[0, 1], so that a short run keeps the phases of the paper's 20 000-iteration
protocol (paper notes, item 9).  The shapes are those of the authors'
notebook:

* search standard deviation ``1 - (tanh(20 (f - 0.75)) + 1) / 2``, floored at
  0.01: about 1 until f ~ 0.65, 0.5 at f = 0.75, the floor from f ~ 0.865;
* Kohonen neighbourhood width ``0.2 n exp(-6 f)`` neurons (10 neurons at
  n = 50, as in the notebook);
* Kohonen learning rate 0.01, frozen (0) from f = 0.7 on.

The random-search step (notes, item 8) replaces the paper's
``x <- x - lambda (f+ - f-) dx``, whose raw free-energy differences of
hundreds of nats make it explode, by
``x <- x - lr (f+ - f-) / s * dx / sigma`` with ``s`` a running mean of
``|f+ - f-|`` (:class:`RunningMeanAbs`).
"""

from __future__ import annotations

import math

import numpy as np

from controllers.errors import ParameterError

__all__ = [
    "search_std",
    "kohonen_width",
    "kohonen_width_sq",
    "kohonen_learning_rate",
    "antithetic_step",
    "RunningMeanAbs",
]


def _check_fraction(f: float) -> float:
    if not 0.0 <= f <= 1.0:
        raise ParameterError(f"schedule.f must be in [0, 1], got {f!r}.")
    return float(f)


def search_std(
    f: float, high: float = 1.0, low: float = 0.01, switch: float = 0.75, sharpness: float = 20.0
) -> float:
    """Standard deviation of the search perturbation ``dx`` at training fraction ``f``.

    ``max(low, high * (1 - (tanh(sharpness * (f - switch)) + 1) / 2))``.

    Parameters
    ----------
    f : float
        Training fraction ``e / E``, in [0, 1].
    high : float
        Plateau value before the switch (> 0), in units of the activation
        signal ``x`` (dimensionless).
    low : float
        Floor (>= 0, <= high); the notes use 0.01.
    switch : float
        Fraction at which the value is ``high / 2``.
    sharpness : float
        Slope factor of the tanh (> 0); the fall spans about ``4 / sharpness``
        in ``f``.

    Returns
    -------
    float
        The standard deviation ``sigma`` (the paper's ``sigma^2(e)`` is its square).
    """
    f = _check_fraction(f)
    if not (high > 0.0 and math.isfinite(high)):
        raise ParameterError(f"schedule.high must be a finite number > 0, got {high!r}.")
    if not 0.0 <= low <= high:
        raise ParameterError(f"schedule.low must be in [0, high={high!r}], got {low!r}.")
    if not (sharpness > 0.0 and math.isfinite(sharpness)):
        raise ParameterError(f"schedule.sharpness must be a finite number > 0, got {sharpness!r}.")
    if not math.isfinite(switch):
        raise ParameterError(f"schedule.switch must be finite, got {switch!r}.")
    value = high * (1.0 - (math.tanh(sharpness * (f - switch)) + 1.0) / 2.0)
    return max(low, value)


def kohonen_width(f: float, n: int, start_fraction: float = 0.2, decay: float = 6.0) -> float:
    """Neighbourhood width of the Kohonen ring at training fraction ``f``, in neurons.

    ``start_fraction * n * exp(-decay * f)``.  The authors' notebook starts at
    10 neurons for n = 50, i.e. ``start_fraction = 0.2``.  It is written as a
    fraction of ``n`` because 10 neurons on a ring of n = 10 cover the whole
    ring and every primitive then learns the same stroke (notes, item 9).
    The width shrinks but never reaches 0 (``0.2 n e^-6 ~ 0.0005 n`` at f = 1).

    Parameters
    ----------
    f : float
        Training fraction ``e / E``, in [0, 1].
    n : int
        Number of neurons on the ring (>= 1).
    start_fraction : float
        Width at f = 0 as a fraction of ``n`` (> 0).
    decay : float
        Exponential decay rate per unit of ``f`` (>= 0).

    Returns
    -------
    float
        Width ``sigma_k``, in neurons.
    """
    f = _check_fraction(f)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"schedule.n must be an integer >= 1, got {n!r}.")
    if not (start_fraction > 0.0 and math.isfinite(start_fraction)):
        raise ParameterError(f"schedule.start_fraction must be a finite number > 0, got {start_fraction!r}.")
    if not (decay >= 0.0 and math.isfinite(decay)):
        raise ParameterError(f"schedule.decay must be a finite number >= 0, got {decay!r}.")
    return start_fraction * n * math.exp(-decay * f)


def kohonen_width_sq(f: float, n: int, start_fraction: float = 0.2, decay: float = 6.0) -> float:
    """Squared neighbourhood width ``sigma_k^2`` used in ``N = exp(-d^2 / sigma_k^2)``, neurons^2.

    Parameters are those of :func:`kohonen_width`.

    Returns
    -------
    float
        ``kohonen_width(f, n, start_fraction, decay) ** 2``.
    """
    return kohonen_width(f, n, start_fraction, decay) ** 2


def kohonen_learning_rate(f: float, lr: float = 0.01, freeze_at: float = 0.7) -> float:
    """Kohonen learning rate ``lambda_k`` at training fraction ``f``.

    Parameters
    ----------
    f : float
        Training fraction ``e / E``, in [0, 1].
    lr : float
        Rate before the freeze, in [0, 1] (the paper's 0.01).
    freeze_at : float
        Fraction from which the map is frozen; ``f >= freeze_at`` gives 0.

    Returns
    -------
    float
        ``lr`` if ``f < freeze_at`` else 0.0.
    """
    f = _check_fraction(f)
    if not 0.0 <= lr <= 1.0:
        raise ParameterError(f"schedule.lr must be in [0, 1], got {lr!r}.")
    if not math.isfinite(freeze_at):
        raise ParameterError(f"schedule.freeze_at must be finite, got {freeze_at!r}.")
    return float(lr) if f < freeze_at else 0.0


def antithetic_step(
    x: np.ndarray,
    delta: np.ndarray,
    f_plus: float | np.ndarray,
    f_minus: float | np.ndarray,
    sigma: float,
    scale: float,
    lr: float = 0.05,
) -> np.ndarray:
    """Normalised antithetic random-search update of an activation signal.

    ``x_new = x - lr / (scale * sigma) * mean_p[(f_plus_p - f_minus_p) * delta_p]``

    For one pair this is ``x - lr * (f_plus - f_minus) / scale * delta / sigma``.

    Parameters
    ----------
    x : np.ndarray, shape (n_units,)
        Current activation signal.
    delta : np.ndarray, shape (n_units,) or (P, n_units)
        Perturbation(s) ``dx ~ N(0, sigma^2)``; ``x + dx`` scored ``f_plus``,
        ``x - dx`` scored ``f_minus``.
    f_plus, f_minus : float or np.ndarray of shape (P,)
        Free energies of the two sides of each pair, nats.
    sigma : float
        Standard deviation of ``delta`` (> 0).
    scale : float
        Running mean of ``|f_plus - f_minus|``, nats (see
        :class:`RunningMeanAbs`); a value <= 0 or NaN is replaced by 1.
    lr : float
        Step size (>= 0).

    Returns
    -------
    np.ndarray, shape (n_units,)
        The updated signal (a new array; ``x`` is not modified).

    Raises
    ------
    ParameterError
        If ``sigma`` <= 0, ``lr`` < 0, or the shapes do not match.
    """
    if not (sigma > 0.0 and math.isfinite(sigma)):
        raise ParameterError(f"search.sigma must be a finite number > 0, got {sigma!r}.")
    if not (lr >= 0.0 and math.isfinite(lr)):
        raise ParameterError(f"search.lr must be a finite number >= 0, got {lr!r}.")
    if not scale > 0.0:
        scale = 1.0
    x = np.asarray(x, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    if x.ndim != 1:
        raise ParameterError(f"search.x must have shape (n_units,), got {x.shape}.")
    if delta.ndim not in (1, 2) or delta.shape[-1] != x.shape[0]:
        n = x.shape[0]
        raise ParameterError(f"search.delta must have shape ({n},) or (P, {n}), got {delta.shape}.")
    diff = np.subtract(f_plus, f_minus, dtype=np.float64)
    if delta.ndim == 1:
        if diff.ndim != 0:
            raise ParameterError(f"search.f_plus must be a scalar for one pair, got shape {diff.shape}.")
        step = delta * float(diff)
    else:
        if diff.shape != (delta.shape[0],):
            raise ParameterError(f"search.f_plus must have shape ({delta.shape[0]},), got {diff.shape}.")
        step = np.dot(diff, delta)
        step /= delta.shape[0]
    step *= lr / (scale * sigma)
    return x - step


class RunningMeanAbs:
    """Exponential running mean of absolute values, e.g. of ``|f_plus - f_minus|``.

    ``m <- m + rate * (v - m)`` with ``v`` the mean absolute value of the
    update's argument; ``m`` starts at the first ``v``.

    Parameters
    ----------
    rate : float
        Weight of a new value, in (0, 1] (default 0.01: a memory of ~100
        updates).

    Attributes
    ----------
    value : float or None
        Current mean (same unit as the values), None before the first update.

    Notes
    -----
    Update it with the current pair(s) *before* the step, so that the first
    step is already normalised: with one pair the first step then moves ``x``
    by ``lr * delta / sigma``.
    """

    __slots__ = ("rate", "value")

    def __init__(self, rate: float = 0.01) -> None:
        if not 0.0 < rate <= 1.0:
            raise ParameterError(f"running_mean.rate must be in (0, 1], got {rate!r}.")
        self.rate = float(rate)
        self.value: float | None = None

    def update(self, value: float | np.ndarray) -> float:
        """Fold in a new value and return the updated mean.

        Parameters
        ----------
        value : float or np.ndarray
            A difference, or several (their mean absolute value is folded in
            as one observation).  NaN and infinite values are rejected.

        Returns
        -------
        float
            The running mean after the update.
        """
        v = float(np.mean(np.abs(value)))
        if not math.isfinite(v):
            raise ParameterError(f"running_mean.value must be finite, got {value!r}.")
        if self.value is None:
            self.value = v
        else:
            self.value += self.rate * (v - self.value)
        return self.value

    def __repr__(self) -> str:
        return f"RunningMeanAbs(rate={self.rate}, value={self.value})"
