"""Letters of the UCI Character Trajectories data set, as pen paths.

The data set (Ben H. Williams, UCI Machine Learning Repository, CC BY 4.0)
holds 2858 single-stroke lowercase letters written by one person on a
tablet at 200 Hz.  Every sample is a series of three channels: x velocity,
y velocity and pen-tip force.  There are 20 letters; label *k* (1-based)
is the *k*-th letter of :data:`LETTERS`, which is the order of the UCI
``consts.key``.

Three packagings are read:

* the UEA per-dimension ARFF files
  ``CharacterTrajectoriesDimension{1,2,3}_{TRAIN,TEST}.arff``
  (:func:`read_arff_dimensions`; Dimension1 is x, Dimension2 is y and
  Dimension3, the force, is optional and only checked for consistency);
* the UEA multivariate ARFF files ``CharacterTrajectories_{TRAIN,TEST}.arff``
  (:func:`read_arff_multivariate`), whose rows hold one relational value;
* the original UCI MATLAB file ``mixoutALL_shifted.mat``
  (:func:`read_uci_mat`), which has no train/test split.

Conventions
-----------
Path
    The pen path of a sample is the cumulative sum of its (x, y) velocity
    steps, in float64.  The pen is at the origin ``(0, 0)`` *before* the
    first step, and that origin is not stored: ``path[0] == v[0]`` and
    ``path[t] == v[0] + ... + v[t]``.  So ``len(path)`` is the number of
    valid steps; prepend a zero row to draw from the origin.  The unit is
    that of the normalised velocities of the data set (one step is
    ``dt = 0.005`` s), not millimetres.
Missing steps (ARFF)
    UEA pads every series with ``?`` (NaN) at the end.  The valid length of
    a sample is the longest prefix in which *both* x and y are numbers.  In
    39 UEA samples the channels have different valid lengths; the extra
    steps of the longer channel are dropped.  A ``?`` followed by a number
    in the same channel is not padding and is reported as an error.
Zero padding (MAT)
    The UCI ``mixout`` series carry zero padding at both ends, which UEA
    cut off.  Leading and trailing columns in which every channel is exactly
    zero are removed.  The result need not match the UEA lengths step for
    step.

All problems with a file raise :class:`~fep_bullet.errors.DataError` (or
its subclass :class:`~fep_bullet.errors.ChecksumError`) with one sentence
that names the file and the fault.  Nothing is ever unpickled.
"""

from __future__ import annotations

import hashlib
import http.client
import os
import re
import subprocess
import sys
import tempfile
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from fep_bullet.errors import ChecksumError, DataError, InputError

__all__ = [
    "LETTERS",
    "SPLITS",
    "UCI_URL",
    "UCI_SHA256",
    "DATA_ENV_VAR",
    "MAT_FILENAME",
    "LetterSample",
    "CharacterTrajectories",
    "read_arff_dimensions",
    "read_arff_multivariate",
    "read_uci_mat",
    "cache_folder",
    "data_location",
    "load",
    "download",
]

#: The 20 letters, in the order of the UCI ``consts.key`` (label k is LETTERS[k-1]).
LETTERS: tuple[str, ...] = tuple("abcdeghlmnopqrsuvwyz")

#: The split names a sample can carry.
SPLITS: tuple[str, ...] = ("train", "test", "all")

#: Where UCI publishes the original MATLAB file.
UCI_URL = (
    "https://archive.ics.uci.edu/ml/machine-learning-databases/"
    "character-trajectories/mixoutALL_shifted.mat"
)

#: The published sha256 of ``mixoutALL_shifted.mat``.
UCI_SHA256 = "00ab9af03f74167b5ddee9d5f3e7ed3da8df0bc49d2e9c4078c51857fdc13ebe"

#: Environment variable naming the data folder or file.
DATA_ENV_VAR = "FEP_BULLET_DATA"

#: File name of the UCI MATLAB file.
MAT_FILENAME = "mixoutALL_shifted.mat"

_DIMENSION_NAME = "CharacterTrajectoriesDimension{dim}_{split}.arff"
_MULTIVARIATE_NAME = "CharacterTrajectories_{split}.arff"
_DIMENSION_RE = re.compile(r"CharacterTrajectoriesDimension([123])_(TRAIN|TEST)\.arff")
_ARFF_SPLITS = ("train", "test")
_CHUNK = 1 << 16

_LETTER_LIST = " ".join(LETTERS)


# --------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class LetterSample:
    """One handwritten letter.

    Parameters
    ----------
    letter : str
        One of :data:`LETTERS`.
    path : numpy.ndarray
        Pen positions, shape ``(T, 2)``, float64, read-only: the cumulative
        sum of the (x, y) velocity steps, so ``path[0]`` is the first
        velocity step and the pen starts at ``(0, 0)`` before it.
    split : str
        ``"train"`` or ``"test"`` for the UEA files, ``"all"`` for the UCI
        MATLAB file.

    Raises
    ------
    DataError
        If `letter` is not one of :data:`LETTERS`.
    InputError
        If `path` is not a finite ``(T, 2)`` array with ``T >= 1`` or
        `split` is not one of :data:`SPLITS`.
    """

    letter: str
    path: np.ndarray
    split: str

    def __post_init__(self) -> None:
        if self.letter not in LETTERS:
            raise DataError(f"unknown letter {self.letter!r}; the data set has: {_LETTER_LIST}.")
        if self.split not in SPLITS:
            raise InputError(f"split {self.split!r} is not one of: {' '.join(SPLITS)}.")
        path = np.array(self.path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1:
            raise InputError(f"a letter path must have shape (T, 2) with T >= 1, not {path.shape}.")
        if not np.all(np.isfinite(path)):
            raise InputError(f"the path of a letter {self.letter!r} has non-finite values.")
        path.setflags(write=False)
        object.__setattr__(self, "path", path)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LetterSample):
            return NotImplemented
        return (
            self.letter == other.letter
            and self.split == other.split
            and np.array_equal(self.path, other.path)
        )

    def __hash__(self) -> int:
        return hash((self.letter, self.split, self.path.shape, self.path.tobytes()))

    def __len__(self) -> int:
        """Number of time steps ``T``."""
        return int(self.path.shape[0])


