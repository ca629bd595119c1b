"""Drawing quality: chamfer distances by hand, the calibrated scale on real letters and real scribbles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fep_bullet.canvas import rasterize
from fep_bullet.classifier import CHAIN_CANVAS, letter_images, place_letter
from fep_bullet.config import RunConfig
from fep_bullet.errors import DataError, InputError
from fep_bullet.experiments.chain import chain_env
from fep_bullet.experiments.drawing import execute_chains, scribble_images
from fep_bullet.quality import EMPTY_PX, DrawingQuality, chamfer

S = CHAIN_CANVAS.size


def _image(pixels) -> np.ndarray:
    img = np.zeros((S, S))
    for r, c in pixels:
        img[r, c] = 1.0
    return img


# --------------------------------------------------------------------------
# The distance by hand
# --------------------------------------------------------------------------


def test_chamfer_by_hand():
    line = _image([(30, c) for c in range(10, 20)])
    assert chamfer(line, line) == 0.0
    # The same stroke moved k rows: every ink pixel is exactly k from the other's nearest one.
    for k in (1, 3, 7):
        assert chamfer(line, _image([(30 + k, c) for c in range(10, 20)])) == pytest.approx(k, abs=1e-12)
    # Ten pixels against one at the stroke's end: (0 + 1 + ... + 9) / 10 = 4.5 one way, 0 the other: 2.25.
    point = _image([(30, 10)])
    assert chamfer(line, point) == pytest.approx(2.25, abs=1e-12)
    assert chamfer(point, line) == pytest.approx(2.25, abs=1e-12)
    # A diagonal neighbour is sqrt(2) away (Euclidean, not city-block).
    assert chamfer(point, _image([(31, 11)])) == pytest.approx(math.sqrt(2), abs=1e-12)
    blank = np.zeros((S, S))
    assert chamfer(blank, blank) == 0.0
    assert chamfer(line, blank) == pytest.approx(EMPTY_PX) == pytest.approx(S * math.sqrt(2))
    with pytest.raises(InputError, match="shape"):
        chamfer(np.zeros(10), line)


# --------------------------------------------------------------------------
# The scale, on the data set and on real random chains
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def world(letters_data):
    cfg = RunConfig().replace(search={"steps": 60})
    env = chain_env(cfg)
    try:
        scribbles, reach = scribble_images(cfg, env, steps=5, count=60, rng=np.random.default_rng(3))
    finally:
        env.close()
    data = letters_data
    quality = DrawingQuality.fit(data, ("c", "h", "l", "s"), scribbles)
    return cfg, data, quality, scribbles, reach


def _train(data, letter: str, i: int = 0) -> np.ndarray:
    return [s.path for s in data if s.letter == letter and s.split == "train"][i]


def test_scale_is_one_for_human_letters_and_zero_for_scribbles(world):
    _, _, quality, _, _ = world
    for L in ("c", "h", "l", "s"):
        # Medians of the calibration sets map onto 1 and 0 (odd counts: the median is a member).
        assert np.median(quality.human_quality[L]) == pytest.approx(1.0, abs=1e-12)
        assert np.median(quality.scribble_quality[L]) == pytest.approx(0.0, abs=1e-12)
        cal = quality.calibration()[L]
        assert 0 < cal["human_px"] < cal["scribble_px"]
        # The threshold is the 5th percentile of the human letters: 95% of them pass, the scribbles far less.
        assert 0.5 < cal["threshold"] < 1.0
        hq = quality.human_quality[L]
        assert np.mean(quality.looks_like(hq, L)) >= 0.95 - 1.0 / hq.size  # interpolated percentile
        assert cal["scribble_looks_like"] < 0.1


def test_the_letter_itself_a_shifted_letter_the_blank_canvas(world):
    _, data, quality, _, _ = world
    scale = quality.scale
    sample = _train(data, "c", 3)
    own = letter_images([sample], scale)[0]
    # A training sample is its own nearest reference: distance 0, quality above the human median.
    assert quality.distance(own, "c") == 0.0
    q_own = quality.quality(own, "c")
    j = quality.letters.index("c")
    assert q_own == pytest.approx(quality.scribble[j] / (quality.scribble[j] - quality.human[j]))
    assert q_own > 1.0 and quality.looks_like(q_own, "c")
    # Moved k pixels right (no ink near the edge, so nothing wraps): every pixel is k from its original,
    # so the distance is at most k; far enough, it no longer looks like a 'c'.
    img = own.reshape(S, S)
    assert not img[:, -10:].any()
    dist = [quality.distance(np.roll(img, k, axis=1), "c") for k in (1, 2, 4, 8)]
    for k, d in zip((1, 2, 4, 8), dist):
        assert 0.0 < d <= k + 1e-12
    assert dist[0] < dist[-1]
    assert not quality.looks_like(quality.to_quality(dist[-1], "c"), "c")
    # The blank canvas: every reference pixel counts the canvas diagonal away; quality far below a scribble's.
    blank = np.zeros(S * S)
    assert quality.distance(blank, "c") == pytest.approx(EMPTY_PX)
    assert quality.quality(blank, "c") == pytest.approx(
        (quality.scribble[j] - EMPTY_PX) / (quality.scribble[j] - quality.human[j]))
    assert quality.quality(blank, "c") < -10


def test_a_straight_stroke_looks_like_no_letter(world):
    _, _, quality, _, _ = world
    # The 13-pixel horizontal stroke from the pen's start (the classifier gives it q('c') = 0.62).
    stroke = rasterize(np.array([[0.0, 0.0], [13 * CHAIN_CANVAS.extent / S, 0.0]]), CHAIN_CANVAS)
    assert int(stroke.sum()) == 14
    for L in quality.letters:
        q = quality.quality(stroke, L)
        assert q < quality.threshold(L) and not quality.looks_like(q, L)


def test_a_slanted_downstroke_is_close_to_an_l_not_to_a_c(world):
    # In this data set 'l' is a narrow slanted loop: at one pixel per 3 cm it is nearly a line, so a
    # straight down-left stroke of 20 px resembles it (the measure's known leniency for 'l' and 'r').
    _, _, quality, _, _ = world
    px = CHAIN_CANVAS.extent / S
    stroke = rasterize(np.array([[0.0, 0.0], [-7 * px, -20 * px]]), CHAIN_CANVAS)
    assert quality.quality(stroke, "c") < 0.5 < 0.85 < quality.quality(stroke, "l")
    assert not quality.looks_like(quality.quality(stroke, "c"), "c")


def test_a_letter_drawn_as_another_scores_lower(world):
    _, data, quality, _, _ = world
    h = letter_images([_train(data, "h", 0)], quality.scale)[0]
    assert quality.quality(h, "h") > 1.0
    assert quality.quality(h, "c") < quality.threshold("c")
    assert quality.quality(h, "s") < quality.threshold("s")


def test_scribbles_are_seeded_and_reach_is_measured(world):
    cfg, _, _, scribbles, reach = world
    env = chain_env(cfg)
    try:
        again, reach2 = scribble_images(cfg, env, steps=5, count=60, rng=np.random.default_rng(3))
        np.testing.assert_array_equal(again, scribbles)  # same seed, same bits
        np.testing.assert_array_equal(reach2, reach)
        other, _ = scribble_images(cfg, env, steps=5, count=60, rng=np.random.default_rng(4))
        assert not np.array_equal(other, scribbles)
        # Known answer: a chain of still primitives leaves one ink pixel at the start and reaches 0 m.
        T, J = cfg.search.steps, env.n_joints
        images, r = execute_chains(env, np.zeros((1, 3, T, J)))
        assert r.tolist() == [0.0]
        assert np.flatnonzero(images[0]).tolist() == [(S // 2) * S + S // 2]
    finally:
        env.close()
    assert np.all(reach > 0) and np.median(reach) < CHAIN_CANVAS.extent


def test_save_and_load(world, tmp_path):
    _, data, quality, scribbles, _ = world
    quality.save(tmp_path / "q.npz")
    back = DrawingQuality.load(tmp_path / "q.npz")
    assert back.letters == quality.letters and back.canvas == quality.canvas
    for i in range(0, 60, 7):
        for L in quality.letters:
            assert back.quality(scribbles[i], L) == quality.quality(scribbles[i], L)
    back.save(tmp_path / "r.npz")
    assert (tmp_path / "q.npz").read_bytes() == (tmp_path / "r.npz").read_bytes()  # reproducible bytes
    with pytest.raises(DataError, match="does not exist"):
        DrawingQuality.load(tmp_path / "none.npz")
    with pytest.raises(DataError, match="not one of the quality measure's letters c h l s"):
        quality.quality(scribbles[0], "r")
    with pytest.raises(DataError, match="unknown letter 'i'"):
        DrawingQuality.fit(data, ("c", "i"), scribbles)
    assert place_letter(_train(data, "c"), quality.scale)[0].tolist() == [0.0, 0.0]
