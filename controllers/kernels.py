"""The Kohonen move, compiled when numba is installed (``pip install 'fep-bullet[fast]'``).

The numba kernel and its numpy twin perform the same IEEE operations in the same order on every element, so
both give bit-identical results (``tests/test_fast_path.py`` checks it).  Without numba, or with the
environment variable ``FEP_BULLET_NO_NUMBA=1``, the numpy twin runs; :func:`compiled_twin` makes that choice
here and for the rasteriser (``fep_bullet/canvas.py``).
"""

from __future__ import annotations

import importlib
import os

import numpy as np

__all__ = ["backend", "compiled_twin", "kohonen_move"]

_compiled = None  # the numba Kohonen kernel once built; False when numba is not used


def _move_numpy(W: np.ndarray, o: np.ndarray, coef: np.ndarray, a: int, b: int, buf: np.ndarray) -> None:
    rows = W[a:b]
    tmp = buf[: b - a]
    np.subtract(o, rows, out=tmp)
    tmp *= coef[a:b, None]
    rows += tmp


def compiled_twin(module: str, name: str):
    """Function ``name`` of the numba module ``module``; None without numba or with ``FEP_BULLET_NO_NUMBA`` set."""
    if os.environ.get("FEP_BULLET_NO_NUMBA", "") not in ("", "0"):
        return None
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError:
        return None


def _build():
    global _compiled
    if _compiled is None:
        _compiled = compiled_twin("controllers._numba_kernels", "kohonen_move") or False
    return _compiled


def backend() -> str:
    """``"numba"`` when the compiled kernel is in use, else ``"numpy"``."""
    return "numba" if _build() else "numpy"


def kohonen_move(W: np.ndarray, o: np.ndarray, coef: np.ndarray, a: int, b: int, buf: np.ndarray) -> None:
    """``W[i] += coef[i] * (o - W[i])`` for rows ``a <= i < b``, in place.

    ``W`` (n, d) and ``o`` (d,) float64 C-contiguous, ``coef`` (n,); ``buf``
    is scratch of at least ``(b - a, d)`` for the numpy twin.
    """
    kernel = _compiled if _compiled is not None else _build()
    if kernel:
        kernel(W, o, coef, a, b)
    else:
        _move_numpy(W, o, coef, a, b, buf)

