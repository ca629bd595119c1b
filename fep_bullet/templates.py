"""The letters a chain traces (``chain --model path``): human samples of each letter, placed on the chaining canvas.

A letter's templates are its TRAIN-split samples (the "all" split when the data have no train split) ranked
by how typical they are: by their summed symmetric chamfer distance to the letter's other samples, rendered
on the canvas as :func:`fep_bullet.classifier.letter_images` renders them.  The first is the *medoid*, the
most typical way the data set's writer wrote that letter.  Points are in canvas metres, the first at the
pen's start (:func:`fep_bullet.classifier.place_letter`).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

from .canvas import CanvasConfig
from .classifier import CHAIN_CANVAS, letter_images, place_letter
from .errors import DataError
from .letters import CharacterTrajectories, check_letter

__all__ = ["letter_templates", "typicality_order"]


def typicality_order(images: np.ndarray, size: int) -> np.ndarray:
    """Indices of images (N, size * size), ink > 0.5, each with ink, from the least summed symmetric chamfer
    distance (pixels) to the others to the most; ties keep the lower index."""
    ink = np.asarray(images) > 0.5
    maps = np.stack([distance_transform_edt(~row.reshape(size, size)).reshape(-1) for row in ink])
    directed = (ink @ maps.T) / ink.sum(axis=1, keepdims=True)   # [i, j]: mean distance of i's ink to j's
    return np.argsort((directed + directed.T).sum(axis=1), kind="stable")


def letter_templates(data: CharacterTrajectories, letter: str, scale: float, count: int = 1,
                     canvas: CanvasConfig = CHAIN_CANVAS) -> list[np.ndarray]:
    """The ``count`` most typical samples of ``letter`` at ``scale`` m per data unit, most typical first, each
    as canvas points (T + 1, 2) in metres from the pen's start.  ``DataError`` if the letter has none."""
    check_letter(letter)
    split = "train" if "train" in data.splits() else "all"
    paths = [s.path for s in data if s.letter == letter and s.split == split]
    images = letter_images(paths, scale, canvas)
    inked = [i for i, row in enumerate(images) if row.any()]
    if not inked:
        raise DataError(f"the data from {data.source} has no {split} sample of letter {letter!r} that leaves ink "
                        f"on the {canvas.size}-pixel canvas.")
    order = typicality_order(images[inked], canvas.size)
    return [place_letter(paths[inked[i]], scale) for i in order[:count]]
