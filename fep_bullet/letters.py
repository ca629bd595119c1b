"""Letters of the UCI Character Trajectories data set, as pen paths, read with :mod:`scipy.io`.

2858 single-stroke lowercase letters written on a tablet at 200 Hz ("Character Trajectories", Ben H.
Williams, UCI Machine Learning Repository, DOI 10.24432/C58G7V, CC BY 4.0): x velocity, y velocity and pen
force per step of 0.005 s.  Label *k* (1-based) is ``LETTERS[k - 1]``.  Four packagings are read: UEA's
per-dimension ARFF files (:func:`read_arff_dimensions`; the force file is optional and only checked), UEA's
multivariate ARFF files (:func:`read_arff_multivariate`), UCI's ``mixoutALL_shifted.mat``
(:func:`read_uci_mat`, split ``"all"``) and the compact file that :func:`pack` makes from the per-dimension
files (:func:`read_packed`).  One such file is installed with the package (:func:`bundled_file`, credited in
``fep_bullet/data/README.md``): :func:`load` reads it unless told otherwise (:func:`data_location`).

A path is the cumulative sum of the (x, y) velocity steps, float64 ``(T, 2)`` in the data set's
normalised units: the pen is at ``(0, 0)`` before the first step, which is not stored.  UEA pads
series with ``?`` (NaN) at the end, and a sample lasts while both x and y are numbers (39 UEA
samples have channels of unequal lengths); UCI pads with zero columns at both ends, cut off here.
Every problem with a file raises DataError (ChecksumError for a download), one sentence naming it.
"""

from __future__ import annotations

import hashlib
import http.client
import io
import os
import re
import shutil
import subprocess
import sys
import tempfile
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.lib.recfunctions import structured_to_unstructured
from tqdm import tqdm

from fep_bullet.errors import ChecksumError, DataError, InputError

__all__ = ["LETTERS", "SPLITS", "UCI_URL", "UCI_SHA256", "DATA_ENV_VAR", "MAT_FILENAME", "MAX_BYTES",
           "LetterSample", "CharacterTrajectories", "check_letter", "read_arff_dimensions", "read_arff_multivariate",
           "read_uci_mat", "PACKED_NAME", "PACKED_SHA256", "PACKED_ATTRIBUTION", "bundled_file", "pack",
           "read_packed", "cache_folder", "data_location", "load", "download"]

LETTERS: tuple[str, ...] = tuple("abcdeghlmnopqrsuvwyz")  # the order of UCI's consts.key
SPLITS: tuple[str, ...] = ("train", "test", "all")
UCI_URL = "https://archive.ics.uci.edu/ml/machine-learning-databases/character-trajectories/mixoutALL_shifted.mat"
UCI_SHA256 = "00ab9af03f74167b5ddee9d5f3e7ed3da8df0bc49d2e9c4078c51857fdc13ebe"  # published with the file
DATA_ENV_VAR = "FEP_BULLET_DATA"
MAT_FILENAME = "mixoutALL_shifted.mat"
PACKED_NAME = "character_trajectories.npz"
#: sha256 of bundled_file(), as `fep-bullet data pack` printed it; checked each time the file is read.
PACKED_SHA256 = "55ae0ed8669250fcf0b8c9656e6f9bdec7e44c9ee91483f325c7c171b7a37297"
MAX_BYTES = 64 * 2**20  # larger data files are refused unread (the real ones have under 2 MB)

_DIMENSION_NAME = "CharacterTrajectoriesDimension{dim}_{split}.arff"
_MULTIVARIATE_NAME = "CharacterTrajectories_{split}.arff"
_DIMENSION_RE = re.compile(r"CharacterTrajectoriesDimension([123])_(TRAIN|TEST)\.arff")
_RELATIONAL_RE = re.compile(r"^\s*@attribute\s.*\srelational\s*$", re.IGNORECASE | re.MULTILINE)
_LABELS = {str(k): k for k in range(1, len(LETTERS) + 1)}


def _check(condition: object, message: str) -> None:
    if not condition:
        raise DataError(message)


def check_letter(letter: str) -> None:
    """DataError unless ``letter`` is one of :data:`LETTERS`, the message listing them."""
    _check(letter in LETTERS, f"unknown letter {letter!r}; the data set has: {' '.join(LETTERS)}.")


