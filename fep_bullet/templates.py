"""The letter a chain traces (``chain --model path``): one human sample of it, placed on the chaining canvas.

The template of a letter is the *medoid* of its TRAIN-split samples: the sample whose summed symmetric
chamfer distance to the others, rendered on the canvas as :func:`fep_bullet.classifier.letter_images`
renders them, is least.  It is the most typical way the data set's writer wrote that letter.  Its points are
in canvas metres, the first at the pen's start (:func:`fep_bullet.classifier.place_letter`).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

from .canvas import CanvasConfig
from .classifier import CHAIN_CANVAS, letter_images, place_letter
from .errors import DataError
from .letters import CharacterTrajectories, check_letter

__all__ = ["letter_template", "medoid"]


def medoid(images: np.ndarray, size: int) -> int:
    """Index of the image (N, size * size), ink > 0.5, whose summed symmetric chamfer distance (pixels) to
    the others is least; ties go to the lower index."""
    ink = np.asarray(images) > 0.5
    maps = np.stack([distance_transform_edt(~row.reshape(size, size)).reshape(-1) for row in ink])
    directed = (ink @ maps.T) / ink.sum(axis=1, keepdims=True)   # [i, j]: mean distance of i's ink to j's
    return int(np.argmin((directed + directed.T).sum(axis=1)))


def letter_template(data: CharacterTrajectories, letter: str, scale: float,
                    canvas: CanvasConfig = CHAIN_CANVAS) -> np.ndarray:
    """The template of ``letter``: its medoid TRAIN sample (the data's "all" split when it has no train
    split) at ``scale`` m per data unit, as canvas points (T + 1, 2) in metres from the pen's start."""
    check_letter(letter)
    split = "train" if "train" in data.splits() else "all"
    paths = [s.path for s in data if s.letter == letter and s.split == split]
    if not paths:
        raise DataError(f"the data from {data.source} has no {split} sample of letter {letter!r}.")
    images = letter_images(paths, scale, canvas)
    keep = [i for i, row in enumerate(images) if row.any()]
    if not keep:
        raise DataError(f"no sample of letter {letter!r} leaves ink on the {canvas.size}-pixel canvas.")
    return place_letter(paths[keep[medoid(images[keep], canvas.size)]], scale)
