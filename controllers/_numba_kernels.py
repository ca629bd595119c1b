"""The numba Kohonen move of ``controllers.kernels`` (imported only when numba is installed)."""

import numba


# No fastmath: every element gets w + c * (o - w), rounded after each operation
# exactly as numpy's three calls round it (no fused multiply-add).
@numba.njit("void(float64[:, ::1], float64[::1], float64[::1], int64, int64)", cache=True,
            fastmath=False, boundscheck=False, nogil=True)
def kohonen_move(W, o, coef, a, b):  # pragma: no cover - compiled
    d = W.shape[1]
    for i in range(a, b):
        c = coef[i]
        for j in range(d):
            w = W[i, j]
            W[i, j] = w + c * (o[j] - w)

