"""Rasteriser: known pixels, no gaps at high speed, clipping."""

from __future__ import annotations

import numpy as np
import pytest

from fep_bullet import CanvasConfig, rasterize
from fep_bullet.errors import ParameterError


def test_known_horizontal_segment():
    cfg = CanvasConfig(size=8, extent=8.0)  # 1 m per pixel, origin at pixel corner (4, 4)
    img = rasterize(np.array([[0.5, 0.5], [3.5, 0.5]]), cfg)
    expected = np.zeros((8, 8))
    expected[3, 4:8] = 1.0  # v = 0.5 -> row 3; u = 0.5..3.5 -> cols 4..7
    np.testing.assert_array_equal(img, expected)


def test_known_diagonal_and_vertical():
    cfg = CanvasConfig(size=8, extent=8.0)
    img = rasterize(np.array([[-3.5, -3.5], [-0.5, -0.5], [-0.5, 2.5]]), cfg)
    expected = np.zeros((8, 8))
    for k in range(4):
        expected[7 - k, k] = 1.0  # diagonal up-right from the bottom-left pixel
    for k in range(1, 4):
        # The diagonal passes exactly through pixel corners; a point on a corner
        # belongs to the pixel to its lower right in image coordinates.
        expected[8 - k, k] = 1.0
    expected[1:5, 3] = 1.0  # then straight up in column 3
    np.testing.assert_array_equal(img, expected)


def test_single_point_and_start_at_centre():
    img = rasterize(np.zeros((1, 2)))
    assert img.shape == (64, 64) and img.sum() == 1.0 and img[32, 32] == 1.0


def test_no_gaps_however_fast_the_pen_moves():
    # Two points far apart: one segment crossing the whole canvas diagonally.
    img = rasterize(np.array([[-0.99, -0.99], [0.99, 0.99]]))
    rows, cols = np.nonzero(img)
    # Every column from the first to the last is inked, and consecutive pixels touch.
    assert set(cols) == set(range(cols.min(), cols.max() + 1))
    order = np.argsort(cols)
    steps = np.abs(np.diff(np.stack([rows[order], cols[order]]), axis=1))
    assert steps.max() <= 1
    assert cols.min() == 0 and cols.max() == 63


def test_path_leaving_the_canvas_is_clipped_not_wrapped():
    cfg = CanvasConfig(size=8, extent=8.0)
    img = rasterize(np.array([[2.5, 0.5], [10.5, 0.5]]), cfg)
    expected = np.zeros((8, 8))
    expected[3, 6:8] = 1.0
    np.testing.assert_array_equal(img, expected)
    assert img[3, :6].sum() == 0  # nothing wrapped to the left edge


def test_stroke_width():
    cfg = CanvasConfig(size=16, extent=16.0, stroke_width=3)
    img = rasterize(np.array([[0.5, 0.5], [4.5, 0.5]]), cfg)
    assert img.sum() == 5 * 3 + 2  # 3 rows of the segment plus the round caps' tips
    assert img[6:9, 8:13].all()


def test_values_are_binary():
    rng = np.random.default_rng(0)
    img = rasterize(rng.normal(0, 0.5, size=(200, 2)))
    assert set(np.unique(img)) <= {0.0, 1.0}


@pytest.mark.parametrize("kwargs, field", [({"size": 1}, "size"), ({"extent": -1.0}, "extent"),
                                           ({"stroke_width": 0}, "stroke_width")])
def test_bad_canvas_config(kwargs, field):
    with pytest.raises(ParameterError, match=field):
        CanvasConfig(**kwargs)


def test_compiled_rasteriser_equals_its_numpy_twin_bit_for_bit():
    pytest.importorskip("numba")
    from fep_bullet._raster_kernel import draw_path
    from fep_bullet.canvas import _brush, draw_numpy

    rng = np.random.default_rng(9)
    size, extent = 64, 2.0
    for width in (1, 2, 3):
        dr, dc = _brush(width)
        for trial in range(150):
            T = int(rng.integers(1, 120))
            path = np.cumsum(rng.normal(0.0, [0.01, 0.1, 0.5][trial % 3], size=(T, 2)), axis=0)
            if trial % 10 == 0:
                path *= [5.0, 1e2][trial % 2]  # partly off the canvas
            fast, slow = np.zeros(size * size), np.zeros(size * size)
            assert draw_path(fast, path, size, extent, dr, dc)
            draw_numpy(slow, path, size, extent, dr, dc)
            np.testing.assert_array_equal(fast, slow)
    far = np.array([[0.0, 0.0], [0.3, 0.1], [300.0, -200.0]])  # beyond 64 image widths: left to numpy
    assert not draw_path(np.zeros(size * size), far, size, extent, *_brush(1))


def test_canvas_draws_with_the_compiled_twin_when_numba_is_installed(monkeypatch):
    import importlib.util

    from fep_bullet import canvas

    monkeypatch.setattr(canvas, "_kernel", None)
    monkeypatch.delenv("FEP_BULLET_NO_NUMBA", raising=False)
    assert (canvas.raster_kernel() is not None) == (importlib.util.find_spec("numba") is not None)
    monkeypatch.setattr(canvas, "_kernel", None)
    monkeypatch.setenv("FEP_BULLET_NO_NUMBA", "1")
    assert canvas.raster_kernel() is None
