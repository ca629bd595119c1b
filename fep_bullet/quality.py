"""How much a drawing looks like its letter: a measure the planner never sees.

The planner scores drawings with the letter classifier
(:mod:`fep_bullet.classifier`), whose posterior is relative to the letters it
knows: a drawing only has to be less unlike the target than unlike the
others.  This module judges the drawing itself, against the handwritten
letters of the data set, and the planner never calls it.

Distance
--------
A drawing and a letter are binary images on the chaining canvas, the letter
rendered exactly as the classifier renders it (:func:`fep_bullet.classifier.letter_images`:
pen start at the canvas origin, one global scale).  Their *symmetric chamfer
distance*, in pixels, is the mean of two directed means: over the drawing's
ink pixels, the Euclidean distance to the nearest letter ink pixel, and over
the letter's ink pixels, the distance to the nearest drawing ink pixel.  It is
0 for identical images, ``k`` for a straight stroke and its copy moved ``k``
pixels across, and it grows both when the drawing has ink far from the letter
(a scribble) and when parts of the letter are missing (a fragment).  An empty
image has no nearest pixel; its distances count as the canvas diagonal
(:data:`EMPTY_PX`, 90.5 px on 64 x 64), the largest distance on the canvas.

The distance of a drawing to a letter is its smallest distance to any
TRAIN-split sample of that letter: it is near 0 when the drawing resembles the
way some human wrote the letter.

Scale
-----
Per letter, two calibration sets fix a linear scale::

    quality = (d_scribble - d) / (d_scribble - d_human)

``d_human`` is the median distance of the letter's TEST-split samples
(rendered the same way, never among the references); ``d_scribble`` the
median distance of random chains of ``M`` primitives (built by
:func:`fep_bullet.experiments.drawing.scribble_images` from seeded
Generators).  So a typical human letter scores 1 and a typical scribble 0;
the scale is not clipped (the blank canvas scores far below 0, a training
sample itself above 1).  Neither set looks at what a planner drew.

A drawing *looks like its letter* when its quality is at least that of the
5th percentile of the letter's own TEST samples (:data:`HUMAN_PERCENTILE`):
it is then as close to some human's letter as 95% of the human letters are.
The threshold, about 0.9 on the scale, comes from the calibration alone and
was fixed before any planner's chain was scored.  Half-way (0.5) is not
enough: 14-28% of the calibration scribbles reach it on the default canvas,
and they look like nothing (blobs and arcs near the start), whereas none of
the 200 reaches the human threshold (:meth:`DrawingQuality.calibration`
reports both shares).

Placement
---------
The measure reads the data set and renders letters with the canvas's
rasteriser, so it belongs with the world (``fep_bullet/``), beside the
classifier whose rendering it reuses, and not in ``controllers/``, which holds
the agent's numpy-only parts and never reads the data.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt

from controllers.repertoire import RepertoireFileError, read_npz, save_npz

from .canvas import CanvasConfig
from .classifier import CHAIN_CANVAS, DEFAULT_LETTER_SIZE, _splits, letter_images, letter_scale
from .errors import DataError, InputError
from .letters import LETTERS, CharacterTrajectories

__all__ = ["EMPTY_PX", "HUMAN_PERCENTILE", "DrawingQuality", "chamfer", "distance_map"]

#: A drawing looks like its letter at a quality >= this percentile of the letter's TEST samples (fixed in advance).
HUMAN_PERCENTILE: float = 5.0

#: Distance given to an empty image's ink on the default chaining canvas (its diagonal), pixels.
EMPTY_PX: float = CHAIN_CANVAS.size * math.sqrt(2.0)

_KIND = "fep-bullet drawing quality"


def _ink(images: np.ndarray, size: int) -> np.ndarray:
    a = np.asarray(images)
    if a.shape[-2:] == (size, size):
        a = a.reshape(a.shape[:-2] + (size * size,))
    if a.shape[-1] != size * size or a.ndim not in (1, 2):
        raise InputError(f"images must have shape ({size * size},), ({size}, {size}) or (B, {size * size}), "
                         f"got {np.shape(images)}.")
    if not np.all(np.isfinite(a)):
        raise InputError("images must be finite, got a NaN or infinite pixel.")
    return a > 0.5


def distance_map(ink: np.ndarray, size: int) -> np.ndarray:
    """Euclidean distance (pixels) from every pixel to the nearest ink pixel, flattened (size * size,).

    An image without ink gives the canvas diagonal ``size * sqrt(2)`` everywhere.
    """
    ink = np.asarray(ink, dtype=bool).reshape(size, size)
    if not ink.any():
        return np.full(size * size, size * math.sqrt(2.0))
    return distance_transform_edt(~ink).reshape(-1)


def chamfer(a: np.ndarray, b: np.ndarray, size: int = CHAIN_CANVAS.size) -> float:
    """Symmetric chamfer distance between two binary images, pixels (see the module docstring).

    Parameters
    ----------
    a, b : array_like, shape (size * size,) or (size, size)
        Ink where a pixel is > 0.5.
    size : int
        Image side, pixels.

    Returns
    -------
    float
        0 when both have the same ink; the canvas diagonal when exactly one is empty.
    """
    ia, ib = _ink(a, size), _ink(b, size)
    if ia.ndim != 1 or ib.ndim != 1:
        raise InputError("chamfer compares two single images.")
    diag = size * math.sqrt(2.0)
    if not ia.any() and not ib.any():
        return 0.0
    ab = float(distance_map(ib, size)[ia].mean()) if ia.any() else diag
    ba = float(distance_map(ia, size)[ib].mean()) if ib.any() else diag
    return 0.5 * (ab + ba)


class _Reference:
    """The TRAIN-split samples of one letter, ready for nearest-sample chamfer distances."""

    def __init__(self, ink: np.ndarray, size: int) -> None:
        self.size = size
        self.ink = np.asarray(ink, dtype=bool)                       # (N, d)
        self.counts = self.ink.sum(axis=1).astype(np.float64)        # (N,)
        if self.ink.shape[0] < 1 or np.any(self.counts == 0):
            raise DataError("every reference letter sample must leave ink on the canvas.")
        self.maps = np.stack([distance_map(row, size) for row in self.ink])  # (N, d)
        self._weights = self.ink / self.counts[:, None]              # (N, d), rows sum to 1

    def distances(self, ink: np.ndarray) -> np.ndarray:
        """Chamfer distance of one ink mask (d,) to every reference sample, shape (N,)."""
        if not ink.any():
            return np.full(self.ink.shape[0], self.size * math.sqrt(2.0))
        to_ref = self.maps[:, ink].mean(axis=1)                      # drawing ink -> nearest reference ink
        to_drawing = self._weights @ distance_map(ink, self.size)    # reference ink -> nearest drawing ink
        return 0.5 * (to_ref + to_drawing)


@dataclass
class DrawingQuality:
    """Nearest-human chamfer distance of drawings to letters, on the calibrated scale.

    Build with :meth:`fit`; :meth:`save` and :meth:`load` keep it in a file.

    Attributes
    ----------
    letters : tuple of str
    canvas : CanvasConfig
    scale : float
        Metres per data unit used to render the letters.
    reference_ink : numpy.ndarray, shape (N, d), bool
        The TRAIN-split samples of all letters, rendered.
    reference_labels : numpy.ndarray, shape (N,), int64
        Index into :attr:`letters` of each reference.
    human : numpy.ndarray, shape (m,)
        ``d_human`` per letter: median distance of its TEST-split samples, pixels.
    scribble : numpy.ndarray, shape (m,)
        ``d_scribble`` per letter: median distance of the calibration scribbles, pixels.
    human_quality, scribble_quality : dict of str to numpy.ndarray
        The calibration sets' own qualities per letter.
    """

    letters: tuple[str, ...]
    canvas: CanvasConfig
    scale: float
    reference_ink: np.ndarray
    reference_labels: np.ndarray
    human: np.ndarray
    scribble: np.ndarray
    human_quality: dict
    scribble_quality: dict

    def __post_init__(self) -> None:
        self._refs = {L: _Reference(self.reference_ink[self.reference_labels == j], self.canvas.size)
                      for j, L in enumerate(self.letters)}

    # --------------------------------------------------------------- building
    @classmethod
    def fit(cls, data: CharacterTrajectories, letters: Iterable[str], scribbles: np.ndarray,
            canvas: CanvasConfig = CHAIN_CANVAS, letter_size: float = DEFAULT_LETTER_SIZE) -> "DrawingQuality":
        """References from the TRAIN split, the human scale from the TEST split, the scribble scale from images.

        Parameters
        ----------
        data : CharacterTrajectories
            The whole data set (the scale is the classifier's: the median over all of it).
        letters : iterable of str
        scribbles : array_like, shape (K, d)
            Final images of random chains (see
            :func:`fep_bullet.experiments.drawing.scribble_images`), K >= 1.
        canvas, letter_size
            As for the classifier.

        Raises
        ------
        DataError
            If a letter is unknown or lacks train or test samples.
        """
        letters = tuple(letters)
        for L in letters:
            if L not in LETTERS:
                raise DataError(f"unknown letter {L!r}; the data set has: {' '.join(LETTERS)}.")
        scale = letter_scale(data, letter_size)
        size = canvas.size
        sc = _ink(scribbles, size)
        if sc.ndim != 2 or sc.shape[0] < 1:
            raise InputError(f"scribbles must be a stack (K, {size * size}) with K >= 1, got {np.shape(scribbles)}.")
        ink, labels, tests = [], [], []
        for j, L in enumerate(letters):
            train, test, _ = _splits(data, L)
            if not train or not test:
                raise DataError(f"the data from {data.source} has no {'train' if not train else 'test'} sample "
                                f"of letter {L!r}.")
            ink.append(letter_images(train, scale, canvas) > 0.5)
            labels.append(np.full(len(train), j, dtype=np.int64))
            tests.append(letter_images(test, scale, canvas) > 0.5)
        obj = cls(letters, canvas, float(scale), np.concatenate(ink), np.concatenate(labels),
                  np.zeros(len(letters)), np.zeros(len(letters)), {}, {})
        for j, L in enumerate(letters):
            dh = np.array([obj.distance(t, L) for t in tests[j]])
            ds = np.array([obj.distance(s, L) for s in sc])
            obj.human[j], obj.scribble[j] = float(np.median(dh)), float(np.median(ds))
            if not obj.scribble[j] > obj.human[j]:
                raise DataError(f"the scribbles are as close to letter {L!r} as its test samples "
                                f"({obj.scribble[j]:.2f} against {obj.human[j]:.2f} px): no scale can be fixed.")
            obj.human_quality[L] = obj.to_quality(dh, L)
            obj.scribble_quality[L] = obj.to_quality(ds, L)
        return obj

    # ---------------------------------------------------------------- queries
    def _index(self, letter: str) -> int:
        if letter not in self.letters:
            raise DataError(f"letter {letter!r} is not one of the quality measure's letters {' '.join(self.letters)}.")
        return self.letters.index(letter)

    def distance(self, image: np.ndarray, letter: str) -> float:
        """Smallest chamfer distance (pixels) of an image to a TRAIN sample of ``letter``."""
        self._index(letter)
        ink = _ink(image, self.canvas.size)
        if ink.ndim != 1:
            raise InputError("distance takes one image.")
        return float(self._refs[letter].distances(ink).min())

    def to_quality(self, distance: float | np.ndarray, letter: str) -> float | np.ndarray:
        """Map distances (pixels) onto the letter's scale (scribble 0, human 1)."""
        j = self._index(letter)
        q = (self.scribble[j] - np.asarray(distance, dtype=np.float64)) / (self.scribble[j] - self.human[j])
        return float(q) if q.ndim == 0 else q

    def threshold(self, letter: str) -> float:
        """Quality from which a drawing looks like ``letter``: the :data:`HUMAN_PERCENTILE` of its TEST samples."""
        self._index(letter)
        return float(np.percentile(self.human_quality[letter], HUMAN_PERCENTILE))

    def looks_like(self, quality: float | np.ndarray, letter: str) -> bool | np.ndarray:
        """Whether qualities reach the letter's :meth:`threshold`."""
        out = np.asarray(quality) >= self.threshold(letter)
        return bool(out) if out.ndim == 0 else out

    def quality(self, image: np.ndarray, letter: str) -> float:
        """Quality of one drawing as ``letter``: 1 for a typical human letter, 0 for a typical scribble."""
        return self.to_quality(self.distance(image, letter), letter)

    def calibration(self) -> dict[str, dict[str, float]]:
        """Per letter: ``d_human``, ``d_scribble`` (px), the threshold, and the share of scribbles reaching
        it and reaching 0.5."""
        return {L: {"human_px": float(self.human[j]), "scribble_px": float(self.scribble[j]),
                    "threshold": self.threshold(L),
                    "scribble_looks_like": float(np.mean(self.looks_like(self.scribble_quality[L], L))),
                    "scribble_above_half": float(np.mean(self.scribble_quality[L] >= 0.5)),
                    "human_count": int(self.human_quality[L].size),
                    "scribble_count": int(self.scribble_quality[L].size)}
                for j, L in enumerate(self.letters)}

    # ------------------------------------------------------------------- I/O
    def save(self, path: str | os.PathLike) -> None:
        """Write an ``.npz`` of plain arrays, atomically (read back with ``allow_pickle=False``)."""
        arrays = {"kind": np.array(_KIND), "letters": np.array(self.letters),
                  "canvas": np.array([self.canvas.size, self.canvas.stroke_width], dtype=np.int64),
                  "extent": np.array(float(self.canvas.extent)), "scale": np.array(self.scale),
                  "reference_ink": np.packbits(self.reference_ink, axis=1),
                  "reference_labels": self.reference_labels, "human": self.human, "scribble": self.scribble}
        for L in self.letters:
            arrays[f"human_quality_{L}"] = self.human_quality[L]
            arrays[f"scribble_quality_{L}"] = self.scribble_quality[L]
        save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "DrawingQuality":
        """Read a file written by :meth:`save`.

        Raises
        ------
        DataError
            If the file is missing, damaged or not of this kind.
        """
        path = Path(path)
        try:
            a = read_npz(path, "drawing-quality")
        except RepertoireFileError as exc:
            raise DataError(str(exc)) from None
        if "kind" not in a or str(a["kind"]) != _KIND:
            raise DataError(f"{path} is not a fep-bullet drawing-quality file.")
        try:
            letters = tuple(str(s) for s in a["letters"])
            size, width = (int(v) for v in a["canvas"])
            canvas = CanvasConfig(size=size, extent=float(a["extent"]), stroke_width=width)
            ink = np.unpackbits(a["reference_ink"], axis=1, count=size * size).astype(bool)
            return cls(letters, canvas, float(a["scale"]), ink, a["reference_labels"], a["human"], a["scribble"],
                       {L: a[f"human_quality_{L}"] for L in letters},
                       {L: a[f"scribble_quality_{L}"] for L in letters})
        except KeyError as exc:
            raise DataError(f"{path} lacks the drawing-quality array {exc.args[0]!r}.") from None
