"""Letters of the UCI Character Trajectories data set, as pen paths, read with :mod:`scipy.io`.

2858 single-stroke lowercase letters written on a tablet at 200 Hz (Ben H. Williams, UCI Machine
Learning Repository, CC BY 4.0): x velocity, y velocity and pen force per step of 0.005 s.  Label
*k* (1-based) is ``LETTERS[k - 1]``.  Three packagings are read: UEA's per-dimension ARFF files
(:func:`read_arff_dimensions`; the force file is optional and only checked), UEA's multivariate ARFF files
(:func:`read_arff_multivariate`) and UCI's ``mixoutALL_shifted.mat`` (:func:`read_uci_mat`, split ``"all"``).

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
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.lib.recfunctions import structured_to_unstructured
from tqdm import tqdm

from fep_bullet.errors import ChecksumError, DataError, InputError

__all__ = ["LETTERS", "SPLITS", "UCI_URL", "UCI_SHA256", "DATA_ENV_VAR", "MAT_FILENAME", "MAX_BYTES",
           "LetterSample", "CharacterTrajectories", "check_letter", "read_arff_dimensions", "read_arff_multivariate",
           "read_uci_mat", "cache_folder", "data_location", "load", "download"]

LETTERS: tuple[str, ...] = tuple("abcdeghlmnopqrsuvwyz")  # the order of UCI's consts.key
SPLITS: tuple[str, ...] = ("train", "test", "all")
UCI_URL = "https://archive.ics.uci.edu/ml/machine-learning-databases/character-trajectories/mixoutALL_shifted.mat"
UCI_SHA256 = "00ab9af03f74167b5ddee9d5f3e7ed3da8df0bc49d2e9c4078c51857fdc13ebe"  # published with the file
DATA_ENV_VAR = "FEP_BULLET_DATA"
MAT_FILENAME = "mixoutALL_shifted.mat"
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


def _read_dimension_split(folder: Path, split: str) -> list[LetterSample]:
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
    return _samples(xpath, x, y, np.minimum(xlen, ylen), labels, split)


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


def cache_folder() -> Path:
    """``$XDG_CACHE_HOME/fep-bullet`` if that variable is an absolute path, else ``~/.cache/fep-bullet``."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    return (Path(base) if os.path.isabs(base) else Path.home() / ".cache") / "fep-bullet"


def data_location(data: str | os.PathLike[str] | None = None) -> tuple[Path, str]:
    """Where load() looks, unchecked: `data`, else $FEP_BULLET_DATA, else cache_folder(); and why."""
    if data is not None:
        return Path(data).expanduser(), "the given location"
    if os.environ.get(DATA_ENV_VAR):
        return Path(os.environ[DATA_ENV_VAR]).expanduser(), f"from {DATA_ENV_VAR}"
    return cache_folder(), f"the user cache folder; {DATA_ENV_VAR} is not set"


def load(data: str | os.PathLike[str] | None = None) -> CharacterTrajectories:
    """Load the letters from data_location(data).  A folder may hold, by preference, the
    per-dimension ARFF files, the multivariate ones or ``mixoutALL_shifted.mat``; a file may be a
    ``.mat``, a multivariate ``.arff`` or a per-dimension one (then its split is read from its folder)."""
    location, origin = data_location(data)
    _check(os.path.exists(location),  # False, not OSError, for a name too long for the file system
           f"no Character Trajectories data at {location} ({origin}); run `fep-bullet data download` "
           f"to fetch it, or set {DATA_ENV_VAR} to the folder or file that holds it.")
    if location.is_dir():
        for name, read in ((_DIMENSION_NAME, read_arff_dimensions), (_MULTIVARIATE_NAME, read_arff_multivariate)):
            if any((location / name.format(dim=d, split=s)).is_file() for d in (1, 2) for s in ("TRAIN", "TEST")):
                return read(location)
        _check((location / MAT_FILENAME).is_file(), f"{location} ({origin}) holds no Character Trajectories files "
               "(CharacterTrajectoriesDimension{1,2,3}_{TRAIN,TEST}.arff, CharacterTrajectories_{TRAIN,TEST}.arff "
               f"or {MAT_FILENAME}); run `fep-bullet data download` to fetch {MAT_FILENAME} into it.")
        return read_uci_mat(location / MAT_FILENAME)
    if location.suffix.lower() == ".mat":
        return read_uci_mat(location)
    _check(location.suffix.lower() == ".arff", f"{location} is neither a .mat nor an .arff file, nor a folder.")
    if _RELATIONAL_RE.search(_read_bytes(location).decode("utf-8", "replace")):
        return read_arff_multivariate(location)
    match = _DIMENSION_RE.fullmatch(location.name)
    _check(match, f"{location} is neither a multivariate ARFF file (no relational attribute) nor named like a "
                  "per-dimension file CharacterTrajectoriesDimension<k>_<TRAIN|TEST>.arff.")
    return CharacterTrajectories(_read_dimension_split(location.parent, match.group(2).lower()), str(location.parent))


def download(dest_folder: str | os.PathLike[str] | None = None, url: str = UCI_URL,
             sha256: str | None = UCI_SHA256, progress: bool = True, *, timeout: float = 60.0) -> Path:
    """Fetch `url` (http, https or file) into `dest_folder` (default: where load() looks) under the
    last part of its path, and return the file.  The bytes go to a hidden temporary file, renamed into
    place only if their sha256 is `sha256` (None: unchecked), else ChecksumError and nothing is left.
    A file already there with that sha256 is kept.  `progress`: a tqdm bar on a terminal; `timeout`
    (s): for the connection and each read."""
    folder = Path(dest_folder).expanduser() if dest_folder is not None else data_location()[0]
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