@dataclass(frozen=True, eq=False)
class LetterSample:
    """One letter: `letter` in LETTERS (else DataError), `path` a finite ``(T, 2)`` array with T >= 1,
    stored read-only in float64, and `split` in SPLITS (else InputError)."""

    letter: str
    path: np.ndarray
    split: str

    def __post_init__(self) -> None:
        check_letter(self.letter)
        path = np.array(self.path, dtype=np.float64)
        if self.split not in SPLITS:
            raise InputError(f"split {self.split!r} is not one of: {' '.join(SPLITS)}.")
        if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1:
            raise InputError(f"a letter path must have shape (T, 2) with T >= 1, not {path.shape}.")
        if not np.all(np.isfinite(path)):
            raise InputError(f"the path of a letter {self.letter!r} has non-finite values.")
        path.setflags(write=False)
        object.__setattr__(self, "path", path)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LetterSample):
            return NotImplemented
        return (self.letter, self.split) == (other.letter, other.split) and np.array_equal(self.path, other.path)

    def __hash__(self) -> int:
        return hash((self.letter, self.split, self.path.shape, self.path.tobytes()))

    def __len__(self) -> int:
        return int(self.path.shape[0])


@dataclass(frozen=True)
class CharacterTrajectories:
    """Samples (train before test; any iterable, kept as a tuple) and the folder or file they were read from."""

    samples: tuple[LetterSample, ...]
    source: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "samples", tuple(self.samples))

    def __len__(self) -> int:
        return len(self.samples)

    def __iter__(self) -> Iterator[LetterSample]:
        return iter(self.samples)

    def letters(self) -> tuple[str, ...]:
        """Letters with at least one sample, in LETTERS order."""
        return tuple(letter for letter in LETTERS if any(s.letter == letter for s in self.samples))

    def by_letter(self, letter: str) -> list[np.ndarray]:
        """Paths of one letter's samples in data-set order (maybe none); DataError if not in LETTERS."""
        check_letter(letter)
        return [s.path for s in self.samples if s.letter == letter]

    def splits(self) -> tuple[str, ...]:
        """Split names present, in SPLITS order."""
        return tuple(name for name in SPLITS if any(s.split == name for s in self.samples))

    def split(self, name: str) -> CharacterTrajectories:
        """The samples of split `name`; DataError if none carries it."""
        chosen = tuple(s for s in self.samples if s.split == name)
        _check(chosen, f"the data from {self.source} has no split {name!r}; "
                       f"it has: {' '.join(self.splits()) or 'no samples'}.")
        return CharacterTrajectories(chosen, self.source)

    def counts(self) -> dict[str, int]:
        """Samples per letter, for all 20 LETTERS in order."""
        return {letter: sum(s.letter == letter for s in self.samples) for letter in LETTERS}

    def digest(self) -> str:
        """sha256 of every sample's letter, split and path (float64 bits), in order: two packagings of the
        data set that give the same paths give the same digest."""
        h = hashlib.sha256()
        for s in self.samples:
            h.update(f"{s.letter} {s.split} {len(s)};".encode())
            h.update(np.ascontiguousarray(s.path, dtype="<f8").tobytes())
        return h.hexdigest()


def _reason(exc: BaseException) -> str:
    """A short single-line description of an exception."""
    if isinstance(exc, urllib.error.URLError) and not isinstance(exc, urllib.error.HTTPError):
        exc = exc.reason if isinstance(exc.reason, BaseException) else Exception(exc.reason)
    text = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc) or type(exc).__name__
    return " ".join(text.split())[:200].rstrip(".")


def _read_bytes(path: Path) -> bytes:
    """The bytes of a data file, refused unread when larger than MAX_BYTES."""
    try:
        _check(not path.is_dir(), f"{path} is a folder, not a file.")
        size = path.stat().st_size
        _check(size <= MAX_BYTES, f"{path} has {size} bytes, more than the {MAX_BYTES} a data file may have.")
        return path.read_bytes()
    except FileNotFoundError:
        raise DataError(f"{path} does not exist.") from None
    except OSError as exc:
        raise DataError(f"cannot read {path} ({_reason(exc)}).") from None


def _folder(folder: str | os.PathLike[str]) -> Path:
    folder = Path(folder).expanduser()
    _check(folder.exists(), f"the data folder {folder} does not exist.")
    _check(folder.is_dir(), f"{folder} is a file, not a data folder.")
    return folder


