"""Tests of controllers.free_energy on hand-computed 4-pixel cases (nats)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.free_energy import (Likelihood, bernoulli_terms, clip_filters, complexity, inaccuracy,
                                    log_ring_prior, ring_prior)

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


# --- complexity -------------------------------------------------------------------


def test_complexity_hand_values() -> None:
    # cyclic n = 5, k = 0, beta = ln 2: p = (0.4, 0.2, 0.1, 0.1, 0.2)
    lp = log_ring_prior(0, 5, LN2)
    assert complexity(lp, 0) == pytest.approx(-math.log(0.4), rel=1e-13)  # 0.916
    assert complexity(lp, 2) == pytest.approx(math.log(10.0), rel=1e-13)  # 2.303
    assert complexity(lp, 4) == pytest.approx(-math.log(0.2), rel=1e-13)
    # linear: p(s_4) = 0.0625 / 1.9375 -> complexity log(31)
    assert complexity(log_ring_prior(0, 5, LN2, cyclic=False), 4) == pytest.approx(math.log(31.0), rel=1e-13)
    assert complexity(log_ring_prior(0, 5, 1000.0), 2) == 2000.0
    # one row per goal: goals (0, 3), winners (2, 3)
    rows = np.stack([log_ring_prior(0, 5, LN2), log_ring_prior(3, 5, LN2)])
    np.testing.assert_allclose(complexity(rows, np.array([2, 3])), [math.log(10.0), -math.log(0.4)], rtol=1e-13)


# --- clipping and likelihood ------------------------------------------------------


def test_clip_filters_bounds_and_copy() -> None:
    clipped = clip_filters(FILTERS)
    np.testing.assert_array_equal(clipped[2], [0.9995, 0.0005, 0.3, 0.6])
    np.testing.assert_array_equal(clipped[:2], FILTERS[:2])
    assert FILTERS[2, 0] == 1.0  # the input is untouched
    np.testing.assert_array_equal(clip_filters([0.0, 1.0], eps=0.1), [0.1, 0.9])


@pytest.mark.parametrize("log1p", [True, False])
def test_bernoulli_terms_and_inaccuracy_hand_values(log1p: bool) -> None:
    for i, ll in enumerate((LL0, LL1, LL2)):
        a, b = bernoulli_terms(FILTERS[i], log1p=log1p)
        assert inaccuracy(O, a, b) == pytest.approx(-ll, rel=1e-13)  # 1.127, 6.908, 2.121
    A, B = bernoulli_terms(FILTERS, log1p=log1p)  # every row at once
    assert A.shape == (3, 4) and B.shape == (3,)
    np.testing.assert_allclose(O @ A.T + B, [LL0, LL1, LL2], rtol=1e-13)
    # b is log p of a blank image: sum_l log(1 - w_l)
    assert B[1] == pytest.approx(math.log(0.9 * 0.2 * 0.5 * 0.1), rel=1e-13)


def test_clipping_avoids_minus_infinity() -> None:
    # Pixel 1 is lit but filter 2 has 0.0 there; pixel 0 is dark but filter 2 has 1.0.
    o = np.array([0.0, 1.0, 0.0, 0.0])
    ll = Likelihood(FILTERS)(o)
    assert np.all(np.isfinite(ll))
    # filter 2 clipped: log(1 - 0.9995) + log(0.0005) + log(1 - 0.3) + log(1 - 0.6)
    expected = math.log(0.0005) + math.log(0.0005) + math.log(0.7) + math.log(0.4)  # = -16.4544...
    assert ll[2] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("log1p", [True, False])
def test_likelihood_rows_batch_and_cache(log1p: bool) -> None:
    O2 = np.array([O, [0.0, 1.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    filters = FILTERS.copy()
    lik = Likelihood(filters, log1p=log1p)
    assert lik.row(O, 1) == pytest.approx(LL1, rel=1e-13)  # one row first, then all
    batch = lik(O2)
    assert batch.shape == (3, 3)
    np.testing.assert_allclose(batch[0], [LL0, LL1, LL2], rtol=1e-13)
    np.testing.assert_allclose(lik(O), batch[0], rtol=1e-15)
    # (0, 1, 0, 1) under filter 1: log 0.9 + log 0.8 + log 0.5 + log 0.9 (mirror of LL0)
    assert batch[1, 1] == pytest.approx(LL0, rel=1e-13)
    assert batch[2, 0] == pytest.approx(math.log(0.9 * 0.2 * 0.5 * 0.1), rel=1e-13)  # all ones: sum log w
    for b in range(3):
        for i in range(3):
            assert lik.row(O2[b], i) == pytest.approx(batch[b, i], rel=1e-13)
    # the filters are held by reference: a changed row counts only once marked stale
    filters[0] = 0.5
    filters[1] = 0.9
    lik.stale([0])
    assert lik.row(O, 0) == pytest.approx(4 * math.log(0.5), rel=1e-13)
    np.testing.assert_allclose(lik(O), [4 * math.log(0.5), LL1, LL2], rtol=1e-13)
    lik.stale(np.ones(3, dtype=bool))
    assert lik.row(O, 1) == pytest.approx(2 * math.log(0.9) + 2 * math.log(0.1), rel=1e-13)


def test_the_two_complement_logs_differ_only_in_the_last_bits() -> None:
    """Training's history uses log1p(-w), the metrics and the classifier log(1 - w) (free_energy.bernoulli_terms)."""
    rng = np.random.default_rng(0)
    filters = rng.uniform(0, 0.2, size=(3, 64))
    o = (rng.uniform(size=64) > 0.5).astype(float)
    exact, plain = Likelihood(filters)(o), Likelihood(filters, log1p=False)(o)
    np.testing.assert_allclose(exact, plain, rtol=1e-13)
    a, b = bernoulli_terms(filters, log1p=True)
    a2, b2 = bernoulli_terms(filters, log1p=False)
    assert not (np.array_equal(a, a2) and np.array_equal(b, b2))  # not bit-identical: each output keeps its own
