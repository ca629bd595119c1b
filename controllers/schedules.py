"""Training schedules and the normalised random-search step; plain functions of ``f = e / E`` in [0, 1].

Writing every schedule over the training fraction keeps the phases of the paper's 20 000-iteration protocol in
a short run (docs/FAITHFULNESS.md row 9).  The shapes are the authors' notebook's; their parameters are
checked once, in ``SearchConfig`` and ``KohonenConfig``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["search_std", "kohonen_width", "kohonen_learning_rate", "antithetic_step"]


def search_std(f: float, high: float = 1.0, low: float = 0.01, switch: float = 0.75,
               sharpness: float = 20.0) -> float:
    """Std ``sigma`` of the search perturbation: ``max(low, high (1 - (tanh(sharpness (f - switch)) + 1) / 2))``.

    Dimensionless (units of ``x``); the paper's ``sigma^2(e)`` is its square.
    With the defaults: about 1 until f ~ 0.65, 0.5 at f = 0.75, the floor 0.01
    from f ~ 0.865; the fall spans about ``4 / sharpness`` in ``f``.
    """
    return max(low, high * (1.0 - (math.tanh(sharpness * (f - switch)) + 1.0) / 2.0))


def kohonen_width(f: float, n: int, start_fraction: float = 0.2, decay: float = 6.0) -> float:
    """Neighbourhood width ``sigma_k = start_fraction n exp(-decay f)``, in neurons.

    10 neurons at f = 0 for n = 50, as in the notebook; a fraction of ``n`` because 10 neurons on a ring of 10
    would make every primitive learn the same stroke.  It never reaches 0 (``0.0005 n`` at f = 1).
    """
    return start_fraction * n * math.exp(-decay * f)


def kohonen_learning_rate(f: float, lr: float = 0.01, freeze_at: float = 0.7) -> float:
    """Kohonen learning rate ``lambda_k``: ``lr`` before ``freeze_at``, 0 (map frozen) from it on."""
    return float(lr) if f < freeze_at else 0.0


def antithetic_step(x: np.ndarray, delta: np.ndarray, f_plus: float | np.ndarray, f_minus: float | np.ndarray,
                    sigma: float, scale: float, lr: float = 0.05) -> np.ndarray:
    """Normalised antithetic step ``x - lr / (scale sigma) mean_p[(f_plus_p - f_minus_p) delta_p]`` (a new array).

    It replaces the paper's ``x - lambda (f+ - f-) dx`` (docs/FAITHFULNESS.md row 8), whose raw differences of
    hundreds of nats make it explode.  ``x`` (n_units,) is the activation signal; ``delta`` (n_units,) or (P,
    n_units) the perturbations, ``x + delta`` scored ``f_plus`` and ``x - delta`` ``f_minus`` (nats, scalars
    or (P,)); ``sigma`` (> 0) the step's length unit; ``scale`` the running mean of ``|f_plus - f_minus|`` (<=
    0 or NaN counts as 1).
    """
    if not scale > 0.0:
        scale = 1.0
    x = np.asarray(x, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    diff = np.subtract(f_plus, f_minus, dtype=np.float64)
    if delta.ndim == 1:
        step = delta * float(diff)
    else:
        step = np.dot(diff, delta)
        step /= delta.shape[0]
    step *= lr / (scale * sigma)
    return x - step
