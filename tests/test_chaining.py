"""Chaining (paper section III): the pure EFE functions, the greedy loop, rewinds, and the chain command."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from controllers.chaining import (ChainWorld, ambiguity, bernoulli_entropy, expected_free_energy, greedy_chain,
                                  preferences, risk, tempered_posterior)
from controllers.errors import ParameterError
from controllers.repertoire import Repertoire
from controllers.reservoir import Reservoir, ReservoirConfig
from fep_bullet.canvas import CanvasConfig
from fep_bullet.classifier import CHAIN_CANVAS
from fep_bullet.config import RunConfig, to_toml
from fep_bullet.errors import ConfigError, DataError, RepertoireError
from fep_bullet.experiments import chain
from fep_bullet.experiments.chain import EnvWorld, chain_env, executed, replay_chain

from helpers import assert_png_drawn


# --------------------------------------------------------------------------
# Pure functions
# --------------------------------------------------------------------------


def test_tempered_posterior_by_hand():
    # loglik (-10, -10 + 2 ln 3) at temperature 2 -> (-5, -5 + ln 3) -> q = (1, 3) / 4.
    q = tempered_posterior(np.array([-10.0, -10.0 + 2 * math.log(3)]), 2.0)
    np.testing.assert_allclose(q, [0.25, 0.75], rtol=1e-14)
    # Batched, and no overflow for log-likelihoods of thousands of nats.
    Q = tempered_posterior(np.array([[-5000.0, -5001.0], [0.0, 0.0]]), 1.0)
    np.testing.assert_allclose(Q[0], [1 / (1 + math.exp(-1)), math.exp(-1) / (1 + math.exp(-1))], rtol=1e-14)
    np.testing.assert_allclose(Q[1], [0.5, 0.5])


def test_risk_by_hand():
    # KL((1/2, 1/2) || (1/4, 3/4)) = 1/2 ln 2 + 1/2 ln(2/3) = 1/2 ln(4/3).
    assert risk([0.5, 0.5], np.log([0.25, 0.75])) == pytest.approx(0.5 * math.log(4 / 3), rel=1e-14)
    # 0 log 0 = 0: KL((1, 0) || (1/2, 1/2)) = ln 2.
    assert risk([1.0, 0.0], np.log([0.5, 0.5])) == pytest.approx(math.log(2), rel=1e-14)
    assert risk([0.5, 0.5], np.array([0.0, -math.inf])) == math.inf
    np.testing.assert_allclose(risk(np.array([[0.5, 0.5], [1.0, 0.0]]), np.log(np.full((2, 2), 0.5))),
                               [0.0, math.log(2)])


def test_ambiguity_by_hand():
    # Filters (1/2, 1/2) and (0.9, 0.1): H = 2 ln 2 and 2 h(0.1), h(0.1) = 0.325083 nats.
    H = bernoulli_entropy(np.array([[0.5, 0.5], [0.9, 0.1]]))
    np.testing.assert_allclose(H, [2 * math.log(2), 0.650166], atol=1e-6)
    np.testing.assert_allclose(ambiguity(H, 2.0), H / 2, rtol=1e-15)
    np.testing.assert_array_equal(ambiguity(H, 2.0, "raw"), H)
    np.testing.assert_array_equal(ambiguity(H, 2.0, "none"), [0.0, 0.0])


def test_preferences_sum_to_one():
    p = preferences(2, 5)
    assert p.tolist() == [0.01, 0.01, 0.96, 0.01, 0.01]  # the paper's numbers, exactly
    assert p.sum() == pytest.approx(1.0, abs=1e-15)
    # Three letters: (0.01, 0.96, 0.01) / 0.98.
    np.testing.assert_allclose(preferences(1, 3), np.array([0.01, 0.96, 0.01]) / 0.98, rtol=1e-15)


def test_expected_free_energy_two_states_by_hand():
    # q = (1/4, 3/4), p = (0.96, 0.04) (two states, normalised), ambiguity A = (2, 1) nats:
    #   KL = 1/4 ln(0.25/0.96) + 3/4 ln(0.75/0.04)
    #      = 0.25 * (-1.345472) + 0.75 * 2.931194 = -0.336368 + 2.198396 = 1.862028
    #   sum q A = 0.25 * 2 + 0.75 * 1 = 1.25
    #   G = 3.112028 nats
    q = np.array([0.25, 0.75])
    lp = np.log([0.96, 0.04])
    g = expected_free_energy(q, lp, np.array([2.0, 1.0]))
    assert g == pytest.approx(0.25 * math.log(0.25 / 0.96) + 0.75 * math.log(0.75 / 0.04) + 1.25, rel=1e-14)
    assert g == pytest.approx(3.112028, abs=1e-6)
    # Batched: (B,), and a one-hot q on the preferred state with no ambiguity costs -ln 0.96.
    G = expected_free_energy(np.array([[1.0, 0.0], [0.25, 0.75]]), lp, np.zeros(2))
    assert G.shape == (2,)
    assert G[0] == pytest.approx(-math.log(0.96), rel=1e-14)
    assert G[1] == pytest.approx(1.862028, abs=1e-6)


# --------------------------------------------------------------------------
# The greedy loop on a toy world
# --------------------------------------------------------------------------


class ToyWorld:
    """A 1-D pen on 10 cells: a command row moves it by its first entry and inks the cell it lands on."""

    def __init__(self) -> None:
        self.pos = 0
        self.image = np.zeros(10)
        self.live: set[int] = set()
        self.runs = 0
        self._next = 0

    def snapshot(self):
        self._next += 1
        self.live.add(self._next)
        return (self._next, self.pos, self.image.copy())

    def restore(self, snap) -> None:
        assert snap[0] in self.live
        self.pos, self.image = snap[1], snap[2].copy()

    def release(self, snap) -> None:
        self.live.remove(snap[0])

    def run(self, commands: np.ndarray) -> np.ndarray:
        self.runs += 1
        for c in commands[:, 0]:
            self.pos = int(np.clip(self.pos + int(c), 0, 9))
            self.image[self.pos] = 1.0
        return self.image


def test_greedy_chain_on_a_toy_world():
    # Primitives move the pen by +1, +2, -1 and +2 cells (the last ties with k = 1).
    commands = np.array([[[1.0, 0.0]], [[2.0, 0.0]], [[-1.0, 0.0]], [[2.0, 0.0]]])
    goal = 5

    def score(image):
        # G = distance from the last inked cell to the goal; q = (inked fraction, rest).
        last = int(np.flatnonzero(image).max())
        return float(abs(last - goal)), np.array([image.mean(), 1.0 - image.mean()])

    world = ToyWorld()
    assert isinstance(world, ChainWorld)
    res = greedy_chain(world, commands, score, steps=4, log_pref=np.log([0.5, 0.5]))
    # G is the distance from the rightmost inked cell to cell 5 (k = 2 at cell 0 is clipped there):
    # step 1 from cell 0, ink {}:        cells (1, 2, 0, 2)  -> G = (4, 3, 5, 3): k = 1 (tie with 3: lower k)
    # step 2 from cell 2, ink {2}:       cells (3, 4, 1, 4)  -> G = (2, 1, 3, 1): k = 1
    # step 3 from cell 4, ink {2, 4}:    cells (5, 6, 3, 6)  -> G = (0, 1, 1, 1): k = 0
    # step 4 from cell 5, ink {2, 4, 5}: cells (6, 7, 4, 7)  -> G = (1, 2, 0, 2): k = 2 (ink stays {2, 4, 5})
    assert res.ks.tolist() == [1, 1, 0, 2]
    np.testing.assert_array_equal(res.efe, [[4, 3, 5, 3], [2, 1, 3, 1], [0, 1, 1, 1], [1, 2, 0, 2]])
    assert world.runs == 4 * (4 + 1)
    assert world.live == set()  # every snapshot released
    np.testing.assert_array_equal(res.images[-1], [0, 0, 1, 0, 1, 1, 0, 0, 0, 0])  # the canvas accumulates
    np.testing.assert_array_equal(res.images[0], [0, 0, 1, 0, 0, 0, 0, 0, 0, 0])
    assert res.rewind_exact.all()
    # Final q = (0.3, 0.7) against p = (1/2, 1/2): KL = 0.3 ln 0.6 + 0.7 ln 1.4.
    assert res.risk == pytest.approx(0.3 * math.log(0.6) + 0.7 * math.log(1.4), rel=1e-12)
    with pytest.raises(ParameterError, match=r"^chaining\.score returned NaN for candidate 0 at step 0\.$"):
        greedy_chain(ToyWorld(), commands, lambda image: (math.nan, np.ones(2) / 2), steps=1)


def test_greedy_chain_reports_an_inexact_rewind():
    class Leaky(ToyWorld):
        def restore(self, snap) -> None:  # forgets to restore the image
            self.pos = snap[1]

    # Trial k = 0 inks cell 1 (G = 1 inked cell); trial k = 1, on the un-restored image, inks cells 1 and 3
    # (G = 2).  The argmin is k = 0, but executing it now gives cells {1, 3}, not its trial image {1}.
    commands = np.array([[[1.0, 0.0]], [[3.0, 0.0]]])
    res = greedy_chain(Leaky(), commands, lambda im: (float(im.sum()), np.array([1.0])), steps=1)
    assert res.ks.tolist() == [0]
    np.testing.assert_array_equal(res.efe, [[1.0, 2.0]])
    assert res.rewind_exact.tolist() == [False]
    assert res.risk is None  # no log_pref given


# --------------------------------------------------------------------------
# A real DrawingEnv
# --------------------------------------------------------------------------


def test_greedy_step_equals_brute_force_for_one_step(small_chain):
    cfg, rep, clf = small_chain()
    score = clf.scorer("a")
    A = rep.commands(cfg.search.steps)
    env = chain_env(cfg, CHAIN_CANVAS)
    try:
        brute = []
        for k in range(rep.n):
            env.reset()
            brute.append(score(env.run(A[k]).image.reshape(-1))[0])
        env.reset()
        res = greedy_chain(EnvWorld(env), A, score, steps=1, log_pref=score.log_pref)
    finally:
        env.close()
    np.testing.assert_array_equal(res.efe[0], brute)  # bit for bit: a restore is a fresh start
    assert res.ks[0] == int(np.argmin(brute))
    assert len(set(np.round(brute, 9))) == rep.n  # the candidates really differ


def test_rewind_leaves_no_trace(small_chain):
    cfg, rep, clf = small_chain(seed=1)
    A = rep.commands(cfg.search.steps)
    env = chain_env(cfg, CHAIN_CANVAS)
    try:
        # Trials of every primitive after primitive 0, then primitive 3 ...
        env.reset()
        env.run(A[0])
        snap = env.snapshot()
        for k in range(rep.n):
            env.restore(snap)
            env.run(A[k])
        env.restore(snap)
        after = env.run(A[3])
        env.release(snap)
        # ... against primitive 3 executed directly after primitive 0.
        env.reset()
        env.run(A[0])
        direct = env.run(A[3])
        np.testing.assert_array_equal(after.image, direct.image)
        np.testing.assert_array_equal(after.joint_angles, direct.joint_angles)
        np.testing.assert_array_equal(after.pen_path, direct.pen_path)
        assert direct.image.sum() > 0

        # A whole chain: replaying its choices from a reset gives every step's image bit for bit.
        env.reset()
        res = greedy_chain(EnvWorld(env), A, clf.scorer("b"), steps=3, log_pref=np.log(clf.preferences("b")))
        assert res.rewind_exact.all()
        env.reset()
        for m, k in enumerate(res.ks):
            np.testing.assert_array_equal(env.run(A[k]).image.reshape(-1), res.images[m])
        paths, image = replay_chain(env, executed(A, res.ks))
        np.testing.assert_array_equal(image.reshape(-1), res.images[-1])
        assert len(paths) == 3 and np.array_equal(paths[1][0], paths[0][-1])  # the arm state carries over
    finally:
        env.close()


def test_canvas_mismatch_is_refused(small_chain):
    cfg, rep, clf = small_chain()
    env = chain_env(cfg, CanvasConfig(size=64, extent=4.0))  # not the classifier's canvas
    try:
        with pytest.raises(ConfigError, match="canvas"):
            chain.chain_letter(rep, "a", clf, env, steps=1)
    finally:
        env.close()


# --------------------------------------------------------------------------
# The chain command, end to end
# --------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fep-bullet")
    chain.register(parser.add_subparsers(dest="command", required=True))
    return parser


def test_chain_command_writes_its_files(tmp_path, letters_file):
    cfg = RunConfig().replace(search={"steps": 30, "primitives": 6})
    res = Reservoir(ReservoirConfig(n_units=30, seed=4), 2)
    rep = Repertoire(np.random.default_rng(4).normal(size=(6, 30)), res, np.zeros((6, 4)), to_toml(cfg))
    rep.save(tmp_path / "repertoire.npz")
    out = tmp_path / "out"
    args = _parser().parse_args(["chain", "--repertoire", str(tmp_path / "repertoire.npz"), "--letter", "s",
                                 "--steps", "2", "--classes", "paper", "--data", str(letters_file), "--gif", "--out",
                                 str(out)])
    assert args.func(args) == 0
    summary = json.loads((out / "chain_s.json").read_text())
    assert len(summary["ks"]) == 2 and all(0 <= k < 6 for k in summary["ks"])
    efe = np.array(summary["efe"])
    assert efe.shape == (2, 6)
    assert summary["ks"] == np.argmin(efe, axis=1).tolist()
    q = summary["q"]
    assert list(q) == ["c", "h", "l", "s", "r"] and sum(q.values()) == pytest.approx(1.0, abs=1e-12)
    assert summary["hit"] == (max(q, key=q.get) == "s")
    p = np.array(list(summary["preferences"].values()))
    qa = np.array(list(q.values()))
    assert summary["complexity"] == pytest.approx(float(np.sum(qa * np.log(qa / p))), rel=1e-9)
    assert 15 < summary["temperature"] < 25  # fitted on the test split: 18.81 measured
    assert summary["T"] == 30 and summary["rewind_exact"] and summary["replay_exact"]
    # The drawing quality sits beside the complexity; the planner never saw it.
    assert summary["classes"] == "paper"
    assert summary["chamfer_px"] > 0 and 0.5 < summary["quality_threshold"] < 1.0
    assert summary["looks_like"] == (summary["quality"] >= summary["quality_threshold"])
    # The judge, which never sees the planner's model, reads the drawing the .npy holds.
    from fep_bullet.judge import Judge

    drawing = np.load(out / "chain_s.npy", allow_pickle=False)
    reading = Judge.default().read(drawing)[0]
    assert drawing.shape == (64, 64) and drawing.reshape(-1).tolist() == summary_image(summary, out)
    assert (summary["read_as"], summary["legible"]) == (reading.read_as, reading.legible("s"))
    assert summary["confidence"] == pytest.approx(reading.confidence)
    assert_png_drawn(out / "chain_s.png", figsize=(11.5, 4.0))
    from PIL import Image

    with Image.open(out / "chain_s.gif") as gif:
        assert gif.n_frames == summary["gif_frames"] == 1 + 2 * 3  # start + every 10th of 30 steps, twice
        assert gif.size == (320, 320)


def test_chain_command_beam_planner_ends_no_worse_than_greedy(tmp_path, letters_file):
    cfg = RunConfig().replace(search={"steps": 30, "primitives": 5})
    res = Reservoir(ReservoirConfig(n_units=30, seed=7), 2)
    rep = Repertoire(np.random.default_rng(7).normal(size=(5, 30)), res, np.zeros((5, 4)), to_toml(cfg))
    rep.save(tmp_path / "repertoire.npz")
    final = {}
    for name, extra in (("greedy", []), ("beam", ["--beam-width", "2"])):
        args = _parser().parse_args(["chain", "--repertoire", str(tmp_path / "repertoire.npz"), "--letter", "c",
                                     "--steps", "2", "--classes", "paper", "--data", str(letters_file),
                                     "--planner", name, *extra, "--out", str(tmp_path / name)])
        assert args.func(args) == 0
        summary = json.loads((tmp_path / name / "chain_c.json").read_text())
        assert len(summary["ks"]) == 2 and summary["replay_exact"]
        assert summary.get("planner") == (None if name == "greedy" else {"name": "beam", "beam_width": 2})
        final[name] = min(summary["efe"][-1])  # G of the drawing that was executed
    assert final["beam"] <= final["greedy"] + 1e-12
    bad = _parser().parse_args(["chain", "--repertoire", "r.npz", "--letter", "c", "--planner", "greedy",
                                "--beam-width", "3", "--classes", "paper", "--out", str(tmp_path / "x")])
    with pytest.raises(ParameterError, match="width 3"):  # refused before any file is read
        bad.func(bad)


def test_chain_command_user_errors(tmp_path, letters_file):
    cfg = RunConfig().replace(search={"steps": 10, "primitives": 2})
    rep = Repertoire(np.zeros((2, 20)), Reservoir(ReservoirConfig(n_units=20), 2), np.zeros((2, 4)), to_toml(cfg))
    rep.save(tmp_path / "r.npz")
    parser = _parser()

    def run(*extra):
        args = parser.parse_args(["chain", "--repertoire", str(tmp_path / "r.npz"), "--data", str(letters_file),
                                  "--out", str(tmp_path / "o"), *extra])
        return args.func(args)

    with pytest.raises(DataError, match="'i'.*a b c d e g h l m n o p q r s u v w y z"):
        run("--letter", "i")
    with pytest.raises(DataError, match="'a' is not one of the classifier's letters c h l s r"):
        run("--letter", "a", "--model", "classes")
    with pytest.raises(DataError, match="'x'"):
        run("--letter", "c", "--letters", "c", "x", "--classes", "none")
    with pytest.raises(ConfigError, match="--temperature.*'hot'"):
        run("--letter", "c", "--temperature", "hot", "--classes", "paper")
    with pytest.raises(ConfigError, match="cannot be used with --model path"):
        run("--letter", "c", "--model", "path", "--classes", "paper")
    with pytest.raises(ConfigError, match="--planner greedy keeps one plan"):
        run("--letter", "a", "--planner", "greedy", "--beam-width", "2")
    with pytest.raises(ConfigError, match="--steps"):
        run("--letter", "c", "--steps", "0")
    with pytest.raises(RepertoireError, match="does not exist"):
        args = parser.parse_args(["chain", "--repertoire", str(tmp_path / "none.npz"), "--letter", "c",
                                  "--out", str(tmp_path / "o")])
        args.func(args)
    assert not (tmp_path / "o").exists()  # nothing written on error


def summary_image(summary, out):
    """The final image a chain's files agree on: the .npy as a flat list (the JSON has no image)."""
    return np.load(out / f"chain_{summary['letter']}.npy").reshape(-1).tolist()


