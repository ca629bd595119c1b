"""The virtual canvas: a pen path in canvas coordinates becomes an image (docs/FAITHFULNESS.md row 10).

Canvas coordinates are metres in the canvas plane, with the pen's start position at the origin (see
:meth:`fep_bullet.arm.Arm.project`).  The image is ``size`` x ``size`` pixels covering ``extent`` metres on
each side, centred on the origin: pixel (row, col) = (0, 0) is the top-left corner, the canvas ``u`` axis
points right and ``v`` points up.  Strokes are binary (0 = blank, 1 = ink), so each pixel is a Bernoulli
observation.

The rasteriser has two twins that draw the same pixels: :func:`draw_numpy` and, when numba is installed (``pip
install 'fep-bullet[fast]'``) and ``FEP_BULLET_NO_NUMBA`` is unset or 0, the compiled loop of
``fep_bullet/_raster_kernel.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.kernels import compiled_twin

from .errors import ParameterError, is_count, is_positive

__all__ = ["CanvasConfig", "Canvas", "draw_numpy", "raster_kernel", "rasterize"]

_kernel = None  # the compiled twin once looked up; False when it is not used


@dataclass(frozen=True)
class CanvasConfig:
    """Image settings: ``size`` (side in pixels, the paper's 64), ``extent`` (side in metres, default 2.0 m;
    None in a run's config: the arm's reach, filled in by :class:`fep_bullet.env.DrawingEnv`) and
    ``stroke_width`` (pixels; odd widths keep the stroke centred).
    """

    size: int = 64
    extent: float | None = 2.0
    stroke_width: int = 1

    def __post_init__(self) -> None:
        if not is_count(self.size, 2):
            raise ParameterError(f"canvas.size must be an integer >= 2, got {self.size!r}.")
        if self.extent is not None and not is_positive(self.extent):
            raise ParameterError(f"canvas.extent must be a positive length in metres, got {self.extent!r}.")
        if not is_count(self.stroke_width) or self.stroke_width > self.size:
            raise ParameterError(f"canvas.stroke_width must be an integer in [1, size], got {self.stroke_width!r}.")


def _brush(width: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel offsets (rows, cols) of a round brush of the given width, (0, 0) alone for width 1."""
    r = (width - 1) / 2.0
    lo, hi = -math.floor(r), math.ceil(r)
    dr, dc = np.mgrid[lo:hi + 1, lo:hi + 1]
    keep = dr ** 2 + dc ** 2 <= r * r + 0.5
    return dr[keep].astype(np.intp), dc[keep].astype(np.intp)


def _pixels(path: np.ndarray, size: int, extent: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous pixel coordinates (col, row) of a path densified to <= 0.5 px steps."""
    scale = size / extent
    x = path[:, 0] * scale + size / 2.0
    y = size / 2.0 - path[:, 1] * scale
    if x.shape[0] == 1:
        return x, y
    dx, dy = np.diff(x), np.diff(y)
    # Samples per segment so that consecutive samples are at most 0.5 px apart
    # in each axis: the drawn pixels are then 8-connected, with no gaps.
    n = np.ceil(2.0 * np.maximum(np.abs(dx), np.abs(dy))).astype(np.intp)
    np.maximum(n, 1, out=n)
    seg = np.repeat(np.arange(n.shape[0]), n)
    start = np.cumsum(n) - n
    frac = (np.arange(seg.shape[0]) - start[seg]) / n[seg]
    xs = np.concatenate([x[seg] + frac * dx[seg], x[-1:]])
    ys = np.concatenate([y[seg] + frac * dy[seg], y[-1:]])
    return xs, ys


def draw_numpy(flat: np.ndarray, path: np.ndarray, size: int, extent: float, dr: np.ndarray,
               dc: np.ndarray) -> None:
    """Ink the pixels of a pen path (canvas metres, shape (T, 2)) in ``flat`` (size * size,), in place;
    ``dr``, ``dc``: the brush's pixel offsets.  (The compiled twin returns False for the paths it leaves to this one.)
    """
    xs, ys = _pixels(path, size, extent)
    col = np.floor(xs).astype(np.intp)
    row = np.floor(ys).astype(np.intp)
    if dr.shape[0] > 1:
        row = (row[:, None] + dr).ravel()
        col = (col[:, None] + dc).ravel()
    inside = (col >= 0) & (col < size) & (row >= 0) & (row < size)
    flat[row[inside] * size + col[inside]] = 1.0


def raster_kernel():
    """The compiled twin ``draw_path(flat, path, size, extent, dr, dc) -> bool``, or None without numba."""
    global _kernel
    if _kernel is None:
        _kernel = compiled_twin("fep_bullet._raster_kernel", "draw_path") or False
    return _kernel or None


class Canvas:
    """An accumulating image; :meth:`draw` adds strokes until :meth:`clear`."""

    def __init__(self, config: CanvasConfig | None = None) -> None:
        self.config = config or CanvasConfig()
        if self.config.extent is None:
            raise ParameterError("canvas.extent is unset; a canvas needs its side in metres.")
        s = self.config.size
        self.image = np.zeros((s, s))
        self._flat = self.image.reshape(-1)
        self._brush = _brush(self.config.stroke_width)

    def clear(self) -> None:
        """Blank the canvas."""
        self.image.fill(0.0)

    def draw(self, path: np.ndarray) -> None:
        """Ink a pen path in canvas coordinates (m), shape (T, 2), consecutive points joined by straight
        segments; what falls outside the image is clipped.
        """
        size, extent = self.config.size, float(self.config.extent)
        kernel = raster_kernel()
        if kernel is not None and path.shape[0] > 0:
            path = np.ascontiguousarray(path, dtype=np.float64)
            if kernel(self._flat, path, size, extent, *self._brush):
                return
        draw_numpy(self._flat, path, size, extent, *self._brush)


def rasterize(path: np.ndarray, config: CanvasConfig | None = None) -> np.ndarray:
    """Image (size, size) of one path on a blank canvas."""
    canvas = Canvas(config)
    canvas.draw(np.asarray(path, dtype=float))
    return canvas.image