@dataclass(frozen=True)
class CharacterTrajectories:
    """A collection of letter samples.

    Parameters
    ----------
    samples : tuple of LetterSample
        The samples, train before test when both are present.
    source : str
        The folder or file the samples were read from.
    """

    samples: tuple[LetterSample, ...]
    source: str

    def __post_init__(self) -> None:
        samples = tuple(self.samples)
        for sample in samples:
            if not isinstance(sample, LetterSample):
                raise InputError(
                    f"CharacterTrajectories holds LetterSample objects, not {type(sample).__name__}."
                )
        object.__setattr__(self, "samples", samples)

    def __len__(self) -> int:
        return len(self.samples)

    def __iter__(self) -> Iterator[LetterSample]:
        return iter(self.samples)

    def letters(self) -> tuple[str, ...]:
        """Letters that have at least one sample, in :data:`LETTERS` order.

        Returns
        -------
        tuple of str
        """
        present = {sample.letter for sample in self.samples}
        return tuple(letter for letter in LETTERS if letter in present)

    def by_letter(self, letter: str) -> list[np.ndarray]:
        """Paths of all samples of one letter, in data-set order.

        Parameters
        ----------
        letter : str
            One of :data:`LETTERS`.

        Returns
        -------
        list of numpy.ndarray
            Read-only ``(T, 2)`` arrays; empty if the letter is valid but
            has no sample here.

        Raises
        ------
        DataError
            If `letter` is not one of :data:`LETTERS` (there is no 'i',
            for instance).
        """
        if letter not in LETTERS:
            raise DataError(f"unknown letter {letter!r}; the data set has: {_LETTER_LIST}.")
        return [sample.path for sample in self.samples if sample.letter == letter]

    def splits(self) -> tuple[str, ...]:
        """Split names present, in :data:`SPLITS` order.

        Returns
        -------
        tuple of str
        """
        present = {sample.split for sample in self.samples}
        return tuple(name for name in SPLITS if name in present)

    def split(self, name: str) -> CharacterTrajectories:
        """The samples of one split.

        Parameters
        ----------
        name : str
            ``"train"``, ``"test"`` or ``"all"``; it must be present (the
            UCI MATLAB file has only ``"all"``).

        Returns
        -------
        CharacterTrajectories

        Raises
        ------
        DataError
            If no sample carries that split name.
        """
        chosen = tuple(sample for sample in self.samples if sample.split == name)
        if not chosen:
            raise DataError(
                f"the data from {self.source} has no split {name!r}; "
                f"it has: {' '.join(self.splits()) or 'no samples'}."
            )
        return CharacterTrajectories(chosen, self.source)

    def counts(self) -> dict[str, int]:
        """Number of samples of every letter.

        Returns
        -------
        dict of str to int
            All 20 letters of :data:`LETTERS`, in that order, zeros included.
        """
        result = dict.fromkeys(LETTERS, 0)
        for sample in self.samples:
            result[sample.letter] += 1
        return result


# --------------------------------------------------------------------------
# ARFF header
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class _Attribute:
    name: str
    kind: str  # "numeric", "nominal", "relational", "string", "date" or the raw type
    values: tuple[str, ...] = ()
    inner: tuple[_Attribute, ...] = ()


@dataclass(frozen=True)
class _Arff:
    path: Path
    attributes: tuple[_Attribute, ...]
    data: str  # text after the @data line


def _unquote(text: str) -> str:
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    return text


def _split_attribute(path: Path, line_no: int, rest: str) -> tuple[str, str]:
    """Split the text after ``@attribute`` into name and type."""
    rest = rest.strip()
    if rest[:1] in ("'", '"'):
        end = rest.find(rest[0], 1)
        if end < 0:
            raise DataError(
                f"{path} is corrupt: line {line_no} has an "
                "attribute name with no closing quote."
            )
        if not rest[end + 1 :].strip():
            raise DataError(f"{path} is corrupt: line {line_no} declares an attribute without a type.")
        return rest[1:end], rest[end + 1 :].strip()
    parts = rest.split(None, 1)
    if len(parts) != 2:
        raise DataError(f"{path} is corrupt: line {line_no} declares an attribute without a type.")
    return parts[0], parts[1].strip()


def _parse_type(path: Path, line_no: int, name: str, spec: str) -> _Attribute:
    if spec.startswith("{"):
        if not spec.endswith("}"):
            raise DataError(
                f"{path} is corrupt: the values of attribute "
                f"{name!r} on line {line_no} are not closed by '}}'."
            )
        values = tuple(_unquote(v) for v in spec[1:-1].split(",") if v.strip())
        return _Attribute(name, "nominal", values)
    word = spec.split(None, 1)[0].lower()
    if word in ("numeric", "real", "integer"):
        return _Attribute(name, "numeric")
    return _Attribute(name, word)


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DataError(f"{path} does not exist.") from None
    except IsADirectoryError:
        raise DataError(f"{path} is a folder, not a file.") from None
    except OSError as exc:
        raise DataError(f"cannot read {path} ({_reason(exc)}).") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(
            f"{path} is corrupt: byte 0x{raw[exc.start]:02x} at offset {exc.start} is not text."
        ) from None