def test_chain_command_with_the_path_model_traces_any_letter_and_the_judge_reads_it(tmp_path, letters_file):
    cfg = RunConfig().replace(search={"steps": 40, "primitives": 6})
    res = Reservoir(ReservoirConfig(n_units=30, seed=3), 2)
    rep = Repertoire(np.random.default_rng(3).normal(size=(6, 30)), res, np.zeros((6, 4)), to_toml(cfg))
    rep.save(tmp_path / "repertoire.npz")
    out = tmp_path / "o"
    args = _parser().parse_args(["chain", "--repertoire", str(tmp_path / "repertoire.npz"), "--letter", "a",
                                 "--steps", "4", "--exemplars", "1", "--beam-width", "2", "--data", str(letters_file),
                                 "--out", str(out)])
    assert args.func(args) == 0
    summary = json.loads((out / "chain_a.json").read_text())
    assert summary["model"] == "path" and 1 <= summary["steps"] <= 4 and summary["replay_exact"]
    assert summary["settings"]["width"] == 2 and summary["settings"]["exemplars"] == 1
    assert len(summary["durations"]) == summary["steps"] and all(3 <= t <= 40 for t in summary["durations"])
    assert summary["efe_total"] == pytest.approx(sum(summary["efe"])) and summary["efe_total"] < 0
    assert 0 < summary["written"] <= 1 and summary["progress"] == sorted(summary["progress"])
    assert summary["letter_size"] == pytest.approx(0.7) and summary["canvas"]["extent"] == 2.0
    from fep_bullet.judge import Judge

    reading = Judge.default().read(np.load(out / "chain_a.npy"))[0]
    assert (summary["read_as"], summary["legible"]) == (reading.read_as, reading.legible("a"))
    assert_png_drawn(out / "chain_a.png")
