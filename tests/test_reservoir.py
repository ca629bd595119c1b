"""Tests of controllers.reservoir: initialisation, dynamics (eqs 1-3), validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.errors import ParameterError
from controllers.reservoir import Reservoir, ReservoirConfig

SEEDS = range(5)


def _mean_abs_final_activity(init: str, seed: int, T: int = 100) -> float:
    res = Reservoir(ReservoirConfig(init=init, seed=seed), n_outputs=2)
    x0 = np.random.default_rng(100 + seed).standard_normal(res.n_units)
    return float(np.abs(res.states(x0, T)[-1]).mean())


# --- activity and spectral radius -------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_laje_activity_is_sustained_to_T(seed: int) -> None:
    # Measured mean |r(100)| for seeds 0..4: 0.244, 0.184, 0.162, 0.184, 0.195.
    assert _mean_abs_final_activity("laje", seed) > 0.05


@pytest.mark.parametrize("seed", SEEDS)
def test_literal_activity_dies_out(seed: int) -> None:
    # Measured mean |r(100)| for seeds 0..4: 4.5e-4, 2.7e-4, 4.7e-4, 3.6e-4, 3.6e-4.
    assert _mean_abs_final_activity("literal", seed) < 0.01


@pytest.mark.parametrize("seed", SEEDS)
def test_spectral_radius_of_both_inits(seed: int) -> None:
    # Measured for seeds 0..4 -- laje: 1.489, 1.249, 1.254, 1.319, 1.334 (circular law:
    # sqrt(1.5) = 1.22); literal: 0.471, 0.395, 0.396, 0.417, 0.422 (sqrt(0.15) = 0.39).
    laje = Reservoir(ReservoirConfig(init="laje", seed=seed), 2).spectral_radius()
    literal = Reservoir(ReservoirConfig(init="literal", seed=seed), 2).spectral_radius()
    assert 1.1 < laje < 1.6
    assert literal < 0.6


def test_spectral_radius_hand_case() -> None:
    # Eigenvalues of [[0, 2], [-2, 0]] are +-2i, of modulus 2.
    res = Reservoir.from_weights([[0.0, 2.0], [-2.0, 0.0]], [[1.0, 1.0]], ReservoirConfig(n_units=2))
    assert res.spectral_radius() == pytest.approx(2.0, rel=1e-12)


def test_weight_statistics_match_the_config() -> None:
    cfg = ReservoirConfig(seed=3)
    res = Reservoir(cfg, n_outputs=2)
    nonzero = res.W_r[res.W_r != 0.0]
    # 10 000 Bernoulli(0.1) draws: the fraction is 0.1 +- 0.003 (one sd).
    assert 0.09 < nonzero.size / res.W_r.size < 0.11
    # Laje scaling: variance 1.5 / (0.1 * 100) = 0.15; ~1000 values, sd of the estimate ~4.5%.
    assert nonzero.var() == pytest.approx(0.15, rel=0.15)
    literal = Reservoir(ReservoirConfig(seed=3, init="literal"), 2)
    # Same mask and normals, values scaled by sqrt(p_connect): variance 0.015.
    np.testing.assert_array_equal(literal.W_r != 0.0, res.W_r != 0.0)
    np.testing.assert_allclose(literal.W_r, res.W_r * math.sqrt(0.1), rtol=1e-14)
    assert res.W_o.shape == (2, 100)
    # Laje readout: variance sigma_o2 / n_units = 0.01 (200 draws); literal: 1.0.
    assert res.W_o.var() == pytest.approx(0.01, rel=0.3)
    lit_out = Reservoir(ReservoirConfig(seed=3, readout_init="literal"), 2)
    np.testing.assert_allclose(lit_out.W_o, res.W_o * 10.0, rtol=1e-14)
    with pytest.raises(ParameterError, match="readout_init"):
        ReservoirConfig(readout_init="wide")


# --- determinism ------------------------------------------------------------------


def test_same_seed_gives_identical_weights_and_outputs() -> None:
    a = Reservoir(ReservoirConfig(seed=7), 2)
    b = Reservoir(ReservoirConfig(seed=7), 2)
    assert np.array_equal(a.W_r, b.W_r) and np.array_equal(a.W_o, b.W_o)
    x0 = np.random.default_rng(0).standard_normal(100)
    assert np.array_equal(a.run(x0, 50), b.run(x0, 50))
    assert np.array_equal(a.run(x0, 50), a.run(x0, 50))


def test_different_seed_gives_different_weights() -> None:
    a = Reservoir(ReservoirConfig(seed=0), 2)
    b = Reservoir(ReservoirConfig(seed=1), 2)
    assert not np.array_equal(a.W_r, b.W_r)
    assert not np.array_equal(a.W_o, b.W_o)


def test_recurrent_weights_do_not_depend_on_n_outputs() -> None:
    a = Reservoir(ReservoirConfig(seed=2), 2)
    b = Reservoir(ReservoirConfig(seed=2), 5)
    assert np.array_equal(a.W_r, b.W_r)
    assert b.W_o.shape == (5, 100)
    # W_o is drawn after W_r from the same stream: its first rows coincide.
    assert np.array_equal(a.W_o, b.W_o[:2])


def test_weights_are_read_only() -> None:
    res = Reservoir(ReservoirConfig(), 2)
    with pytest.raises(ValueError):
        res.W_r[0, 0] = 1.0


# --- dynamics ---------------------------------------------------------------------


def _two_unit() -> Reservoir:
    # tau = 2, so u(t) = 0.5 u(t-1) + 0.5 W_r r(t-1).
    return Reservoir.from_weights(
        W_r=[[0.5, -1.0], [2.0, 0.0]],
        W_o=[[1.0, 0.0], [0.5, -0.5]],
        config=ReservoirConfig(n_units=2, tau=2.0),
    )


def test_two_unit_hand_case() -> None:
    res = _two_unit()
    x0 = np.array([1.0, -0.5])
    # r(0) = tanh(u(0)) = (tanh 1, tanh -0.5) = (0.7615941559557649, -0.46211715726000974)
    r0 = (0.7615941559557649, -0.46211715726000974)
    # u(1) = 0.5 * u(0) + 0.5 * W_r r(0)
    u1 = (0.5 * 1.0 + 0.5 * (0.5 * r0[0] - 1.0 * r0[1]), 0.5 * -0.5 + 0.5 * (2.0 * r0[0]))
    assert u1 == pytest.approx((0.9214571176189461, 0.5115941559557649), abs=1e-15)
    r1 = (math.tanh(u1[0]), math.tanh(u1[1]))  # (0.72658600894, 0.47118635707)
    # a(1) = tanh(W_o r(1)) = (tanh(r1_0), tanh(0.5 r1_0 - 0.5 r1_1))
    a1 = (math.tanh(r1[0]), math.tanh(0.5 * r1[0] - 0.5 * r1[1]))
    u2 = (0.5 * u1[0] + 0.5 * (0.5 * r1[0] - 1.0 * r1[1]), 0.5 * u1[1] + 0.5 * (2.0 * r1[0]))
    r2 = (math.tanh(u2[0]), math.tanh(u2[1]))
    a2 = (math.tanh(r2[0]), math.tanh(0.5 * r2[0] - 0.5 * r2[1]))
    expected = np.array([a1, a2])
    np.testing.assert_allclose(expected, [[0.6209722612926619, 0.1270101799401623],
                                          [0.3676791546711311, -0.1821247293195663]], atol=1e-15)
    np.testing.assert_allclose(res.run(x0, 2), expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(res.states(x0, 2), [r0, r1, r2], rtol=0, atol=1e-14)


def test_outputs_shape_and_range() -> None:
    res = Reservoir(ReservoirConfig(seed=1), 2)
    rng = np.random.default_rng(5)
    single = res.run(rng.standard_normal(100), 100)
    batch = res.run(rng.standard_normal((3, 100)) * 5.0, 100)
    assert single.shape == (100, 2) and single.dtype == np.float64
    assert batch.shape == (3, 100, 2) and batch.flags.c_contiguous
    assert np.all(np.abs(single) < 1.0)
    # With x0 ~ 5 N(0, 1) the units saturate and tanh(W_o r) may round to exactly +-1
    # in float64 (|W_o r| > 19), never beyond.
    assert np.all(np.abs(batch) <= 1.0)
    # Activity is alive: the commands are not all near zero.
    assert np.abs(single).mean() > 0.05


def test_run_is_the_readout_of_states() -> None:
    res = Reservoir(ReservoirConfig(seed=4), 3)
    x0 = np.random.default_rng(1).standard_normal(100)
    r = res.states(x0, 30)
    assert r.shape == (31, 100)
    np.testing.assert_array_equal(r[0], np.tanh(x0))
    np.testing.assert_allclose(res.run(x0, 30), np.tanh(r[1:] @ res.W_o.T), rtol=0, atol=1e-12)


def test_batch_agrees_with_single_runs() -> None:
    res = Reservoir(ReservoirConfig(seed=0), 2)
    X = np.random.default_rng(9).standard_normal((4, 100))
    batch = res.run(X, 100)
    for b in range(4):
        np.testing.assert_allclose(batch[b], res.run(X[b], 100), rtol=0, atol=1e-12)
    states = res.states(X, 20)
    assert states.shape == (4, 21, 100)
    np.testing.assert_allclose(states[2], res.states(X[2], 20), rtol=0, atol=1e-12)


def test_scratch_reuse_does_not_alias_outputs() -> None:
    res = Reservoir(ReservoirConfig(seed=0), 2)
    rng = np.random.default_rng(3)
    x1, x2 = rng.standard_normal(100), rng.standard_normal(100)
    a1 = res.run(x1, 40)
    kept = a1.copy()
    res.run(x2, 40)
    np.testing.assert_array_equal(a1, kept)


# --- validation -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_units", 0),
        ("n_units", 2.5),
        ("tau", 0.5),
        ("tau", -1.0),
        ("tau", float("inf")),
        ("p_connect", 0.0),
        ("p_connect", 1.5),
        ("sigma_r2", 0.0),
        ("sigma_r2", float("nan")),
        ("sigma_o2", -1.0),
        ("init", "gaussian"),
        ("seed", -1),
    ],
)
def test_bad_config_raises_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ParameterError, match=rf"^reservoir\.{field} must .*got"):
        ReservoirConfig(**{field: value})


def test_from_weights_validates() -> None:
    cfg = ReservoirConfig(n_units=2)
    with pytest.raises(ParameterError, match=r"reservoir\.W_r must have shape \(2, 2\)"):
        Reservoir.from_weights(np.zeros((3, 3)), np.zeros((2, 2)), cfg)
    with pytest.raises(ParameterError, match=r"reservoir\.W_o must have shape"):
        Reservoir.from_weights(np.zeros((2, 2)), np.zeros((2, 3)), cfg)
    with pytest.raises(ParameterError, match=r"reservoir\.W_r must be finite"):
        Reservoir.from_weights([[0.0, np.inf], [0.0, 0.0]], np.zeros((1, 2)), cfg)
    w = np.eye(2)
    res = Reservoir.from_weights(w, np.ones((1, 2)), cfg)
    w[0, 0] = 5.0  # the reservoir holds a copy
    assert res.W_r[0, 0] == 1.0 and res.n_outputs == 1
