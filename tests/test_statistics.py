"""The statistics behind the claims, on cases with known answers: R3's ring test and the chaining tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fep_bullet.experiments.metrics import ring_alignment, ring_alignment_test


# --------------------------------------------------------------------------
# R3: stroke direction against ring position
# --------------------------------------------------------------------------


@pytest.mark.parametrize("offset", [0.0, 0.3, 1.7, math.pi, -2.5, 5.9])
@pytest.mark.parametrize("direction", [1, -1])
def test_a_perfect_ring_scores_one_at_any_offset_in_either_direction(offset, direction):
    n = 50
    rng = np.random.default_rng(1)
    theta = direction * 2 * np.pi * np.arange(n) / n + offset + rng.normal(0.0, 0.02, n)
    theta = np.angle(np.exp(1j * theta))  # wrapped to (-pi, pi], as arctan2 gives them
    R, s = ring_alignment(theta)
    assert R >= 0.99 and s == direction
    t = ring_alignment_test(theta, np.random.default_rng(2), permutations=499)
    assert t["alignment"] == R and t["direction"] == direction
    assert t["p_value"] == pytest.approx(1 / 500)  # no shuffle comes close
    assert t["null_mean"] < 0.25


def test_exact_values_by_hand():
    # n = 4, theta = 2 pi k / 4 except the last stroke, turned by pi: R+ = |1 + 1 + 1 - 1| / 4 = 1/2.
    theta = np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2 + np.pi])
    assert ring_alignment(theta) == (pytest.approx(0.5, abs=1e-15), 1)
    # All strokes the same way: R+ = R- = |mean of e^{-i 2 pi k / n}| = 0 for n >= 2; the tie goes to +1.
    R, s = ring_alignment(np.zeros(6))
    assert R == pytest.approx(0.0, abs=1e-15) and s == 1


def test_a_shuffled_ring_scores_near_chance():
    n = 50
    ring = 2 * np.pi * np.arange(n) / n + 0.4
    # For n independent uniform directions each of R+ and R- is about Rayleigh with mean sqrt(pi / (4 n)); the
    # larger of two independent ones has mean (2 - 1/sqrt 2) times that: 0.162 at n = 50.
    chance = (2 - 1 / math.sqrt(2)) * math.sqrt(math.pi / (4 * n))
    Rs, ps = [], []
    for seed in range(20):
        shuffled = ring[np.random.default_rng(100 + seed).permutation(n)]
        t = ring_alignment_test(shuffled, np.random.default_rng(seed), permutations=199)
        Rs.append(t["alignment"])
        ps.append(t["p_value"])
        assert t["null_mean"] == pytest.approx(chance, rel=0.15)
    assert np.mean(Rs) == pytest.approx(chance, rel=0.3) and max(Rs) < 0.4
    assert sum(p < 0.05 for p in ps) <= 3 and np.mean(ps) > 0.3


def test_ring_test_is_seeded():
    theta = np.random.default_rng(0).uniform(-np.pi, np.pi, 30)
    a = ring_alignment_test(theta, np.random.default_rng(7), permutations=99)
    b = ring_alignment_test(theta, np.random.default_rng(7), permutations=99)
    assert a == b


# --------------------------------------------------------------------------
# Chaining: intervals and tests over repertoires
# --------------------------------------------------------------------------

from fep_bullet.experiments.evaluate import paired_statistics, size_seeds  # noqa: E402
from fep_bullet.experiments.stats import (bootstrap_interval, paired_t_power, sign_flip_test,  # noqa: E402
                                          units_for_power)


def test_bootstrap_interval_covers_a_known_mean_difference_about_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    covered = 0
    trials = 300
    for _ in range(trials):
        d = rng.normal(0.4, 1.0, size=30)  # true mean difference 0.4
        lo, hi = bootstrap_interval(d, rng, draws=2000)
        covered += lo <= 0.4 <= hi
    # Binomial(300, 0.95) has sd 3.8 points; the percentile bootstrap at m = 30 runs slightly under 95%.
    assert 0.89 <= covered / trials <= 0.98, covered / trials


def test_bootstrap_of_a_constant_is_that_constant():
    assert bootstrap_interval(np.full(7, 0.3), np.random.default_rng(1)) == (pytest.approx(0.3), pytest.approx(0.3))


def test_sign_flip_p_values_of_an_exact_null_and_of_a_strong_effect():
    rng = np.random.default_rng(0)
    # Exactly null: the differences are symmetric about 0, so the observed mean (0) is matched by every pattern.
    assert sign_flip_test(np.array([1.0, -1.0, 2.0, -2.0, 0.5, -0.5]), rng) == 1.0
    # Strong effect, 10 units all positive: only the all-plus and all-minus patterns reach |mean|: p = 2/1024.
    assert sign_flip_test(np.linspace(1.0, 2.0, 10), rng) == pytest.approx(2 / 1024)
    # 5 units (the paper's count) can never give p below 2/32 = 0.0625.
    assert sign_flip_test(np.full(5, 3.0), rng) == pytest.approx(0.0625)
    # (1, 1, 1, -0.5): observed |sum| = 2.5.  Signed sums reaching it: the three 1s with one sign and the
    # 0.5 with either (+-3.5, +-2.5); two 1s against one give at most 1.5.  So 4 of 16 patterns.
    assert sign_flip_test(np.array([1.0, 1.0, 1.0, -0.5]), rng) == pytest.approx(4 / 16)
    # Beyond the exact range: a Monte Carlo p-value from the generator, reproducible and near the truth.
    big = np.concatenate([np.full(20, 1.0), np.full(20, -1.0)])
    assert sign_flip_test(big, np.random.default_rng(3), draws=4999) > 0.9
    strong = np.full(40, 1.0)
    assert sign_flip_test(strong, np.random.default_rng(3), draws=4999) == pytest.approx(1 / 5000)


def test_power_matches_the_textbook_sample_sizes():
    # Paired t-test, two-sided alpha 0.05, power 0.8 (Cohen's tables): d = 0.5 -> 34, d = 0.8 -> 15, d = 1 -> 10.
    assert units_for_power(0.5) == 34
    assert units_for_power(0.8) == 15
    assert units_for_power(-1.0) == 10
    assert paired_t_power(0.5, 34) >= 0.8 > paired_t_power(0.5, 33)
    assert units_for_power(0.0) is None and units_for_power(float("nan")) is None


def _records(diff_by_repertoire, letters=("c", "s", "h"), sizes=(10, 20), base=1.0):
    """Chains whose learned-minus-random difference is ``diff[n][r]`` on average over letters,
    with letter-to-letter variation that cancels within each repertoire."""
    recs = []
    wiggle = np.linspace(-1.0, 1.0, len(letters))
    for n in sizes:
        for r, d in enumerate(diff_by_repertoire[n]):
            for L, w in zip(letters, wiggle):
                recs.append({"size": n, "repertoire": r, "kind": "random", "letter": L, "complexity": base + r,
                             "hit": 0.0})
                recs.append({"size": n, "repertoire": r, "kind": "learned", "letter": L,
                             "complexity": base + r + d + w, "hit": 1.0})
    return recs


def test_paired_statistics_resample_repertoires_not_chains():
    # Every repertoire's mean difference is exactly -0.3: letters vary (+-1) but cancel within a repertoire.
    # Resampling repertoires gives the interval [-0.3, -0.3]; resampling chains would not.
    diffs = {10: [-0.3] * 6, 20: [-0.3] * 6}
    st = paired_statistics(_records(diffs), "complexity", [10, 20], 6, np.random.default_rng(0))
    for n in ("10", "20"):
        e = st["per_size"][n]
        assert e["units"] == 6 and e["mean_difference"] == pytest.approx(-0.3)
        assert e["bootstrap95_low"] == pytest.approx(-0.3) and e["bootstrap95_high"] == pytest.approx(-0.3)
        assert e["sign_flip_p"] == pytest.approx(2 / 64)
        assert e["learned"]["mean"] == pytest.approx(e["random"]["mean"] - 0.3)
    assert st["pooled"]["units"] == 12 and st["pooled"]["sign_flip_p"] == pytest.approx(2 / 4096)
    assert st["better"] == "lower"
    hits = paired_statistics(_records(diffs), "hit", [10, 20], 6, np.random.default_rng(0))
    assert hits["per_size"]["10"]["mean_difference"] == 1.0 and hits["better"] == "higher"


def test_paired_statistics_of_a_null_design():
    # Differences +d and -d in equal numbers at each size: mean 0, p = 1, no power at any size.
    diffs = {10: [0.5, -0.5, 0.2, -0.2], 20: [1.0, -1.0, 0.1, -0.1]}
    st = paired_statistics(_records(diffs), "complexity", [10, 20], 4, np.random.default_rng(0))
    for n in ("10", "20"):
        assert st["per_size"][n]["mean_difference"] == pytest.approx(0.0, abs=1e-12)
        assert st["per_size"][n]["sign_flip_p"] == 1.0
        assert st["per_size"][n]["bootstrap95_low"] < 0 < st["per_size"][n]["bootstrap95_high"]
    assert st["pooled"]["sign_flip_p"] == 1.0


def test_every_size_has_reservoirs_of_its_own():
    a, b = size_seeds(0, 10, 5), size_seeds(0, 20, 5)
    assert len(set(a) | set(b)) == 10 and size_seeds(0, 10, 5) == a
    assert size_seeds(0, 10, 3) == a[:3]  # more repertoires extend the list: earlier runs stay valid
