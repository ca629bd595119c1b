"""The numba twin of :func:`fep_bullet.canvas.draw_numpy` (imported only when numba is installed)."""

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
def _stamp(flat, x, y, size, dr, dc):  # pragma: no cover - compiled
    col = int(np.floor(x))
    row = int(np.floor(y))
    for j in range(dr.shape[0]):
        r = row + dr[j]
        c = col + dc[j]
        if 0 <= c < size and 0 <= r < size:
            flat[r * size + c] = 1.0


# No fastmath: every sample is computed with numpy's operations in numpy's order, so the pixels are the same.
@numba.njit("boolean(float64[::1], float64[:, ::1], int64, float64, int64[::1], int64[::1])", cache=True,
            fastmath=False, boundscheck=False, nogil=True)
def draw_path(flat, path, size, extent, dr, dc):  # pragma: no cover - compiled
    """Returns False, drawing nothing, when a point is not finite or lies beyond 64 image widths."""
    scale = size / extent
    limit = 64.0 * size
    for i in range(path.shape[0]):
        if not (abs(path[i, 0] * scale) <= limit and abs(path[i, 1] * scale) <= limit):
            return False
    half = size / 2.0
    px = path[0, 0] * scale + half
    py = half - path[0, 1] * scale
    for i in range(path.shape[0] - 1):
        qx = path[i + 1, 0] * scale + half
        qy = half - path[i + 1, 1] * scale
        dx = qx - px
        dy = qy - py
        n = int(np.ceil(2.0 * max(abs(dx), abs(dy))))
        if n < 1:
            n = 1
        for k in range(n):
            f = k / n
            _stamp(flat, px + f * dx, py + f * dy, size, dr, dc)
        px = qx
        py = qy
    _stamp(flat, px, py, size, dr, dc)
    return True
