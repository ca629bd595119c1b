"""The baseline repertoires (controllers/baselines.py) and the comparison of evaluate-chaining --methods."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from controllers.baselines import Discriminator, map_elites, straightness
from controllers.random_search import FreeEnergyConfig, KohonenConfig, Learner, SearchConfig
from controllers.repertoire import Repertoire
from controllers.reservoir import Reservoir, ReservoirConfig
from fep_bullet.cli import main
from fep_bullet.config import RunConfig
from fep_bullet.experiments.learn import run_learning

from helpers import assert_png_drawn

pytest.importorskip("ribs")


# ---------------------------------------------------------------- the discriminator's reward
def test_reward_is_zero_before_learning_and_log_n_q_by_hand():
    disc = Discriminator(3, 4, np.random.default_rng(0))
    O = np.eye(4)[:2]
    assert np.array_equal(disc.reward(O, 1), np.zeros(2))  # q = 1/3 = p(k)
    # n = 2, d = 1, logits (ln 3, 0) for o = 1: q(0 | o) = 3/4, so the reward is ln(3/4) + ln 2 = ln 1.5.
    disc = Discriminator(2, 1, np.random.default_rng(0))
    disc.W[:] = [[math.log(3.0)], [0.0]]
    assert disc.reward(np.ones((1, 1)), 0)[0] == pytest.approx(math.log(1.5), abs=1e-12)
    assert disc.reward(np.ones((1, 1)), 1)[0] == pytest.approx(math.log(0.5), abs=1e-12)


def test_discriminator_learns_to_tell_skills_apart():
    rng = np.random.default_rng(1)
    disc = Discriminator(2, 6, rng, lr=0.5)
    a, b = np.r_[np.ones(3), np.zeros(3)], np.r_[np.zeros(3), np.ones(3)]
    for _ in range(30):
        disc.objective(np.stack([a, a]), 0)
        disc.objective(np.stack([b, b]), 1)
    assert disc.reward(a[None], 0)[0] > 0.5 * math.log(2) and disc.reward(b[None], 1)[0] > 0.5 * math.log(2)
    assert disc.reward(a[None], 1)[0] < 0


def test_straightness():
    line = np.stack([np.linspace(0, 1, 5), np.zeros(5)], axis=1)
    back = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0]])
    still = np.zeros((3, 2))
    assert straightness(line[None])[0] == pytest.approx(1.0)
    assert straightness(back[None])[0] == pytest.approx(0.5 / 1.5)
    assert straightness(still[None])[0] == 0.0


# ---------------------------------------------------------------- map-elites on a stand-in world
def _fake_run(counter):
    def run(X):  # a straight stroke to 0.3 * X[:, :2], 11 points
        counter.append(X.shape[0])
        t = np.linspace(0.0, 1.0, 11)[None, :, None]
        return t * (0.3 * X[:, None, :2])
    return run


def test_map_elites_fills_its_archive_within_the_budget_and_is_seeded():
    calls: list[int] = []
    x, info = map_elites(_fake_run(calls), 6, 5, rollouts=400, batch=8, reach=0.3, rng=np.random.default_rng(2))
    assert x.shape == (6, 5) and np.all(np.isfinite(x))
    assert sum(calls) == 400 == info["rollouts"]
    assert info["filled"] == 6
    assert len({row.tobytes() for row in x}) == 6
    again, _ = map_elites(_fake_run([]), 6, 5, rollouts=400, batch=8, reach=0.3, rng=np.random.default_rng(2))
    assert np.array_equal(x, again)
    with pytest.raises(ValueError, match="whole number of batches"):
        map_elites(_fake_run([]), 6, 5, rollouts=401, batch=8, reach=0.3, rng=np.random.default_rng(2))


# ---------------------------------------------------------------- diayn-objective: algorithm 1, other objective
def test_diayn_objective_keeps_the_search_and_its_budget():
    reservoir = Reservoir(ReservoirConfig(n_units=20, seed=3), 2)
    rows: list[int] = []

    def observe(A):
        rows.append(A.shape[0])
        return (np.abs(A).mean(axis=1) > 0.2).astype(float).repeat(2, axis=1)  # (B, 4) "images"

    search = SearchConfig(primitives=4, iterations=30, steps=5, pairs=2)
    learner = Learner.create(reservoir, observe, 4, search, KohonenConfig(), FreeEnergyConfig(), np.random.default_rng(5))
    fep_twin = Learner.create(reservoir, observe, 4, search, KohonenConfig(), FreeEnergyConfig(),
                              np.random.default_rng(5))
    disc = Discriminator(4, 4, np.random.default_rng(6))
    calls: list[int] = []

    def objective(O, k):
        calls.append(O.shape[0])
        return disc.objective(O, k)

    learner.objective = objective
    learner.run()
    assert sum(calls) == 30 * 2 * 2 == sum(rows)
    fep_twin.run()
    assert np.array_equal(learner.history.k, fep_twin.history.k)  # the same draws of k
    assert not np.array_equal(learner.x, fep_twin.x)  # another objective moved x


# ---------------------------------------------------------------- each kind through `learn` on the arm
@pytest.mark.parametrize("method", ["fep", "map-elites", "diayn-objective"])
def test_each_method_learns_n_distinct_finite_primitives_on_its_budget_deterministically(tmp_path, method):
    cfg = RunConfig().replace(seed=3, search={"primitives": 4, "iterations": 24, "steps": 20, "pairs": 1},
                              reservoir={"seed": 3, "n_units": 40})
    for d in "ab":
        (tmp_path / d).mkdir()
    m = run_learning(cfg, tmp_path / "a", method=method)
    run_learning(cfg, tmp_path / "b", method=method)
    a, b = ((tmp_path / d / "repertoire.npz").read_bytes() for d in "ab")
    assert a == b
    rep = Repertoire.load(tmp_path / "a" / "repertoire.npz")
    assert rep.x.shape == (4, 40) and np.all(np.isfinite(rep.x))
    assert len({row.tobytes() for row in rep.x}) == 4
    assert m["rollouts"] == 24 * 2
    assert m.get("method", "fep") == method
    if method == "map-elites":
        assert 1 <= m["archive_filled"] <= 4


# ---------------------------------------------------------------- the comparison command
@pytest.mark.slow  # 16 learning runs and 16 chains; the default tier learns each method once above
def test_comparison_command_end_to_end(tmp_path, capsys, letters_file):
    out = tmp_path / "cmp"
    code = main(["evaluate-chaining", "--methods", "random,fep,map-elites,diayn-objective", "--sizes", "4",
                 "--repertoires", "2", "--letters", "c", "l", "--iterations", "24", "--workers", "1",
                 "--data", str(letters_file), "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    for m in ("fep", "random", "map-elites", "diayn-objective"):
        assert m in printed
    rep = json.loads((out / "chaining.json").read_text())
    assert rep["methods"] == ["fep", "random", "map-elites", "diayn-objective"] and rep["planner"] == "greedy"
    assert {(c["kind"], c["repertoire"], c["letter"]) for c in rep["chains"]} == {
        (k, r, L) for k in rep["methods"] for r in (0, 1) for L in "cl"}
    per = rep["statistics"]["complexity"]["per_size"]["4"]
    for m in rep["methods"][1:]:
        d = per["minus_fep"][m]
        assert d["units"] == 2
        assert d["mean_difference"] == pytest.approx(per[m]["mean"] - per["fep"]["mean"], abs=1e-12)
    assert rep["statistics"]["hit"]["pooled_minus_fep"]["random"]["units"] == 2
    assert_png_drawn(out / "comparison.png", figsize=(11, 3.8))
    assert_png_drawn(out / "drawings.png")


@pytest.mark.parametrize("methods, fragment", [("fep,pso", "unknown method 'pso'"),
                                               ("random,map-elites", "fep among them"),
                                               ("fep,fep", "each method once")])
def test_bad_methods_are_one_sentence_and_exit_2(tmp_path, capsys, methods, fragment):
    code = main(["evaluate-chaining", "--methods", methods, "--sizes", "4", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_a_beam_width_for_greedy_is_refused_before_anything_is_written(tmp_path, capsys):
    code = main(["evaluate-chaining", "--methods", "fep,random", "--beam-width", "3", "--sizes", "4",
                 "--out", str(tmp_path / "o")])
    assert code == 2 and "greedy planner keeps one prefix" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_method_statistics_pair_each_method_with_fep_on_its_reservoir():
    from fep_bullet.experiments.evaluate import method_statistics

    # Two repertoires, two letters: fep (1, 3) and (2, 4) by letter, map-elites 1 more on r0, 3 more on r1.
    values = {("fep", 0): (1.0, 3.0), ("fep", 1): (2.0, 4.0), ("map-elites", 0): (2.0, 4.0),
              ("map-elites", 1): (5.0, 7.0)}
    records = [{"size": 4, "repertoire": r, "kind": k, "letter": L, "complexity": v[i]}
               for (k, r), v in values.items() for i, L in enumerate("ab")]
    st = method_statistics(records, "complexity", [4], 2, ["fep", "map-elites"], np.random.default_rng(0))
    e = st["per_size"]["4"]
    assert e["fep"]["per_repertoire"] == [2.0, 3.0] and e["map-elites"]["per_repertoire"] == [3.0, 6.0]
    d = e["minus_fep"]["map-elites"]
    assert d["mean_difference"] == 2.0 and d["units"] == 2 and d["sd"] == pytest.approx(math.sqrt(2.0))
    assert d["sign_flip_p"] == 0.5  # both differences positive: 2 of the 4 sign patterns reach |mean| 2
    assert st["pooled_minus_fep"]["map-elites"]["mean_difference"] == 2.0 and st["better"] == "lower"
