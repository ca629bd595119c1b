"""Planners that chain primitives by expected free energy: greedy (the paper's) and beam search.

Both drive a :class:`controllers.chaining.ChainWorld` (run, look, rewind) with a ``score(image) -> (G,
q)`` callable and return a :class:`controllers.chaining.ChainResult`; :func:`planner` picks one by name
(``--planner greedy|beam``).  Greedy (:func:`controllers.chaining.greedy_chain`) executes, at each of the
``M`` steps, the primitive whose own image has the lowest ``G`` (eq 11 with the ambiguity added, nats;
docs/FAITHFULNESS.md row 13); :func:`beam_chain` minimises ``G`` of the drawing after all ``M``
primitives, never above greedy's.  The world is deterministic and rewinds exactly (row 16), so the plan
is made once, from the state at the call, and not revised while it is executed.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

import numpy as np

from controllers.chaining import ChainResult, ChainWorld, Score, checked_score, greedy_chain, trial_images
from controllers.errors import ParameterError, is_int

__all__ = ["PLANNERS", "Planner", "beam_chain", "beam_rollouts", "planner"]

#: The planners :func:`planner` knows.
PLANNERS: tuple[str, ...] = ("greedy", "beam")

#: ``plan(world, commands, score, steps, log_pref=None) -> ChainResult``.
Planner = Callable[..., ChainResult]


def beam_rollouts(n: int, steps: int, width: int) -> int:
    """Number of ``world.run`` calls :func:`beam_chain` makes: ``n * sum_m b_m + sum_{m>=1} b_m + 1``.

    ``b_0 = 1`` and ``b_m = min(width, n * b_{m-1})`` prefixes are kept at depths ``m = 1 .. steps - 1``;
    each is extended by all ``n`` primitives (trials), and each kept prefix is entered once more to
    snapshot it (one run), as is the final sequence's last primitive.  Width 1 gives greedy's ``steps * (n + 1)``.
    """
    kept, total, beam = 0, 0, 1
    for m in range(steps):
        total += n * beam
        if m < steps - 1:
            beam = min(width, n * beam)
            kept += beam
    return total + kept + 1


class _Node:
    """A kept prefix: its world snapshot, its primitives, its executed and trial images, and its children's G."""

    __slots__ = ("snap", "ks", "parent", "image", "trial_image", "efe")

    def __init__(self, snap, ks, parent, image, trial_image) -> None:
        self.snap, self.ks, self.parent = snap, ks, parent
        self.image, self.trial_image = image, trial_image
        self.efe: np.ndarray | None = None  # G of each child, shape (n,), filled when the node is extended


def beam_chain(world: ChainWorld, commands: np.ndarray, score: Score, steps: int = 5, width: int = 3,
               log_pref: np.ndarray | None = None) -> ChainResult:
    """Chain ``steps`` (M >= 1) primitives minimising ``G`` (nats) of the final drawing, keeping ``width`` (B >= 1)
    prefixes per depth.

    ``commands`` (n, T, n_joints) and ``score(image) -> (G, q)`` (deterministic) are greedy's
    (:func:`controllers.chaining.greedy_chain`).  Depth by depth every kept prefix (a snapshot) is
    extended by every ``k`` (:func:`controllers.chaining.trial_images`, scored in order of ``k``); the B
    extensions of lowest ``G`` are kept (ties: earlier prefix, then lower ``k``, so width 1 makes greedy's
    choices), the last giving way to greedy's own prefix when that one is not among them, so the final
    ``G`` is never above greedy's.  A kept extension is entered by restoring its parent, running its last
    primitive once more and snapshotting it; at the last depth the best is executed so, every snapshot is
    released, and the world ends after the chosen sequence (reset it before the chain).  The world makes
    :func:`beam_rollouts` runs.  ``efe[m, k]`` is ``G`` of ``k`` tried after ``ks[:m]``, so width 1 gives
    greedy's :class:`~controllers.chaining.ChainResult` bit for bit; ``log_pref`` (m,) adds the risks.
    ``ParameterError`` if ``commands`` is not a finite (n, T, n_joints) array, ``steps`` or ``width`` not an
    integer >= 1, or ``score`` returns NaN.
    """
    A = np.asarray(commands, dtype=np.float64)
    if A.ndim != 3 or min(A.shape) < 1 or not np.all(np.isfinite(A)):
        raise ParameterError(f"chaining.commands must be a finite array of shape (n, T, n_joints) with all "
                             f"sizes >= 1, got shape {A.shape}.")
    for name, v in (("steps", steps), ("width", width)):
        if not is_int(v) or v < 1:
            raise ParameterError(f"chaining.{name} must be an integer >= 1, got {v!r}.")
    n = A.shape[0]
    t0 = time.perf_counter()
    root = _Node(world.snapshot(), (), None, None, None)
    beam, live = [root], [root]
    greedy = 0  # rank in the beam of the prefix greedy would have drawn, which is always kept
    try:
        for m in range(steps):
            cands: list[tuple[float, int, int, np.ndarray]] = []  # (G, prefix rank, k, trial image)
            for rank, node in enumerate(beam):
                node.efe = np.empty(n)
                for k, image in enumerate(trial_images(world, node.snap, A)):
                    image = np.array(image, dtype=np.float64, copy=True)
                    node.efe[k] = checked_score(score, image, m, k)[0]
                    cands.append((node.efe[k], rank, k, image))
            cands.sort(key=lambda c: c[:3])
            last = m == steps - 1
            kept = cands[:1 if last else width]
            if not last:  # keep greedy's own step from its prefix, so the result is never worse than greedy's
                ahead = next(c for c in cands if c[1] == greedy)
                if not any(c is ahead for c in kept):
                    kept[-1] = ahead
                greedy = next(i for i, c in enumerate(kept) if c is ahead)
            children = []
            for g, rank, k, trial in kept:
                parent = beam[rank]
                world.restore(parent.snap)
                image = np.array(world.run(A[k]), dtype=np.float64, copy=True)
                children.append(_Node(None if last else world.snapshot(), parent.ks + (k,), parent, image, trial))
                if not last:
                    live.append(children[-1])
            for node in beam:  # parents are no longer needed once their children are entered
                world.release(node.snap)
                live.remove(node)
            beam = children
    finally:
        for node in live:
            world.release(node.snap)
    path = [beam[0]]
    while path[-1].parent is not root:
        path.append(path[-1].parent)
    path.reverse()
    images = np.stack([node.image for node in path])
    q_steps = np.stack([checked_score(score, image, m, path[m].ks[-1])[1] for m, image in enumerate(images)])
    return ChainResult.of(np.array(path[-1].ks, dtype=np.int64), np.stack([p.parent.efe for p in path]), q_steps,
                          images, np.array([np.array_equal(p.image, p.trial_image) for p in path]),
                          (time.perf_counter() - t0) / steps, log_pref)


def planner(name: str, width: int | None = None) -> Planner:
    """The planner called ``name`` (one of :data:`PLANNERS`), as ``plan(world, commands, score, steps, log_pref)``.

    ``width`` is the beam's B (default 3); greedy takes only None or 1.  ``ParameterError`` otherwise, or
    for an unknown name.
    """
    if name == "greedy":
        if width not in (None, 1):
            raise ParameterError(f"the greedy planner keeps one prefix; got width {width!r} (use 'beam').")
        return greedy_chain
    if name == "beam":
        width = 3 if width is None else width
        if not is_int(width) or width < 1:
            raise ParameterError(f"the beam width must be an integer >= 1, got {width!r}.")
        return functools.partial(beam_chain, width=int(width))
    raise ParameterError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}.")
