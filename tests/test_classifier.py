"""The letter classifier: placement, hand-computed posteriors and EFE, the temperature fit, files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.chaining import risk
from fep_bullet.canvas import CanvasConfig
from fep_bullet.classifier import (CHAIN_CANVAS, DEFAULT_LETTERS, LetterClassifier, check_letters, fit_temperature,
                                   letter_extents, letter_images, letter_observations, letter_scale, place_letter,
                                   tempered_nll)
from fep_bullet.errors import ConfigError, DataError, InputError
from fep_bullet.letters import CharacterTrajectories, LetterSample


TINY = CanvasConfig(size=2, extent=1.0, stroke_width=1)  # 4 pixels


def tiny_classifier(temperature: float = 2.0) -> LetterClassifier:
    # Letter 'a': every pixel 1/2.  Letter 'b': pixels (0.9, 0.1, 0.5, 0.5).
    means = np.array([[0.5, 0.5, 0.5, 0.5], [0.9, 0.1, 0.5, 0.5]])
    return LetterClassifier(("a", "b"), means, temperature, canvas=TINY)


# --------------------------------------------------------------------------
# Hand-computed cases: 2 letters, 4 pixels
# --------------------------------------------------------------------------


def test_posterior_two_letters_four_pixels_by_hand():
    clf = tiny_classifier(temperature=2.0)
    o = np.array([1.0, 0.0, 1.0, 0.0])
    # log p(o | a) = 4 ln 0.5 = -2.772589
    # log p(o | b) = ln 0.9 + ln 0.9 + ln 0.5 + ln 0.5 = -1.597015
    ll = clf.log_likelihood(o)
    np.testing.assert_allclose(ll, [4 * math.log(0.5), 2 * math.log(0.9) + 2 * math.log(0.5)], rtol=1e-14)
    # Difference 2 ln(0.9 / 0.5) = 2 ln 1.8; at temperature 2 the odds are q_b / q_a = 1.8,
    # so q = (1, 1.8) / 2.8 = (5/14, 9/14).
    np.testing.assert_allclose(clf.posterior(o), [5 / 14, 9 / 14], rtol=1e-13)
    # The image may also be given as (2, 2); a batch gives (B, m).
    np.testing.assert_allclose(clf.posterior(o.reshape(2, 2)), [5 / 14, 9 / 14], rtol=1e-13)
    assert clf.posterior(np.stack([o, o])).shape == (2, 2)
    # Temperature 1 is the exact posterior: odds 1.8^2 = 3.24.
    np.testing.assert_allclose(clf.posterior(o, temperature=1.0), [1 / 4.24, 3.24 / 4.24], rtol=1e-13)


def test_efe_two_letters_four_pixels_by_hand():
    clf = tiny_classifier(temperature=2.0)
    o = np.array([1.0, 0.0, 1.0, 0.0])  # q = (5/14, 9/14), see above
    # Entropies: H(a) = 4 ln 2 = 2.772589; H(b) = 2 h(0.1) + 2 ln 2 with
    # h(0.1) = -(0.1 ln 0.1 + 0.9 ln 0.9) = 0.325083, so H(b) = 2.036460 nats.
    np.testing.assert_allclose(clf.entropies, [2.772589, 2.036460], atol=1e-6)
    # Tempered ambiguity H / 2 = (1.386294, 1.018230).
    np.testing.assert_allclose(clf.ambiguity("tempered"), [1.386294, 1.018230], atol=1e-6)
    np.testing.assert_array_equal(clf.ambiguity("none"), [0.0, 0.0])
    # Preferences with two letters, target 'a': (0.96, 0.01) / 0.97 = (96/97, 1/97).
    np.testing.assert_allclose(clf.preferences("a"), [96 / 97, 1 / 97], rtol=1e-15)
    # KL(q || p) = 5/14 ln((5/14) / (96/97)) + 9/14 ln((9/14) / (1/97))
    #            = 5/14 * (-1.019257) + 9/14 * 4.132878 = -0.364020 + 2.656850 = 2.292830
    # sum q A, tempered: 5/14 * 1.386294 + 9/14 * 1.018230 = 0.495105 + 0.654577 = 1.149682
    # G(tempered) = 3.442512; G(raw) = 2.292830 + 5/14 * 2.772589 + 9/14 * 2.036460 = 4.592193;
    # G(none) = 2.292830.
    kl_a = 5 / 14 * math.log((5 / 14) / (96 / 97)) + 9 / 14 * math.log((9 / 14) / (1 / 97))
    assert risk(clf.posterior(o), np.log(clf.preferences("a"))) == pytest.approx(kl_a, rel=1e-12)
    assert kl_a == pytest.approx(2.292830, abs=1e-6)
    for kind, expected in (("tempered", 3.442512), ("raw", 4.592193), ("none", 2.292830)):
        g, q = clf.scorer("a", ambiguity=kind)(o)
        assert g == pytest.approx(expected, abs=1e-6), kind
        np.testing.assert_allclose(q, [5 / 14, 9 / 14], rtol=1e-13)
    # Target 'b': KL = 5/14 ln((5/14) / (1/97)) + 9/14 ln((9/14) / (96/97))
    #            = 5/14 * 3.545092 + 9/14 * (-0.431470) = 1.266104 - 0.277374 = 0.988731;
    # G(tempered) = 0.988731 + 1.149682 = 2.138412.
    g, q = clf.scorer("b")(o)
    assert g == pytest.approx(2.138412, abs=1e-6)
    assert np.array_equal(q, clf.posterior(o))
    # A batch of images gives one G per image, the same numbers.
    G, Q = clf.scorer("b")(np.stack([o, o]))
    assert G.shape == (2,) and G[0] == pytest.approx(g, rel=1e-15) and np.array_equal(Q[1], q)


def test_preferences_normalised_for_any_letter_count():
    five = LetterClassifier(DEFAULT_LETTERS, np.full((5, 4096), 0.1), 1.0)
    assert five.preferences("s").tolist() == [0.01, 0.01, 0.01, 0.96, 0.01]
    three = LetterClassifier(("c", "h", "l"), np.full((3, 4096), 0.1), 1.0)
    np.testing.assert_allclose(three.preferences("h"), [0.01 / 0.98, 0.96 / 0.98, 0.01 / 0.98], rtol=1e-15)


def test_user_errors_name_the_value():
    with pytest.raises(DataError, match=r"unknown letter 'i'; the data set has: a b c d e g h l m n o p q r s u v w y z"):
        check_letters(["c", "i"])
    with pytest.raises(ConfigError, match="'c' appears more than once"):
        check_letters(["c", "h", "c"])
    with pytest.raises(ConfigError, match="at least two letters"):
        check_letters(["c"])
    clf = tiny_classifier()
    with pytest.raises(DataError, match="'c' is not one of the classifier's letters a b"):
        clf.preferences("c")
    with pytest.raises(ConfigError, match="ambiguity.*'loud'"):
        clf.ambiguity("loud")
    with pytest.raises(InputError, match="images must have shape"):
        clf.posterior(np.zeros(5))
    with pytest.raises(ConfigError, match="temperature.*0"):
        LetterClassifier(("a", "b"), np.zeros((2, 4)), 0.0, canvas=TINY)
    with pytest.raises(ConfigError, match="letter_size.*-1"):
        letter_scale(_synthetic([10.0]), -1.0)


# --------------------------------------------------------------------------
# Placement and fitting on synthetic letters
# --------------------------------------------------------------------------


def _synthetic(widths, split="all", letter="c") -> CharacterTrajectories:
    """Horizontal strokes to the left of the pen, ``w`` data units long, then 1 unit down."""
    samples = [LetterSample(letter, np.array([[-w / 2, 0.0], [-w, 0.0], [-w, -1.0]]), split) for w in widths]
    return CharacterTrajectories(tuple(samples), "synthetic")


def test_letter_placement():
    data = _synthetic([10.0, 20.0, 40.0])
    np.testing.assert_array_equal(letter_extents(data), [10.0, 20.0, 40.0])
    scale = letter_scale(data, 1.6)  # the median extent, 20 units, becomes 1.6 m
    assert scale == pytest.approx(0.08, rel=1e-15)
    p = place_letter(data.samples[1].path, scale)
    np.testing.assert_allclose(p, [[0, 0], [-0.8, 0], [-1.6, 0], [-1.6, -0.08]], atol=1e-15)
    img = letter_images([data.samples[1].path], scale, CanvasConfig(size=64, extent=4.0))[0].reshape(64, 64)
    # The stroke starts at the canvas centre (pixel row 32, col 32; 16 px per metre) and runs 1.6 m =
    # 25.6 px to the left (x = 6.4 px: cols 6 to 32, 27 pixels), then 0.08 m = 1.28 px down (row 33, col 6).
    assert img[32, 32] == 1.0 and img[32, 33] == 0.0 and img[:32].sum() == 0
    assert img[32, 6:33].sum() == 27 and img[33, 6] == 1.0 and img.sum() == 28


def test_alternate_split_when_the_data_has_only_all():
    data = CharacterTrajectories(_synthetic([10.0, 12.0, 14.0, 16.0]).samples
                                 + _synthetic([5.0, 6.0, 7.0], letter="h").samples, "synthetic")
    obs = letter_observations(data, ("c", "h"))
    assert obs.split == "alternate"
    assert obs.train_labels.tolist() == [0, 0, 1, 1] and obs.test_labels.tolist() == [0, 0, 1]
    with pytest.raises(DataError, match="no test sample of letter 'h'"):
        letter_observations(CharacterTrajectories(_synthetic([10.0, 12.0]).samples
                                                  + _synthetic([5.0], letter="h").samples, "s"), ("c", "h"))


def test_fit_temperature_on_a_known_optimum():
    # Three observations right by a gap of 4 nats and one wrong by 4, b = 1/T:
    #   NLL(b) = 3/4 ln(1 + e^(-4b)) + 1/4 ln(1 + e^(4b)),  dNLL/db = (e^(4b) - 3) / (1 + e^(4b)),
    # zero at e^(4b) = 3, i.e. T = 4 / ln 3 = 3.640957.
    ll = np.array([[0.0, -4.0]] * 3 + [[-4.0, 0.0]])
    t, f, at_bound = fit_temperature(ll, np.zeros(4, dtype=int))
    assert t == pytest.approx(4 / math.log(3), rel=1e-5) and not at_bound
    assert f == pytest.approx(tempered_nll(ll, np.zeros(4, dtype=int), 4 / math.log(3)), rel=1e-10)
    # All right: the optimum runs to the lower bound, which is reported.
    t, _, at_bound = fit_temperature(ll[:3], np.zeros(3, dtype=int))
    assert at_bound and t == pytest.approx(1e-3, rel=1e-12)


def test_save_and_load_round_trip(tmp_path):
    clf = tiny_classifier(temperature=3.5)
    clf.info = {"test_accuracy": 0.5, "split": "alternate", "temperature_at_bound": False}
    clf.save(tmp_path / "clf.npz")
    back = LetterClassifier.load(tmp_path / "clf.npz")
    assert back.letters == ("a", "b") and back.temperature == 3.5 and back.canvas == TINY
    assert back.info == clf.info
    o = np.array([1.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(back.posterior(o), clf.posterior(o))
    with np.load(tmp_path / "clf.npz", allow_pickle=False) as z:  # plain arrays only
        assert all(z[k].dtype != object for k in z.files)
    (tmp_path / "bad.npz").write_bytes(b"not a zip file")
    with pytest.raises(DataError, match="bad.npz is not a readable classifier file"):
        LetterClassifier.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(DataError, match="not a fep-bullet letter classifier"):
        LetterClassifier.load(tmp_path / "other.npz")
    with pytest.raises(DataError, match="does not exist"):
        LetterClassifier.load(tmp_path / "missing.npz")


# --------------------------------------------------------------------------
# The real letters
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real(letters_data):
    data = letters_data
    obs = letter_observations(data, DEFAULT_LETTERS, CHAIN_CANVAS, 0.7)
    return data, obs, LetterClassifier.fit(obs)


def test_real_letter_scaling(real):
    data, obs, _ = real
    # One global factor: the median of max(x extent, y extent) over all 2858 samples is 51.35 data
    # units, so 0.7 m means 0.013632 m per unit.
    assert obs.scale == pytest.approx(0.7 / 51.35, rel=1e-3)
    placed = [place_letter(s.path, obs.scale) for s in data]
    sizes = np.array([np.ptp(p, axis=0).max() for p in placed])
    assert float(np.median(sizes)) == pytest.approx(0.7, rel=1e-12)
    # Every image starts at the pen: the centre pixel is inked.
    centre = 32 * 64 + 32
    assert np.all(obs.train_images[:, centre] == 1.0) and np.all(obs.test_images[:, centre] == 1.0)
    assert obs.split == "train/test" and len(obs.train_labels) == 346 and len(obs.test_labels) == 349


def test_real_temperature_fit_and_accuracy(real):
    _, obs, clf = real
    t = clf.temperature
    # Measured on the 2 m canvas with 0.7 m letters: 17.45.
    assert 15.0 < t < 25.0 and not clf.info["temperature_at_bound"]
    loglik = clf.log_likelihood(obs.test_images)
    nll = tempered_nll(loglik, obs.test_labels, t)
    assert nll == pytest.approx(clf.info["test_nll"], rel=1e-12)
    assert nll < tempered_nll(loglik, obs.test_labels, 0.5 * t)
    assert nll < tempered_nll(loglik, obs.test_labels, 2.0 * t)
    assert nll < tempered_nll(loglik, obs.test_labels, 1.0)  # the exact posterior is overconfident
    # Measured accuracy of argmax q on the test split: 0.905 (chance 0.2).
    acc = clf.accuracy(obs.test_images, obs.test_labels)
    assert acc == clf.info["test_accuracy"] and acc > 0.85


def test_real_efe_prefers_the_targets_own_mean_image(real):
    _, _, clf = real
    # Candidates: each letter's mean train image itself (not binarised).
    candidates = clf.means
    for kind in ("tempered", "none"):
        for j, target in enumerate(clf.letters):
            g, _ = clf.scorer(target, ambiguity=kind)(candidates)
            assert int(np.argmin(g)) == j, (kind, target, g)
    # The raw entropies (107 to 179 nats) swamp the preferences (at most ln 96 = 4.6 nats):
    # every target then picks the lowest-entropy letter, 'r'.
    assert int(np.argmin(clf.entropies)) == clf.index("r")
    assert np.ptp(clf.entropies) > 50
    for target in clf.letters:
        g, _ = clf.scorer(target, ambiguity="raw")(candidates)
        assert clf.letters[int(np.argmin(g))] == "r"
