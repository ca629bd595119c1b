"""A learned repertoire: activation signals, reservoir, Kohonen filters and config.

Saved as ``.npz`` holding only numeric and unicode arrays, read back with
``allow_pickle=False``: nothing is ever unpickled.
"""

from __future__ import annotations

import dataclasses
import io
import lzma
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.reservoir import Reservoir, ReservoirConfig

__all__ = ["FORMAT_VERSION", "Repertoire", "RepertoireFileError", "read_npz", "save_npz"]

#: What numpy and zipfile raise on a damaged .npz (a flipped byte can ask for an unknown
#: compression method, encryption, a corrupt deflate stream or an enormous array).
NPZ_ERRORS = (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError, io.UnsupportedOperation, zlib.error,
              lzma.LZMAError, NotImplementedError, RuntimeError, MemoryError)

#: Version of the file layout; a file of another version is refused.
FORMAT_VERSION = 1

_NUMERIC = {"x": 2, "W_r": 2, "W_o": 2, "filters": 2}


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays as an uncompressed ``.npz``, atomically and byte-for-byte reproducibly.

    Like ``numpy.savez`` but every zip entry carries a fixed timestamp, so the
    same arrays always give the same file bytes; the file is written to a
    temporary name, synced, then moved into place with ``os.replace``.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
                for name, value in arrays.items():
                    arr = np.asanyarray(value)
                    if arr.dtype.hasobject:
                        raise ValueError(f"array {name!r} holds Python objects; refusing to pickle it.")
                    info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                    info.external_attr = 0o644 << 16
                    with zf.open(info, "w", force_zip64=True) as entry:
                        np.lib.format.write_array(entry, arr, allow_pickle=False)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class RepertoireFileError(ValueError):
    """A repertoire file is missing, damaged, or of another format version."""


#: The first bytes of a zip archive (a .npz), and of an empty one.
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


def _kind_of_file(head: bytes) -> str:
    """What a file that is not a zip archive seems to be, from its first bytes."""
    if not head:
        return "empty"
    if head.startswith(b"\x93NUMPY"):
        return "a single .npy array"
    try:
        head.decode("utf-8")
        text = True
    except UnicodeDecodeError as exc:  # a character cut by the end of the bytes read is still text
        text = exc.reason == "unexpected end of data"
    return "a text file" if text and b"\x00" not in head else "a binary file of another kind"


def read_npz(path: str | os.PathLike, what: str,
             error: type[Exception] = RepertoireFileError) -> dict[str, np.ndarray]:
    """Every member of an ``.npz`` as an array, never unpickling anything.

    ``what`` names the kind of file in the messages ("repertoire", "classifier", "checkpoint").  A missing or
    damaged file raises ``error`` with one sentence naming the file.
    """
    path = Path(path)
    if not os.path.isfile(path):  # False, not OSError, for a name too long for the file system
        raise error(f"{what} file {path} {'is a folder' if os.path.isdir(path) else 'does not exist'}.")
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError as exc:
        raise error(f"cannot read the {what} file {path} ({exc.strerror or exc}).") from None
    if not head.startswith(_ZIP_MAGIC):  # np.load would offer to unpickle it
        raise error(f"{path} is not a readable {what} file: it is {_kind_of_file(head)}, not a .npz archive.")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except NPZ_ERRORS as exc:
        raise error(f"{path} is not a readable {what} file ({type(exc).__name__}: {exc}).") from None
    for key, value in data.items():
        if not isinstance(value, np.ndarray):  # numpy returns the raw bytes of a member that is not .npy
            raise error(f"{path}: member {key!r} is not a .npy array.")
    return data


@dataclass
class Repertoire:
    """n primitives on one reservoir: activation signals ``x`` (n, n_units), the ``reservoir`` that turns
    them into commands, Kohonen ``filters`` (n, d) in [0, 1] and the run's config as TOML text (opaque here).
    """

    x: np.ndarray
    reservoir: Reservoir
    filters: np.ndarray
    config_toml: str = ""

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def commands(self, T: int) -> np.ndarray:
        """Commands (n, T, n_outputs) of every primitive."""
        return self.reservoir.run(self.x, T)

    # ------------------------------------------------------------------ I/O
    def to_arrays(self) -> dict[str, np.ndarray]:
        rc = self.reservoir.config
        arrays = {"format_version": np.array(FORMAT_VERSION, dtype=np.int64), "x": self.x,
                  "W_r": self.reservoir.W_r, "W_o": self.reservoir.W_o, "filters": self.filters,
                  "config_toml": np.array(self.config_toml)}
        for f in dataclasses.fields(rc):
            arrays[f"reservoir_{f.name}"] = np.array(getattr(rc, f.name))
        return arrays

    def save(self, path: str | os.PathLike) -> None:
        """Write the ``.npz`` atomically (temporary file + ``os.replace``)."""
        save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Repertoire":
        """Read a repertoire; a damaged or foreign file raises :class:`RepertoireFileError`."""
        path = Path(path)
        data = read_npz(path, "repertoire")
        if "format_version" not in data:
            raise RepertoireFileError(f"{path} is not a fep-bullet repertoire (no format_version).")
        version = data["format_version"]
        if version.shape != () or version.dtype.kind not in "iu" or int(version) != FORMAT_VERSION:
            raise RepertoireFileError(f"{path} has format version {version.tolist()!r}; this fep-bullet "
                                      f"reads version {FORMAT_VERSION}.")
        for key, ndim in _NUMERIC.items():
            a = data.get(key)
            if a is None:
                raise RepertoireFileError(f"{path} lacks the array {key!r}.")
            if a.dtype.kind != "f" or a.ndim != ndim or not np.all(np.isfinite(a)):
                raise RepertoireFileError(f"{path}: array {key!r} must be a finite float {ndim}-D array, "
                                          f"got dtype {a.dtype} shape {a.shape}.")
        kwargs = {}
        for f in dataclasses.fields(ReservoirConfig):
            a = data.get(f"reservoir_{f.name}")
            if a is None or a.shape != ():
                raise RepertoireFileError(f"{path} lacks the reservoir setting {f.name!r}.")
            kwargs[f.name] = a.item()
        try:
            rc = ReservoirConfig(**kwargs)
            reservoir = Reservoir.from_weights(data["W_r"], data["W_o"], rc)
        except (ValueError, TypeError) as exc:
            raise RepertoireFileError(f"{path}: inconsistent reservoir ({exc}).") from None
        x, filters = data["x"], data["filters"]
        if x.shape[1] != reservoir.n_units or filters.shape[0] != x.shape[0]:
            raise RepertoireFileError(f"{path}: x has shape {x.shape} and filters {filters.shape}, which do "
                                      f"not fit a reservoir of {reservoir.n_units} units.")
        toml_text = data.get("config_toml", np.array(""))
        if toml_text.dtype.kind != "U" or toml_text.shape != ():
            raise RepertoireFileError(f"{path}: config_toml must be a text field.")
        return cls(x=x.copy(), reservoir=reservoir, filters=filters.copy(), config_toml=str(toml_text))
