"""``fep-bullet judge``: read drawings as a person does, train the judge, or measure its agreement with people.

- ``fep-bullet judge FILE... --letter L [--json]``: for each drawing, the letter it reads as (or none), the
  confidence of that reading, and whether it is legible as ``L`` (:class:`fep_bullet.judge.Judge`).  A FILE
  is a ``.npy`` array, (64, 64) or the 4096 pixels flattened row-major, values in [0, 1], ink > 0.5; or a
  PNG of the canvas, dark ink on white: grey, grey + alpha, RGB or RGBA (transparent is white), 64 x 64 or a
  square whose side is a multiple of 64 (each block of pixels is averaged).  The file's content decides, not
  its name.
- ``fep-bullet judge --train OUT.npz [--seed S]``: train a judge (:func:`fep_bullet.judge.train.fit`) and
  write it; the shipped model is ``--seed 0``.
- ``fep-bullet judge --agreement``: the agreement of a judge (the shipped one, or ``--model``) with the
  drawings labelled by eye (:mod:`fep_bullet.judge.labelled`), on the holdout and the tune split, its time
  per drawing, and how it reads the data set's TEST letters; ``--list`` adds every disagreement.
"""

from __future__ import annotations

import argparse
import json
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError
from ..judge.model import SIZE, Judge, Readings, check_images
from ..letters import check_letter

_PNG = b"\x89PNG\r\n\x1a\n"
_NPY = b"\x93NUMPY"


def _npy(path: Path) -> np.ndarray:
    try:
        a = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path} is not a readable .npy array ({str(exc).rstrip('.')}).") from None
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "biuf":
        raise InputError(f"{path} must hold a numeric array, got dtype {getattr(a, 'dtype', type(a).__name__)}.")
    if a.shape not in ((SIZE, SIZE), (SIZE * SIZE,)):
        raise InputError(f"{path} holds an array of shape {a.shape}; a drawing is ({SIZE}, {SIZE}) or "
                         f"({SIZE * SIZE},), flattened row-major.")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{path} holds a NaN or infinite pixel; pixels must be in [0, 1].")
    if a.min() < 0 or a.max() > 1:
        raise InputError(f"{path} has pixels in [{a.min():g}, {a.max():g}]; they must be in [0, 1] (ink > 0.5).")
    return a.reshape(-1)


def _png(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            mode, (w, h) = im.mode, im.size
            if mode in ("LA", "RGBA", "PA", "P"):
                rgba = np.asarray(im.convert("RGBA"), dtype=np.float64) / 255.0
                alpha = rgba[..., 3:]
                grey = (rgba[..., :3] * alpha + (1.0 - alpha)).mean(axis=2)
            else:
                grey = np.asarray(im.convert("L"), dtype=np.float64) / 255.0
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, zlib.error) as exc:
        raise InputError(f"{path} is not a readable PNG image ({str(exc).rstrip('.')}).") from None
    if w != h or w % SIZE:
        raise InputError(f"{path} is {w} x {h} pixels; a drawing is a square of {SIZE} x {SIZE} pixels or a "
                         f"multiple of it.")
    k = w // SIZE
    grey = grey.reshape(SIZE, k, SIZE, k).mean(axis=(1, 3))
    return (grey < 0.5).astype(np.float64).reshape(-1)


