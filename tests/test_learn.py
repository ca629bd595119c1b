"""Primitive learning: the search lowers F, the run folder is complete, runs repeat bit for bit."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from controllers.random_search import FreeEnergyConfig, KohonenConfig, Learner, SearchConfig
from controllers.repertoire import Repertoire, RepertoireFileError
from controllers.reservoir import Reservoir, ReservoirConfig
from fep_bullet.cli import main

from helpers import assert_png_drawn


def toy_observe(A: np.ndarray, size: int = 12) -> np.ndarray:
    """A numpy-only world: integrate the 2-D commands into a path and ink a size x size grid."""
    out = np.zeros((A.shape[0], size * size))
    for b in range(A.shape[0]):
        path = np.cumsum(A[b] * 0.15, axis=0)
        ij = np.clip(np.floor(path + size / 2).astype(int), 0, size - 1)
        out[b, ij[:, 1] * size + ij[:, 0]] = 1.0
    return out


def test_random_search_lowers_free_energy_on_a_synthetic_problem():
    rng = np.random.default_rng(0)
    res = Reservoir(ReservoirConfig(n_units=40, seed=1), 2)
    search = SearchConfig(primitives=6, iterations=3000, steps=40)
    learner = Learner.create(res, toy_observe, 144, search, KohonenConfig(init_high=0.1),
                             FreeEnergyConfig(beta=4.0), rng)
    before = learner.evaluate()
    learner.run()
    after = learner.evaluate()
    f_before = np.mean(before["complexity"] + before["inaccuracy"])
    f_after = np.mean(after["complexity"] + after["inaccuracy"])
    # Measured: F falls from ~270 to ~15 nats per primitive; require at least a 5-fold drop.
    assert f_after < f_before / 5, (f_before, f_after)
    h = learner.history
    assert np.mean(h.inaccuracy[-300:]) < np.mean(h.inaccuracy[:300]) / 3


def test_antithetic_learner_state_is_deterministic():
    def make(seed):
        res = Reservoir(ReservoirConfig(n_units=30, seed=2), 2)
        ln = Learner.create(res, toy_observe, 144, SearchConfig(primitives=4, iterations=200, steps=20),
                            KohonenConfig(), FreeEnergyConfig(), np.random.default_rng(seed))
        ln.run()
        return ln
    a, b, c = make(5), make(5), make(6)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.kohonen.filters, b.kohonen.filters)
    assert not np.array_equal(a.x, c.x)


def test_repertoire_round_trip_and_damage(tmp_path):
    res = Reservoir(ReservoirConfig(n_units=20, seed=3), 2)
    rng = np.random.default_rng(0)
    rep = Repertoire(rng.normal(size=(5, 20)), res, rng.uniform(size=(5, 64)), "seed = 1\n")
    path = tmp_path / "rep.npz"
    rep.save(path)
    back = Repertoire.load(path)
    np.testing.assert_array_equal(back.x, rep.x)
    np.testing.assert_array_equal(back.filters, rep.filters)
    np.testing.assert_array_equal(back.reservoir.W_r, res.W_r)
    np.testing.assert_array_equal(back.reservoir.W_o, res.W_o)
    assert back.reservoir.config == res.config and back.config_toml == "seed = 1\n"
    np.testing.assert_array_equal(back.commands(10), rep.commands(10))

    raw = path.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(RepertoireFileError, match="trunc.npz is not a readable repertoire file"):
        Repertoire.load(tmp_path / "trunc.npz")
    (tmp_path / "junk.npz").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(RepertoireFileError, match="junk.npz"):
        Repertoire.load(tmp_path / "junk.npz")
    arrays = rep.to_arrays()
    arrays["format_version"] = np.array(99)
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(RepertoireFileError, match="format version 99"):
        Repertoire.load(tmp_path / "v99.npz")
    arrays = rep.to_arrays()
    arrays["x"] = np.array([[np.nan] * 20] * 5)
    np.savez(tmp_path / "nan.npz", **arrays)
    with pytest.raises(RepertoireFileError, match="'x' must be a finite float"):
        Repertoire.load(tmp_path / "nan.npz")
    arrays = rep.to_arrays()
    arrays["x"] = np.array([object()] * 3, dtype=object)
    np.savez(tmp_path / "obj.npz", **arrays)
    with pytest.raises(RepertoireFileError, match="obj.npz"):
        Repertoire.load(tmp_path / "obj.npz")


METRIC_KEYS = {"mean_index_error", "complexity", "inaccuracy", "free_energy", "distinct_winners",
               "mean_pairwise_iou", "direction_spread"}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("learn") / "run"
    assert main(["learn", "--primitives", "8", "--iterations", "300", "--seed", "3", "--out", str(out), "--quiet"]) == 0
    return out


def test_short_learn_writes_every_file(short_run):
    for name in ("config.toml", "repertoire.npz", "history.csv", "metrics.json", "training_curves.png",
                 "primitives.png"):
        assert (short_run / name).is_file() and (short_run / name).stat().st_size > 0, name
    assert_png_drawn(short_run / "training_curves.png", figsize=(11, 3.8))
    assert_png_drawn(short_run / "primitives.png")
    m = json.loads((short_run / "metrics.json").read_text())
    for key in ("config", "seed", "iterations", "rollouts", "wall_seconds", "rollouts_per_second", "initial",
                "final", "random_mean_pairwise_iou", "random_direction_spread"):
        assert key in m, key
    assert METRIC_KEYS <= set(m["initial"]) and METRIC_KEYS <= set(m["final"])
    assert m["iterations"] == 300 and m["rollouts"] == 600 and m["seed"] == 3
    assert 0 <= m["final"]["mean_index_error"] <= 4 and 1 <= m["final"]["distinct_winners"] <= 8
    rows = list(csv.DictReader((short_run / "history.csv").open()))
    assert len(rows) == 300
    assert list(rows[0]) == ["e", "k", "iw_0", "iw_1", "complexity", "inaccuracy", "sigma", "sigma_k"]
    assert float(rows[0]["sigma"]) == pytest.approx(1.0, abs=1e-3)
    assert float(rows[0]["sigma_k"]) == pytest.approx(0.2 * 8)
    rep = Repertoire.load(short_run / "repertoire.npz")
    assert rep.x.shape == (8, 100) and rep.filters.shape == (8, 64 * 64)


def test_same_seed_same_repertoire_and_config_repeats_the_run(short_run, tmp_path):
    again = tmp_path / "again"
    assert main(["learn", "--config", str(short_run / "config.toml"), "--out", str(again), "--quiet"]) == 0
    a = Repertoire.load(short_run / "repertoire.npz")
    b = Repertoire.load(again / "repertoire.npz")
    for name in ("x", "filters"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.reservoir.W_r, b.reservoir.W_r)
    assert (short_run / "history.csv").read_bytes() == (again / "history.csv").read_bytes()


def test_mean_stroke_length_is_the_pen_path_length_in_pixels(short_run):
    from fep_bullet.experiments.metrics import mean_stroke_length

    # A 0.5 m straight stroke and an L of 0.3 + 0.4 m, on 64 pixels over 2 m: 16 and 22.4 pixels.
    paths = np.array([[[0.0, 0.0], [0.25, 0.0], [0.5, 0.0]], [[0.0, 0.0], [0.3, 0.0], [0.3, 0.4]]])
    assert mean_stroke_length(paths, 64, 2.0) == pytest.approx((16.0 + 22.4) / 2, rel=1e-12)
    m = json.loads((short_run / "metrics.json").read_text())
    for block in ("initial", "final", "random"):
        assert 1.0 < m[block]["mean_stroke_length"] < 64 * 4, m[block]


def test_summary_line_says_how_many_filters_won_against_chance(short_run):
    from fep_bullet.experiments.learn import chance_index_error, summary_line

    # Winners drawn at random on a ring of n: the mean ring distance, (0+1+1+2+2+3+3+4)/8 for n = 8.
    assert chance_index_error(8) == 2.0 and chance_index_error(10) == 2.5
    m = json.loads((short_run / "metrics.json").read_text())
    f = m["final"]
    line = summary_line(m, 8, short_run)
    assert (f"{f['distinct_winners']}/8 filters won a primitive, mean index error {f['mean_index_error']:.2f} "
            f"(chance 2.0, {m['initial']['mean_index_error']:.2f} before learning)") in line


def test_quick_preset_sets_its_values_under_the_options():
    from fep_bullet.cli import build_parser
    from fep_bullet.config import RunConfig
    from fep_bullet.experiments.learn import PRESETS, config_from_args

    def cfg(*args):
        return config_from_args(build_parser().parse_args(["learn", "--out", "x", *args]))

    quick = cfg("--preset", "quick")
    assert PRESETS["quick"] == {"search": {"primitives": 10, "iterations": 3000, "pairs": 2},
                                "kohonen": {"learning_rate": 0.05}}
    assert (quick.search.primitives, quick.search.iterations, quick.search.pairs, quick.kohonen.learning_rate) == (
        10, 3000, 2, 0.05)
    assert quick.replace(search={"primitives": 50, "iterations": 20000, "pairs": 1},
                         kohonen={"learning_rate": 0.01}) == cfg()
    assert cfg("--preset", "quick", "--iterations", "50").search.iterations == 50
    assert cfg() == RunConfig().replace(reservoir={"seed": 0})


def test_paper_update_order_scores_both_rollouts_after_both_map_updates():
    """update_order = "paper": the first iteration's F uses the map after both Kohonen updates."""
    from controllers.free_energy import bernoulli_terms, inaccuracy, log_ring_prior

    def make(order):
        res = Reservoir(ReservoirConfig(n_units=30, seed=2), 2)
        return Learner.create(res, toy_observe, 144, SearchConfig(primitives=4, iterations=50, steps=20,
                                                                  update_order=order),
                              KohonenConfig(), FreeEnergyConfig(), np.random.default_rng(5))
    paper, inter = make("paper"), make("interleaved")
    W0 = paper.kohonen.filters.copy()
    paper.step()
    k = int(paper.history.k[0])
    # Replay the first iteration's rollouts by hand against the map after both updates.
    rng = np.random.default_rng(5)
    rng.normal(size=(4, 30)), rng.uniform(size=(4, 144))  # the initial x and filters
    assert int(rng.integers(4)) == k
    delta = rng.normal(0.0, paper.history.sigma[0], size=(1, 30))
    x0 = inter.x[k]
    O = toy_observe(paper.reservoir.run(np.concatenate([x0 + delta, x0 - delta]), 20))
    W = paper.kohonen.filters
    assert not np.array_equal(W, W0)
    lp = log_ring_prior(k, 4, 8.0, True)
    iws = paper.history.winners[0]
    comp = np.mean([-lp[i] for i in iws])
    inacc = np.mean([inaccuracy(o, *bernoulli_terms(W[k], 5e-4)) for o in O])
    assert paper.history.complexity[0] == comp
    assert paper.history.inaccuracy[0] == pytest.approx(inacc, rel=1e-12)
    inter.step()
    assert inter.history.inaccuracy[0] != paper.history.inaccuracy[0]  # the order matters
    with pytest.raises(Exception, match="update_order"):
        SearchConfig(update_order="backwards")


