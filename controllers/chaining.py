"""Chaining motor primitives by expected free energy (paper section III); numpy only, logs in nats.

The agent holds preferences ``p(σ)`` over letter states (0.96 on the target,
0.01 on each other letter, as the paper sets them) and a classifier that turns an
image ``o`` into a posterior ``q(σ | o)``.  To choose the next primitive it
tries every primitive ``k`` from the current arm and canvas state (a perfect
forward model: run, look, rewind; docs/FAITHFULNESS.md row 16) and scores the resulting
``q_k`` with the expected free energy (eq 11, sign corrected; docs/FAITHFULNESS.md row 13)::

    G(k) = KL(q_k || p) + sum_i q_k(σ_i) A(σ_i)

where ``A(σ_i)`` is the ambiguity of state ``σ_i``.  The first term, the
*complexity*, is small when the drawing is recognised as the preferred
letter; the second is small when it is recognised as a letter whose
observation model is precise.  The paper prints a minus sign in front of the
ambiguity, which would reward ambiguous states; the standard expected free
energy adds it.

This module knows nothing about pybullet or images: :func:`greedy_chain`
drives any object with ``snapshot``/``restore``/``release``/``run`` (the
:class:`ChainWorld` protocol) and any scoring callable.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from controllers.errors import ParameterError

__all__ = [
    "ChainWorld",
    "ChainResult",
    "Score",
    "softmax_posterior",
    "kl",
    "expected_free_energy",
    "preferences",
    "greedy_chain",
]


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


# --------------------------------------------------------------------------
# Pure functions
# --------------------------------------------------------------------------


def softmax_posterior(loglik: np.ndarray, temperature: float) -> np.ndarray:
    """Posterior ``q(σ | o) = softmax(log p(o | σ) / temperature)`` under a flat prior.

    Parameters
    ----------
    loglik : array_like, shape (..., m)
        ``log p(o | σ_i)`` in nats for each of the ``m`` states (last axis).
    temperature : float
        Positive, dimensionless.  1 is the exact Bayesian posterior under a
        flat prior; larger values soften it.

    Returns
    -------
    numpy.ndarray, shape (..., m), float64
        Probabilities along the last axis, summing to 1.  Computed as
        ``exp(z - max z)`` normalised, so no overflow for any finite input.

    Raises
    ------
    ParameterError
        If ``temperature`` is not a finite positive number, or ``loglik`` is
        0-dimensional, empty or not finite.
    """
    t = _check_temperature(temperature)
    z = np.asarray(loglik, dtype=np.float64)
    if z.ndim < 1 or z.shape[-1] < 1:
        raise ParameterError(f"chaining.loglik must have a last axis of states, got shape {z.shape}.")
    if not np.all(np.isfinite(z)):
        raise ParameterError("chaining.loglik must be finite, got a NaN or infinite log-likelihood.")
    z = z / t
    z = z - z.max(axis=-1, keepdims=True)
    np.exp(z, out=z)
    z /= z.sum(axis=-1, keepdims=True)
    return z


def _check_temperature(temperature: float) -> float:
    if (not isinstance(temperature, (int, float, np.integer, np.floating)) or isinstance(temperature, bool)
            or not math.isfinite(temperature) or temperature <= 0):
        raise ParameterError(f"chaining.temperature must be a finite number > 0, got {temperature!r}.")
    return float(temperature)


def _xlogx_over(q: np.ndarray, log_p: np.ndarray) -> np.ndarray:
    """``sum q (log q - log_p)`` over the last axis with ``0 log 0 = 0``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(q > 0.0, q * (np.log(np.where(q > 0.0, q, 1.0)) - log_p), 0.0)
    return terms.sum(axis=-1)


