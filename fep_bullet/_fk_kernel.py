"""The compiled loop of :meth:`fep_bullet.arm.Arm.pen_positions_batch` (imported only when numba is installed)."""

import numba
import numpy as np


@numba.njit("void(float64[:, ::1], int64[::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1], "
            "float64[::1], float64[:, ::1])", cache=True, fastmath=False, boundscheck=False, nogil=True)
def pen_positions(qs, cols, rot, trans, axes, pen, out):  # pragma: no cover - compiled
    """``out[t]``: the pen of configuration ``qs[t]``; per link ``l`` from the root, the placement
    (``rot[l]``, ``trans[l]``), then a rotation by ``qs[t, cols[l]]`` about ``axes[l]`` (none when
    ``cols[l] < 0``)."""
    R = np.empty((3, 3))
    M = np.empty((3, 3))
    J = np.empty((3, 3))
    p = np.empty(3)
    for t in range(qs.shape[0]):
        for i in range(3):
            p[i] = 0.0
            for j in range(3):
                R[i, j] = 1.0 if i == j else 0.0
        for link in range(cols.shape[0]):
            for i in range(3):
                p[i] += R[i, 0] * trans[link, 0] + R[i, 1] * trans[link, 1] + R[i, 2] * trans[link, 2]
            for i in range(3):
                for j in range(3):
                    M[i, j] = R[i, 0] * rot[link, 0, j] + R[i, 1] * rot[link, 1, j] + R[i, 2] * rot[link, 2, j]
            c = cols[link]
            if c < 0:
                for i in range(3):
                    for j in range(3):
                        R[i, j] = M[i, j]
                continue
            co = np.cos(qs[t, c])
            si = np.sin(qs[t, c])
            x, y, z = axes[link, 0], axes[link, 1], axes[link, 2]
            k = 1.0 - co
            J[0, 0] = co + k * x * x
            J[0, 1] = k * x * y - si * z
            J[0, 2] = k * x * z + si * y
            J[1, 0] = k * y * x + si * z
            J[1, 1] = co + k * y * y
            J[1, 2] = k * y * z - si * x
            J[2, 0] = k * z * x - si * y
            J[2, 1] = k * z * y + si * x
            J[2, 2] = co + k * z * z
            for i in range(3):
                for j in range(3):
                    R[i, j] = M[i, 0] * J[0, j] + M[i, 1] * J[1, j] + M[i, 2] * J[2, j]
        for i in range(3):
            out[t, i] = p[i] + R[i, 0] * pen[0] + R[i, 1] * pen[1] + R[i, 2] * pen[2]