def _parse_arff(path: Path) -> _Arff:
    """Read an ARFF header; the data section is returned as text."""
    text = _read_text(path)
    if "\x00" in text:
        raise DataError(f"{path} is corrupt: it contains NUL bytes at offset {text.index(chr(0))}.")
    attributes: list[_Attribute] = []
    open_relational: tuple[str, list[_Attribute]] | None = None
    seen_relation = False
    pos = 0
    line_no = 0
    while pos < len(text):
        end = text.find("\n", pos)
        end = len(text) if end < 0 else end
        line = text[pos:end].strip()
        pos = end + 1
        line_no += 1
        if not line or line.startswith("%"):
            continue
        keyword = line.split(None, 1)[0].lower()
        rest = line[len(keyword) :]
        if keyword == "@relation":
            seen_relation = True
        elif keyword == "@attribute":
            name, spec = _split_attribute(path, line_no, rest)
            attribute = _parse_type(path, line_no, name, spec)
            if open_relational is not None:
                if attribute.kind == "relational":
                    raise DataError(
                        f"{path} has a relational attribute {name!r} "
                        f"nested inside another one on line {line_no}."
                    )
                open_relational[1].append(attribute)
            elif attribute.kind == "relational":
                open_relational = (name, [])
            else:
                attributes.append(attribute)
        elif keyword == "@end":
            if open_relational is None:
                raise DataError(
                    f"{path} is corrupt: line {line_no} has "
                    "@end outside a relational attribute."
                )
            relational = _Attribute(open_relational[0], "relational", inner=tuple(open_relational[1]))
            attributes.append(relational)
            open_relational = None
        elif keyword == "@data":
            if not seen_relation:
                raise DataError(f"{path} is not an ARFF file: it has @data but no @relation line.")
            if open_relational is not None:
                raise DataError(
                    f"{path} is corrupt: relational attribute "
                    f"{open_relational[0]!r} has no @end line."
                )
            return _Arff(path, tuple(attributes), text[pos:])
        else:
            what = "a header declaration" if keyword.startswith("@") else "an ARFF declaration"
            raise DataError(
                f"{path} is not a valid ARFF file: line "
                f"{line_no} ({line[:40]!r}) is not {what}."
            )
    if not seen_relation:
        raise DataError(f"{path} is not an ARFF file: it has no @relation line.")
    raise DataError(f"{path} is truncated: it has no @data line.")


def _class_labels(arff: _Arff, attribute: _Attribute) -> dict[str, int]:
    """Map the declared class values to 1-based labels, checking they are 1..20."""
    if attribute.kind != "nominal":
        raise DataError(
            f"{arff.path} has the wrong layout: its last attribute {attribute.name!r} is "
            f"{attribute.kind}, expected the nominal class {{1,...,{len(LETTERS)}}}."
        )
    mapping: dict[str, int] = {}
    for value in attribute.values:
        label = int(value) if re.fullmatch(r"[0-9]{1,9}", value) else 0
        if not 1 <= label <= len(LETTERS):
            raise DataError(
                f"{arff.path} has the wrong layout: class value {value!r} of attribute "
                f"{attribute.name!r} is not a label 1..{len(LETTERS)}."
            )
        mapping[value] = label
    if not mapping:
        raise DataError(
            f"{arff.path} has the wrong layout: the class "
            f"attribute {attribute.name!r} declares no values."
        )
    return mapping


def _label(arff: _Arff, row: int, token: str, mapping: dict[str, int]) -> int:
    token = _unquote(token)
    label = mapping.get(token)
    if label is None:
        if token == "?":
            raise DataError(f"{arff.path} is corrupt: row {row} has no class label ('?').")
        raise DataError(
            f"{arff.path} is corrupt: row {row} has label {token!r}, expected one of 1..{len(LETTERS)}."
        )
    return label


def _to_numbers(arff: _Arff, tokens: list[str], where: Callable[[int], str]) -> np.ndarray:
    """Convert ARFF value tokens to float64; ``?`` becomes NaN, anything else non-numeric is an error."""
    missing = np.fromiter((t == "?" for t in tokens), dtype=bool, count=len(tokens))
    cleaned = ["nan" if flag else t for flag, t in zip(missing, tokens)]
    try:
        values = np.array(cleaned, dtype=np.float64)
    except ValueError:
        for index, token in enumerate(cleaned):
            try:
                float(token)
            except ValueError:
                raise DataError(
                    f"{arff.path} is corrupt: {where(index)} is {token[:20]!r}, which is not a number."
                ) from None
        raise DataError(f"{arff.path} is corrupt: it holds a value that is not a number.") from None
    bad = ~np.isfinite(values) & ~missing
    if bad.any():
        index = int(np.argmax(bad))
        raise DataError(
            f"{arff.path} is corrupt: {where(index)} is {tokens[index]!r}, which is not a finite number."
        )
    return values


def _valid_lengths(arff: _Arff, values: np.ndarray, what: str) -> np.ndarray:
    """Valid length per row of a ``(n, T)`` array padded with trailing NaN."""
    isnan = np.isnan(values)
    steps = values.shape[1]
    lengths = np.where(isnan.any(axis=1), isnan.argmax(axis=1), steps)
    gaps = isnan.sum(axis=1) != steps - lengths
    if gaps.any():
        row = int(np.argmax(gaps))
        raise DataError(
            f"{arff.path} is corrupt: row {row + 1} has a missing {what} at step "
            f"{int(lengths[row])} followed by numbers, but padding may only come at the end."
        )
    return lengths


def _rows_of(arff: _Arff) -> Iterator[tuple[int, str]]:
    """Non-empty, non-comment lines of the data section with 1-based row numbers."""
    row = 0
    for line in arff.data.split("\n"):
        line = line.strip()
        if not line or line[0] == "%":
            continue
        row += 1
        yield row, line