def _loadarff(path: Path, kind: str, meaning: str, count: int = 0) -> tuple[list[np.ndarray], np.ndarray]:
    """Read an ARFF file with scipy, check it holds `count` (0: one or more) attributes of type `kind`
    then the nominal class, and return their columns and the labels, ``(n,)`` ints 1..20."""
    from scipy.io import arff  # imported here: scipy.io takes about 0.5 s, paid only by commands that read data

    raw = _read_bytes(path)
    try:
        data, meta = arff.loadarff(io.StringIO(raw.decode("utf-8")))
    except UnicodeDecodeError as exc:
        raise DataError(f"{path} is corrupt: byte 0x{raw[exc.start]:02x} at offset {exc.start} is not text.") \
            from None
    except StopIteration:
        raise DataError(f"{path} is truncated: it has no @data line.") from None
    except IndexError:  # scipy indexes past the values of a short row
        raise DataError(f"{path} is corrupt: a data row has fewer values than its header declares.") from None
    except Exception as exc:  # scipy raises ValueError, ParseArffError, NotImplementedError ... on damaged text
        raise DataError(f"{path} is not a readable ARFF file ({_reason(exc)}).") from None
    names, types = meta.names(), meta.types()
    layout = [kind] * (count or max(len(names) - 1, 1)) + ["nominal"]
    for number, (name, have, want) in enumerate(zip(names, types, layout), start=1):
        expected = meaning if want == kind else f"the nominal class {{1,...,{len(LETTERS)}}}"
        _check(have == want, f"{path} has the wrong layout: attribute {number} {name!r} is {have}, "
                             f"expected {expected}.")
    _check(len(names) == len(layout), f"{path} has the wrong layout: it has {len(names)} attributes, "
                                      f"expected {meaning}.")
    for value in meta[names[-1]][1]:
        _check(value in _LABELS, f"{path} has the wrong layout: class value {value!r} of attribute {names[-1]!r} "
                                 f"is not a label 1..{len(LETTERS)}.")
    _check(len(data), f"{path} is truncated: its @data section has no rows.")
    labels = [value.decode("utf-8", "replace") for value in data[names[-1]]]
    for row, label in enumerate(labels, start=1):
        _check(label in _LABELS, f"{path} is corrupt: row {row} has label {label!r}, "
                                 f"expected one of 1..{len(LETTERS)}.")
    return [data[name] for name in names[:-1]], np.array([_LABELS[label] for label in labels])


def _lengths(path: Path, values: np.ndarray, what: str) -> np.ndarray:
    """Valid steps per row of a NaN-padded ``(n, T)`` array; DataError for inf or a gap before a number."""
    if np.isinf(values).any():
        row, step = np.argwhere(np.isinf(values))[0]
        raise DataError(f"{path} is corrupt: row {row + 1}, step {step} is {values[row, step]}, "
                        f"which is not a finite {what}.")
    isnan = np.isnan(values)
    lengths = np.where(isnan.any(axis=1), isnan.argmax(axis=1), values.shape[1])
    gaps = np.flatnonzero(isnan.sum(axis=1) != values.shape[1] - lengths)
    if len(gaps):
        raise DataError(f"{path} is corrupt: row {gaps[0] + 1} has a missing {what} at step {lengths[gaps[0]]} "
                        "followed by numbers, but padding may only come at the end.")
    return lengths


def _sample(path: Path, row: int, steps: np.ndarray, letter: str, split: str) -> LetterSample:
    """The sample whose path is the cumulative sum of the ``(T, 2)`` velocity `steps` of row `row`."""
    _check(len(steps), f"{path} is corrupt: row {row + 1} has no step with both x and y values.")
    pen = np.cumsum(steps, axis=0)
    _check(np.all(np.isfinite(pen)), f"{path} is corrupt: the path of row {row + 1} overflows.")
    return LetterSample(letter, pen, split)


def _samples(path: Path, x: np.ndarray, y: np.ndarray, lengths: np.ndarray, labels: np.ndarray, split: str):
    return [_sample(path, row, np.stack((x[row, :n], y[row, :n]), axis=1), LETTERS[label - 1], split)
            for row, (n, label) in enumerate(zip(lengths, labels))]


