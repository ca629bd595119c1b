"""Tests of controllers.kohonen: ring distances, winners, neighbourhood, update rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.errors import ParameterError
from controllers.kohonen import UPDATE_SKIP_BELOW, KohonenRing, ring_distance

E_1 = math.exp(-1.0)  # 0.36787944117144233


def test_ring_distance_n5() -> None:
    expected = [
        [0, 1, 2, 2, 1],
        [1, 0, 1, 2, 2],
        [2, 1, 0, 1, 2],
        [2, 2, 1, 0, 1],
        [1, 2, 2, 1, 0],
    ]
    D = ring_distance(5)
    np.testing.assert_array_equal(D, expected)
    assert D.dtype.kind == "i"
    assert ring_distance(5) is D  # cached
    np.testing.assert_array_equal(ring_distance(1), [[0]])
    np.testing.assert_array_equal(ring_distance(4)[0], [0, 1, 2, 1])


def test_winner_hand_case() -> None:
    ring = KohonenRing(np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]]))
    # squared distances of o = (1, 1): 2, 0, 1.25 -> 1
    assert ring.winner(np.array([1.0, 1.0])) == 1
    # o = (0.2, 0): 0.04, 1.64, 0.09 -> 0
    assert ring.winner(np.array([0.2, 0.0])) == 0
    # o = (0.5, 0.4): 0.41, 0.61, 0.16 -> 2
    assert ring.winner(np.array([0.5, 0.4])) == 2
    O = np.array([[1.0, 1.0], [0.2, 0.0], [0.5, 0.4]])
    np.testing.assert_array_equal(ring.winners(O), [1, 0, 2])


def test_ties_go_to_the_lowest_index() -> None:
    ring = KohonenRing(np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 1.0]]))
    # o = (1, 1): distances 0, 2, 0 -> 0 (tie between 0 and 2)
    assert ring.winner(np.array([1.0, 1.0])) == 0
    # o = (0.5, 0.5): three-way tie at 0.5 -> 0
    assert ring.winner(np.array([0.5, 0.5])) == 0
    np.testing.assert_array_equal(ring.winners(np.array([[1.0, 1.0], [0.5, 0.5], [0.0, 0.1]])), [0, 0, 1])


def test_winner_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    ring = KohonenRing.random(50, 256, rng)
    O = (rng.random((20, 256)) < 0.1).astype(float)
    brute = ((ring.filters[None, :, :] - O[:, None, :]) ** 2).sum(axis=2).argmin(axis=1)
    np.testing.assert_array_equal(ring.winners(O), brute)
    assert [ring.winner(o) for o in O] == list(brute)


def test_neighbourhood_values() -> None:
    ring = KohonenRing(np.zeros((5, 3)))
    # d(i, 0) = 0, 1, 2, 2, 1; width_sq = 2: exp(-0/2), exp(-1/2), exp(-4/2), exp(-4/2), exp(-1/2)
    e_half, e_2 = 0.6065306597126334, 0.1353352832366127
    np.testing.assert_allclose(ring.neighbourhood(0, 2.0), [1.0, e_half, e_2, e_2, e_half], rtol=1e-14)
    np.testing.assert_allclose(ring.neighbourhood(3, 1.0), [math.exp(-4), math.exp(-4), math.exp(-1), 1.0, math.exp(-1)],
                               rtol=1e-14)


def test_width_sq_zero_is_one_hot() -> None:
    ring = KohonenRing(np.zeros((5, 3)))
    np.testing.assert_array_equal(ring.neighbourhood(2, 0.0), [0.0, 0.0, 1.0, 0.0, 0.0])
    W0 = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]])
    ring = KohonenRing(W0)
    changed = ring.update(np.array([1.0, 0.0]), 2, 0.0, 0.5)
    # only the winner moves: (0.5, 0) + 0.5 * ((1, 0) - (0.5, 0)) = (0.75, 0)
    np.testing.assert_array_equal(ring.filters, [[0.0, 0.0], [1.0, 1.0], [0.75, 0.0]])
    np.testing.assert_array_equal(changed, [2])


def test_three_filter_update_by_hand() -> None:
    W0 = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]])
    ring = KohonenRing(W0)
    o = np.array([1.0, 0.0])
    # i_w = 0, width_sq = 1, lr = 0.5.  Ring distances from 0: 0, 1, 1, so
    # N = (1, e^-1, e^-1) and the coefficients lr * N = (0.5, 0.18393972058572117, 0.18393972058572117).
    changed = ring.update(o, 0, 1.0, 0.5)
    expected = np.array(
        [
            # (0, 0) + 0.5 * ((1, 0) - (0, 0))
            [0.5, 0.0],
            # (1, 1) + 0.18393972058572117 * ((1, 0) - (1, 1)) = (1, 1 - 0.18393972058572117)
            [1.0, 0.8160602794142788],
            # (0.5, 0) + 0.18393972058572117 * ((1, 0) - (0.5, 0)) = (0.5 + 0.09196986029286058, 0)
            [0.5919698602928606, 0.0],
        ]
    )
    np.testing.assert_allclose(ring.filters, expected, rtol=0, atol=1e-15)
    assert 0.5 * E_1 == pytest.approx(0.18393972058572117, abs=1e-17)
    np.testing.assert_array_equal(sorted(changed), [0, 1, 2])
    np.testing.assert_array_equal(W0, [[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]])  # input was copied


def test_norm_cache_is_refreshed_after_update() -> None:
    ring = KohonenRing(np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]]))
    probe = np.array([0.5, 0.0])
    assert ring.winner(probe) == 2  # filter 2 is the probe itself
    ring.update(np.array([1.0, 0.0]), 0, 1.0, 0.5)
    # Now filter 0 is (0.5, 0) (distance 0) and filter 2 is (0.59197, 0) (distance 0.0085).
    assert ring.winner(probe) == 0
    assert ring.winners(probe[None, :])[0] == 0


def test_lr_zero_changes_nothing() -> None:
    rng = np.random.default_rng(1)
    ring = KohonenRing.random(6, 4, rng)
    before = ring.filters.copy()
    changed = ring.update(np.ones(4), 3, 4.0, 0.0)
    assert changed.size == 0
    np.testing.assert_array_equal(ring.filters, before)


def test_narrow_update_skips_only_negligible_rows() -> None:
    rng = np.random.default_rng(2)
    W0 = rng.uniform(0.0, 0.1, size=(50, 64))
    o = (rng.random(64) < 0.3).astype(float)
    lr, width_sq, i_w = 0.01, 1.0, 48
    ring = KohonenRing(W0)
    changed = ring.update(o, i_w, width_sq, lr)
    # lr * exp(-5^2) = 1.4e-13 is kept, lr * exp(-6^2) = 2.3e-18 is below 1e-16: the arc 43..3.
    np.testing.assert_array_equal(changed, [43, 44, 45, 46, 47, 48, 49, 0, 1, 2, 3])
    N = np.exp(-ring_distance(50)[i_w].astype(float) ** 2 / width_sq)
    full = W0 + lr * N[:, None] * (o - W0)
    assert np.abs(ring.filters - full).max() <= UPDATE_SKIP_BELOW
    np.testing.assert_array_equal(ring.filters[10:40], W0[10:40])
    # a wide neighbourhood touches every row
    assert KohonenRing(W0).update(o, i_w, 100.0, lr).size == 50


def test_filters_are_checked_at_construction() -> None:
    with pytest.raises(ParameterError, match=r"kohonen\.filters"):
        KohonenRing(np.zeros(4))
    with pytest.raises(ParameterError, match=r"kohonen\.filters"):
        KohonenRing(np.array([[np.nan, 0.0]]))


def test_random_init_is_uniform_in_bounds_and_seeded() -> None:
    a = KohonenRing.random(4, 1000, np.random.default_rng(3))
    b = KohonenRing.random(4, 1000, np.random.default_rng(3))
    assert (a.n, a.d) == (4, 1000)
    np.testing.assert_array_equal(a.filters, b.filters)
    assert a.filters.min() >= 0.0 and a.filters.max() < 0.1
    assert a.filters.mean() == pytest.approx(0.05, abs=0.003)  # sd of the mean: 0.029 / sqrt(4000)
    c = KohonenRing.random(2, 3, np.random.default_rng(0), low=0.4, high=0.6)
    assert c.filters.min() >= 0.4 and c.filters.max() < 0.6


def test_filters_view_is_read_only() -> None:
    ring = KohonenRing(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        ring.filters[0, 0] = 1.0