# --------------------------------------------------------------------------
# Per-dimension ARFF
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class _Channel:
    path: Path
    values: np.ndarray  # (n, T) with NaN padding
    labels: np.ndarray  # (n,) 1-based
    lengths: np.ndarray  # (n,) valid steps


def _read_dimension_file(path: Path) -> _Channel:
    """Read one per-dimension UEA ARFF file (numeric steps then a class)."""
    arff = _parse_arff(path)
    attributes = arff.attributes
    if len(attributes) < 2:
        raise DataError(
            f"{path} has the wrong layout: it declares {len(attributes)} attribute(s), "
            "expected numeric time steps followed by the class."
        )
    for number, attribute in enumerate(attributes[:-1], start=1):
        if attribute.kind != "numeric":
            raise DataError(
                f"{path} has the wrong layout: attribute {number} {attribute.name!r} is "
                f"{attribute.kind}, expected a numeric time step."
            )
    mapping = _class_labels(arff, attributes[-1])
    steps = len(attributes) - 1
    expected = steps + 1
    rows = list(_rows_of(arff))
    tokens: list[str] = []
    labels: list[int] = []
    for row, line in rows:
        if line[0] == "{":
            raise DataError(f"{path} uses sparse rows (row {row}), which this reader does not accept.")
        parts = line.replace(" ", "").replace("\t", "").split(",")
        if len(parts) != expected:
            state = "truncated" if row == len(rows) and len(parts) < expected else "corrupt"
            raise DataError(
                f"{path} is {state}: row {row} has "
                f"{len(parts)} values, expected {expected}."
            )
        labels.append(_label(arff, row, parts[-1], mapping))
        tokens.extend(parts[:-1])
    if not rows:
        raise DataError(f"{path} is truncated: its @data section has no rows.")
    values = _to_numbers(
        arff, tokens, lambda i: f"row {i // steps + 1}, step {i % steps}"
    ).reshape(len(rows), steps)
    lengths = _valid_lengths(arff, values, "value")
    return _Channel(path, values, np.asarray(labels, dtype=np.int64), lengths)


def _paths(
    source: Path,
    x: np.ndarray,
    y: np.ndarray,
    lengths: np.ndarray,
) -> list[np.ndarray]:
    """Cumulative-sum paths of rows with common valid length ``lengths``."""
    result = []
    for row, n in enumerate(lengths):
        if n < 1:
            raise DataError(f"{source} is corrupt: row {row + 1} has no step with both x and y values.")
        result.append(np.cumsum(np.stack((x[row, :n], y[row, :n]), axis=1), axis=0))
    return result


def _samples(
    labels: Sequence[int] | np.ndarray, paths: list[np.ndarray], split: str
) -> list[LetterSample]:
    return [LetterSample(LETTERS[int(k) - 1], p, split) for k, p in zip(labels, paths)]


def _read_dimension_split(folder: Path, split: str) -> list[LetterSample]:
    channels: list[_Channel] = []
    for dim in (1, 2, 3):
        path = folder / _DIMENSION_NAME.format(dim=dim, split=split.upper())
        if dim == 3 and not path.exists():
            continue  # the force channel is optional
        if not path.is_file():
            raise DataError(
                f"{path} is missing; the per-dimension layout "
                "needs Dimension1 (x) and Dimension2 (y)."
            )
        channels.append(_read_dimension_file(path))
    x, y = channels[0], channels[1]
    for other in channels[1:]:
        if len(other.labels) != len(x.labels):
            raise DataError(
                f"{other.path} has {len(other.labels)} rows "
                f"but {x.path.name} has {len(x.labels)}."
            )
        differ = other.labels != x.labels
        if differ.any():
            row = int(np.argmax(differ))
            raise DataError(
                f"{other.path} gives row {row + 1} label {other.labels[row]} but "
                f"{x.path.name} gives it label {x.labels[row]}."
            )
    lengths = np.minimum(x.lengths, y.lengths)
    return _samples(x.labels, _paths(x.path, x.values, y.values, lengths), split)


def read_arff_dimensions(folder: str | os.PathLike[str]) -> CharacterTrajectories:
    """Read the UEA per-dimension ARFF files of a folder.

    Parameters
    ----------
    folder : str or os.PathLike
        Folder holding ``CharacterTrajectoriesDimension1_TRAIN.arff``,
        ``..._TEST.arff`` and the same for Dimension2 (y); the Dimension3
        (force) files are read and checked if present, but not used.

    Returns
    -------
    CharacterTrajectories
        Train samples, then test samples.

    Raises
    ------
    DataError
        If the folder or a needed file is missing, a file is truncated,
        corrupt or of the wrong layout, or the files disagree on the rows.
    """
    folder = _existing_folder(folder)
    samples: list[LetterSample] = []
    for split in _ARFF_SPLITS:
        samples.extend(_read_dimension_split(folder, split))
    return CharacterTrajectories(tuple(samples), str(folder))


# --------------------------------------------------------------------------
# Multivariate (relational) ARFF
# --------------------------------------------------------------------------

_QUOTED_ROW = re.compile(r"""(?:'([^']*)'|"([^"]*)")[ \t]*,[ \t]*([^,\s]+)[ \t]*(?=\r?\n|\Z)""")
_CHANNEL_BREAK = re.compile(r"\\n|\r?\n")
_SKIP = re.compile(r"(?:\s+|%[^\n]*)*")


