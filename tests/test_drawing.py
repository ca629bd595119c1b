"""Drawing quality in the chaining commands: evaluate-chaining's records and grid, reachable, --classes."""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import pytest

from controllers.repertoire import Repertoire
from controllers.reservoir import Reservoir, ReservoirConfig
from fep_bullet.config import RunConfig, to_toml
from fep_bullet.errors import ConfigError
from fep_bullet.experiments import chain, drawing
from fep_bullet.experiments.evaluate import ChainStudy, evaluate_chaining
from fep_bullet.letters import LETTERS
from fep_bullet.quality import DrawingQuality

from helpers import assert_png_drawn



def test_evaluate_chaining_reports_the_drawings_and_reachable_reads_them(tmp_path, capsys, letters_file):
    base = RunConfig().replace(search={"iterations": 20, "steps": 30})
    out = tmp_path / "eval"
    out.mkdir()
    study = ChainStudy(sizes=(3,), repertoires=1, letters=("c", "s"), model="classes", classes="paper", steps=2)
    report = evaluate_chaining(base, study, out, data=str(letters_file))
    quality = DrawingQuality.load(out / "quality.npz")
    assert quality.letters == ("c", "s")
    saved = json.loads((out / "chaining.json").read_text())
    # One record per chain: (learned, random) x (c, s).
    assert saved["classes"] == "paper" and len(saved["chains"]) == 4
    for c in saved["chains"]:
        L = c["letter"]
        img = np.zeros(64 * 64)
        img[c["ink"]] = 1.0
        # The record's drawing gives back its quality; the verdict is the letter's threshold.
        assert c["quality"] == pytest.approx(quality.quality(img, L), abs=1e-12)
        assert c["looks_like"] == (c["quality"] >= quality.threshold(L))
        assert c["quality_threshold"] == quality.threshold(L)
    dr = report["drawing"]["3"]
    for kind in ("learned", "random"):
        recs = [c for c in saved["chains"] if c["kind"] == kind]
        assert dr[kind]["chains"] == 2
        assert dr[kind]["looks_like"] == sum(c["looks_like"] for c in recs)
        assert dr[kind]["mean_quality"] == pytest.approx(np.mean([c["quality"] for c in recs]))
        # The quality's paired statistics are those of the same records.
        assert report["statistics"]["quality"]["per_size"]["3"][kind]["mean"] == pytest.approx(
            dr[kind]["mean_quality"])
    assert_png_drawn(out / "drawings.png")
    # drawing-report counts the same records.
    from fep_bullet.cli import main

    assert main(["drawing-report", "--eval", str(out)]) == 0
    looks = sum(c["looks_like"] for c in saved["chains"])
    assert f"all chains: {looks} of 4 look like their letter" in capsys.readouterr().out

    reach = drawing.reachable(out, chains=15, data_location=str(letters_file))
    assert set(reach["letter_extent_m"]) == {"c", "s"}
    assert 0.3 < reach["letter_extent_m"]["c"]["median"] < 1.2
    for r in reach["repertoires"]:
        assert 0 < r["reach_m"]["p10"] <= r["reach_m"]["median"] <= r["reach_m"]["p90"]
        for v in r["letters"].values():
            assert v["best"] >= v["median"] and 0.0 <= v["looks_like"] <= 1.0
    for kind in ("learned", "random"):
        cell = reach["summary"][f"3 {kind}"]["letters"]["c"]
        r = [x for x in reach["repertoires"] if x["kind"] == kind][0]["letters"]["c"]
        assert cell["mean_best"] == r["best"] and cell["reached"] == int(r["looks_like"] > 0)
    again = drawing.reachable(out, chains=15, data_location=str(letters_file))
    assert again["repertoires"] == reach["repertoires"]  # seeded

    # The classifier of a folder is for one class set: asking for another is refused.
    with pytest.raises(ConfigError, match="--classes all"):
        evaluate_chaining(base, dataclasses.replace(study, classes="all"), out, data=str(letters_file))


