"""The judge (fep_bullet/judge/, `fep-bullet judge`): known answers, the command, the shipped files, the
agreement with the drawings labelled by eye."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from PIL import Image

from fep_bullet.canvas import rasterize
from fep_bullet.classifier import CHAIN_CANVAS, letter_images, letter_scale
from fep_bullet.cli import main
from fep_bullet.errors import DataError, InputError
from fep_bullet.judge import CLASSES, MODEL_PATH, Judge, features
from fep_bullet.judge import drawings as dr
from fep_bullet.judge.labelled import LabelledSet, agreement
from fep_bullet.judge.model import GRID, LETTER_PX, SIGMA, SPAN, file_sha256
from fep_bullet.letters import LETTERS, load

#: sha256 of fep_bullet/judge/data/model.npz, written by `fep-bullet judge --train ... --seed 0`.
MODEL_SHA256 = "92cae8748fa7fc5f35c3a52bc5d14b9141ad7c8dcf55d29f935e96b93d05cf1b"

#: Agreement with the person on the holdout drawings, as docs/judge.md reports (`fep-bullet judge --agreement`).
HOLDOUT_AGREEMENT = 194 / 232
HOLDOUT_LEGIBLE_PRECISION = 52 / 60
HOLDOUT_LEGIBLE_RECALL = 52 / 72


@pytest.fixture(scope="module")
def judge() -> Judge:
    return Judge.default()


@pytest.fixture(scope="module")
def data():
    return load()


@pytest.fixture(scope="module")
def test_letters(data):
    """The first TEST-split sample of each letter, as paths, and the data set's scale."""
    scale = letter_scale(data)
    first = {}
    for s in data:
        if s.split == "test" and s.letter not in first:
            first[s.letter] = s.path
    return first, scale


def _image(path_m: np.ndarray) -> np.ndarray:
    return rasterize(path_m, CHAIN_CANVAS).reshape(-1)


# --- known answers ---------------------------------------------------------------------------------------

def test_human_test_letters_are_legible_as_their_letter(judge, test_letters):
    first, scale = test_letters
    images = letter_images([first[L] for L in LETTERS], scale)
    readings = judge.read(images)
    legible = {L for L, r in zip(LETTERS, readings) if r.legible(L)}
    # All 20 first TEST samples read as their letter to the eye (docs/judge.md); the judge reads 17 so, and
    # h, n and v, whose probability is just under its threshold, as no letter.
    assert legible == set(LETTERS) - set("hnv")
    for L in "hnv":
        r = readings[LETTERS.index(L)]
        assert r.read_as is None and int(np.argmax(r.probabilities)) == LETTERS.index(L)
        assert 0.8 < r.probabilities[LETTERS.index(L)] < judge.threshold == 0.9


def test_blank_canvas_is_no_letter(judge):
    r = judge.read(np.zeros((64, 64)))[0]
    assert r.read_as is None and r.confidence == 1.0
    assert not any(r.legible(L) for L in LETTERS)
    assert np.array_equal(r.probabilities, np.eye(len(CLASSES))[-1])


def test_random_scribbles_are_no_letter(judge):
    from fep_bullet.config import RunConfig
    from fep_bullet.experiments.common import chain_env
    from fep_bullet.experiments.drawing import scribble_images

    cfg = RunConfig()
    with chain_env(cfg) as env:
        images, _ = scribble_images(cfg, env, 5, 8, np.random.default_rng(123))
    readings = judge.read(images)
    assert [r.read_as for r in readings] == [None] * 8


def test_letter_shrunk_to_a_quarter_is_not_legible(judge, test_letters):
    first, scale = test_letters
    images = letter_images([first[L] for L in LETTERS], scale / 4)
    readings = judge.read(images)
    assert [L for L, r in zip(LETTERS, readings) if r.legible(L)] == []


@pytest.mark.parametrize("letter, keep", [("d", 0.45), ("b", 0.45), ("p", 0.4), ("q", 0.5), ("y", 0.5),
                                          ("g", 0.5)])
def test_letter_with_main_stroke_cut_off_is_not_legible(judge, test_letters, letter, keep):
    """The first part of the pen path kept: d and b without their stem, p with its stem only, q, y and g
    without their tail."""
    first, scale = test_letters
    whole = letter_images([first[letter]], scale)
    path = first[letter]
    cut = letter_images([path[: int(keep * len(path))]], scale)
    assert judge.read(whole)[0].legible(letter)
    assert not judge.read(cut)[0].legible(letter)


def test_reading_ignores_place_but_not_size(judge, test_letters):
    first, scale = test_letters
    images = letter_images([first["s"]], scale)
    moved = np.roll(images.reshape(64, 64), (6, -5), axis=(0, 1)).reshape(1, -1)
    a, b = judge.read(np.concatenate([images, moved]))
    assert a.read_as == b.read_as == "s"
    assert abs(a.confidence - b.confidence) < 1e-12


# --- features ---------------------------------------------------------------------------------------------