def _read_multivariate_file(path: Path, split: str) -> list[LetterSample]:
    """Read one UEA multivariate ARFF file (one relational attribute, then the class)."""
    arff = _parse_arff(path)
    attributes = arff.attributes
    kinds = [a.kind for a in attributes]
    if kinds[:1] != ["relational"] or len(attributes) != 2:
        raise DataError(
            f"{path} has the wrong layout: its attributes are {', '.join(kinds) or 'none'}, "
            "expected one relational attribute followed by the class."
        )
    inner = attributes[0].inner
    for number, attribute in enumerate(inner, start=1):
        if attribute.kind != "numeric":
            raise DataError(
                f"{path} has the wrong layout: relational attribute {number} {attribute.name!r} is "
                f"{attribute.kind}, expected a numeric time step."
            )
    if not inner:
        raise DataError(f"{path} has the wrong layout: its relational attribute declares no time steps.")
    mapping = _class_labels(arff, attributes[1])
    steps = len(inner)
    text = arff.data
    pos = _SKIP.match(text, 0).end()
    row = 0
    n_channels = 0
    tokens: list[str] = []
    labels: list[int] = []
    while pos < len(text):
        row += 1
        match = _QUOTED_ROW.match(text, pos)
        if match is None:
            if text[pos] in "'\"" and text.find(text[pos], pos + 1) < 0:
                raise DataError(
                    f"{path} is truncated: row {row} opens "
                    "a quoted value that never closes."
                )
            raise DataError(
                f"{path} is corrupt: row {row} ({text[pos:pos + 30]!r}) is not a quoted set of "
                "channels followed by a class label."
            )
        body = match.group(1) if match.group(1) is not None else match.group(2)
        channels = _CHANNEL_BREAK.split(body.strip())
        if not n_channels:
            n_channels = len(channels)
            if n_channels not in (2, 3):
                raise DataError(
                    f"{path} has the wrong layout: row {row} has {n_channels} channels, "
                    "expected 3 (x velocity, y velocity, force) or 2."
                )
        elif len(channels) != n_channels:
            raise DataError(
                f"{path} is corrupt: row {row} has "
                f"{len(channels)} channels, expected {n_channels}."
            )
        for index, channel in enumerate(channels):
            parts = channel.replace(" ", "").replace("\t", "").split(",")
            if len(parts) != steps:
                raise DataError(
                    f"{path} is corrupt: row {row}, channel {index} has {len(parts)} values, "
                    f"expected {steps}."
                )
            tokens.extend(parts)
        labels.append(_label(arff, row, match.group(3), mapping))
        pos = _SKIP.match(text, match.end()).end()
    if not row:
        raise DataError(f"{path} is truncated: its @data section has no rows.")

    def where(i: int) -> str:
        r, rest = divmod(i, n_channels * steps)
        return f"row {r + 1}, channel {rest // steps}, step {rest % steps}"

    values = _to_numbers(arff, tokens, where).reshape(row, n_channels, steps)
    x, y = values[:, 0, :], values[:, 1, :]
    lengths = np.minimum(_valid_lengths(arff, x, "x value"), _valid_lengths(arff, y, "y value"))
    if n_channels == 3:
        _valid_lengths(arff, values[:, 2, :], "force value")
    return _samples(labels, _paths(path, x, y, lengths), split)


def _split_of(path: Path) -> str:
    stem = path.stem.upper()
    if stem.endswith("_TRAIN"):
        return "train"
    if stem.endswith("_TEST"):
        return "test"
    return "all"


def read_arff_multivariate(location: str | os.PathLike[str]) -> CharacterTrajectories:
    """Read the UEA multivariate ARFF files.

    Each data row of these files is one quoted relational value, whose
    channels (x velocity, y velocity, force) are separated by ``\\n``
    (the two characters or a real line break), then a comma and the class::

        @relation CharacterTrajectories
        @attribute relationalAtt relational
        @attribute t0 numeric
        @attribute t1 numeric
        @end relationalAtt
        @attribute target {1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18,19,20}
        @data
        '0.1,0.2\\n0.3,?\\n1.0,1.0',3

    Parameters
    ----------
    location : str or os.PathLike
        A folder holding ``CharacterTrajectories_TRAIN.arff`` and
        ``CharacterTrajectories_TEST.arff``, or one such file (its split is
        taken from a ``_TRAIN``/``_TEST`` suffix, else ``"all"``).

    Returns
    -------
    CharacterTrajectories

    Raises
    ------
    DataError
        If a file is missing, truncated, corrupt or of the wrong layout.
    """
    location = Path(location).expanduser()
    if location.is_file():
        one_file = _read_multivariate_file(location, _split_of(location))
        return CharacterTrajectories(tuple(one_file), str(location))
    folder = _existing_folder(location)
    samples: list[LetterSample] = []
    for split in _ARFF_SPLITS:
        path = folder / _MULTIVARIATE_NAME.format(split=split.upper())
        if not path.is_file():
            raise DataError(
                f"{path} is missing; the multivariate layout "
                "needs both the TRAIN and the TEST file."
            )
        samples.extend(_read_multivariate_file(path, split))
    return CharacterTrajectories(tuple(samples), str(folder))


# --------------------------------------------------------------------------
# UCI MATLAB file
# --------------------------------------------------------------------------


def _mat_key(path: Path, key: np.ndarray) -> list[str]:
    """Letters of ``consts.key``, stored either as a char array or a cell array of chars."""
    if key.dtype == object:
        entries = ["".join(str(c) for c in np.asarray(cell).ravel()) for cell in key.ravel()]
    elif key.dtype.kind == "U":
        entries = [str(c) for c in key.ravel()]
        if len(entries) == 1:
            entries = list(entries[0])
    else:
        raise DataError(
            f"{path} has the wrong layout: consts.key "
            f"is a {key.dtype} array, expected letters."
        )
    for number, entry in enumerate(entries, start=1):
        if entry not in LETTERS:
            raise DataError(
                f"{path} has the wrong layout: consts.key entry {number} is {entry!r}, "
                f"not one of the letters {_LETTER_LIST}."
            )
    if not entries:
        raise DataError(f"{path} has the wrong layout: consts.key is empty.")
    return entries


