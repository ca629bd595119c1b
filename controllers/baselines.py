"""Repertoires of other makes on the same reservoir: the comparison the paper's conclusion asks for.

A repertoire is n primitives run from the arm's current state (:class:`PrimitiveRepertoire`: ``n``
and ``commands(T)``, shape (n, T, n_outputs)); :class:`controllers.repertoire.Repertoire` is one,
whatever made its initial states ``x`` (n, n_units).  Besides ``fep`` (algorithm 1,
``controllers.random_search``) and ``random`` (``x_k ~ N(0, 1)``), two kinds are made here with the
same arm, T, n, canvas and rollout budget (E x 2 x pairs rollouts):

- ``map-elites`` (:func:`map_elites`): MAP-Elites (pyribs) over the initial states, on a CVT archive
  of n cells; the descriptor is the pen's displacement (dx, dy), metres, and the quality the stroke's
  straightness (chord / path length in [0, 1]), so each cell keeps its cleanest stroke of that
  direction and length rather than a scribble that happens to end there.
- ``diayn-objective`` (:class:`Discriminator`): algorithm 1 unchanged (draws, schedules, antithetic
  pairs) minimising ``-(log q_phi(k | o) - log p(k))``, DIAYN's skill-discriminability reward with
  ``p(k) = 1/n``, instead of the free energy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from scipy.special import log_softmax, softmax

__all__ = ["METHODS", "PrimitiveRepertoire", "Discriminator", "map_elites", "straightness"]

#: The kinds of repertoire, in the order of a comparison table (``fep`` first: the others are paired to it).
METHODS: tuple[str, ...] = ("fep", "random", "map-elites", "diayn-objective")


class PrimitiveRepertoire(Protocol):
    """n primitives run from the arm's current state: what chaining, evaluation and the figures take."""

    @property
    def n(self) -> int: ...

    def commands(self, T: int) -> np.ndarray:
        """Commands (n, T, n_outputs) in (-1, 1) of every primitive."""


class Discriminator:
    """q_phi(k | o) = softmax(W o + b), a softmax regression on the flat image o (d,), learned online.

    Each :meth:`learn` stores the rollouts (image, k) in a ring memory of ``memory`` rows and takes ``steps``
    SGD steps of the cross-entropy on minibatches of ``batch`` rows drawn from it with ``rng``.  W and b start
    at 0, where every reward is 0.
    """

    def __init__(self, n: int, d: int, rng: np.random.Generator, lr: float = 0.1, steps: int = 2,
                 batch: int = 32, memory: int = 1024) -> None:
        self.W, self.b = np.zeros((n, d)), np.zeros(n)
        self.rng, self.lr, self.steps, self.batch = rng, lr, steps, batch
        self.O, self.k, self.filled, self.at = np.zeros((memory, d)), np.zeros(memory, dtype=np.int64), 0, 0

    def reward(self, O: np.ndarray, k: int | np.ndarray) -> np.ndarray:
        """``log q_phi(k | o) - log p(k)`` (nats) of images O (B, d) for skill(s) k, shape (B,)."""
        log_q = log_softmax(O @ self.W.T + self.b, axis=1)
        return log_q[np.arange(O.shape[0]), k] + np.log(self.W.shape[0])

    def learn(self, O: np.ndarray, k: int) -> None:
        for row in O:
            self.O[self.at], self.k[self.at] = row, k
            self.at = (self.at + 1) % self.O.shape[0]
            self.filled = min(self.filled + 1, self.O.shape[0])
        for _ in range(self.steps):
            idx = self.rng.integers(0, self.filled, size=min(self.batch, self.filled))
            X, y = self.O[idx], self.k[idx]
            G = softmax(X @ self.W.T + self.b, axis=1)
            G[np.arange(idx.size), y] -= 1.0  # d cross-entropy / d logits
            self.W -= self.lr * G.T @ X / idx.size
            self.b -= self.lr * G.mean(axis=0)

    def objective(self, O: np.ndarray, k: int) -> np.ndarray:
        """What the search minimises for rollouts O of skill k: minus the reward, scored before q learns them."""
        f = -self.reward(O, k)
        self.learn(O, k)
        return f


def straightness(paths: np.ndarray) -> np.ndarray:
    """Chord over path length of pen paths (B, T + 1, 2), in [0, 1]; 0 for a pen that does not move."""
    chord = np.linalg.norm(paths[:, -1] - paths[:, 0], axis=1)
    length = np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)
    return np.where(length > 0, chord / np.maximum(length, 1e-300), 0.0)


def map_elites(run: Callable[[np.ndarray], np.ndarray], n: int, n_units: int, rollouts: int, batch: int,
               reach: float, rng: np.random.Generator, sigma: float = 0.3,
               x_init_std: float = 1.0) -> tuple[np.ndarray, dict]:
    """MAP-Elites over initial states x (n_units,): ``rollouts`` evaluations in batches of ``batch``.

    ``run(X)`` maps states (B, n_units) to pen paths (B, T + 1, 2), metres.  The archive is a CVT of ``n``
    cells over displacements in [-reach, reach]^2; the emitter adds N(0, sigma^2) to elites, starting from ``x
    ~ N(0, x_init_std^2)``.  Returns x (n, n_units), the elites by cell (a cell left empty takes the
    unarchived start state of its index, so that there are always n), and ``{"filled": cells with an elite,
    "rollouts": evaluations made}``.
    """
    from ribs.archives import CVTArchive
    from ribs.emitters import GaussianEmitter
    from ribs.schedulers import Scheduler

    def seed() -> int:
        return int(rng.integers(2 ** 31))

    archive = CVTArchive(solution_dim=n_units, centroids=n, ranges=[(-reach, reach)] * 2, samples=max(1000, 100 * n),
                         seed=seed())
    start = rng.normal(0.0, x_init_std, size=(batch, n_units))
    emitter = GaussianEmitter(archive, sigma=sigma, initial_solutions=start, batch_size=batch, seed=seed())
    scheduler = Scheduler(archive, [emitter])
    if rollouts % batch:
        raise ValueError(f"the budget of {rollouts} rollouts is not a whole number of batches of {batch}.")
    done = 0
    while done < rollouts:
        X = scheduler.ask()
        paths = run(X)
        scheduler.tell(straightness(paths), paths[:, -1] - paths[:, 0])
        done += X.shape[0]
    elites = archive.data(["index", "solution"])
    x = np.concatenate([start, rng.normal(0.0, x_init_std, size=(max(0, n - batch), n_units))])[:n].copy()
    x[elites["index"]] = elites["solution"]
    return x, {"filled": int(len(archive)), "rollouts": done}
