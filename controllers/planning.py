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
from dataclasses import dataclass

import numpy as np

from controllers.chaining import ChainResult, ChainWorld, Score, checked_score, greedy_chain, trial_images
from controllers.errors import ParameterError, is_int

__all__ = ["PLANNERS", "Planner", "TraceResult", "beam_chain", "beam_rollouts", "planner", "trace_chain"]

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



@dataclass(frozen=True)
class TraceResult:
    """What :func:`trace_chain` returns for ``M`` executed actions: ``ks`` (M,) the primitives, ``durations``
    (M,) their control steps, ``efe`` (M,) the ``G`` of each (nats), ``progress`` (M,) the template index
    reached after each, ``images`` (M, d) the canvas after each, ``rewind_exact`` (M,) whether each executed
    run drew exactly its trial's pen path, ``written`` whether the template's end was reached, and
    ``seconds_per_step`` the mean wall time per executed action."""

    ks: np.ndarray
    durations: np.ndarray
    efe: np.ndarray
    progress: np.ndarray
    images: np.ndarray
    rewind_exact: np.ndarray
    written: bool
    seconds_per_step: float


def _trial(world, snap, commands: np.ndarray) -> np.ndarray:
    """The pen path of ``commands`` run from ``snap``."""
    world.restore(snap)
    return world.run_path(commands)[1]


class _Plan:
    """A kept plan: its world snapshot (None once released), its actions ``(k, t, j, G)``, its progress ``j``,
    its summed ``G``, the trial pen path of each action, and its best prefix (summed ``G``, length)."""

    __slots__ = ("snap", "actions", "j", "g", "trials", "best")

    def __init__(self, snap, actions, j, g, trials, best) -> None:
        self.snap, self.actions, self.j, self.g, self.trials, self.best = snap, actions, j, g, trials, best


def trace_chain(world, commands: np.ndarray, model, max_steps: int = 30, width: int = 4,
                per_primitive: int = 2, patience: int = 2) -> TraceResult:
    """Chain primitives, each run for a chosen number of steps, tracing ``model``'s template
    (:class:`controllers.tracing.PathModel`) by least expected free energy, keeping ``width`` plans.

    ``world`` is a :class:`controllers.chaining.ChainWorld` whose ``run_path(commands)`` returns the image
    and the pen path ((T + 1, 2) canvas metres, from the pen now).  From each kept plan every primitive ``k``
    of ``commands`` (n, T, n_joints) is tried in full, and ``model.options`` gives its ``per_primitive`` best
    durations with their ``G``.  The ``width`` extensions of least summed ``G`` are kept (ties: the earlier
    plan, then the lower ``k``, then the shorter run).  A plan may take up to ``patience`` actions in a row
    that do not lower its summed ``G`` below its best so far (a detour); then, or once the template is
    written, or after ``max_steps`` actions, it is not extended.  The best prefix of any plan (least summed
    ``G``; the empty one has 0) is executed again from the state at the call, where the world is left.
    ``ParameterError`` for a wrong ``commands`` shape or a count below 1.
    """
    A = np.asarray(commands, dtype=np.float64)
    if A.ndim != 3 or min(A.shape) < 1 or not np.all(np.isfinite(A)):
        raise ParameterError(f"chaining.commands must be a finite array of shape (n, T, n_joints) with all "
                             f"sizes >= 1, got shape {A.shape}.")
    for name, v in (("max_steps", max_steps), ("width", width), ("per_primitive", per_primitive),
                    ("patience", patience)):
        if not is_int(v) or v < 1:
            raise ParameterError(f"chaining.{name} must be an integer >= 1, got {v!r}.")
    t0 = time.perf_counter()
    root = world.snapshot()
    beam = [_Plan(root, (), 0, 0.0, (), (0.0, 0))]
    best = beam[0]
    try:
        for _ in range(max_steps):
            grown = []  # (summed G, plan rank, k, t, j', G, trial pen path)
            for rank, plan in enumerate(beam):
                pens = np.stack([_trial(world, plan.snap, a) for a in A])
                for k, opts in enumerate(model.options(pens, plan.j, per_primitive)):
                    grown += [(plan.g + g, rank, k, t, j, g, pens[k, :t + 1]) for g, t, j in opts]
            grown.sort(key=lambda c: c[:4])
            children = []
            for total, rank, k, t, j, g, trial in grown[:width]:
                parent = beam[rank]
                prefix = (total, len(parent.actions) + 1) if total < parent.best[0] else parent.best
                go_on = j < model.end and len(parent.actions) + 1 - prefix[1] < patience
                world.restore(parent.snap)
                world.run_path(A[k][:t])
                children.append(_Plan(world.snapshot() if go_on else None, parent.actions + ((k, t, j, g),), j,
                                      total, parent.trials + (trial,), prefix))
            for plan in beam:
                if plan.snap is not root:
                    world.release(plan.snap)
                plan.snap = None
            for c in children:
                if c.best[0] < best.best[0]:
                    best = c
            beam = [c for c in children if c.snap is not None]
            if not beam:
                break
        actions, trials = best.actions[:best.best[1]], best.trials[:best.best[1]]
        world.restore(root)
        images, exact = [], []
        for (k, t, _, _), trial in zip(actions, trials):
            image, pen = world.run_path(A[k][:t])
            images.append(np.array(image, dtype=np.float64, copy=True))
            exact.append(bool(np.array_equal(pen, trial)))
    finally:
        for plan in beam:
            if plan.snap is not None:
                world.release(plan.snap)
        world.release(root)
    k, t, j, g = (np.array(v) for v in zip(*actions)) if actions else (np.zeros(0),) * 4
    return TraceResult(k.astype(np.int64), t.astype(np.int64), g.astype(np.float64), j.astype(np.int64),
                       np.stack(images) if images else np.zeros((0, 0)), np.array(exact, dtype=bool),
                       bool(actions) and int(j[-1]) >= model.end, (time.perf_counter() - t0) / max(len(actions), 1))
