"""The judge at run time: features of a drawing, the shipped network, and its readings (numpy only).

A drawing is a 64 x 64 binary image on the chaining canvas (:data:`fep_bullet.classifier.CHAIN_CANVAS`, ink
> 0.5).  :func:`features` describes it in two parts:

- its *shape*: the ink pixels, moved so that their bounding box is centred and divided by the box's longer
  side, are splatted with a Gaussian onto a 16 x 16 grid; a single stroke gives about 0.63 along its line and
  two strokes side by side about 0.86 (``1 - exp(-density)``), so scrawls and blobs show;
- its *size and build*: log of the box's longer side over :data:`LETTER_PX`, the box's aspect ratio, ink per
  pixel of box side, the share of the box that is ink, and whether the box touches the canvas edge.

:class:`Judge` is a one-hidden-layer network (ReLU) over the standardised features with a softmax over the
20 letters and :data:`NONE` ("reads as no letter").  Its reading of a drawing is the most probable class; a
letter is *read* only when its probability reaches :attr:`Judge.threshold` (the reject option), and a drawing
is *legible as L* when it is read as L.  The network's weights come from :mod:`fep_bullet.judge.train`; the
shipped model is ``fep_bullet/judge/data/model.npz`` (:func:`Judge.default`).
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.repertoire import read_npz, save_npz

from ..errors import DataError, InputError
from ..letters import LETTERS, check_letter

__all__ = ["CLASSES", "DATA_DIR", "GRID", "LETTER_PX", "MODEL_PATH", "NONE", "N_FEATURES", "N_GEOMETRY", "SIGMA",
           "SIZE", "SPAN", "Judge", "Reading", "Readings", "check_images", "features", "file_sha256"]

#: The class "reads as no letter"; ``read_as`` is None for it.
NONE = "none"

#: The judge's classes: the data set's 20 letters, then :data:`NONE`.
CLASSES: tuple[str, ...] = LETTERS + (NONE,)

#: Side of the drawings, pixels (the chaining canvas).
SIZE = 64

#: Side of the shape grid of :func:`features`.
GRID = 16

#: The data set's median letter extent on the chaining canvas, pixels (0.7 m of 2 m over 64 px).
LETTER_PX = 22.4

#: Where the shipped model and the labelled drawings live.
DATA_DIR = Path(__file__).resolve().parent / "data"

#: The shipped model.
MODEL_PATH = DATA_DIR / "model.npz"

#: Width of the splat, in units of the bounding box's longer side.
SIGMA = 0.06

#: The shape grid covers [-SPAN, SPAN] of the box's longer side around the box's centre.
SPAN = 0.6

#: The size-and-build features, after the shape grid.
N_GEOMETRY = 5
N_FEATURES = GRID * GRID + N_GEOMETRY

_KIND = "fep-bullet judge"
_FORMAT_VERSION = 1
_MIN_INK = 3  # fewer ink pixels than this: the drawing is blank
_CENTRES = np.linspace(-SPAN, SPAN, GRID)


def check_images(images: np.ndarray) -> np.ndarray:
    """Drawings as a float64 array (B, 4096); one drawing may be (4096,) or (64, 64), several (B, 64, 64).

    ``InputError`` for another shape, a non-finite value or a value outside [0, 1].
    """
    a = np.asarray(images)
    if a.dtype == bool:
        a = a.astype(np.float64)
    if a.dtype.kind not in "fiu":
        raise InputError(f"a drawing must hold numbers, got an array of dtype {a.dtype}.")
    a = np.asarray(a, dtype=np.float64)
    d = SIZE * SIZE
    if a.shape in ((d,), (SIZE, SIZE)):
        a = a.reshape(1, d)
    elif a.ndim == 3 and a.shape[1:] == (SIZE, SIZE):
        a = a.reshape(a.shape[0], d)
    elif not (a.ndim == 2 and a.shape[1] == d):
        raise InputError(f"a drawing must have shape ({SIZE}, {SIZE}) or ({d},) (several: (B, {d}) or "
                         f"(B, {SIZE}, {SIZE})), got {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise InputError("a drawing holds a NaN or infinite value; pixels must be in [0, 1].")
    if a.size and (a.min() < 0.0 or a.max() > 1.0):
        raise InputError(f"a drawing's pixels must be in [0, 1], got values in [{a.min():g}, {a.max():g}].")
    return a


def _one(ink: np.ndarray, out: np.ndarray) -> None:
    """Features of one binary image (64, 64) into ``out`` (N_FEATURES,); all zeros for a blank one."""
    rows, cols = np.nonzero(ink)
    n = rows.size
    if n < _MIN_INK:
        out[:] = 0.0
        return
    r0, r1, c0, c1 = rows.min(), rows.max(), cols.min(), cols.max()
    h, w = r1 - r0 + 1, c1 - c0 + 1
    side = float(max(h, w))
    u = (cols - 0.5 * (c0 + c1)) / side
    v = (rows - 0.5 * (r0 + r1)) / side
    gx = np.exp(-0.5 * ((u[:, None] - _CENTRES) / SIGMA) ** 2)   # (n, GRID)
    gy = np.exp(-0.5 * ((v[:, None] - _CENTRES) / SIGMA) ** 2)
    # A stroke of unit length crosses about `side` pixels: dividing by side * sigma * sqrt(2 pi) makes its
    # density about 1 whatever the drawing's size.
    density = (gy.T @ gx) / (side * SIGMA * math.sqrt(2.0 * math.pi))
    out[:GRID * GRID] = 1.0 - np.exp(-density.reshape(-1))
    edge = r0 == 0 or c0 == 0 or r1 == SIZE - 1 or c1 == SIZE - 1
    out[GRID * GRID:] = (math.log(side / LETTER_PX), math.log(h / w), math.log(n / side), n / float(h * w),
                         1.0 if edge else 0.0)


def features(images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Features (B, N_FEATURES) of drawings (see the module docstring) and which are blank (B,) bool."""
    a = check_images(images)
    ink = a.reshape(-1, SIZE, SIZE) > 0.5
    out = np.empty((a.shape[0], N_FEATURES))
    for i in range(a.shape[0]):
        _one(ink[i], out[i])
    blank = ink.reshape(a.shape[0], -1).sum(axis=1) < _MIN_INK
    return out, blank