def _read_dimension_file(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One per-dimension UEA file: NaN-padded values ``(n, T)``, labels ``(n,)``, valid lengths ``(n,)``."""
    columns, labels = _loadarff(path, "numeric", "a numeric time step")
    values = np.stack(columns, axis=1)
    return values, labels, _lengths(path, values, "value")


def _dimension_steps(folder: Path, split: str) -> tuple[Path, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One split of the per-dimension files: the x file's path, x and y (NaN-padded ``(n, T)``), the steps
    of each row where both are numbers ``(n,)`` and the labels ``(n,)``."""
    files = []
    for dim in (1, 2, 3):
        path = folder / _DIMENSION_NAME.format(dim=dim, split=split.upper())
        if dim < 3 or path.exists():  # the force is optional
            _check(path.is_file(), f"{path} is missing; the per-dimension layout needs Dimension1 (x) "
                                   "and Dimension2 (y).")
            files.append((path, *_read_dimension_file(path)))
    (xpath, x, labels, xlen), (_, y, _, ylen) = files[:2]
    for path, _, other, _ in files[1:]:
        _check(len(other) == len(labels), f"{path} has {len(other)} rows but {xpath.name} has {len(labels)}.")
        row = int(np.argmax(other != labels))
        _check(other[row] == labels[row], f"{path} gives row {row + 1} label {other[row]} but {xpath.name} "
                                          f"gives it label {labels[row]}.")
    return xpath, x, y, np.minimum(xlen, ylen), labels


def _read_dimension_split(folder: Path, split: str) -> list[LetterSample]:
    xpath, x, y, lengths, labels = _dimension_steps(folder, split)
    return _samples(xpath, x, y, lengths, labels, split)


def read_arff_dimensions(folder: str | os.PathLike[str]) -> CharacterTrajectories:
    """Read UEA's per-dimension ARFF files of `folder`, train then test."""
    folder = _folder(folder)
    samples = [s for split in ("train", "test") for s in _read_dimension_split(folder, split)]
    return CharacterTrajectories(samples, str(folder))


def _read_multivariate_file(path: Path, split: str) -> list[LetterSample]:
    (series,), labels = _loadarff(path, "relational", "one relational attribute followed by the class", 1)
    channels = sorted({len(value) for value in series})
    _check(channels in ([2], [3]), f"{path} has the wrong layout: its rows have {channels} channels, "
                                   "expected 3 (x velocity, y velocity, force) or 2 in every row.")
    kinds = {field[0].kind for field in (series[0].dtype.fields or {}).values()}
    _check(kinds == {"f"}, f"{path} has the wrong layout: its relational attribute holds other than numeric steps.")
    values = np.stack([structured_to_unstructured(value) for value in series])  # (n, channels, T)
    whats = ("x value", "y value", "force value")[:channels[0]]
    x, y, *_ = (_lengths(path, values[:, c], what) for c, what in enumerate(whats))
    return _samples(path, values[:, 0], values[:, 1], np.minimum(x, y), labels, split)


def read_arff_multivariate(location: str | os.PathLike[str]) -> CharacterTrajectories:
    """Read UEA's multivariate ARFF files: a folder holding ``CharacterTrajectories_{TRAIN,TEST}.arff``,
    or one such file (split from a ``_TRAIN``/``_TEST`` suffix, else "all").  A data row is a quoted
    relational value of channels x, y, force separated by the two characters ``\\n``, then the class::

        @attribute relationalAtt relational
        @attribute t0 numeric
        @attribute t1 numeric
        @end relationalAtt
        @attribute target {1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18,19,20}
        @data
        '0.1,0.2\\n0.3,?\\n1.0,1.0',3
    """
    location = Path(location).expanduser()
    if location.is_file():
        stem = location.stem.upper()
        split = "train" if stem.endswith("_TRAIN") else "test" if stem.endswith("_TEST") else "all"
        return CharacterTrajectories(_read_multivariate_file(location, split), str(location))
    folder, samples = _folder(location), []
    for split in ("train", "test"):
        path = folder / _MULTIVARIATE_NAME.format(split=split.upper())
        _check(path.is_file(), f"{path} is missing; the multivariate layout needs the TRAIN and the TEST file.")
        samples += _read_multivariate_file(path, split)
    return CharacterTrajectories(samples, str(folder))


_MAT_MEMORY = 128 * 2**20  # bytes scipy may allocate for a MAT file (UCI's needs about 15 MB)
_MAT_PROBE = f"""import io, os, resource, sys
from scipy.io import loadmat
raw = sys.stdin.buffer.read()
with open("/proc/self/statm") as fh:
    limit = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE") + {_MAT_MEMORY}
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
try:
    loadmat(io.BytesIO(raw))
except MemoryError:
    sys.exit(3)
except Exception:
    pass"""


def _scipy_fails_on(raw: bytes) -> str:
    """How scipy's MATLAB v5 reader fails on the file `raw` ("" if it does not).  It trusts the types
    and sizes in the file: one damaged type byte crashes the interpreter, a damaged size fills
    gigabytes.  So a v5 file other than UCI's (by sha256) is first read by a child under a memory limit."""
    if raw[124:126] not in (b"\x00\x01", b"\x01\x00") or hashlib.sha256(raw).hexdigest() == UCI_SHA256:
        return ""
    try:
        code = subprocess.run([sys.executable, "-c", _MAT_PROBE], input=raw, capture_output=True,
                              timeout=600).returncode
    except subprocess.TimeoutExpired:
        return "does not finish"
    except (OSError, subprocess.SubprocessError):
        return ""  # no child process to try it in: read it here
    if code == 3:
        return f"needs more than {_MAT_MEMORY >> 20} MB of memory"
    return f"crashes (signal {-code})" if code < 0 else ""


def read_uci_mat(path: str | os.PathLike[str]) -> CharacterTrajectories:
    """Read UCI's ``mixoutALL_shifted.mat``: ``mixout``, a 1×N cell array of 3×L arrays (x velocity,
    y velocity, force), and ``consts.charlabels`` (1×N), 1-based indices into ``consts.key`` (a char
    or cell array of letters).  Columns all zero are cut off both ends of each series."""
    from scipy.io import loadmat  # imported here, as in _loadarff

    path = Path(path).expanduser()
    raw, layout = _read_bytes(path), f"{path} has the wrong layout:"
    failure = _scipy_fails_on(raw)
    _check(not failure, f"{path} is a corrupt MATLAB file: scipy's reader {failure} on it.")
    try:
        mat = loadmat(io.BytesIO(raw))
    except NotImplementedError:
        raise DataError(f"{path} is a MATLAB v7.3 (HDF5) file, which this reader cannot open; "
                        "save it as v7.") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError, MatReadError ... on junk
        raise DataError(f"{path} is not a readable MATLAB file ({_reason(exc)}).") from None
    for name in ("mixout", "consts"):
        _check(name in mat, f"{layout} it has no variable {name!r}.")
    mixout, consts = mat["mixout"], mat["consts"]
    _check(isinstance(mixout, np.ndarray) and mixout.dtype == object and mixout.ndim == 2 and min(mixout.shape) == 1,
           f"{layout} mixout has shape {getattr(mixout, 'shape', '?')}, expected a 1×N cell array.")
    _check(isinstance(consts, np.ndarray) and consts.size == 1, f"{layout} consts is not a single struct.")
    for field in ("charlabels", "key"):
        _check(field in (consts.dtype.names or ()), f"{layout} the struct consts has no field {field!r}.")
    cells, key, labels = (np.asarray(a) for a in (mixout.ravel(), consts.flat[0]["key"], consts.flat[0]["charlabels"]))
    _check(key.dtype.kind in "OU", f"{layout} consts.key is a {key.dtype} array, expected letters.")
    if key.dtype == object:
        key = ["".join(map(str, np.ravel(cell))) for cell in key.flat]
    else:  # a char array: one string of all the letters, or one letter per entry
        key = list(str(key.flat[0])) if key.size == 1 else [str(c) for c in key.flat]
    for number, entry in enumerate(key, start=1):
        _check(entry in LETTERS, f"{layout} consts.key entry {number} is {entry!r}, "
                                 f"not one of the letters {' '.join(LETTERS)}.")
    _check(labels.dtype.kind in "iuf" and labels.size == cells.size, f"{layout} consts.charlabels has {labels.size} "
           f"{labels.dtype} values, expected {cells.size} numbers (one per mixout cell).")
    labels = labels.ravel().astype(np.float64)
    bad = np.flatnonzero(~np.isin(labels, np.arange(1, len(key) + 1)))
    if len(bad):
        raise DataError(f"{path} is corrupt: consts.charlabels({bad[0] + 1}) is {labels[bad[0]]:g}, "
                        f"expected an index 1..{len(key)} into consts.key.")
    samples = []
    for index, cell in enumerate(cells):
        data, name = np.asarray(cell), f"mixout{{{index + 1}}}"
        _check(data.dtype.kind in "iuf" and data.ndim == 2 and data.shape[0] in (2, 3) and data.shape[1] >= 1,
               f"{layout} {name} is a {data.dtype} array of shape {data.shape}, expected 3×L numbers "
               "(x velocity, y velocity, force).")
        data = data.astype(np.float64)
        _check(np.all(np.isfinite(data)), f"{path} is corrupt: {name} has non-finite values.")
        used = np.flatnonzero(np.any(data != 0.0, axis=0))
        _check(used.size, f"{path} is corrupt: {name} is all zeros.")
        samples.append(_sample(path, index, data[:2, used[0]:used[-1] + 1].T, key[int(labels[index]) - 1], "all"))
    return CharacterTrajectories(samples, str(path))


_PACK_FORMAT = 1
_PACK_SCALE = 10**6  # the UEA files give every step with at most 6 decimals: step = integer / 10**6, exactly
_PACK_ORDER = 6  # differences of the integers, sample by sample: the steps are smooth, the residuals small
_PACK_MEMBERS = {"format": "i", "scale": "i", "order": "i", "labels": "u", "splits": "u", "lengths": "u",
                 "residuals": "u", "attribution": "U"}
PACKED_ATTRIBUTION = (
    "Character Trajectories, by Ben H. Williams, from the UCI Machine Learning Repository "
    "(https://doi.org/10.24432/C58G7V), licensed under CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/); "
    "repackaged by the UEA multivariate time series classification archive (Bagnall et al. 2018, arXiv:1811.00075, "
    "per-dimension ARFF files). Changed by fep-bullet: the pen force channel is left out, and the x and y velocity "
    "steps of all 2858 samples, with their labels and UEA's train/test split, are stored as integers in "
    "millionths, unchanged in value.")


def bundled_file() -> Path:
    """The copy of the data set installed with the package (``fep_bullet/data/``, see its README.md)."""
    return Path(__file__).resolve().parent / "data" / PACKED_NAME


def _differences(values: np.ndarray, lengths: np.ndarray, order: int) -> np.ndarray:
    """``order`` times the first difference along the last axis, each of the segments of `lengths` on
    its own (a segment's first value is kept): integers in, integers out."""
    out = values.astype(np.int64)
    first = np.cumsum(lengths) - lengths
    for _ in range(order):
        previous = np.concatenate((np.zeros_like(out[..., :1]), out[..., :-1]), axis=-1)
        previous[..., first] = 0
        out = out - previous
    return out


def _undo_differences(residuals: np.ndarray, lengths: np.ndarray, order: int) -> np.ndarray:
    """The inverse of :func:`_differences`: ``order`` cumulative sums, restarted at each segment."""
    out = residuals.astype(np.int64)
    first = np.cumsum(lengths) - lengths
    for _ in range(order):
        total = np.cumsum(out, axis=-1)
        before = np.where(first > 0, total[..., first - 1], 0)
        out = total - np.repeat(before, lengths, axis=-1)
    return out


def pack(folder: str | os.PathLike[str], out: str | os.PathLike[str]) -> str:
    """Write the x and y steps, labels and splits of UEA's per-dimension ARFF files in `folder` to `out`
    (the layout of :func:`read_packed`, the bundled copy's), atomically, and return its sha256.  Each step
    must be an integer number of millionths (DataError naming the first that is not); the file is read
    back and must give the paths of :func:`read_arff_dimensions`, bit for bit."""
    from . import io as fio

    folder = _folder(folder)
    ints, lengths, labels, splits = [], [], [], []
    for code, split in enumerate(("train", "test")):
        xpath, x, y, n, rows = _dimension_steps(folder, split)
        for row, k in enumerate(n):
            steps = np.stack((x[row, :k], y[row, :k]))
            scaled = np.round(steps * _PACK_SCALE)
            bad = np.argwhere(scaled / _PACK_SCALE != steps)
            if len(bad):
                axis, step = bad[0]
                raise DataError(f"{folder}: the {'xy'[axis]} step {step} of {split} row {row + 1} is "
                                f"{float(steps[axis, step])!r}, not a whole number of millionths, so it cannot be "
                                "packed exactly.")
            ints.append(scaled.astype(np.int64))
        lengths += list(n)
        labels += list(rows)
        splits += [code] * len(n)
    lengths = np.array(lengths, dtype=np.uint16)
    residuals = _differences(np.concatenate(ints, axis=1), lengths.astype(np.int64), _PACK_ORDER)
    _check(np.abs(residuals).max() < 2**31, f"the steps in {folder} are too large to pack into 32-bit integers.")
    # As byte planes (every lowest byte, then every next one ...), which compress better than whole integers.
    planes = residuals.astype("<i4").view(np.uint8).reshape(2, -1, 4).transpose(0, 2, 1)
    arrays = {"format": np.int64(_PACK_FORMAT), "scale": np.int64(_PACK_SCALE), "order": np.int64(_PACK_ORDER),
              "labels": np.array(labels, dtype=np.uint8), "splits": np.array(splits, dtype=np.uint8),
              "lengths": lengths, "residuals": np.ascontiguousarray(planes), "attribution": np.str_(PACKED_ATTRIBUTION)}
    out = Path(out).expanduser()
    with fio.atomic_path(out) as tmp:
        # A zip (what numpy calls npz) with fixed dates, so that the same data gives the same bytes.
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_LZMA) as archive:
            for name, array in arrays.items():
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.asanyarray(array), allow_pickle=False)
                archive.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), buffer.getvalue(),
                                 compress_type=zipfile.ZIP_LZMA)
        _check(read_packed(tmp).samples == read_arff_dimensions(folder).samples,
               f"the packed copy of {folder} does not give back its paths.")  # a bug if it ever fires
    return hashlib.sha256(out.read_bytes()).hexdigest()