def test_chain_with_all_twenty_letters_as_hidden_states(tmp_path, letters_file):
    cfg = RunConfig().replace(search={"steps": 30, "primitives": 4})
    res = Reservoir(ReservoirConfig(n_units=30, seed=5), 2)
    Repertoire(np.random.default_rng(5).normal(size=(4, 30)), res, np.zeros((4, 4)), to_toml(cfg)).save(
        tmp_path / "r.npz")
    parser = argparse.ArgumentParser(prog="fep-bullet")
    chain.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["chain", "--repertoire", str(tmp_path / "r.npz"), "--letter", "h", "--steps", "1",
                              "--classes", "all", "--data", str(letters_file), "--out", str(tmp_path / "o")])
    assert args.func(args) == 0
    s = json.loads((tmp_path / "o" / "chain_h.json").read_text())
    assert s["letters"] == list(LETTERS) and s["classes"] == "all"
    p = s["preferences"]
    assert sum(p.values()) == pytest.approx(1.0) and p["h"] == pytest.approx(0.96 / (0.96 + 19 * 0.01))
    assert sum(s["q"].values()) == pytest.approx(1.0)
    assert isinstance(s["looks_like"], bool) and s["looks_like"] == (s["quality"] >= s["quality_threshold"])


def _ev(qualities: dict, classes: str) -> dict:
    """An evaluation record with given learned qualities {(size, index): {letter: q}} (threshold 0.9)."""
    chains = [{"size": n, "repertoire": r, "kind": "learned", "letter": L, "quality": q, "looks_like": q >= 0.9,
               "hit": True} for (n, r), qs in qualities.items() for L, q in qs.items()]
    return {"sizes": [10], "repertoires": 3, "letters": ["c", "s"], "run_seeds": [1, 2, 3], "classes": classes,
            "chains": chains, "drawing": {}}


def test_classes_criterion_by_hand():
    paper = _ev({(10, 0): {"c": 0.2, "s": 0.4}, (10, 1): {"c": 0.5, "s": 0.5}, (10, 2): {"c": 0.95, "s": 0.1}},
                "paper")
    # Per-repertoire mean differences (0.3, 0.2, 0.1): mean 0.2, SE 0.1 / sqrt(3) = 0.0577, interval [0.087, 0.313].
    better = _ev({(10, 0): {"c": 0.5, "s": 0.7}, (10, 1): {"c": 0.91, "s": 0.49}, (10, 2): {"c": 0.95, "s": 0.3}},
                 "all")
    c = drawing.compare_classes(paper, better)
    assert c["paired_difference"]["mean"] == pytest.approx(0.2)
    assert c["paired_difference"]["ci95_low"] == pytest.approx(0.2 - 1.96 * 0.1 / np.sqrt(3))
    assert c["looks_like"] == {"paper": 1, "other": 2}
    assert c["default"] == "all"
    # Higher quality but no more chains that look like their letter: the default stays.
    same_count = _ev({(10, 0): {"c": 0.5, "s": 0.7}, (10, 1): {"c": 0.8, "s": 0.6}, (10, 2): {"c": 0.95, "s": 0.3}},
                     "all")
    assert drawing.compare_classes(paper, same_count)["default"] == "paper"
    with pytest.raises(ConfigError, match="same repertoires"):
        drawing.compare_classes(paper, {**better, "run_seeds": [7, 8, 9]})


def test_none_state_takes_the_blank_canvas_and_scribbles_but_not_letters(letters_data):
    from fep_bullet.classifier import NONE_STATE, letter_observations

    cfg = RunConfig().replace(search={"steps": 30})
    data = letters_data
    clf = drawing.none_classifier(cfg, data, ("c", "h", "s"), steps=2)
    assert clf.letters == ("c", "h", "s", NONE_STATE)
    assert clf.info["none_seed"] == drawing.NONE_SEED and clf.info["temperature_source"] == "fit on test NLL"
    assert clf.letters[int(clf.predict(np.zeros(64 * 64)))] == NONE_STATE
    # The letters' own test samples are still read as letters (mostly), and as the right one.
    obs = letter_observations(data, ("c", "h", "s"))
    assert np.mean(clf.predict(obs.test_images) == obs.test_labels) > 0.85
    # Fresh scribbles (another seed than the none state's) are read as none, mostly.
    env = chain.chain_env(cfg)
    try:
        fresh, _ = drawing.scribble_images(cfg, env, 2, 40, np.random.default_rng(99))
    finally:
        env.close()
    assert np.mean(clf.predict(fresh) == 3) > 0.6
    p = clf.preferences("c")
    assert p.tolist() == pytest.approx(np.array([0.96, 0.01, 0.01, 0.01]) / 0.99)