_MAT_MEMORY = 128 * 1024 * 1024  # bytes scipy may allocate for a MAT file (the UCI file needs ~15 MB)
_MAT_PROBE = f"""
import sys
from scipy.io import loadmat
try:  # a corrupt size field makes scipy allocate (and fill) an enormous array
    import resource
    with open("/proc/self/statm") as fh:
        limit = int(fh.read().split()[0]) * resource.getpagesize() + {_MAT_MEMORY}
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
except (ImportError, OSError, ValueError):
    pass
try:
    loadmat(sys.argv[1], squeeze_me=False, struct_as_record=True, chars_as_strings=True)
except MemoryError:
    sys.exit(3)
except BaseException:  # errors are reported by the parent; only a crash or a memory flood matters here
    pass
"""


def _scipy_fails_on(path: Path) -> str:
    """How scipy's MATLAB v5 reader fails on `path` ("" if it does not).

    That reader trusts the data types and sizes written in the file: a corrupt
    type indexes past a table and crashes the interpreter, a corrupt size makes
    it allocate gigabytes.  A file other than the published UCI one is therefore
    first read in a child process with a memory limit.
    """
    try:
        with path.open("rb") as stream:
            head = stream.read(128)
        if head[124:126] not in (b"\x00\x01", b"\x01\x00") or _file_sha256(path) == UCI_SHA256:
            return ""  # not v5 (the header check and the v4 reader are plain Python), or the known file
        proc = subprocess.run([sys.executable, "-c", _MAT_PROBE, str(path)], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600)
    except subprocess.TimeoutExpired:
        return "does not finish"
    except (OSError, ValueError, subprocess.SubprocessError):
        return ""  # no child process to try it in: read it here, as before
    if proc.returncode == 3:
        return f"needs more than {_MAT_MEMORY // 2**20} MB of memory"
    return f"crashes (signal {-proc.returncode})" if proc.returncode < 0 else ""


def read_uci_mat(path: str | os.PathLike[str]) -> CharacterTrajectories:
    """Read the UCI file ``mixoutALL_shifted.mat``.

    The file (MATLAB v5) holds ``mixout``, a 1×N cell array of 3×L arrays
    (x velocity, y velocity, force), and the struct ``consts`` whose field
    ``charlabels`` (1×N) gives 1-based indices into ``consts.key`` (the
    letters, as a char array or a cell array).  Leading and trailing
    columns in which every channel is exactly zero are cut off; then the
    path is the cumulative sum of the x and y rows.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mat`` file.

    Returns
    -------
    CharacterTrajectories
        Samples with split ``"all"``.

    Raises
    ------
    DataError
        If the file is missing or unreadable, lacks ``mixout`` or
        ``consts``, or they have the wrong types or shapes.
    """
    from scipy.io import loadmat

    path = Path(path).expanduser()
    if not path.is_file():
        raise DataError(f"{path} does not exist." if not path.exists() else f"{path} is not a file.")
    failure = _scipy_fails_on(path)
    if failure:
        raise DataError(f"{path} is a corrupt MATLAB file: scipy's reader {failure} on it.")
    try:
        mat = loadmat(path, squeeze_me=False, struct_as_record=True, chars_as_strings=True)
    except NotImplementedError:
        raise DataError(
            f"{path} is a MATLAB v7.3 (HDF5) file, which "
            "this reader cannot open; save it as v7."
        ) from None
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError, MatReadError ... on junk
        raise DataError(f"{path} is not a readable MATLAB file ({_reason(exc)}).") from None
    for name in ("mixout", "consts"):
        if name not in mat:
            raise DataError(f"{path} has the wrong layout: it has no variable {name!r}.")
    mixout = mat["mixout"]
    is_cell_row = isinstance(mixout, np.ndarray) and mixout.dtype == object and mixout.ndim == 2
    if not is_cell_row or min(mixout.shape) != 1:
        shape = getattr(mixout, "shape", "?")
        raise DataError(
            f"{path} has the wrong layout: mixout has "
            f"shape {shape}, expected a 1×N cell array."
        )
    cells = mixout.ravel()
    consts = mat["consts"]
    names = getattr(getattr(consts, "dtype", None), "names", None) or ()
    if not isinstance(consts, np.ndarray) or consts.size != 1:
        raise DataError(f"{path} has the wrong layout: consts is not a single struct.")
    for field in ("charlabels", "key"):
        if field not in names:
            raise DataError(f"{path} has the wrong layout: the struct consts has no field {field!r}.")
    record = consts.ravel()[0]
    key = _mat_key(path, np.asarray(record["key"]))
    raw_labels = np.asarray(record["charlabels"])
    if raw_labels.dtype.kind not in "iuf" or raw_labels.size != cells.size:
        raise DataError(
            f"{path} has the wrong layout: consts.charlabels has {raw_labels.size} {raw_labels.dtype} "
            f"values, expected {cells.size} numbers (one per mixout cell)."
        )
    labels = raw_labels.ravel().astype(np.float64)
    bad = (labels != np.round(labels)) | (labels < 1) | (labels > len(key))
    if bad.any():
        index = int(np.argmax(bad))
        raise DataError(
            f"{path} is corrupt: consts.charlabels({index + 1}) is {labels[index]:g}, "
            f"expected an index 1..{len(key)} into consts.key."
        )
    samples: list[LetterSample] = []
    for index, cell in enumerate(cells):
        data = np.asarray(cell)
        numeric = data.dtype.kind in "iuf"
        if not numeric or data.ndim != 2 or data.shape[0] not in (2, 3) or data.shape[1] < 1:
            raise DataError(
                f"{path} has the wrong layout: mixout{{{index + 1}}} is a {data.dtype} array of shape "
                f"{data.shape}, expected 3×L numbers (x velocity, y velocity, force)."
            )
        data = data.astype(np.float64)
        if not np.all(np.isfinite(data)):
            raise DataError(f"{path} is corrupt: mixout{{{index + 1}}} has non-finite values.")
        used = np.flatnonzero(np.any(data != 0.0, axis=0))
        if used.size == 0:
            raise DataError(f"{path} is corrupt: mixout{{{index + 1}}} is all zeros.")
        steps = data[:2, used[0] : used[-1] + 1].T
        samples.append(LetterSample(key[int(labels[index]) - 1], np.cumsum(steps, axis=0), "all"))
    return CharacterTrajectories(tuple(samples), str(path))