def read_packed(path: str | os.PathLike[str], sha256: str | None = None) -> CharacterTrajectories:
    """Read a file written by :func:`pack` (the bundled copy is one), checking its sha256 if given."""
    path = Path(path).expanduser()
    raw = _read_bytes(path)
    if sha256 is not None:
        digest = hashlib.sha256(raw).hexdigest()
        _check(digest == sha256, f"{path} is damaged: its sha256 is {digest}, expected {sha256}; "
                                 "reinstall fep-bullet to restore it.")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in _PACK_MEMBERS if name in npz.files}
    except Exception as exc:  # zipfile, zlib, lzma and numpy raise many types on damaged bytes
        raise DataError(f"{path} is not a readable packed Character Trajectories file ({_reason(exc)}).") from None
    for name, kind in _PACK_MEMBERS.items():
        _check(name in arrays and arrays[name].dtype.kind == kind, f"{path} has the wrong layout: it has no member "
               f"{name!r} of {({'i': 'integers', 'u': 'unsigned integers', 'U': 'text'})[kind]}.")
    _check(arrays["format"] == _PACK_FORMAT, f"{path} has format {arrays['format']}, but this fep-bullet reads "
                                             f"format {_PACK_FORMAT}.")
    labels, splits, lengths = (arrays[name] for name in ("labels", "splits", "lengths"))
    residuals, n = arrays["residuals"], len(labels)
    _check(labels.shape == splits.shape == lengths.shape == (n,) and residuals.shape == (2, 4, int(lengths.sum()))
           and np.all((labels >= 1) & (labels <= len(LETTERS))) and np.all(splits <= 1) and np.all(lengths >= 1)
           and arrays["order"] >= 0 and arrays["scale"] >= 1,
           f"{path} has the wrong layout: its labels, splits, lengths and steps do not fit together.")
    planes = np.ascontiguousarray(residuals.transpose(0, 2, 1)).view("<i4")[..., 0]
    lengths = lengths.astype(np.int64)
    steps = _undo_differences(planes, lengths, int(arrays["order"])) / int(arrays["scale"])
    samples = [_sample(path, row, np.stack((steps[0, end - k:end], steps[1, end - k:end]), axis=1),
                       LETTERS[label - 1], ("train", "test")[split])
               for row, (k, end, label, split) in enumerate(zip(lengths, np.cumsum(lengths), labels, splits))]
    return CharacterTrajectories(samples, str(path))