def read_drawing(path: str | Path) -> np.ndarray:
    """One drawing (4096,) in [0, 1] from a ``.npy`` or PNG file (module docstring); ``InputError`` naming the
    file for a missing or unreadable one, a wrong shape, a NaN, or a file that is neither."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path} {'is a folder, not a drawing file' if path.is_dir() else 'does not exist'}.")
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise InputError(f"cannot read {path} ({exc.strerror or exc}).") from None
    if head.startswith(_NPY):
        return _npy(path)
    if head == _PNG:
        return _png(path)
    raise InputError(f"{path} is neither a .npy array nor a PNG image.")


def verdicts(files: list[str], readings: Readings, letter: str) -> list[dict[str, Any]]:
    """The JSON records: ``file``, ``read_as`` (a letter or None), ``confidence``, ``legible`` (as ``letter``)."""
    legible = readings.legible(letter)
    return [{"file": f, "read_as": r.read_as, "confidence": round(r.confidence, 4), "legible": bool(ok)}
            for f, r, ok in zip(files, readings, legible)]


def _model(args: argparse.Namespace) -> Judge:
    return Judge.load(args.model) if args.model else Judge.default()


def _cmd_read(args: argparse.Namespace) -> int:
    if args.letter is None:
        raise ConfigError("fep-bullet judge needs --letter L: the letter the drawings should read as.")
    check_letter(args.letter)
    judge = _model(args)
    images = np.stack([read_drawing(f) for f in args.files])
    records = verdicts(args.files, judge.read(check_images(images)), args.letter)
    if args.json:
        print(json.dumps(records, indent=2))
        return 0
    for r in records:
        reading = f"reads as '{r['read_as']}'" if r["read_as"] else "reads as no letter"
        print(f"{r['file']}: {reading} (confidence {r['confidence']:.2f}); "
              f"{'legible' if r['legible'] else 'not legible'} as '{args.letter}'")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from ..judge.train import fit
    from ..letters import load

    out = Path(args.train)
    if out.is_dir():
        raise ConfigError(f"--train {out} is a folder; give the .npz file to write.")
    if not out.parent.is_dir():
        raise ConfigError(f"--train {out}: the folder {out.parent} does not exist.")
    t0 = time.perf_counter()
    judge = fit(load(args.data), np.random.default_rng(args.seed))
    judge.save(out)
    i = judge.info
    print(f"trained the judge on {i['train_drawings']} drawings from {i['train_letters']} TRAIN letters in "
          f"{time.perf_counter() - t0:.0f} s (training accuracy {i['train_accuracy']:.3f}); threshold "
          f"{judge.threshold:.2f} agrees with {i['tune_agreement']:.3f} of the {i['tune_drawings']} tune "
          f"drawings; wrote {out} ({out.stat().st_size} bytes)")
    return 0


def _test_split_line(judge: Judge, location: str | None) -> str:
    """How many of the data set's TEST letters (rendered as the chaining canvas shows them) read as their
    letter, and as the most probable letter before the reject option."""
    from ..classifier import letter_images, letter_scale
    from ..errors import DataError
    from ..letters import LETTERS, load

    try:
        data = load(location)
    except DataError as exc:
        return f"data-set TEST letters: not measured ({str(exc).rstrip('.')})."
    test = [s for s in data if s.split == "test"]
    if not test:
        return f"data-set TEST letters: not measured (the data from {data.source} has no test split)."
    readings = judge.read(letter_images([s.path for s in test], letter_scale(data)))
    legible = sum(r.read_as == s.letter for r, s in zip(readings, test))
    top = sum(int(np.argmax(r.probabilities[:len(LETTERS)])) == LETTERS.index(s.letter) for r, s in zip(readings, test))
    return (f"data-set TEST letters: {legible} of {len(test)} legible as their letter ({legible / len(test):.3f}); "
            f"the most probable letter is theirs for {top} ({top / len(test):.3f})")


def _cmd_agreement(args: argparse.Namespace) -> int:
    from ..judge.labelled import LabelledSet, agreement

    judge = _model(args)
    labelled = LabelledSet.load()
    judge.read(labelled.images[:10])
    t0 = time.perf_counter()
    judge.read(labelled.images)
    ms = 1e3 * (time.perf_counter() - t0) / len(labelled)
    print(f"read the {len(labelled)} labelled drawings in {ms:.2f} ms a drawing")
    for split in ("holdout", "tune"):
        part = labelled.select(split)
        a = agreement(judge, part)
        o, leg = a["overall"], a["legible"]
        print(f"{split}: the judge reads {o['agree']} of {o['of']} drawings as the person did ({o['share']:.3f})")
        for source, s in a["per_source"].items():
            made = (f"; legible as their target: person {s['person_legible']}, judge {s['judge_legible']} of "
                    f"{s['made_as_letter']}" if s["made_as_letter"] else "")
            print(f"  {source:<9} {s['agree']:>3} / {s['of']:<3} ({s['share']:.3f}){made}")
        print(f"  legible as its target: precision {leg['precision']:.3f}, recall {leg['recall']:.3f} "
              f"(true positives {leg['true_positives']}, false positives {leg['false_positives']}, "
              f"false negatives {leg['false_negatives']}, true negatives {leg['true_negatives']})")
        if args.list:
            for r, rec in zip(judge.read(part.images), part.records):
                if r.read_as != rec["label"]:
                    print(f"    {rec['id']}: the person reads {rec['label'] or 'none'}, the judge "
                          f"{r.read_as or 'none'} (confidence {r.confidence:.2f}); made as {rec['target'] or '-'}; "
                          f"{rec['note']}")
    print(_test_split_line(judge, args.data))
    return 0


def _cmd_judge(args: argparse.Namespace) -> int:
    modes = [m for m, on in (("FILE", bool(args.files)), ("--train", args.train is not None),
                             ("--agreement", args.agreement)) if on]
    if len(modes) != 1:
        raise ConfigError("fep-bullet judge takes drawing files, --train OUT.npz or --agreement, one of them"
                          + (f"; got {' and '.join(modes)}." if modes else "."))
    if args.train is not None:
        return _cmd_train(args)
    if args.agreement:
        return _cmd_agreement(args)
    return _cmd_read(args)


def register(sub) -> None:
    """Add the ``judge`` subcommand to an argparse sub-parser collection."""
    p = sub.add_parser("judge", help="read drawings as a person does: which letter, or none; legible as L?")
    p.add_argument("files", nargs="*", metavar="FILE", help="drawings: .npy (64 x 64 or 4096 values in [0, 1]) "
                                                           "or PNG (dark ink on white, side a multiple of 64)")
    p.add_argument("--letter", default=None, help="the letter the drawings should read as")
    p.add_argument("--json", action="store_true", help="print a JSON list of {file, read_as, confidence, legible}")
    p.add_argument("--model", default=None, help="a judge .npz to use instead of the shipped one")
    p.add_argument("--train", default=None, metavar="OUT.npz", help="train a judge and write it here")
    p.add_argument("--seed", type=int, default=0, help="seed of --train (default 0: the shipped model)")
    p.add_argument("--data", default=None, help="Character Trajectories folder or file for --train and "
                                                "--agreement (default: $FEP_BULLET_DATA or the cache)")
    p.add_argument("--agreement", action="store_true",
                   help="print the agreement with the drawings labelled by eye (holdout and tune)")
    p.add_argument("--list", action="store_true", help="with --agreement: also list every disagreement")
    p.set_defaults(func=_cmd_judge)