@pytest.mark.parametrize("scaling, early, along, lam", [("probe", None, 2.0, 0.05), ("unit", None, 1.0, 0.05),
                                                       ("probe", 0.2, 2.0, 0.2)])
def test_first_step_moves_x_k_by_lambda_delta_over_the_step_scaling(scaling, early, along, lam):
    """search.step_scaling and search.step_size_early by hand.

    The first step's scale s is |f+ - f-| itself, so x_k moves by -sign(f+ - f-) lambda delta / along, with
    along = sigma_high = 2 ("probe") or sigma(0) = 2 (1 - (tanh 0 + 1) / 2) = 1 ("unit", sigma_switch = 0),
    and lambda = step_size_early while e/E < kohonen.freeze_at.
    """
    res = Reservoir(ReservoirConfig(n_units=30, seed=2), 2)
    search = SearchConfig(primitives=4, iterations=50, steps=20, sigma_high=2.0, sigma_switch=0.0,
                          step_scaling=scaling, step_size_early=early)
    learner = Learner.create(res, toy_observe, 144, search, KohonenConfig(), FreeEnergyConfig(),
                             np.random.default_rng(5))
    x0 = learner.x.copy()
    learner.step()
    k = int(learner.history.k[0])
    rng = np.random.default_rng(5)  # replay the draws: initial x, filters, k, delta
    rng.normal(size=(4, 30)), rng.uniform(size=(4, 144)), rng.integers(4)
    assert learner.history.sigma[0] == 1.0
    delta = rng.normal(0.0, 1.0, size=30)
    moved = learner.x[k] - x0[k]
    assert learner.scale > 0.0
    np.testing.assert_allclose(np.abs(moved), lam * np.abs(delta) / along, rtol=1e-12)
    assert abs(np.sign(moved * delta).sum()) == 30  # along +delta or -delta, every coordinate alike
    others = [i for i in range(4) if i != k]
    np.testing.assert_array_equal(learner.x[others], x0[others])


def test_read_history_gives_each_column_of_history_csv(tmp_path):
    from fep_bullet.experiments.common import read_history

    (tmp_path / "history.csv").write_text("e,k,complexity,sigma\n0,3,1.25,0.1\n1,7,nan,1e-3\n")
    h = read_history(tmp_path)
    assert list(h) == ["e", "k", "complexity", "sigma"]
    assert h["k"].tolist() == [3.0, 7.0] and h["sigma"].tolist() == [0.1, 1e-3]
    assert h["complexity"][0] == 1.25 and np.isnan(h["complexity"][1])