def test_features_of_a_line_have_its_size_and_build():
    line = _image(np.array([[-0.3, 0.0], [0.3, 0.0]]))     # a horizontal line of 20 pixels
    x, blank = features(line)
    n = int(line.sum())
    assert not blank[0] and n == 20
    size, aspect, per_side, filled, edge = x[0, GRID * GRID:]
    assert size == pytest.approx(math.log(20 / LETTER_PX))
    assert aspect == pytest.approx(math.log(1 / 20))
    assert per_side == pytest.approx(math.log(1.0)) and filled == pytest.approx(1.0) and edge == 0.0
    # The shape grid: a stroke has density ~1 on its line, so a cell centred at a distance c (in units of the
    # box side) from it holds 1 - exp(-exp(-c^2 / (2 sigma^2))); the row nearest to the line is at c = 0.6 / 15.
    grid = x[0, :GRID * GRID].reshape(GRID, GRID)
    c = SPAN / (GRID - 1)
    assert grid[GRID // 2, GRID // 2] == pytest.approx(1 - math.exp(-math.exp(-c * c / (2 * SIGMA ** 2))),
                                                       rel=0.02)
    assert grid[0].max() < 1e-6


def test_features_are_blank_below_three_pixels():
    im = np.zeros(4096)
    im[[100, 2000]] = 1.0
    x, blank = features(im)
    assert blank[0] and not x.any()


def test_shapes_and_bad_values_are_refused(judge):
    assert len(judge.read(np.zeros((3, 4096)))) == 3
    assert len(judge.read(np.zeros((2, 64, 64)))) == 2
    for bad, words in ((np.zeros(100), "shape"), (np.full(4096, np.nan), "NaN"), (np.full(4096, 2.0), "[0, 1]"),
                       (np.array(["a"] * 4096), "numbers")):
        with pytest.raises(InputError, match=words):
            judge.read(bad)


def test_reading_is_fast(judge):
    images = np.concatenate([dr.render(dr.random_chain(np.random.default_rng(i)))[None] for i in range(200)])
    judge.read(images[:5])
    t0 = time.perf_counter()
    judge.read(images)
    per = (time.perf_counter() - t0) / len(images)
    assert per < 0.01, f"{1e3 * per:.2f} ms a drawing"


# --- the shipped files ------------------------------------------------------------------------------------

def test_shipped_model_is_the_recorded_file():
    assert file_sha256(MODEL_PATH) == MODEL_SHA256
    assert MODEL_PATH.stat().st_size < 200_000


def test_default_is_loaded_once():
    assert Judge.default() is Judge.default()


def test_save_load_round_trip(tmp_path, judge):
    path = tmp_path / "j.npz"
    judge.save(path)
    again = Judge.load(path)
    assert again.threshold == judge.threshold
    assert file_sha256(path) == MODEL_SHA256     # the same judge, the same bytes
    im = dr.render(dr.random_chain(np.random.default_rng(0)))
    np.testing.assert_array_equal(again.probabilities(im), judge.probabilities(im))


def test_foreign_model_file_is_refused(tmp_path):
    bad = tmp_path / "x.npz"
    np.savez(bad, kind=np.array("something else"))
    with pytest.raises(DataError, match="not a fep-bullet judge file"):
        Judge.load(bad)
    with pytest.raises(DataError, match="does not exist"):
        Judge.load(tmp_path / "missing.npz")


def test_labelled_set_round_trip_and_extend(tmp_path):
    ls = LabelledSet.load()
    assert len(ls) == len(ls.images) and {r["split"] for r in ls.records} == {"tune", "holdout"}
    more = ls.extend(np.zeros((1, 4096)), [{"id": "blank-0001", "source": "blank", "split": "holdout",
                                            "label": None, "target": "c", "note": "the blank canvas"}])
    more.save(tmp_path / "l.npz", tmp_path / "l.json")
    back = LabelledSet.load(tmp_path / "l.npz", tmp_path / "l.json")
    assert len(back) == len(ls) + 1 and back.records[-1]["id"] == "blank-0001"
    np.testing.assert_array_equal(back.images[:-1], ls.images)
    with pytest.raises(DataError, match="repeats the id"):
        ls.extend(np.zeros((1, 4096)), [dict(ls.records[0])])
    with pytest.raises(DataError, match="label 'x'"):
        ls.extend(np.zeros((1, 4096)), [dict(ls.records[0], id="new", label="x")])


def test_agreement_on_the_holdout_is_at_least_what_is_reported(judge):
    a = agreement(judge, LabelledSet.load().select("holdout"))
    assert a["overall"]["share"] >= HOLDOUT_AGREEMENT
    assert a["legible"]["precision"] >= HOLDOUT_LEGIBLE_PRECISION
    assert a["legible"]["recall"] >= HOLDOUT_LEGIBLE_RECALL


