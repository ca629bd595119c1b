"""How much a drawing looks like its letter: a measure the planner never sees.

The classifier's posterior (:mod:`fep_bullet.classifier`) is relative to the letters it knows; this
module judges the drawing itself against the data set's handwritten letters, rendered alike.

*Distance*: the symmetric chamfer distance in pixels, the mean of the two directed means (drawing ink
to the nearest letter ink, and back); an empty image's distances count as the canvas diagonal
(:data:`EMPTY_PX`).  A drawing's distance to a letter is its smallest to any TRAIN sample of it.

*Scale*, per letter: ``quality = (d_scribble - d) / (d_scribble - d_human)``, ``d_human`` the median
distance of the letter's TEST samples and ``d_scribble`` that of random chains
(:func:`fep_bullet.experiments.drawing.scribble_images`): a typical human letter scores 1, a typical
scribble 0 (not clipped).  A drawing *looks like its letter* from the :data:`HUMAN_PERCENTILE` of
the TEST samples' qualities on, a threshold fixed by the calibration alone.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt

from controllers.repertoire import read_npz, save_npz

from .canvas import CanvasConfig
from .classifier import CHAIN_CANVAS, DEFAULT_LETTER_SIZE, _labels, flat_images, letter_scale, split_images
from .errors import DataError, InputError
from .letters import CharacterTrajectories

__all__ = ["EMPTY_PX", "HUMAN_PERCENTILE", "DrawingQuality", "chamfer", "distance_map"]

#: A drawing looks like its letter at a quality >= this percentile of the letter's TEST samples (fixed in advance).
HUMAN_PERCENTILE: float = 5.0

#: Distance given to an empty image's ink on the default chaining canvas (its diagonal), pixels.
EMPTY_PX: float = CHAIN_CANVAS.size * math.sqrt(2.0)

_KIND = "fep-bullet drawing quality"


def _ink(images: np.ndarray, size: int) -> np.ndarray:
    return flat_images(images, size) > 0.5


def distance_map(ink: np.ndarray, size: int) -> np.ndarray:
    """Euclidean distance (pixels) from every pixel to the nearest ink pixel, flattened (size * size,).

    An image without ink gives the canvas diagonal ``size * sqrt(2)`` everywhere.
    """
    ink = np.asarray(ink, dtype=bool).reshape(size, size)
    if not ink.any():
        return np.full(size * size, size * math.sqrt(2.0))
    return distance_transform_edt(~ink).reshape(-1)


def chamfer(a: np.ndarray, b: np.ndarray, size: int = CHAIN_CANVAS.size) -> float:
    """Symmetric chamfer distance (pixels) between two binary images (size * size,) or (size, size), ink > 0.5.

    0 for the same ink; the canvas diagonal when exactly one image is empty.
    """
    ia, ib = _ink(a, size), _ink(b, size)
    if ia.ndim != 1 or ib.ndim != 1:
        raise InputError("chamfer compares two single images.")
    if not ib.any():
        return size * math.sqrt(2.0) if ia.any() else 0.0
    return float(_Reference(ib[None], size).distances(ia)[0])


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

    Built by :meth:`fit`, kept by :meth:`save` / :meth:`load`.  ``scale``: metres per data unit of the
    rendered letters; ``reference_ink`` (N, d) bool and ``reference_labels`` (N,): the rendered TRAIN samples
    and their letter index; ``human``, ``scribble`` (m,): ``d_human`` and ``d_scribble`` per letter (px);
    ``human_quality``, ``scribble_quality``: the calibration sets' qualities.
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

    @classmethod
    def fit(cls, data: CharacterTrajectories, letters: Iterable[str], scribbles: np.ndarray,
            canvas: CanvasConfig = CHAIN_CANVAS, letter_size: float = DEFAULT_LETTER_SIZE) -> "DrawingQuality":
        """References from the TRAIN split, the human scale from the TEST split, the scribble scale from images.

        ``data``: the whole data set (its median letter size fixes the scale, as for
        the classifier); ``scribbles`` (K, d), K >= 1: final images of random chains.
        DataError for an unknown letter or one without train or test samples.
        """
        letters = tuple(letters)
        scale = letter_scale(data, letter_size)
        size = canvas.size
        sc = _ink(scribbles, size)
        if sc.ndim != 2 or sc.shape[0] < 1:
            raise InputError(f"scribbles must be a stack (K, {size * size}) with K >= 1, got {np.shape(scribbles)}.")
        train, tests, _ = zip(*(split_images(data, L, scale, canvas) for L in letters))
        obj = cls(letters, canvas, float(scale), np.concatenate(train) > 0.5, _labels(train),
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
        """Read a file written by :meth:`save`; DataError if it is missing, damaged or of another kind."""
        path = Path(path)
        a = read_npz(path, "drawing-quality", DataError)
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
