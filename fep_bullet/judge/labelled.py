"""Drawings labelled by eye, and the judge's agreement with them.

The set is two files in ``fep_bullet/judge/data/``: ``labelled.npz`` holds the drawings as packed bits
(``bits``: (N, 512) uint8, ``numpy.packbits`` of each 4096-pixel image, row-major), and ``labelled.json`` one
record per drawing, in the same order::

    {"id": "planner-0007", "source": "planner", "split": "holdout", "label": "c", "target": "c",
     "note": "full0 --classes none-all greedy"}

``label`` is what a person reads (a letter, or null for no letter), ``target`` the letter the drawing was
made as (null for a random chain), ``split`` is ``tune`` (thresholds were chosen on it) or ``holdout`` (never
looked at while building the judge).  :meth:`LabelledSet.extend` adds drawings; :func:`agreement` prints-ready
figures: overall, per source, and for the decision "legible as its target" (precision and recall).
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as fio
from ..errors import DataError
from ..letters import LETTERS
from .model import DATA_DIR, SIZE, Judge

__all__ = ["LABELLED_BITS", "LABELLED_JSON", "SPLITS", "LabelledSet", "agreement"]

LABELLED_BITS = DATA_DIR / "labelled.npz"
LABELLED_JSON = DATA_DIR / "labelled.json"
SPLITS = ("tune", "holdout")
_FIELDS = ("id", "source", "split", "label", "target", "note")


def _check_record(r: Any, where: str) -> dict[str, Any]:
    if not isinstance(r, dict) or set(r) != set(_FIELDS):
        raise DataError(f"{where} must be an object with exactly the keys {', '.join(_FIELDS)}.")
    if r["split"] not in SPLITS:
        raise DataError(f"{where} has split {r['split']!r}; it must be one of {', '.join(SPLITS)}.")
    for key in ("label", "target"):
        if r[key] is not None and r[key] not in LETTERS:
            raise DataError(f"{where} has {key} {r[key]!r}; it must be one of the 20 letters or null.")
    return dict(r)


@dataclass
class LabelledSet:
    """Drawings (N, 4096) in {0, 1} and their records (module docstring)."""

    images: np.ndarray
    records: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.images = np.asarray(self.images, dtype=np.float64).reshape(-1, SIZE * SIZE)
        if self.images.shape[0] != len(self.records):
            raise DataError(f"the labelled set has {self.images.shape[0]} drawings but {len(self.records)} records.")
        self.records = [_check_record(r, f"record {i}") for i, r in enumerate(self.records)]
        ids = [r["id"] for r in self.records]
        if len(set(ids)) != len(ids):
            raise DataError(f"the labelled set repeats the id {Counter(ids).most_common(1)[0][0]!r}.")

    @classmethod
    def load(cls, bits: str | os.PathLike = LABELLED_BITS, records: str | os.PathLike = LABELLED_JSON) -> "LabelledSet":
        """Read the two files (default: the shipped set); ``DataError`` naming a missing or damaged one."""
        bits, records = Path(bits), Path(records)
        try:
            with np.load(bits, allow_pickle=False) as z:
                packed = z["bits"]
            text = records.read_text(encoding="utf-8")
        except FileNotFoundError as exc:
            raise DataError(f"{exc.filename} does not exist.") from None
        except (OSError, ValueError, KeyError) as exc:
            raise DataError(f"{bits} is not a readable labelled-drawings file ({exc}).") from None
        try:
            recs = json.loads(text)["drawings"]
        except (ValueError, KeyError, TypeError):
            raise DataError(f"{records} is not a labelled-drawings JSON file with a \"drawings\" list.") from None
        if packed.dtype != np.uint8 or packed.ndim != 2 or packed.shape[1] != SIZE * SIZE // 8:
            raise DataError(f"{bits} must hold bits of shape (N, {SIZE * SIZE // 8}) uint8, got {packed.shape}.")
        return cls(np.unpackbits(packed, axis=1).astype(np.float64), recs)

    def save(self, bits: str | os.PathLike = LABELLED_BITS, records: str | os.PathLike = LABELLED_JSON) -> None:
        """Write both files atomically."""
        packed = np.packbits(self.images > 0.5, axis=1)
        with fio.atomic_path(bits) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, bits=packed)
        fio.write_json(records, {"drawings": self.records})

    def extend(self, images: np.ndarray, records: list[dict[str, Any]]) -> "LabelledSet":
        """A new set with more drawings and their records appended."""
        images = np.asarray(images, dtype=np.float64).reshape(-1, SIZE * SIZE)
        return LabelledSet(np.concatenate([self.images, images]), self.records + list(records))

    def select(self, split: str | None = None) -> "LabelledSet":
        """The drawings of one split (None: all)."""
        keep = [i for i, r in enumerate(self.records) if split is None or r["split"] == split]
        return LabelledSet(self.images[keep], [self.records[i] for i in keep])

    def __len__(self) -> int:
        return len(self.records)


def _share(hits: int, total: int) -> dict[str, Any]:
    return {"agree": hits, "of": total, "share": hits / total if total else float("nan")}


def agreement(judge: Judge, labelled: LabelledSet) -> dict[str, Any]:
    """How often the judge reads a drawing as the person did (the letter, or no letter): overall and per
    source (with, per source, how many drawings were made as a letter and how many of them the person and
    the judge read as it); and, over the drawings made as a letter, the decision "legible as its target":
    true and false positives and negatives, precision and recall."""
    readings = judge.read(labelled.images)
    agree = [r.read_as == rec["label"] for r, rec in zip(readings, labelled.records)]
    sources = sorted({rec["source"] for rec in labelled.records})
    per_source = {}
    for s in sources:
        mine = [(a, r, rec) for a, r, rec in zip(agree, readings, labelled.records) if rec["source"] == s]
        per_source[s] = _share(sum(a for a, _, _ in mine), len(mine))
        made = [(r, rec) for _, r, rec in mine if rec["target"] is not None]
        per_source[s].update(made_as_letter=len(made),
                             person_legible=sum(rec["label"] == rec["target"] for _, rec in made),
                             judge_legible=sum(r.read_as == rec["target"] for r, rec in made))
    tp = fp = fn = tn = 0
    for r, rec in zip(readings, labelled.records):
        if rec["target"] is None:
            continue
        said, truth = r.read_as == rec["target"], rec["label"] == rec["target"]
        tp += said and truth
        fp += said and not truth
        fn += truth and not said
        tn += not said and not truth
    return {"overall": _share(sum(agree), len(agree)), "per_source": per_source,
            "legible": {"true_positives": tp, "false_positives": fp, "false_negatives": fn, "true_negatives": tn,
                        "precision": tp / (tp + fp) if tp + fp else float("nan"),
                        "recall": tp / (tp + fn) if tp + fn else float("nan")}}