def test_agreement_counts_by_hand():
    """Three drawings: a blank labelled none (agree), a blank labelled 'c' with target 'c' (a false negative),
    and a blank labelled none with target 'c' (a true negative)."""
    j = Judge.default()
    recs = [{"id": str(i), "source": s, "split": "tune", "label": lab, "target": t, "note": ""}
            for i, (s, lab, t) in enumerate([("a", None, None), ("b", "c", "c"), ("b", None, "c")])]
    a = agreement(j, LabelledSet(np.zeros((3, 4096)), recs))
    assert a["overall"] == {"agree": 2, "of": 3, "share": 2 / 3}
    assert a["per_source"]["a"] == {"agree": 1, "of": 1, "share": 1.0, "made_as_letter": 0, "person_legible": 0,
                                    "judge_legible": 0}
    assert a["per_source"]["b"] == {"agree": 1, "of": 2, "share": 0.5, "made_as_letter": 2, "person_legible": 1,
                                    "judge_legible": 0}
    leg = a["legible"]
    assert (leg["true_positives"], leg["false_negatives"], leg["true_negatives"]) == (0, 1, 1)
    assert a["legible"]["recall"] == 0.0


# --- the command ------------------------------------------------------------------------------------------

@pytest.fixture
def files(tmp_path, test_letters):
    first, scale = test_letters
    image = letter_images([first["s"]], scale)[0]
    npy = tmp_path / "s.npy"
    np.save(npy, image)
    square = tmp_path / "s64.npy"
    np.save(square, image.reshape(64, 64))
    png = tmp_path / "s.png"
    Image.fromarray(((1 - image.reshape(64, 64)) * 255).astype(np.uint8)).save(png)
    big = tmp_path / "s_rgba_x4.png"
    rgba = np.zeros((256, 256, 4), dtype=np.uint8)            # transparent (white) with opaque dark ink
    ink = np.kron(image.reshape(64, 64), np.ones((4, 4))) > 0.5
    rgba[ink] = (20, 20, 60, 255)
    Image.fromarray(rgba, "RGBA").save(big)
    blank = tmp_path / "blank.npy"
    np.save(blank, np.zeros(4096))
    return {"npy": npy, "square": square, "png": png, "big": big, "blank": blank}


def test_cli_prints_one_line_a_file(files, capsys):
    assert main(["judge", str(files["npy"]), str(files["blank"]), "--letter", "s"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{files['npy']}: reads as 's' (confidence ") and out[0].endswith("legible as 's'")
    assert out[1] == f"{files['blank']}: reads as no letter (confidence 1.00); not legible as 's'"


def test_cli_json_keys_and_forms_agree(files, capsys):
    names = [str(files[k]) for k in ("npy", "square", "png", "big", "blank")]
    assert main(["judge", *names, "--letter", "s", "--json"]) == 0
    records = json.loads(capsys.readouterr().out)
    assert [set(r) for r in records] == [{"file", "read_as", "confidence", "legible"}] * 5
    assert [r["file"] for r in records] == names
    assert len({(r["read_as"], r["confidence"], r["legible"]) for r in records[:4]}) == 1
    assert records[0]["read_as"] == "s" and records[0]["legible"] is True and 0 < records[0]["confidence"] <= 1
    assert records[4] == {"file": names[4], "read_as": None, "confidence": 1.0, "legible": False}


def test_cli_bad_input_is_one_sentence_and_exit_2(files, tmp_path, capsys):
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((32, 32)))
    nan = tmp_path / "nan.npy"
    np.save(nan, np.full(4096, np.nan))
    text = tmp_path / "notes.png"
    text.write_text("not an image\n")
    odd = tmp_path / "odd.png"
    Image.new("L", (100, 100), 255).save(odd)
    cases = [([str(tmp_path / "missing.npy"), "--letter", "s"], "does not exist"),
             ([str(wrong), "--letter", "s"], "shape (32, 32)"),
             ([str(nan), "--letter", "s"], "NaN"),
             ([str(text), "--letter", "s"], "neither a .npy array nor a PNG image"),
             ([str(odd), "--letter", "s"], "100 x 100 pixels"),
             ([str(files["npy"]), "--letter", "x"], "unknown letter 'x'"),
             ([str(files["npy"])], "needs --letter"),
             (["--agreement", str(files["npy"])], "one of them")]
    for argv, words in cases:
        assert main(["judge", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("fep-bullet: error: ") and words in err and err.count("\n") == 1, (argv, err)


def test_cli_agreement_prints_the_figures(capsys):
    assert main(["judge", "--agreement", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("read the 464 labelled drawings in ")
    assert lines[1] == "holdout: the judge reads 194 of 232 drawings as the person did (0.836)"
    assert "  scribble   30 / 30  (1.000)" in lines
    assert sum(line.startswith("    ") and ": the person reads " in line for line in lines) == (232 - 194) + (232 - 185)
    assert lines[-1].startswith("data-set TEST letters: 1106 of 1436 legible as their letter")


@pytest.mark.slow
def test_retraining_reproduces_the_shipped_model(tmp_path, capsys):
    out = tmp_path / "judge.npz"
    assert main(["judge", "--train", str(out), "--seed", "0"]) == 0
    assert "trained the judge on" in capsys.readouterr().out
    assert file_sha256(out) == MODEL_SHA256
