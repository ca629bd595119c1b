"""Tests of controllers.free_energy on hand-computed 4-pixel cases (nats)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.errors import ParameterError
from controllers.free_energy import (
    BernoulliModel,
    bernoulli_log_likelihood,
    clip_filters,
    complexity,
    free_energy,
    inaccuracy_goal,
    inaccuracy_winner,
    log_ring_prior,
    ring_prior,
)

LN2 = math.log(2.0)  # with beta = ln 2, exp(-beta * d) = 2^-d

# Three filters over 4 pixels; the third needs clipping (a 1.0 and a 0.0).
FILTERS = np.array(
    [
        [0.9, 0.2, 0.5, 0.1],
        [0.1, 0.8, 0.5, 0.9],
        [1.0, 0.0, 0.3, 0.6],
    ]
)
O = np.array([1.0, 0.0, 1.0, 0.0])
# log p(o | s_i) = sum_l o_l log w_il + (1 - o_l) log(1 - w_il):
LL0 = math.log(0.9) + math.log(1 - 0.2) + math.log(0.5) + math.log(1 - 0.1)  # = -1.1270117631898076
LL1 = math.log(0.1) + math.log(1 - 0.8) + math.log(0.5) + math.log(1 - 0.9)  # = -6.907755278982137
# row 2 clipped with eps = 5e-4 to (0.9995, 0.0005, 0.3, 0.6):
LL2 = math.log(0.9995) + math.log(1 - 0.0005) + math.log(0.3) + math.log(1 - 0.6)  # = -2.1212637862834556


def test_hand_values_of_the_constants() -> None:
    assert LL0 == pytest.approx(-1.1270117631898076, abs=1e-15)
    assert LL1 == pytest.approx(-6.907755278982137, abs=1e-15)
    assert LL2 == pytest.approx(-2.1212637862834556, abs=1e-15)


# --- prior ------------------------------------------------------------------------


def test_ring_prior_cyclic_n5() -> None:
    # distances from k = 0 on the ring: 0, 1, 2, 2, 1 -> weights 1, 1/2, 1/4, 1/4, 1/2, sum 2.5
    np.testing.assert_allclose(ring_prior(0, 5, LN2), [0.4, 0.2, 0.1, 0.1, 0.2], rtol=1e-13)
    np.testing.assert_allclose(log_ring_prior(0, 5, LN2), np.log([0.4, 0.2, 0.1, 0.1, 0.2]), rtol=1e-13)
    # k = 3: distances 2, 2, 1, 0, 1
    np.testing.assert_allclose(ring_prior(3, 5, LN2), [0.1, 0.1, 0.2, 0.4, 0.2], rtol=1e-13)


def test_ring_prior_linear_n5() -> None:
    # |k - i| from k = 0: 0..4 -> weights 1, 1/2, 1/4, 1/8, 1/16, sum 1.9375
    expected = np.array([1.0, 0.5, 0.25, 0.125, 0.0625]) / 1.9375
    np.testing.assert_allclose(ring_prior(0, 5, LN2, cyclic=False), expected, rtol=1e-13)
    # k = 2 sits in the middle of the line: distances 2, 1, 0, 1, 2 -> 1/4, 1/2, 1, 1/2, 1/4, sum 2.5
    np.testing.assert_allclose(ring_prior(2, 5, LN2, cyclic=False), [0.1, 0.2, 0.4, 0.2, 0.1], rtol=1e-13)


def test_cyclic_and_linear_differ_only_across_the_seam() -> None:
    cyc, lin = ring_prior(0, 5, LN2), ring_prior(0, 5, LN2, cyclic=False)
    # the cyclic prior is symmetric around k across the seam, the linear one is not
    assert cyc[1] == pytest.approx(cyc[4]) and lin[4] < lin[1] / 4
    assert cyc[4] == pytest.approx(0.2) and lin[4] == pytest.approx(0.0625 / 1.9375)
    # in the middle of the line, far from the seam, they agree
    np.testing.assert_allclose(ring_prior(2, 5, LN2), ring_prior(2, 5, LN2, cyclic=False), rtol=1e-13)
    # n = 3, k = 0: cyclic distances 0, 1, 1 -> (1/2, 1/4, 1/4); linear 0, 1, 2 -> (4/7, 2/7, 1/7)
    np.testing.assert_allclose(ring_prior(0, 3, LN2), [0.5, 0.25, 0.25], rtol=1e-13)
    np.testing.assert_allclose(ring_prior(0, 3, LN2, cyclic=False), [4 / 7, 2 / 7, 1 / 7], rtol=1e-13)


def test_log_prior_is_stable_for_large_beta_and_uniform_at_zero() -> None:
    # beta = 1000: the other terms underflow; log p = -1000 d exactly, p = one-hot
    np.testing.assert_array_equal(log_ring_prior(0, 5, 1000.0), [0.0, -1000.0, -2000.0, -2000.0, -1000.0])
    np.testing.assert_array_equal(ring_prior(0, 5, 1000.0), [1.0, 0.0, 0.0, 0.0, 0.0])
    # beta = 40: the 2e-18 tail is kept (log1p), log p(k) = -log(1 + 2 e^-40 + 2 e^-80)
    assert log_ring_prior(0, 5, 40.0)[0] == pytest.approx(-2 * math.exp(-40.0), rel=1e-12)
    np.testing.assert_allclose(ring_prior(1, 5, 0.0), [0.2] * 5, rtol=1e-15)
    assert ring_prior(4, 50, 8.0).sum() == pytest.approx(1.0, abs=1e-15)


def test_prior_validates() -> None:
    with pytest.raises(ParameterError, match=r"free_energy\.k must be an integer in \[0, 5\), got 5\."):
        ring_prior(5, 5, 1.0)
    with pytest.raises(ParameterError, match=r"free_energy\.n"):
        ring_prior(0, 0, 1.0)
    with pytest.raises(ParameterError, match=r"free_energy\.beta"):
        ring_prior(0, 5, -1.0)


# --- complexity -------------------------------------------------------------------


def test_complexity_hand_values() -> None:
    # cyclic n = 5, k = 0, beta = ln 2: p = (0.4, 0.2, 0.1, 0.1, 0.2)
    assert complexity(0, 0, 5, LN2) == pytest.approx(-math.log(0.4), rel=1e-13)  # 0.916
    assert complexity(2, 0, 5, LN2) == pytest.approx(math.log(10.0), rel=1e-13)  # 2.303
    assert complexity(4, 0, 5, LN2) == pytest.approx(-math.log(0.2), rel=1e-13)
    # linear: p(s_4) = 0.0625 / 1.9375 -> complexity log(31)
    assert complexity(4, 0, 5, LN2, cyclic=False) == pytest.approx(math.log(31.0), rel=1e-13)
    # KL(one-hot || p) = -log p(s_iw): same as the prior's log
    assert complexity(3, 1, 7, 0.7) == pytest.approx(-log_ring_prior(1, 7, 0.7)[3], rel=1e-14)
    assert complexity(2, 0, 5, 1000.0) == 2000.0


# --- clipping and likelihood ------------------------------------------------------


def test_clip_filters_bounds_and_copy() -> None:
    clipped = clip_filters(FILTERS)
    np.testing.assert_array_equal(clipped[2], [0.9995, 0.0005, 0.3, 0.6])
    np.testing.assert_array_equal(clipped[:2], FILTERS[:2])
    assert FILTERS[2, 0] == 1.0  # the input is untouched
    np.testing.assert_array_equal(clip_filters([0.0, 1.0], eps=0.1), [0.1, 0.9])
    with pytest.raises(ParameterError, match=r"free_energy\.eps"):
        clip_filters(FILTERS, eps=0.0)


def test_bernoulli_log_likelihood_hand_values() -> None:
    ll = bernoulli_log_likelihood(O, FILTERS)
    assert ll.shape == (3,)
    np.testing.assert_allclose(ll, [LL0, LL1, LL2], rtol=1e-13)


def test_clipping_avoids_minus_infinity() -> None:
    # Pixel 1 is lit but filter 2 has 0.0 there; pixel 0 is dark but filter 2 has 1.0.
    o = np.array([0.0, 1.0, 0.0, 0.0])
    ll = bernoulli_log_likelihood(o, FILTERS)
    assert np.all(np.isfinite(ll))
    # filter 2 clipped: log(1 - 0.9995) + log(0.0005) + log(1 - 0.3) + log(1 - 0.6)
    expected = math.log(0.0005) + math.log(0.0005) + math.log(0.7) + math.log(0.4)  # = -16.4544...
    assert ll[2] == pytest.approx(expected, rel=1e-12)


def test_batch_likelihood_and_model_agree_with_the_function() -> None:
    O2 = np.array([O, [0.0, 1.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    model = BernoulliModel(FILTERS)
    batch = model.log_likelihood(O2)
    assert batch.shape == (3, 3)
    for b in range(3):
        np.testing.assert_allclose(batch[b], bernoulli_log_likelihood(O2[b], FILTERS), rtol=1e-13)
        for i in range(3):
            assert model.log_likelihood_of(O2[b], i) == pytest.approx(batch[b, i], rel=1e-13)
    np.testing.assert_allclose(batch[0], [LL0, LL1, LL2], rtol=1e-13)
    # (0, 1, 0, 1) under filter 1: log 0.9 + log 0.8 + log 0.5 + log 0.9 (mirror of LL0)
    assert batch[1, 1] == pytest.approx(LL0, rel=1e-13)
    # all-ones image: sum_l log w_il
    np.testing.assert_allclose(model.sum_log_w, batch[2], rtol=1e-13)
    assert model.sum_log_w[0] == pytest.approx(math.log(0.9 * 0.2 * 0.5 * 0.1), rel=1e-13)
    assert model.sum_log_1mw[1] == pytest.approx(math.log(0.9 * 0.2 * 0.5 * 0.1), rel=1e-13)
    np.testing.assert_allclose(model.log_odds, model.log_w - model.log_1mw, rtol=1e-13)


def test_model_lazy_rows_and_refresh() -> None:
    model = BernoulliModel(FILTERS)
    # scoring one filter first, then all, gives the same numbers
    assert model.log_likelihood_of(O, 1) == pytest.approx(LL1, rel=1e-13)
    np.testing.assert_allclose(model.log_likelihood(O), [LL0, LL1, LL2], rtol=1e-13)
    # the model is a snapshot; refresh_rows takes the changed rows only
    new = FILTERS.copy()
    new[0] = [0.5, 0.5, 0.5, 0.5]
    new[1] = [0.9, 0.9, 0.9, 0.9]  # not refreshed below: must be ignored
    model.refresh_rows(new, [0])
    assert model.log_likelihood_of(O, 0) == pytest.approx(4 * math.log(0.5), rel=1e-13)
    np.testing.assert_allclose(model.log_likelihood(O), [4 * math.log(0.5), LL1, LL2], rtol=1e-13)
    model.refresh_rows(new)  # all rows
    assert model.log_likelihood_of(O, 1) == pytest.approx(2 * math.log(0.9) + 2 * math.log(0.1), rel=1e-13)


def test_model_validates() -> None:
    model = BernoulliModel(FILTERS)
    with pytest.raises(ParameterError, match=r"free_energy\.o"):
        model.log_likelihood(np.zeros(5))
    with pytest.raises(ParameterError, match=r"free_energy\.i"):
        model.log_likelihood_of(O, 3)
    with pytest.raises(ParameterError, match=r"free_energy\.filters"):
        BernoulliModel(np.zeros(4))


# --- inaccuracy and free energy ---------------------------------------------------


def test_inaccuracies_hand_values() -> None:
    model = BernoulliModel(FILTERS)
    assert inaccuracy_goal(O, model, 0) == pytest.approx(-LL0, rel=1e-13)  # 1.127
    assert inaccuracy_winner(O, model, 1) == pytest.approx(-LL1, rel=1e-13)  # 6.908
    assert inaccuracy_winner(O, model, 2) == pytest.approx(-LL2, rel=1e-13)


def test_free_energy_both_forms() -> None:
    model = BernoulliModel(FILTERS)
    # n = 3, k = 0, i_w = 1, beta = ln 2, cyclic: p = (1/2, 1/4, 1/4), complexity = -log(1/4) = log 4
    F, c, a = free_energy(O, model, i_w=1, k=0, n=3, beta=LN2)
    assert c == pytest.approx(math.log(4.0), rel=1e-13)
    assert a == pytest.approx(-LL0, rel=1e-13)  # goal form: filter k = 0
    assert F == pytest.approx(math.log(4.0) - LL0, rel=1e-13)  # 1.3863 + 1.1270 = 2.5133
    F, c, a = free_energy(O, model, i_w=1, k=0, n=3, beta=LN2, inaccuracy="winner")
    assert a == pytest.approx(-LL1, rel=1e-13)  # winner form: filter i_w = 1
    assert F == pytest.approx(math.log(4.0) - LL1, rel=1e-13)  # 1.3863 + 6.9078 = 8.2940
    # linear prior, i_w = 2: p = (4/7, 2/7, 1/7), complexity log 7
    F, c, a = free_energy(O, model, i_w=2, k=0, n=3, beta=LN2, inaccuracy="winner", cyclic=False)
    assert c == pytest.approx(math.log(7.0), rel=1e-13)
    assert F == pytest.approx(math.log(7.0) - LL2, rel=1e-13)


def test_free_energy_validates() -> None:
    model = BernoulliModel(FILTERS)
    with pytest.raises(ParameterError, match=r"^free_energy\.inaccuracy must be 'goal' or 'winner', got 'both'\.$"):
        free_energy(O, model, 0, 0, 3, 1.0, inaccuracy="both")
    with pytest.raises(ParameterError, match=r"free_energy\.n"):
        free_energy(O, model, 0, 0, 4, 1.0)
    with pytest.raises(ParameterError, match=r"free_energy\.i_w"):
        free_energy(O, model, 3, 0, 3, 1.0)


def test_log_likelihood_row_equals_the_model():
    from controllers.free_energy import BernoulliModel, log_likelihood_row

    rng = np.random.default_rng(0)
    filters = rng.uniform(0, 1, size=(3, 16))
    o = (rng.uniform(size=16) > 0.5).astype(float)
    model = BernoulliModel(filters)
    for i in range(3):
        assert log_likelihood_row(o, filters[i]) == pytest.approx(model.log_likelihood_of(o, i), rel=1e-12)
