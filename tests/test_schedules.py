"""Tests of controllers.schedules against hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.errors import ParameterError
from controllers.random_search import KohonenConfig, SearchConfig
from controllers.schedules import antithetic_step, kohonen_learning_rate, kohonen_width, search_std

# 1 - (tanh z + 1) / 2 = (1 - tanh z) / 2, with z = 20 (f - 0.75).
TANH_5 = 0.9999092042625951
TANH_15 = 0.9999999999998128


def test_search_std_hand_values() -> None:
    # f = 0: z = -15 -> (1 + tanh 15) / 2
    assert search_std(0.0) == pytest.approx((1 + TANH_15) / 2, rel=1e-15)  # 0.99999999999990...
    # f = 0.5: z = -5 -> (1 + tanh 5) / 2 = 0.99995460213129755
    assert search_std(0.5) == pytest.approx(0.99995460213129755, rel=1e-14)
    # f = 0.75: z = 0 -> exactly 1/2
    assert search_std(0.75) == 0.5
    # f = 1: z = 5 -> (1 - tanh 5) / 2 = 4.5397868702e-5, below the 0.01 floor
    assert search_std(1.0) == 0.01
    assert search_std(1.0, low=0.0) == pytest.approx((1 - TANH_5) / 2, rel=1e-9)
    assert search_std(0.75, high=2.0) == 1.0
    # stays near `high` until ~0.65, then falls: f = 0.65 -> z = -2 -> (1 + tanh 2) / 2 = 0.98201
    assert search_std(0.65) == pytest.approx(0.9820137900379085, rel=1e-13)
    assert search_std(0.85) == pytest.approx((1 - math.tanh(2.0)) / 2, rel=1e-12)  # 0.01799


def test_kohonen_width_hand_values() -> None:
    # 0.2 * 50 = 10 neurons at f = 0, then 10 exp(-6 f)
    assert kohonen_width(0.0, 50) == 10.0
    assert kohonen_width(0.5, 50) == pytest.approx(0.49787068367863943, rel=1e-14)  # 10 e^-3
    assert kohonen_width(0.75, 50) == pytest.approx(0.11108996538242306, rel=1e-14)  # 10 e^-4.5
    assert kohonen_width(1.0, 50) == pytest.approx(0.024787521766663585, rel=1e-14)  # 10 e^-6
    assert KohonenConfig().width(0.5, 50) == kohonen_width(0.5, 50)


def test_kohonen_width_scales_with_n() -> None:
    assert kohonen_width(0.0, 10) == 2.0
    for f in (0.0, 0.3, 1.0):
        assert kohonen_width(f, 50) == pytest.approx(5 * kohonen_width(f, 10), rel=1e-15)
    assert kohonen_width(0.0, 10, start_fraction=1.0) == 10.0
    assert kohonen_width(1.0, 50, decay=0.0) == 10.0


def test_kohonen_learning_rate_freezes_at_0_7() -> None:
    assert kohonen_learning_rate(0.0) == 0.01
    assert kohonen_learning_rate(0.5) == 0.01
    assert kohonen_learning_rate(0.6999) == 0.01
    assert kohonen_learning_rate(0.7) == 0.0
    assert kohonen_learning_rate(0.75) == 0.0
    assert kohonen_learning_rate(1.0) == 0.0
    assert kohonen_learning_rate(0.9, lr=0.2, freeze_at=1.01) == 0.2


def test_schedule_parameters_are_checked_once_in_the_configs() -> None:
    with pytest.raises(ParameterError, match=r"^search\.sigma_low must be <= search\.sigma_high=1\.0, got 2\.0\.$"):
        SearchConfig(sigma_low=2.0)
    with pytest.raises(ParameterError, match=r"search\.sigma_sharpness"):
        SearchConfig(sigma_sharpness=0.0)
    with pytest.raises(ParameterError, match=r"search\.sigma_high"):
        SearchConfig(sigma_high=0.0, sigma_low=0.0)
    with pytest.raises(ParameterError, match=r"kohonen\.learning_rate"):
        KohonenConfig(learning_rate=2.0)


# --- random-search step -----------------------------------------------------------


def test_antithetic_step_one_pair_hand_case() -> None:
    x = np.array([1.0, 2.0, 3.0])
    delta = np.array([0.1, -0.2, 0.05])
    # lr (f+ - f-) / scale / sigma = 0.05 * (10 - 6) / 2 / 0.1 = 1.0, so x_new = x - delta
    new = antithetic_step(x, delta, 10.0, 6.0, sigma=0.1, scale=2.0, lr=0.05)
    np.testing.assert_allclose(new, [0.9, 2.2, 2.95], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(x, [1.0, 2.0, 3.0])  # not modified
    # f+ < f-: move towards +delta; factor 0.05 * (-2) / 4 / 0.5 = -0.05
    new = antithetic_step(x, delta, 1.0, 3.0, sigma=0.5, scale=4.0, lr=0.05)
    np.testing.assert_allclose(new, [1.005, 1.99, 3.0025], rtol=0, atol=1e-15)


def test_antithetic_step_several_pairs_average() -> None:
    x = np.array([1.0, 2.0, 3.0])
    delta = np.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]])
    # pair contributions (f+ - f-) delta: 2 * (0.1, 0, 0) and -1 * (0, 0.2, 0); mean (0.1, -0.1, 0)
    # factor lr / (scale sigma) = 0.05 / (0.5 * 0.1) = 1
    new = antithetic_step(x, delta, np.array([3.0, 1.0]), np.array([1.0, 2.0]), sigma=0.1, scale=0.5, lr=0.05)
    np.testing.assert_allclose(new, [0.9, 2.1, 3.0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("scale", [0.0, -3.0, float("nan")])
def test_antithetic_step_guards_the_scale(scale: float) -> None:
    # scale treated as 1: 0 - 0.5 * (1 - 0) / 1 * 1 / 1 = -0.5
    new = antithetic_step(np.array([0.0]), np.array([1.0]), 1.0, 0.0, sigma=1.0, scale=scale, lr=0.5)
    np.testing.assert_array_equal(new, [-0.5])