@dataclass(frozen=True)
class Reading:
    """One drawing's reading: the letter it reads as (None: no letter), the probability of that reading, and
    the probability of each class (:data:`CLASSES`)."""

    read_as: str | None
    confidence: float
    probabilities: np.ndarray

    def legible(self, letter: str) -> bool:
        """Whether the drawing reads as ``letter`` (``DataError`` for an unknown letter)."""
        check_letter(letter)
        return self.read_as == letter


@dataclass(frozen=True)
class Readings:
    """The readings of a batch of drawings: ``read_as`` (B,) letters or None, ``confidence`` (B,) in [0, 1] (the
    probability of the reading: of the letter read, or that it is none of the letters), ``probabilities``
    (B, 21)."""

    read_as: tuple[str | None, ...]
    confidence: np.ndarray
    probabilities: np.ndarray

    def __len__(self) -> int:
        return len(self.read_as)

    def __getitem__(self, i: int) -> Reading:
        return Reading(self.read_as[i], float(self.confidence[i]), self.probabilities[i])

    def __iter__(self) -> Iterator[Reading]:
        return (self[i] for i in range(len(self)))

    def legible(self, letter: str) -> np.ndarray:
        """Which drawings read as ``letter``, (B,) bool (``DataError`` for an unknown letter)."""
        check_letter(letter)
        return np.array([r == letter for r in self.read_as], dtype=bool)


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass
class Judge:
    """A trained judge: feature standardisation ``mean``, ``scale`` (N_FEATURES,), hidden layer ``w1``
    (N_FEATURES, H), ``b1`` (H,), output layer ``w2`` (H, 21), ``b2`` (21,), and the reject ``threshold`` in
    (0, 1]; ``info`` holds numbers about its training, for the record only."""

    mean: np.ndarray
    scale: np.ndarray
    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: np.ndarray
    threshold: float
    info: dict

    def __post_init__(self) -> None:
        arrays = [np.asarray(getattr(self, k), dtype=np.float64) for k in ("mean", "scale", "w1", "b1", "w2", "b2")]
        self.mean, self.scale, self.w1, self.b1, self.w2, self.b2 = arrays
        hidden = self.b1.shape[0] if self.b1.ndim == 1 else -1
        shapes = {"mean": (N_FEATURES,), "scale": (N_FEATURES,), "w1": (N_FEATURES, hidden), "b1": (hidden,),
                  "w2": (hidden, len(CLASSES)), "b2": (len(CLASSES),)}
        for (name, want), a in zip(shapes.items(), arrays):
            if a.shape != want or not np.all(np.isfinite(a)):
                raise InputError(f"the judge's {name} must be a finite array of shape {want}, got {a.shape}.")
        if not np.all(self.scale > 0):
            raise InputError("the judge's feature scales must be > 0.")
        if not (isinstance(self.threshold, (int, float)) and 0.0 < float(self.threshold) <= 1.0):
            raise InputError(f"the judge's threshold must be in (0, 1], got {self.threshold!r}.")
        self.threshold = float(self.threshold)

    @classmethod
    def default(cls) -> "Judge":
        """The shipped model, read once per process."""
        return _default()

    def probabilities(self, images: np.ndarray) -> np.ndarray:
        """Class probabilities (B, 21) of drawings (:func:`check_images`'s shapes); a blank drawing is
        :data:`NONE` with probability 1."""
        x, blank = features(images)
        hidden = np.maximum((x - self.mean) / self.scale @ self.w1 + self.b1, 0.0)
        z = hidden @ self.w2 + self.b2
        z -= z.max(axis=1, keepdims=True)
        p = np.exp(z)
        p /= p.sum(axis=1, keepdims=True)
        p[blank] = 0.0
        p[blank, -1] = 1.0
        return p

    def read(self, images: np.ndarray) -> Readings:
        """The readings of drawings: the most probable letter when its probability reaches :attr:`threshold`
        (and that of :data:`NONE`), with that probability as confidence; else no letter (None), with
        confidence ``1 -`` the most probable letter's probability."""
        p = self.probabilities(images)
        letters = p[:, :len(LETTERS)]
        top = np.argmax(letters, axis=1)
        best = letters[np.arange(p.shape[0]), top]
        is_letter = (best >= self.threshold) & (best >= p[:, -1])
        read_as = tuple(LETTERS[k] if ok else None for k, ok in zip(top, is_letter))
        return Readings(read_as, np.where(is_letter, best, 1.0 - best), p)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """What :meth:`save` writes: weights in float32 (the file stays small), the rest as plain arrays."""
        out = {"kind": np.array(_KIND), "format_version": np.array(_FORMAT_VERSION, dtype=np.int64),
               "classes": np.array(CLASSES), "grid": np.array(GRID, dtype=np.int64),
               "threshold": np.array(self.threshold)}
        for k in ("mean", "scale", "w1", "b1", "w2", "b2"):
            out[k] = getattr(self, k).astype(np.float32)
        for key, value in self.info.items():
            if isinstance(value, (int, float, str)) and not isinstance(value, bool):
                out[f"info_{key}"] = np.array(value)
        return out

    def save(self, path: str | os.PathLike) -> None:
        """Write the judge as an uncompressed ``.npz`` atomically, the same bytes for the same judge."""
        save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Judge":
        """Read a file written by :meth:`save`; ``DataError`` (one sentence naming it) if missing or foreign."""
        path = Path(path)
        data = read_npz(path, "judge", DataError)
        kind = data.get("kind")
        if kind is None or kind.dtype.kind != "U" or str(kind) != _KIND:
            raise DataError(f"{path} is not a fep-bullet judge file.")
        version = data.get("format_version")
        if version is None or version.shape != () or int(version) != _FORMAT_VERSION:
            raise DataError(f"{path} has judge format version {None if version is None else version.tolist()!r}; "
                            f"this fep-bullet reads version {_FORMAT_VERSION}.")
        try:
            if tuple(str(c) for c in data["classes"]) != CLASSES or int(data["grid"]) != GRID:
                raise DataError(f"{path} was trained on other classes or another feature grid.")
            info = {k[5:]: v.item() for k, v in data.items() if k.startswith("info_") and v.shape == ()}
            return cls(*(data[k] for k in ("mean", "scale", "w1", "b1", "w2", "b2")),
                       threshold=float(data["threshold"]), info=info)
        except KeyError as exc:
            raise DataError(f"{path} lacks the judge array {exc.args[0]!r}.") from None
        except InputError as exc:
            raise DataError(f"{path} holds an inconsistent judge ({exc}).") from None


@functools.lru_cache(maxsize=1)
def _default() -> Judge:
    return Judge.load(MODEL_PATH)
