"""Statistics of the claims: intervals and tests whose unit of replication is a repertoire.

Each function takes one value per independent unit (a repertoire's mean over letters, say), never one per
chain: chains of the same repertoire are repeated measures of it.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

#: Sign-flip tests enumerate all 2^m sign patterns up to this many units, and draw patterns beyond.
EXACT_UNITS = 16


def bootstrap_interval(values: np.ndarray, rng: np.random.Generator, draws: int = 10_000,
                       level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values``, resampling the units with replacement."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 0:
        return (math.nan, math.nan)
    means = v[rng.integers(0, v.size, size=(draws, v.size))].mean(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return (float(lo), float(hi))


def sign_flip_test(values: np.ndarray, rng: np.random.Generator, draws: int = 99_999) -> float:
    """Two-sided p-value of "the mean of ``values`` is 0", by flipping the sign of each unit.

    Up to :data:`EXACT_UNITS` units every sign pattern is enumerated (the exact p, at least ``2 / 2^m``);
    beyond, ``draws`` patterns are drawn and ``p = (1 + #{>=}) / (1 + draws)``."""
    v = np.asarray(values, dtype=float).reshape(-1)
    m = v.size
    if m == 0:
        return math.nan
    observed = abs(v.mean())
    tol = 1e-12 * max(1.0, float(np.abs(v).max()))
    if m <= EXACT_UNITS:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=m)))
        return float(np.mean(np.abs(signs @ v) / m >= observed - tol))
    signs = rng.choice((1.0, -1.0), size=(draws, m))
    hits = int(np.sum(np.abs(signs @ v) / m >= observed - tol))
    return (1 + hits) / (1 + draws)


def paired_t_power(effect: float, units: int, alpha: float = 0.05) -> float:
    """Power of the two-sided one-sample (paired) t-test at standardised effect ``effect`` with ``units`` units."""
    if units < 2:
        return math.nan
    from scipy import stats  # imported here: scipy.stats costs every command, learn included, about 50 MiB

    df = units - 1
    t = stats.t.ppf(1.0 - alpha / 2.0, df)
    nc = abs(effect) * math.sqrt(units)
    return float(stats.nct.sf(t, df, nc) + stats.nct.cdf(-t, df, nc))


def units_for_power(effect: float, power: float = 0.8, alpha: float = 0.05, limit: int = 100_000) -> int | None:
    """Smallest number of units at which the paired t-test reaches ``power`` for a standardised effect;
    ``None`` when the effect is 0 (or not finite) or more than ``limit`` units would be needed."""
    if not math.isfinite(effect) or effect == 0.0:
        return None
    lo, hi = 2, 2
    while paired_t_power(effect, hi, alpha) < power:
        if hi >= limit:
            return None
        lo, hi = hi, min(2 * hi, limit)
    while lo < hi:  # power grows with the number of units
        mid = (lo + hi) // 2
        if paired_t_power(effect, mid, alpha) >= power:
            hi = mid
        else:
            lo = mid + 1
    return hi


def spearman_rho(x, y) -> float:
    """Spearman's rho of ``y`` against ``x``; NaN where it is undefined (fewer than 3 points, or a flat ``y``)."""
    if len(x) < 3 or np.ptp(y) == 0:
        return math.nan
    from scipy import stats  # imported here, as in paired_t_power

    return float(stats.spearmanr(x, y).statistic)


def paired_summary(differences: np.ndarray, rng: np.random.Generator) -> dict[str, float | int | None]:
    """Mean paired difference over units, its bootstrap interval, sign-flip p-value, effect size ``d_z`` (mean
    over sd) and ``units_for_power_0.8`` (units the paired t-test needs for power 0.8 at a two-sided 5%)."""
    d = np.asarray(differences, dtype=float).reshape(-1)
    lo, hi = bootstrap_interval(d, rng)
    sd = float(d.std(ddof=1)) if d.size > 1 else math.nan
    effect = float(d.mean() / sd) if sd and math.isfinite(sd) and sd > 0 else math.nan
    return {"units": int(d.size), "mean_difference": float(d.mean()), "sd": sd,
            "bootstrap95_low": lo, "bootstrap95_high": hi, "sign_flip_p": sign_flip_test(d, rng),
            "effect_size": effect, "units_for_power_0.8": units_for_power(effect)}


def difference_text(summary: dict[str, Any], digits: int = 3) -> str:
    """A :func:`paired_summary`'s mean difference and bootstrap 95% interval, as ``+d [+low, +high]``."""
    f = f"+.{digits}f"
    return f"{summary['mean_difference']:{f}} [{summary['bootstrap95_low']:{f}}, {summary['bootstrap95_high']:{f}}]"
