"""Chaining motor primitives by expected free energy (paper section III): the generative model and the loop.

Hidden states ``σ`` are letters.  The agent's model, numpy only, logs in nats:

* tempered posterior ``q(σ | o) = softmax(log p(o | σ) / temperature)`` under a
  flat prior (docs/FAITHFULNESS.md row 14), ``p(o | σ)`` the Bernoulli filters of eq 7;
* preferences ``p(σ)``: 0.96 on the target, 0.01 on each other letter;
* ambiguity ``A(σ) = H(p(o | σ)) / temperature``, the expected surprise of the
  tempered likelihood (``H`` the summed per-pixel Bernoulli entropies);
* expected free energy (eq 11, sign of the ambiguity corrected; row 13)
  ``G(k) = risk + ambiguity = KL(q_k || p) + sum_i q_k(σ_i) A(σ_i)``.

:func:`greedy_chain` tries every primitive ``k`` from the current state of a rewindable world (run, look,
rewind; row 16), executes the argmin of ``G`` and repeats.  It knows nothing of pybullet or images: the world
is any :class:`ChainWorld` and the scorer any ``image -> (G, q)`` callable, such as :class:`EFEScorer`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from controllers.errors import ParameterError

__all__ = ["AMBIGUITIES", "ChainWorld", "ChainResult", "EFEScorer", "Score", "checked_score", "tempered_posterior",
           "risk", "bernoulli_entropy", "ambiguity", "expected_free_energy", "preferences", "trial_images",
           "greedy_chain"]

#: The ambiguity terms understood by :func:`ambiguity`.
AMBIGUITIES: tuple[str, ...] = ("tempered", "raw", "none")


def tempered_posterior(loglik: np.ndarray, temperature: float) -> np.ndarray:
    """``q(σ | o) = softmax(log p(o | σ) / temperature)`` along the last axis of ``loglik`` (..., m), nats in.

    ``temperature > 0``; 1 is the exact Bayesian posterior.  Computed as
    ``exp(z - max z)`` normalised: no overflow for finite log-likelihoods.
    """
    z = np.asarray(loglik, dtype=np.float64) / float(temperature)
    z = z - z.max(axis=-1, keepdims=True)
    np.exp(z, out=z)
    z /= z.sum(axis=-1, keepdims=True)
    return z


def risk(q: np.ndarray, log_pref: np.ndarray) -> float | np.ndarray:
    """``KL(q || p) = sum_i q_i (log q_i - log p_i)`` over the last axis, with ``0 log 0 = 0``, nats.

    ``q`` (..., m) and ``log_pref`` = ``log p`` (m,) or (..., m); a term with
    ``q_i > 0`` and ``p_i = 0`` is +inf.  A float for 1-D ``q``.
    """
    q = np.asarray(q, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(q > 0.0, q * (np.log(np.where(q > 0.0, q, 1.0)) - log_pref), 0.0)
    out = terms.sum(axis=-1)
    return float(out) if out.ndim == 0 else out


def bernoulli_entropy(w: np.ndarray) -> np.ndarray:
    """``H(p(o | σ_j)) = -sum_l w log w + (1 - w) log(1 - w)`` of clipped filters ``w`` (m, d), shape (m,), nats."""
    return -(w * np.log(w) + (1.0 - w) * np.log1p(-w)).sum(axis=1)


def ambiguity(entropy: np.ndarray, temperature: float, kind: str = "tempered") -> np.ndarray:
    """``A(σ)``, shape (m,), nats: ``entropy / temperature`` (``"tempered"``), ``entropy`` (``"raw"``)
    or 0 (``"none"``); ``entropy`` from :func:`bernoulli_entropy`.

    Raw, the letters' entropies differ by tens of nats while the preferences are worth at most ``ln(0.96 /
    0.01) = 4.56``, so the raw term alone would decide (docs/INVESTIGATIONS.md, "Ambiguity").
    """
    if kind == "tempered":
        return entropy / temperature
    return entropy.copy() if kind == "raw" else np.zeros(len(entropy))


def expected_free_energy(q: np.ndarray, log_pref: np.ndarray, ambiguity: np.ndarray) -> float | np.ndarray:
    """``G = risk(q, log_pref) + q . A`` for ``q`` (m,) or (B, m), ``log_pref`` and ``A`` (m,); nats, float or (B,)."""
    q = np.asarray(q, dtype=np.float64)
    out = risk(q, log_pref) + q @ np.asarray(ambiguity, dtype=np.float64)
    return float(out) if np.ndim(out) == 0 else out


def preferences(target_index: int, m: int, high: float = 0.96, low: float = 0.01) -> np.ndarray:
    """``p(σ)``, shape (m,): ``high`` on the target, ``low`` elsewhere (``high > low > 0``), normalised.

    The paper's five letters give ``0.96 + 4 * 0.01 = 1``, which is kept as is.
    """
    p = np.full(int(m), float(low))
    p[int(target_index)] = float(high)
    total = float(p.sum())
    if total != 1.0:
        p /= total
    return p


class EFEScorer:
    """``score(image) -> (G, q)`` for one target (a :data:`Score`): the model above, with a likelihood callable.

    ``loglik(o)`` gives ``log p(o | σ)``, shape (m,) or (B, m); ``temperature``
    as in :func:`tempered_posterior`; ``preferences`` and ``ambiguity`` (m,).
    """

    def __init__(self, loglik: Callable[[np.ndarray], np.ndarray], temperature: float, preferences: np.ndarray,
                 ambiguity: np.ndarray) -> None:
        self.loglik, self.temperature, self.ambiguity = loglik, temperature, ambiguity
        self.preferences, self.log_pref = preferences, np.log(preferences)

    def __call__(self, image: np.ndarray) -> tuple[float | np.ndarray, np.ndarray]:
        q = tempered_posterior(self.loglik(image), self.temperature)
        return expected_free_energy(q, self.log_pref, self.ambiguity), q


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


def trial_images(world: ChainWorld, snap: Any, commands: np.ndarray) -> Iterator[np.ndarray]:
    """The image of each row of ``commands`` (n, T, n_joints) run from ``snap``, in row order.

    A world with a ``trials(snap, commands)`` method (such as one running them in worker processes) gives
    them itself; otherwise each is ``restore(snap)`` then ``run(row)``, as the image is asked for.  Either
    way the world's state afterwards is not defined: restore before running on.
    """
    batch = getattr(world, "trials", None)
    if batch is not None:
        yield from batch(snap, commands)
        return
    for c in commands:
        world.restore(snap)
        yield np.asarray(world.run(c))


#: A scoring function: image (d,) -> (expected free energy in nats, posterior q of shape (m,)).
Score = Callable[[np.ndarray], "tuple[float, np.ndarray]"]


@dataclass(frozen=True)
class ChainResult:
    """What :func:`greedy_chain` returns (``M`` steps, ``n`` primitives, ``m`` states).

    ``ks`` (M,) the primitive chosen at each step; ``efe`` (M, n) ``G(k)`` of every candidate, nats;
    ``q_steps`` (M, m) the posterior of the image after each step, ``q`` the last; ``risk`` and
    ``risk_steps`` (M,) ``KL(q || p)`` of the final and each step's image, nats, when ``log_pref`` was
    given (else None); ``images`` (M, d) the canvas after each step; ``rewind_exact`` (M,) whether the
    executed image equals its trial bit for bit; ``seconds_per_step`` the mean wall time of a step.
    """

    ks: np.ndarray
    efe: np.ndarray
    q_steps: np.ndarray
    q: np.ndarray
    risk: float | None
    risk_steps: np.ndarray | None
    images: np.ndarray
    rewind_exact: np.ndarray
    seconds_per_step: float

    @classmethod
    def of(cls, ks: np.ndarray, efe: np.ndarray, q_steps: np.ndarray, images: np.ndarray,
           rewind_exact: np.ndarray, seconds_per_step: float, log_pref: np.ndarray | None) -> "ChainResult":
        """The result of the executed steps, with their risks when ``log_pref`` (m,) is given."""
        r = None if log_pref is None else risk(q_steps, np.asarray(log_pref, dtype=np.float64))
        return cls(ks, efe, q_steps, q_steps[-1].copy(), None if r is None else float(r[-1]), r, images,
                   rewind_exact, seconds_per_step)


def checked_score(score: Score, image: np.ndarray, step: int, k: int | None) -> tuple[float, np.ndarray]:
    """``score(image)`` as (float, float64 array); ``ParameterError`` naming candidate ``k`` (None: the
    executed primitive) and the step when ``G`` is NaN."""
    g, q = score(image)
    if math.isnan(g):
        where = f"candidate {k}" if k is not None else "the executed primitive"
        raise ParameterError(f"chaining.score returned NaN for {where} at step {step}.")
    return float(g), np.asarray(q, dtype=np.float64)


def greedy_chain(world: ChainWorld, commands: np.ndarray, score: Score, steps: int = 5,
                 log_pref: np.ndarray | None = None) -> ChainResult:
    """Chain ``steps`` (>= 1) primitives, each the argmin of the expected free energy (the paper's algorithm).

    At each step, from a snapshot of the world, the image of every ``commands[k]`` (n, T, n_joints; computed
    once, as the reservoir restarts from ``x_k`` at each use) is scored (:func:`trial_images`, in order of
    ``k``), then the primitive of lowest ``G`` (ties: the lowest ``k``) is executed and the snapshot
    released; the world is not reset between steps.  ``score`` must be deterministic; ``log_pref`` (m,),
    when given, adds the risk of each step's image to the result.
    """
    A = np.asarray(commands, dtype=np.float64)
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
            for k, image in enumerate(trial_images(world, snap, A)):
                g, _ = checked_score(score, image, m, k)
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
        qs.append(checked_score(score, image, m, None)[1])
    return ChainResult.of(ks, efe, np.stack(qs), np.stack(images), exact, (time.perf_counter() - t0) / steps,
                          log_pref)