def cache_folder() -> Path:
    """``$XDG_CACHE_HOME/fep-bullet`` if that variable is an absolute path, else ``~/.cache/fep-bullet``."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    return (Path(base) if os.path.isabs(base) else Path.home() / ".cache") / "fep-bullet"


def _folder_reader(folder: Path):
    """The reader for the files `folder` holds (per-dimension ARFF, multivariate ARFF, then the .mat), or None."""
    for name, read in ((_DIMENSION_NAME, read_arff_dimensions), (_MULTIVARIATE_NAME, read_arff_multivariate)):
        if any((folder / name.format(dim=d, split=s)).is_file() for d in (1, 2) for s in ("TRAIN", "TEST")):
            return read
    return (lambda f: read_uci_mat(f / MAT_FILENAME)) if (folder / MAT_FILENAME).is_file() else None


def _download_folder() -> Path:
    """Where `fep-bullet data download` puts the file: $FEP_BULLET_DATA if set, else cache_folder()."""
    return Path(os.environ[DATA_ENV_VAR]).expanduser() if os.environ.get(DATA_ENV_VAR) else cache_folder()


def data_location(data: str | os.PathLike[str] | None = None) -> tuple[Path, str]:
    """Where load() looks, unchecked, and why: `data`, else $FEP_BULLET_DATA, else cache_folder() if it
    holds data files (`fep-bullet data download` puts UCI's there), else bundled_file()."""
    if data is not None:
        return Path(data).expanduser(), "the given location"
    if os.environ.get(DATA_ENV_VAR):
        return Path(os.environ[DATA_ENV_VAR]).expanduser(), f"from {DATA_ENV_VAR}"
    if cache_folder().is_dir() and _folder_reader(cache_folder()):
        return cache_folder(), "the user cache folder"
    return bundled_file(), f"the copy installed with fep-bullet; {DATA_ENV_VAR} is not set and the user cache " \
                           "folder holds no data files"


def load(data: str | os.PathLike[str] | None = None) -> CharacterTrajectories:
    """Load the letters from data_location(data).  A folder may hold, by preference, the
    per-dimension ARFF files, the multivariate ones or ``mixoutALL_shifted.mat``; a file may be a
    ``.mat``, a multivariate ``.arff``, a per-dimension one (then its split is read from its folder) or a
    file written by :func:`pack` (``.npz``; the bundled copy's sha256 is checked)."""
    location, origin = data_location(data)
    _check(os.path.exists(location),  # False, not OSError, for a name too long for the file system
           f"no Character Trajectories data at {location} ({origin}); run `fep-bullet data download` "
           f"to fetch it, or set {DATA_ENV_VAR} to the folder or file that holds it.")
    if location.is_dir():
        read = _folder_reader(location)
        _check(read, f"{location} ({origin}) holds no Character Trajectories files "
               "(CharacterTrajectoriesDimension{1,2,3}_{TRAIN,TEST}.arff, CharacterTrajectories_{TRAIN,TEST}.arff "
               f"or {MAT_FILENAME}); run `fep-bullet data download` to fetch {MAT_FILENAME} into it.")
        return read(location)
    if location.suffix.lower() == ".npz":
        return read_packed(location, PACKED_SHA256 if location.resolve() == bundled_file() else None)
    if location.suffix.lower() == ".mat":
        return read_uci_mat(location)
    _check(location.suffix.lower() == ".arff", f"{location} is neither a .mat, an .arff nor an .npz file, nor a "
                                               "folder.")
    if _RELATIONAL_RE.search(_read_bytes(location).decode("utf-8", "replace")):
        return read_arff_multivariate(location)
    match = _DIMENSION_RE.fullmatch(location.name)
    _check(match, f"{location} is neither a multivariate ARFF file (no relational attribute) nor named like a "
                  "per-dimension file CharacterTrajectoriesDimension<k>_<TRAIN|TEST>.arff.")
    return CharacterTrajectories(_read_dimension_split(location.parent, match.group(2).lower()), str(location.parent))


def download(dest_folder: str | os.PathLike[str] | None = None, url: str = UCI_URL,
             sha256: str | None = UCI_SHA256, progress: bool = True, *, timeout: float = 60.0) -> Path:
    """Fetch `url` (http, https or file) into `dest_folder` (default: $FEP_BULLET_DATA, else
    cache_folder(), where load() looks before the bundled copy) under the
    last part of its path, and return the file.  The bytes go to a hidden temporary file, renamed into
    place only if their sha256 is `sha256` (None: unchecked), else ChecksumError and nothing is left.
    A file already there with that sha256 is kept.  `progress`: a tqdm bar on a terminal; `timeout`
    (s): for the connection and each read."""
    folder = Path(dest_folder).expanduser() if dest_folder is not None else _download_folder()
    name = Path(urllib.parse.unquote(urllib.parse.urlsplit(url).path)).name or MAT_FILENAME
    target, expected = folder / name, sha256.strip().lower() if sha256 else None
    if expected and target.is_file() and hashlib.sha256(_read_bytes(target)).hexdigest() == expected:
        return target
    _check(not folder.exists() or folder.is_dir(), f"cannot download into {folder}: it is a file, not a folder.")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle, temp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=folder)
    except OSError as exc:
        raise DataError(f"cannot write into the data folder {folder} ({_reason(exc)}).") from None
    try:
        with os.fdopen(handle, "wb") as out:
            try:
                with urllib.request.urlopen(url, timeout=timeout) as response:
                    total = response.headers.get("Content-Length", "").strip()
                    total = int(total) if total.isdigit() else None
                    shown = progress and getattr(sys.stdout, "isatty", lambda: False)()
                    with tqdm.wrapattr(out, "write", total=total, disable=not shown, desc=name) as sink:
                        shutil.copyfileobj(response, sink)
                out.flush()
                os.fsync(out.fileno())
            except urllib.error.HTTPError as exc:
                raise DataError(f"could not download {url}: the server answered HTTP {exc.code} {exc.reason}.") \
                    from None
            except (OSError, ValueError, http.client.HTTPException) as exc:
                raise DataError(f"could not download {url} ({_reason(exc)}).") from None
        _check(total is None or os.path.getsize(temp) == total,
               f"the download of {url} stopped after {os.path.getsize(temp)} of {total} bytes.")
        if expected and (digest := hashlib.sha256(_read_bytes(Path(temp))).hexdigest()) != expected:
            raise ChecksumError(f"{target} was not saved because the file from {url} has sha256 {digest}, "
                                f"expected {expected}.")
        os.replace(temp, target)
    except OSError as exc:
        raise DataError(f"cannot move the download into {target} ({_reason(exc)}).") from None
    finally:
        Path(temp).unlink(missing_ok=True)
    return target
