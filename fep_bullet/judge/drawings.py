"""Drawings the judge learns from: data-set letters varied as a chain might draw them, and drawings that are no letter.

Every function takes a letter's pen path in canvas metres (:func:`fep_bullet.classifier.place_letter`: the
pen starts at the origin, the canvas centre) and a seeded ``numpy.random.Generator``, and returns the pieces
of ink (a list of paths (T, 2), each drawn as a polyline) that :func:`render` puts on the chaining canvas.

- :func:`vary` keeps the letter legible: a moderate change of size (0.6x-2x), rotation, shear and aspect,
  a smooth jitter of the stroke, and sometimes the path cut into straight pieces, part of it drawn twice, a
  short hook at the end, a short lead-in from the pen's start, or the whole letter moved.
- The negatives make it illegible: :func:`tiny` (under half the size), :func:`partial` (a prefix or
  a suffix of under 60%), :func:`cut` (a middle part of 25-55% removed), :func:`overlaid` (large extra strokes
  or a second letter), and from nothing: :func:`random_chain` (arcs one after another, like primitives),
  :func:`retraced` (a few short strokes drawn back and forth) and :func:`blob` (a tangle a few pixels across).
"""

from __future__ import annotations

import math

import numpy as np

from ..canvas import Canvas
from ..classifier import CHAIN_CANVAS

__all__ = ["PX", "blob", "cut", "extent", "overlaid", "partial", "random_chain", "render", "retraced", "tiny",
           "vary"]

#: One pixel of the chaining canvas, metres.
PX = float(CHAIN_CANVAS.extent) / CHAIN_CANVAS.size

Pieces = list[np.ndarray]


def render(pieces: Pieces, canvas: Canvas | None = None) -> np.ndarray:
    """The image (4096,) in {0, 1} of some pieces of ink on the chaining canvas."""
    c = canvas or Canvas(CHAIN_CANVAS)
    c.clear()
    for p in pieces:
        c.draw(np.asarray(p, dtype=np.float64))
    return c.image.reshape(-1).copy()


def extent(path: np.ndarray) -> float:
    """``max(x extent, y extent)`` of a path, metres."""
    return float(np.ptp(path, axis=0).max())


def _linear(rng: np.random.Generator, scale: float) -> np.ndarray:
    """A random 2 x 2 map: overall ``scale``, aspect within 15%, shear up to 0.3, rotation up to 15 degrees."""
    a = math.exp(rng.uniform(-0.15, 0.15))
    k = rng.uniform(-0.3, 0.3)
    t = math.radians(rng.uniform(-15.0, 15.0))
    rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    return scale * rot @ np.array([[1.0, k], [0.0, 1.0]]) @ np.diag([a, 1.0 / a])


def _jitter(path: np.ndarray, rng: np.random.Generator, amplitude: float) -> np.ndarray:
    """The path with a smooth displacement of about ``amplitude`` metres (three random sines per axis)."""
    t = np.linspace(0.0, 1.0, path.shape[0])[:, None]
    f = rng.uniform(0.5, 3.0, size=(3, 2))
    phase = rng.uniform(0.0, 2 * math.pi, size=(3, 2))
    amp = rng.normal(0.0, amplitude, size=(3, 2))
    return path + np.einsum("kd,tkd->td", amp, np.sin(2 * math.pi * f[None] * t[:, :, None] + phase[None]))