def kl(q: np.ndarray, p: np.ndarray) -> float | np.ndarray:
    """Kullback-Leibler divergence ``KL(q || p) = sum_i q_i log(q_i / p_i)``, nats.

    Parameters
    ----------
    q, p : array_like, shape (..., m)
        Distributions over the last axis (not renormalised here).  Terms with
        ``q_i = 0`` count 0; a term with ``q_i > 0`` and ``p_i = 0`` is +inf.

    Returns
    -------
    float or numpy.ndarray of shape (...)
        A float when the inputs are 1-D.

    Raises
    ------
    ParameterError
        If the shapes differ, or a value is negative or not finite.
    """
    q = np.asarray(q, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    _check_distribution("q", q)
    _check_distribution("p", p)
    if q.shape != p.shape:
        raise ParameterError(f"chaining.kl needs q and p of the same shape, got {q.shape} and {p.shape}.")
    with np.errstate(divide="ignore"):
        log_p = np.log(p)
    out = _xlogx_over(q, log_p)
    return float(out) if out.ndim == 0 else out


def _check_distribution(name: str, a: np.ndarray) -> None:
    if a.ndim < 1 or a.shape[-1] < 1:
        raise ParameterError(f"chaining.{name} must have a last axis of states, got shape {a.shape}.")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ParameterError(f"chaining.{name} must hold finite probabilities >= 0.")


def expected_free_energy(q: np.ndarray, log_pref: np.ndarray, ambiguity: np.ndarray) -> float | np.ndarray:
    """Expected free energy ``G = KL(q || p) + sum_i q_i A_i`` (eq 11 with the ambiguity added), nats.

    Parameters
    ----------
    q : array_like, shape (m,) or (B, m)
        Predicted posterior(s) over the ``m`` states.
    log_pref : array_like, shape (m,)
        ``log p(σ_i)``, the log-preferences (finite).
    ambiguity : array_like, shape (m,)
        ``A(σ_i)`` in nats (finite; all zeros to drop the term).

    Returns
    -------
    float or numpy.ndarray of shape (B,)
        A float for one ``q``.

    Raises
    ------
    ParameterError
        If a shape does not match or a value is not finite.
    """
    q = np.asarray(q, dtype=np.float64)
    log_pref = np.asarray(log_pref, dtype=np.float64)
    amb = np.asarray(ambiguity, dtype=np.float64)
    _check_distribution("q", q)
    if q.ndim > 2:
        raise ParameterError(f"chaining.q must have shape (m,) or (B, m), got {q.shape}.")
    m = q.shape[-1]
    if log_pref.shape != (m,) or not np.all(np.isfinite(log_pref)):
        raise ParameterError(f"chaining.log_pref must be {m} finite log-probabilities, got shape {log_pref.shape}.")
    if amb.shape != (m,) or not np.all(np.isfinite(amb)):
        raise ParameterError(f"chaining.ambiguity must be {m} finite values in nats, got shape {amb.shape}.")
    out = _xlogx_over(q, log_pref) + q @ amb
    return float(out) if out.ndim == 0 else out


def preferences(target_index: int, m: int, high: float = 0.96, low: float = 0.01) -> np.ndarray:
    """Prior preferences over ``m`` states: ``high`` on the target, ``low`` elsewhere, normalised.

    With the paper's five letters, ``0.96 + 4 * 0.01 = 1`` already; for any
    other ``m`` the vector is divided by its sum.

    Parameters
    ----------
    target_index : int
        The preferred state, in [0, m).
    m : int
        Number of states (>= 2).
    high, low : float
        Unnormalised weights, ``high > low > 0``.

    Returns
    -------
    numpy.ndarray, shape (m,), float64
        Probabilities summing to 1.

    Raises
    ------
    ParameterError
        If an argument is out of range.
    """
    if not _is_int(m) or m < 2:
        raise ParameterError(f"chaining.m must be an integer >= 2, got {m!r}.")
    if not _is_int(target_index) or not 0 <= target_index < m:
        raise ParameterError(f"chaining.target_index must be an integer in [0, {m}), got {target_index!r}.")
    for name, v in (("high", high), ("low", low)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v) or v <= 0:
            raise ParameterError(f"chaining.{name} must be a finite number > 0, got {v!r}.")
    if not high > low:
        raise ParameterError(f"chaining.high must exceed chaining.low, got high={high!r} and low={low!r}.")
    p = np.full(int(m), float(low))
    p[int(target_index)] = float(high)
    total = float(p.sum())
    if total != 1.0:
        p /= total
    return p


# --------------------------------------------------------------------------
# The greedy chaining loop
# --------------------------------------------------------------------------


@runtime_checkable
class ChainWorld(Protocol):
    """What :func:`greedy_chain` needs from the world (a perfect, rewindable forward model).

    ``run`` continues from the current state (it does *not* reset), so the
    arm's state carries over between primitives and the image accumulates.
    """

    def snapshot(self) -> Any:
        """Save the whole state; returns an opaque handle."""

    def restore(self, snap: Any) -> None:
        """Bring back a saved state exactly."""

    def release(self, snap: Any) -> None:
        """Free a saved state."""

    def run(self, commands: np.ndarray) -> np.ndarray:
        """Execute commands of shape (T, n_joints); return the image after them, shape (d,)."""


#: A scoring function: image (d,) -> (expected free energy in nats, posterior q of shape (m,)).
Score = Callable[[np.ndarray], "tuple[float, np.ndarray]"]


@dataclass(frozen=True)
class ChainResult:
    """What :func:`greedy_chain` returns.

    Attributes
    ----------
    ks : numpy.ndarray, shape (M,), int64
        The primitive chosen at each step.
    efe : numpy.ndarray, shape (M, n), float64
        ``G(k)`` of every candidate ``k`` at every step, nats.
    q_steps : numpy.ndarray, shape (M, m), float64
        Posterior of the image actually drawn after each step.
    q : numpy.ndarray, shape (m,), float64
        Posterior of the final image (``q_steps[-1]``).
    complexity : float or None
        ``KL(q || p)`` of the final image, nats, when ``log_pref`` was given.
    complexity_steps : numpy.ndarray, shape (M,) or None
        ``KL(q_steps[m] || p)`` after each step, nats, when ``log_pref`` was given.
    images : numpy.ndarray, shape (M, d), float64
        The image after each step (the canvas accumulates).
    rewind_exact : numpy.ndarray, shape (M,), bool
        Whether the image obtained by executing the chosen primitive equals,
        bit for bit, the image of its trial at that step (it must, for a
        deterministic world whose rewind is exact).
    seconds_per_step : float
        Mean wall-clock time of one step (n trials and one execution), s.
    """

    ks: np.ndarray
    efe: np.ndarray
    q_steps: np.ndarray
    q: np.ndarray
    complexity: float | None
    complexity_steps: np.ndarray | None
    images: np.ndarray
    rewind_exact: np.ndarray
    seconds_per_step: float


def _score(score: Score, image: np.ndarray, step: int, k: int | None) -> tuple[float, np.ndarray]:
    g, q = score(image)
    g = float(g)
    q = np.asarray(q, dtype=np.float64)
    if math.isnan(g):
        where = f"candidate {k}" if k is not None else "the executed primitive"
        raise ParameterError(f"chaining.score returned NaN for {where} at step {step}.")
    return g, q


def greedy_chain(world: ChainWorld, commands: np.ndarray, score: Score, steps: int = 5,
                 log_pref: np.ndarray | None = None) -> ChainResult:
    """Chain ``steps`` primitives, each the argmin of the expected free energy (paper's algorithm).

    At each step: snapshot the world; for every primitive ``k`` restore the
    snapshot, run ``commands[k]`` and score the image; then restore once more,
    execute the primitive of lowest ``G`` (ties go to the lowest ``k``) and
    release the snapshot.  The world is not reset between steps: call its
    reset yourself before the chain.

    Parameters
    ----------
    world : ChainWorld
        The rewindable world (see :class:`ChainWorld`).
    commands : array_like, shape (n, T, n_joints)
        The command sequence of every primitive.  The reservoir restarts from
        ``x_k`` at each use, so a primitive's commands do not depend on when
        it runs: compute them once for all ``n`` (a batched reservoir run).
    score : callable
        ``score(image) -> (G, q)``: expected free energy (nats) and posterior
        (shape (m,)).  It must be deterministic.
    steps : int
        ``M``, the number of primitives to chain (>= 1).
    log_pref : array_like, shape (m,), optional
        ``log p(σ)``; when given, the final complexity ``KL(q || p)`` is
        returned as well.

    Returns
    -------
    ChainResult

    Raises
    ------
    ParameterError
        If ``commands`` is not a finite (n, T, n_joints) array with n, T >= 1,
        ``steps`` is not an integer >= 1, or ``score`` returns NaN.
    """
    A = np.asarray(commands, dtype=np.float64)
    if A.ndim != 3 or min(A.shape) < 1:
        raise ParameterError(f"chaining.commands must have shape (n, T, n_joints) with all sizes >= 1, "
                             f"got {A.shape}.")
    if not np.all(np.isfinite(A)):
        raise ParameterError("chaining.commands must be finite, got a NaN or infinite command.")
    if not _is_int(steps) or steps < 1:
        raise ParameterError(f"chaining.steps must be an integer >= 1, got {steps!r}.")
    lp = None
    if log_pref is not None:
        lp = np.asarray(log_pref, dtype=np.float64)
        if lp.ndim != 1 or not np.all(np.isfinite(lp)):
            raise ParameterError(f"chaining.log_pref must be a 1-D array of finite log-probabilities, "
                                 f"got shape {lp.shape}.")
    n = A.shape[0]
    efe = np.empty((steps, n))
    ks = np.empty(steps, dtype=np.int64)
    images: list[np.ndarray] = []
    qs: list[np.ndarray] = []
    exact = np.zeros(steps, dtype=bool)
    t0 = time.perf_counter()
    for m in range(steps):
        snap = world.snapshot()
        try:
            best_k, best_g, best_image = -1, math.inf, None
            for k in range(n):
                world.restore(snap)
                image = np.asarray(world.run(A[k]))
                g, _ = _score(score, image, m, k)
                efe[m, k] = g
                if best_image is None or g < best_g:  # strict: ties keep the lowest k
                    best_k, best_g, best_image = k, g, image.copy()
            world.restore(snap)
            image = np.array(world.run(A[best_k]), dtype=np.float64, copy=True)
        finally:
            world.release(snap)
        ks[m] = best_k
        exact[m] = bool(np.array_equal(image, best_image))
        images.append(image)
        qs.append(_score(score, image, m, None)[1])
    seconds = (time.perf_counter() - t0) / steps
    q_steps = np.stack(qs)
    comp = comp_steps = None
    if lp is not None:
        if lp.shape != q_steps.shape[1:]:
            raise ParameterError(f"chaining.log_pref must have {q_steps.shape[1]} entries, got {lp.shape[0]}.")
        comp_steps = _xlogx_over(q_steps, lp)
        comp = float(comp_steps[-1])
    return ChainResult(ks=ks, efe=efe, q_steps=q_steps, q=q_steps[-1].copy(), complexity=comp,
                       complexity_steps=comp_steps, images=np.stack(images), rewind_exact=exact,
                       seconds_per_step=seconds)