# --------------------------------------------------------------------------
# Locating and loading
# --------------------------------------------------------------------------


def _reason(exc: BaseException) -> str:
    """A short, single-clause description of an exception."""
    if isinstance(exc, urllib.error.URLError) and not isinstance(exc, urllib.error.HTTPError):
        exc_reason = exc.reason
        if isinstance(exc_reason, OSError) and exc_reason.strerror:
            text = exc_reason.strerror
        else:
            text = str(exc_reason)
    elif isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    text = " ".join(text.split())
    return text.rstrip(".")


def _existing_folder(folder: str | os.PathLike[str]) -> Path:
    folder = Path(folder).expanduser()
    if not folder.exists():
        raise DataError(f"the data folder {folder} does not exist.")
    if not folder.is_dir():
        raise DataError(f"{folder} is a file, not a data folder.")
    return folder


def cache_folder() -> Path:
    """The user cache folder of fep-bullet.

    Returns
    -------
    pathlib.Path
        ``$XDG_CACHE_HOME/fep-bullet`` if ``XDG_CACHE_HOME`` is an absolute
        path, else ``~/.cache/fep-bullet``.  It may not exist.
    """
    base = os.environ.get("XDG_CACHE_HOME", "")
    root = Path(base) if base and os.path.isabs(base) else Path.home() / ".cache"
    return root / "fep-bullet"


def data_location(data: str | os.PathLike[str] | None = None) -> tuple[Path, str]:
    """Where :func:`load` looks, and why.

    Parameters
    ----------
    data : str, os.PathLike or None
        An explicit folder or file; ``None`` falls back to the environment
        variable :data:`DATA_ENV_VAR`, then to :func:`cache_folder`.

    Returns
    -------
    location : pathlib.Path
        The folder or file (not checked).
    origin : str
        A few words saying where the location came from.
    """
    if data is not None:
        return Path(data).expanduser(), "the given location"
    env = os.environ.get(DATA_ENV_VAR, "")
    if env:
        return Path(env).expanduser(), f"from {DATA_ENV_VAR}"
    return cache_folder(), f"the user cache folder; {DATA_ENV_VAR} is not set"


def _folder_layout(folder: Path) -> str | None:
    def has(name: str) -> bool:
        return (folder / name).is_file()

    if any(has(_DIMENSION_NAME.format(dim=d, split=s)) for d in (1, 2) for s in ("TRAIN", "TEST")):
        return "dimensions"
    if any(has(_MULTIVARIATE_NAME.format(split=s)) for s in ("TRAIN", "TEST")):
        return "multivariate"
    if has(MAT_FILENAME):
        return "mat"
    return None


def _header_is_relational(path: Path) -> bool:
    """Whether an ARFF file declares a relational attribute (reads only the header lines)."""
    try:
        with path.open("rb") as stream:
            for raw in stream:
                words = raw.decode("utf-8", "replace").strip().lower().split()
                if words[:1] == ["@data"]:
                    return False
                if len(words) >= 3 and words[0] == "@attribute" and words[-1] == "relational":
                    return True
    except OSError as exc:
        raise DataError(f"cannot read {path} ({_reason(exc)}).") from None
    return False


def load(data: str | os.PathLike[str] | None = None) -> CharacterTrajectories:
    """Load the Character Trajectories letters from wherever they are.

    The location is `data` if given, else the environment variable
    ``FEP_BULLET_DATA``, else the user cache folder (see
    :func:`cache_folder`).  A folder may hold, in order of preference, the
    UEA per-dimension ARFF files, the UEA multivariate ARFF files, or
    ``mixoutALL_shifted.mat``.  A file may be a ``.mat`` file, a
    multivariate ``.arff`` file, or one per-dimension ``.arff`` file (then
    the Dimension1 and Dimension2 files of its split are read from its
    folder).

    Parameters
    ----------
    data : str, os.PathLike or None
        Folder or file; ``None`` for the default search.

    Returns
    -------
    CharacterTrajectories

    Raises
    ------
    DataError
        If nothing is found (the message says where it looked and that
        ``fep-bullet data download`` fetches the data) or a file is bad.
    """
    location, origin = data_location(data)
    if not os.path.exists(location):  # False, not OSError, for a name too long for the file system
        raise DataError(
            f"no Character Trajectories data at {location} ({origin}); run `fep-bullet data download` "
            f"to fetch it, or set {DATA_ENV_VAR} to the folder or file that holds it."
        )
    if location.is_dir():
        layout = _folder_layout(location)
        if layout == "dimensions":
            return read_arff_dimensions(location)
        if layout == "multivariate":
            return read_arff_multivariate(location)
        if layout == "mat":
            return read_uci_mat(location / MAT_FILENAME)
        raise DataError(
            f"{location} ({origin}) holds no Character Trajectories files "
            "(CharacterTrajectoriesDimension{1,2,3}_{TRAIN,TEST}.arff, "
            "CharacterTrajectories_{TRAIN,TEST}.arff "
            f"or {MAT_FILENAME}); run `fep-bullet data download` to fetch {MAT_FILENAME} into it."
        )
    suffix = location.suffix.lower()
    if suffix == ".mat":
        return read_uci_mat(location)
    if suffix == ".arff":
        if _header_is_relational(location):
            return read_arff_multivariate(location)
        match = _DIMENSION_RE.fullmatch(location.name)
        if match is None:
            raise DataError(
                f"{location} is neither a multivariate ARFF file (no relational attribute) nor named "
                "like a per-dimension file CharacterTrajectoriesDimension<k>_<TRAIN|TEST>.arff."
            )
        split = match.group(2).lower()
        samples = _read_dimension_split(location.parent, split)
        return CharacterTrajectories(tuple(samples), str(location.parent))
    raise DataError(f"{location} is neither a .mat nor an .arff file, nor a folder.")