def _polyline(path: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The path through 5-12 of its points equally spaced along it: straight pieces."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    if s[-1] <= 0:
        return path
    n = int(rng.integers(5, 13))
    idx = np.searchsorted(s, np.linspace(0.0, s[-1], n)).clip(0, path.shape[0] - 1)
    return path[np.unique(idx)]


def _retrace(path: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The path with a part of 10-35% of it drawn back and forth once more."""
    n = path.shape[0]
    length = max(2, int(rng.uniform(0.1, 0.35) * n))
    a = int(rng.integers(0, max(1, n - length)))
    b = a + length
    return np.concatenate([path[:b], path[a:b][::-1], path[a:]])


def _arc(start: np.ndarray, heading: float, length: float, turn: float, points: int = 24) -> np.ndarray:
    """A circular arc (points, 2) from ``start``, initial ``heading`` (rad), total ``turn`` (rad)."""
    s = np.linspace(0.0, 1.0, points)
    h = heading + turn * s
    step = length / (points - 1)
    xy = np.cumsum(np.stack([np.cos(h), np.sin(h)], axis=1) * step, axis=0) - np.array([math.cos(heading),
                                                                                         math.sin(heading)]) * step
    return start + xy


def vary(path: np.ndarray, rng: np.random.Generator) -> Pieces:
    """A legible variant of a letter's path (module docstring)."""
    p = path @ _linear(rng, math.exp(rng.uniform(math.log(0.6), math.log(2.0)))).T
    size = max(extent(p), PX)
    p = _jitter(p, rng, rng.uniform(0.0, 0.04) * size)
    if rng.random() < 0.35:
        p = _polyline(p, rng)
    if rng.random() < 0.3:
        p = _retrace(p, rng)
    if rng.random() < 0.2:  # a short hook at the end
        d = p[-1] - p[-2] if p.shape[0] > 1 else np.array([1.0, 0.0])
        p = np.concatenate([p, _arc(p[-1], math.atan2(d[1], d[0]), rng.uniform(0.05, 0.15) * size,
                                    rng.normal(0.0, 2.5))[1:]])
    if rng.random() < 0.2:  # the letter starts a little away from the pen's start, joined to it
        p = np.concatenate([np.zeros((1, 2)), p + rng.normal(0.0, 0.12 * size, size=2)])
    p = p - p[0] + rng.uniform(-0.25, 0.25, size=2) * (rng.random() < 0.3)
    if rng.random() < 0.15:  # a short stray stroke beside it
        start = p[int(rng.integers(p.shape[0]))] + rng.normal(0.0, 0.3 * size, size=2)
        return [p, _arc(start, rng.uniform(0, 2 * math.pi), rng.uniform(0.15, 0.45) * size, rng.normal(0.0, 1.0))]
    return [p]


def tiny(path: np.ndarray, rng: np.random.Generator) -> Pieces:
    """The letter at 0.12x-0.45x of its size: too small to read."""
    return [path @ _linear(rng, math.exp(rng.uniform(math.log(0.12), math.log(0.45)))).T]


def _resized(path: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return path @ _linear(rng, math.exp(rng.uniform(math.log(0.6), math.log(1.6)))).T


def partial(path: np.ndarray, rng: np.random.Generator) -> Pieces:
    """A prefix or a suffix of 15-60% of the letter's path (a suffix is moved to start at the pen's start)."""
    p = _resized(path, rng)
    n = p.shape[0]
    keep = max(2, int(rng.uniform(0.15, 0.6) * n))
    q = p[:keep] if rng.random() < 0.5 else p[n - keep:]
    return [q - q[0]]


def cut(path: np.ndarray, rng: np.random.Generator) -> Pieces:
    """The letter with a middle part of 25-55% of its path removed, the two ends left apart or joined."""
    p = _resized(path, rng)
    n = p.shape[0]
    length = int(rng.uniform(0.25, 0.55) * n)
    a = int(rng.integers(1, max(2, n - length - 1)))
    b = min(n - 1, a + length)
    if rng.random() < 0.5:
        return [p[:a + 1], p[b:]]
    return [np.concatenate([p[:a + 1], p[b:]])]


def overlaid(path: np.ndarray, rng: np.random.Generator, other: np.ndarray | None = None) -> Pieces:
    """The letter with 1-3 large extra strokes (arcs of 0.9-2 times its size), or with ``other`` (another
    letter's path) drawn over it when given."""
    p = _resized(path, rng)
    size = max(extent(p), PX)
    pieces = [p]
    if other is not None:
        q = _resized(other, rng)
        return pieces + [q - q[0] + p[int(rng.integers(p.shape[0]))] + rng.normal(0.0, 0.2 * size, size=2)]
    for _ in range(int(rng.integers(1, 4))):
        start = p[int(rng.integers(p.shape[0]))] + rng.normal(0.0, 0.15 * size, size=2)
        pieces.append(_arc(start, rng.uniform(0, 2 * math.pi), rng.uniform(0.9, 2.0) * size, rng.normal(0.0, 2.0)))
    return pieces


def random_chain(rng: np.random.Generator, arcs: int | None = None) -> Pieces:
    """1-8 arcs (0.08-0.6 m long, turning by N(0, 2.5) rad) drawn one after another from the pen's start."""
    arcs = int(rng.integers(1, 9)) if arcs is None else arcs
    pieces, start, heading = [], np.zeros(2), rng.uniform(0, 2 * math.pi)
    for _ in range(arcs):
        turn = rng.normal(0.0, 2.5)
        a = _arc(start, heading, rng.uniform(0.08, 0.6), turn)
        pieces.append(a)
        start = a[-1]
        heading = heading + turn + rng.normal(0.0, 1.0) + (math.pi if rng.random() < 0.25 else 0.0)
    return [np.concatenate(pieces)]


def retraced(rng: np.random.Generator) -> Pieces:
    """1-3 short arcs (0.1-0.45 m) one after another, each drawn back and forth 2-4 times, half of them with a
    small tangle on the way: thin strokes and smudges, as a chain of a few short primitives reused makes."""
    out, start, heading = [], np.zeros(2), rng.uniform(0, 2 * math.pi)
    for _ in range(int(rng.integers(1, 4))):
        a = _arc(start, heading, rng.uniform(0.1, 0.45), rng.normal(0.0, 1.5))
        for j in range(int(rng.integers(2, 5))):
            out.append(a[::-1] if j % 2 else a)
            a = a + rng.normal(0.0, 0.3 * PX, size=a.shape)
        start = out[-1][-1]
        heading = rng.uniform(0, 2 * math.pi)
    p = np.concatenate(out)
    if rng.random() < 0.5:  # a smudge on it: a tangle 2-6 pixels across
        knot = random_chain(rng, int(rng.integers(4, 9)))[0]
        knot = knot * (rng.uniform(2.0, 6.0) * PX / max(extent(knot), 1e-9))
        i = int(rng.integers(p.shape[0]))
        p = np.concatenate([p[:i + 1], knot - knot[0] + p[i], p[i:]])
    return [p]


def blob(rng: np.random.Generator) -> Pieces:
    """A tangle of 5-15 arcs shrunk to 4-18 pixels across."""
    p = random_chain(rng, int(rng.integers(5, 16)))[0]
    target = rng.uniform(4.0, 18.0) * PX
    return [p * (target / max(extent(p), 1e-9))]
