"""Planners: beam search against brute force and against greedy, on a toy world and on the real DrawingEnv."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from controllers.chaining import ChainResult, greedy_chain
from controllers.errors import ParameterError
from controllers.planning import PLANNERS, beam_chain, beam_rollouts, planner
from fep_bullet.classifier import CHAIN_CANVAS
from fep_bullet.experiments.chain import EnvWorld, chain_env, summarise


class SequenceWorld:
    """A world whose image is the sequence of primitives run so far (one-hot rows of length n, M rows).

    A primitive's id is its first command.  It counts runs and checks that every snapshot is
    restored only while alive and released exactly once.
    """

    def __init__(self, n: int, M: int) -> None:
        self.n, self.M = n, M
        self.seq: tuple[int, ...] = ()
        self.live: dict[int, tuple[int, ...]] = {}
        self.runs = 0
        self._next = 0

    def snapshot(self):
        self._next += 1
        self.live[self._next] = self.seq
        return self._next

    def restore(self, snap) -> None:
        self.seq = self.live[snap]

    def release(self, snap) -> None:
        del self.live[snap]

    def run(self, commands: np.ndarray) -> np.ndarray:
        self.runs += 1
        self.seq = self.seq + (int(commands[0, 0]),)
        image = np.zeros((self.M, self.n))
        image[np.arange(len(self.seq)), self.seq] = 1.0
        return image.reshape(-1)


def _table_score(n: int, M: int, seed: int):
    """G of a drawn sequence from a seeded table (one value per prefix); q from G, over two states."""
    rng = np.random.default_rng(seed)
    table = {s: float(rng.uniform(0.0, 10.0)) for L in range(1, M + 1)
             for s in itertools.product(range(n), repeat=L)}

    def seq_of(image):
        rows = np.asarray(image).reshape(M, n)
        return tuple(int(np.argmax(r)) for r in rows if r.any())

    def score(image):
        g = table[seq_of(image)]
        q = np.array([1.0 / (1.0 + g), g / (1.0 + g)])
        return g, q

    return table, score


def _commands(n: int) -> np.ndarray:
    return np.arange(n, dtype=np.float64).reshape(n, 1, 1)


def test_beam_of_width_n_finds_the_brute_force_optimum_for_m_2_n_4():
    n, M = 4, 2
    # Seed 1: greedy and a beam of width 2 both miss the optimum (asserted), so the test tells them apart.
    table, score = _table_score(n, M, seed=1)
    brute = {}
    for seq in itertools.product(range(n), repeat=M):  # all 16 sequences, each from a fresh world
        world = SequenceWorld(n, M)
        for k in seq:
            image = world.run(_commands(n)[k])
        brute[seq] = score(image)[0]
    best = min(brute, key=brute.get)
    assert len(brute) == 16 and len(set(brute.values())) == 16

    g = greedy_chain(SequenceWorld(n, M), _commands(n), score, steps=M)
    assert tuple(g.ks) != best and brute[tuple(g.ks)] > brute[best]
    assert tuple(beam_chain(SequenceWorld(n, M), _commands(n), score, steps=M, width=2).ks) != best

    world = SequenceWorld(n, M)
    res = beam_chain(world, _commands(n), score, steps=M, width=n, log_pref=np.log([0.5, 0.5]))
    assert isinstance(res, ChainResult)
    assert tuple(res.ks) == best
    assert score(res.images[-1])[0] == brute[best]
    # efe[m, k]: G of k tried after the chosen prefix (the greedy quantity).
    np.testing.assert_array_equal(res.efe[0], [table[(k,)] for k in range(n)])
    np.testing.assert_array_equal(res.efe[1], [table[(best[0], k)] for k in range(n)])
    # Rollouts: 4 trials at depth 0, 4 prefixes kept and entered (4 runs), 16 trials at depth 1,
    # and the best sequence's last primitive executed once: 4 + 4 + 16 + 1 = 25 (greedy: 2 * (4 + 1) = 10).
    assert world.runs == beam_rollouts(n, M, n) == 25
    assert beam_rollouts(n, M, 1) == M * (n + 1)
    assert world.live == {}  # every snapshot released
    assert world.seq == best  # the world ends after the chosen sequence
    assert res.rewind_exact.all()
    q = np.array([1.0 / (1.0 + brute[best]), brute[best] / (1.0 + brute[best])])
    assert res.risk == pytest.approx(float(np.sum(q * np.log(q / 0.5))), rel=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_beam_of_width_1_is_greedy_on_the_toy_world(seed):
    n, M = 5, 4
    _, score = _table_score(n, M, seed)
    lp = np.log([0.3, 0.7])
    worlds = SequenceWorld(n, M), SequenceWorld(n, M)
    g = greedy_chain(worlds[0], _commands(n), score, steps=M, log_pref=lp)
    b = beam_chain(worlds[1], _commands(n), score, steps=M, width=1, log_pref=lp)
    _assert_same_result(g, b)
    assert worlds[0].runs == worlds[1].runs == beam_rollouts(n, M, 1)


def test_beam_is_never_worse_than_greedy():
    n, M = 5, 4
    for seed in range(30):
        table, score = _table_score(n, M, seed)
        g = greedy_chain(SequenceWorld(n, M), _commands(n), score, steps=M)
        for width in (2, 3, 7):
            b = beam_chain(SequenceWorld(n, M), _commands(n), score, steps=M, width=width)
            assert table[tuple(b.ks)] <= table[tuple(g.ks)]
    # Seed 7, width 3: ranking by G alone (emulated on the table) drops greedy's prefix at depth 3, and every
    # sequence that ranking can still reach costs more than greedy's; the beam keeps greedy's prefix instead.
    table, score = _table_score(n, M, 7)
    g = tuple(greedy_chain(SequenceWorld(n, M), _commands(n), score, steps=M).ks)
    kept = [()]
    for depth in range(1, M):
        kept = sorted((p + (k,) for p in kept for k in range(n)), key=table.get)[:3]
    assert g[:M - 1] not in kept
    assert min(table[p + (k,)] for p in kept for k in range(n)) > table[g]
    b = beam_chain(SequenceWorld(n, M), _commands(n), score, steps=M, width=3)
    assert table[tuple(b.ks)] <= table[g]


def test_beam_breaks_ties_by_the_lower_k_as_greedy_does():
    def score(image):  # every sequence costs the same
        return 1.0, np.array([1.0])

    b = beam_chain(SequenceWorld(3, 2), _commands(3), score, steps=2, width=2)
    assert b.ks.tolist() == greedy_chain(SequenceWorld(3, 2), _commands(3), score, steps=2).ks.tolist() == [0, 0]


def test_beam_releases_its_snapshots_when_the_score_fails():
    world = SequenceWorld(3, 3)

    def score(image):
        return (float("nan") if image.sum() == 2 else 1.0), np.array([1.0])

    with pytest.raises(ParameterError, match="NaN for candidate 0 at step 1"):
        beam_chain(world, _commands(3), score, steps=3, width=2)
    assert world.live == {}


def test_beam_rejects_bad_arguments():
    _, score = _table_score(2, 1, 0)
    for kwargs, word in (({"steps": 0}, "steps"), ({"width": 0}, "width"), ({"width": 1.5}, "width")):
        with pytest.raises(ParameterError, match=word):
            beam_chain(SequenceWorld(2, 1), _commands(2), score, **{"steps": 1, **kwargs})
    with pytest.raises(ParameterError, match="commands"):
        beam_chain(SequenceWorld(2, 1), np.zeros((2, 1)), score, steps=1)


def test_planner_factory():
    assert PLANNERS == ("greedy", "beam")
    assert planner("greedy") is greedy_chain and planner("greedy", 1) is greedy_chain
    _, score = _table_score(4, 2, 3)
    res = planner("beam", 4)(SequenceWorld(4, 2), _commands(4), score, 2)
    assert res.ks.tolist() == beam_chain(SequenceWorld(4, 2), _commands(4), score, 2, 4).ks.tolist()
    with pytest.raises(ParameterError, match="unknown planner 'mcts'"):
        planner("mcts")
    with pytest.raises(ParameterError, match="greedy planner"):
        planner("greedy", 3)
    with pytest.raises(ParameterError, match="beam width"):
        planner("beam", 0)


def _assert_same_result(g: ChainResult, b: ChainResult) -> None:
    np.testing.assert_array_equal(b.ks, g.ks)
    np.testing.assert_array_equal(b.efe, g.efe)  # bit for bit
    np.testing.assert_array_equal(b.images, g.images)
    np.testing.assert_array_equal(b.q_steps, g.q_steps)
    np.testing.assert_array_equal(b.rewind_exact, g.rewind_exact)
    assert b.risk == g.risk
    np.testing.assert_array_equal(b.risk_steps, g.risk_steps)


# --------------------------------------------------------------------------
# The real DrawingEnv
# --------------------------------------------------------------------------


def test_beam_on_the_drawing_env(small_chain):
    cfg, rep, clf = small_chain(n=5, seed=2)
    A = rep.commands(cfg.search.steps)
    score = clf.scorer("b")
    env = chain_env(cfg, CHAIN_CANVAS)
    try:
        env.reset()
        g = greedy_chain(EnvWorld(env), A, score, steps=3, log_pref=score.log_pref)
        env.reset()
        b1 = beam_chain(EnvWorld(env), A, score, steps=3, width=1, log_pref=score.log_pref)
        _assert_same_result(g, b1)  # width 1 is greedy, bit for bit, on pybullet too
        env.reset()
        b3 = beam_chain(EnvWorld(env), A, score, steps=3, width=3, log_pref=score.log_pref)
        assert score(b3.images[-1])[0] <= score(g.images[-1])[0]

        # M = 2, n = 4, width 4: every sequence is tried; brute force from resets agrees.
        A4 = A[:4]
        brute = {}
        for seq in itertools.product(range(4), repeat=2):
            env.reset()
            for k in seq:
                image = env.run(A4[k]).image.reshape(-1)
            brute[seq] = score(image)[0]
        env.reset()
        b4 = beam_chain(EnvWorld(env), A4, score, steps=2, width=4, log_pref=score.log_pref)
        assert tuple(b4.ks) == min(brute, key=brute.get)
        assert score(b4.images[-1])[0] == min(brute.values())  # bit for bit: a restore is a fresh start
        assert b4.rewind_exact.all()
        # The world is left after the chosen sequence, and a replay from a reset draws the same images.
        np.testing.assert_array_equal(env.canvas.image.reshape(-1), b4.images[-1])
        env.reset()
        for m, k in enumerate(b4.ks):
            np.testing.assert_array_equal(env.run(A4[k]).image.reshape(-1), b4.images[m])
        # The chain command's summary takes a beam result as it takes greedy's.
        s = summarise(b4, "b", clf, "tempered", A.shape[1])
        assert s["ks"] == b4.ks.tolist() and s["complexity"] == b4.risk and s["steps"] == 2
    finally:
        env.close()