# --------------------------------------------------------------------------
# Download
# --------------------------------------------------------------------------


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        for chunk in iter(lambda: stream.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _url_file_name(url: str) -> str:
    name = Path(urllib.parse.unquote(urllib.parse.urlsplit(url).path)).name
    return name or MAT_FILENAME


def _stream(url: str, out: BinaryIO, name: str, progress: bool, timeout: float) -> str:
    """Copy `url` into the open binary file `out`; return the sha256 hex digest."""
    from tqdm import tqdm

    try:
        response = urllib.request.urlopen(url, timeout=timeout)
    except urllib.error.HTTPError as exc:
        raise DataError(
            f"could not download {url}: the server "
            f"answered HTTP {exc.code} {exc.reason}."
        ) from None
    except (urllib.error.URLError, http.client.HTTPException, OSError, ValueError) as exc:
        raise DataError(f"could not download {url} ({_reason(exc)}).") from None
    digest = hashlib.sha256()
    received = 0
    with response:
        header = response.headers.get("Content-Length") if response.headers else None
        total = int(header) if header and header.strip().isdigit() else None
        isatty = getattr(sys.stdout, "isatty", None)
        disable = not progress or isatty is None or not isatty()
        bar_options = {"unit": "B", "unit_scale": True, "unit_divisor": 1024, "desc": name}
        with tqdm(total=total, disable=disable, **bar_options) as bar:
            while True:
                try:
                    chunk = response.read(_CHUNK)
                except (OSError, http.client.HTTPException) as exc:
                    raise DataError(
                        f"the download of {url} broke off after {received} bytes ({_reason(exc)})."
                    ) from None
                if not chunk:
                    break
                try:
                    out.write(chunk)
                except OSError as exc:
                    raise DataError(
                        f"cannot write the download of {url} "
                        f"to {out.name} ({_reason(exc)})."
                    ) from None
                digest.update(chunk)
                received += len(chunk)
                bar.update(len(chunk))
    if total is not None and received != total:
        raise DataError(f"the download of {url} stopped after {received} of {total} bytes.")
    return digest.hexdigest()


def download(
    dest_folder: str | os.PathLike[str] | None = None,
    url: str = UCI_URL,
    sha256: str | None = UCI_SHA256,
    progress: bool = True,
    *,
    timeout: float = 60.0,
) -> Path:
    """Download the UCI file and check its sha256.

    The file is streamed into a hidden temporary file in `dest_folder`
    while its sha256 is computed; only if it matches is the temporary file
    renamed into place (atomically, with :func:`os.replace`).  On any
    failure the temporary file is deleted, so nothing partial is left.  If
    the file is already there with the right sha256 it is not fetched
    again.

    Parameters
    ----------
    dest_folder : str, os.PathLike or None
        Target folder, created if needed; ``None`` means the folder named by
        ``FEP_BULLET_DATA`` or else :func:`cache_folder`, which is where
        :func:`load` looks.
    url : str
        Any URL :func:`urllib.request.urlopen` handles (``https``,
        ``http``, ``file``).  The file keeps the last part of its path as
        its name.
    sha256 : str or None
        Expected hex digest; ``None`` skips the check.
    progress : bool
        Show a tqdm progress bar (only when stdout is a terminal).
    timeout : float
        Seconds to wait for the connection and for each read.

    Returns
    -------
    pathlib.Path
        The downloaded file.

    Raises
    ------
    ChecksumError
        If the downloaded bytes do not have the expected sha256.
    DataError
        If the network or the folder fails.
    """
    folder = Path(dest_folder).expanduser() if dest_folder is not None else data_location()[0]
    if folder.exists() and not folder.is_dir():
        raise DataError(f"cannot download into {folder}: it is a file, not a folder.")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f"cannot create the data folder {folder} ({_reason(exc)}).") from None
    name = _url_file_name(url)
    target = folder / name
    expected = sha256.strip().lower() if sha256 else None
    if expected and target.is_file() and _file_sha256(target) == expected:
        return target
    try:
        handle, temp_name = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=folder)
    except OSError as exc:
        raise DataError(f"cannot write into the data folder {folder} ({_reason(exc)}).") from None
    temp = Path(temp_name)
    done = False
    try:
        with os.fdopen(handle, "wb") as out:
            digest = _stream(url, out, name, progress, timeout)
            try:
                out.flush()
                os.fsync(out.fileno())
            except OSError as exc:
                raise DataError(f"cannot write the download to {temp} ({_reason(exc)}).") from None
        if expected and digest != expected:
            raise ChecksumError(
                f"{target} was not saved because the file from {url} has sha256 {digest}, "
                f"expected {expected}."
            )
        try:
            os.replace(temp, target)
        except OSError as exc:
            raise DataError(f"cannot move the download into {target} ({_reason(exc)}).") from None
        done = True
    finally:
        if not done:
            temp.unlink(missing_ok=True)
    return target
