"""Tests of fep_bullet.letters: the readers, the bundled copy and pack(), load(), download() and the errors."""

from __future__ import annotations

import hashlib
import http.server
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from fep_bullet import letters
from fep_bullet.errors import ChecksumError, DataError
from fep_bullet.letters import (
    LETTERS,
    CharacterTrajectories,
    LetterSample,
    download,
    load,
    read_arff_dimensions,
    read_arff_multivariate,
    read_uci_mat,
)

from helpers import run_main

NAN = float("nan")
STEPS = 6  # time-step attributes in the small test files

# Three small samples: (split, label, x, y, force), NaN-padded to STEPS.
# Values are multiples of 1/4 so that every cumulative sum is exact.
# Sample 2 has the UEA quirk: y is one step shorter than x (and force).
# Sample 3 has x shorter than y.
SMALL = [
    ("train", 1, [0.5, 1.0, -0.25, 0.75, NAN, NAN], [0.25, 0.25, 0.5, -1.0, NAN, NAN], [1.0, 2.0, 2.0, 1.0, NAN, NAN]),
    ("train", 20, [1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [-0.5, 0.0, 0.5, 1.0, 1.5, NAN], [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]),
    ("test", 6, [-1.0, -2.0, 0.25, NAN, NAN, NAN], [2.0, 0.0, -0.75, 0.5, 0.25, NAN], [3.0, 3.0, 3.0, 3.0, 3.0, NAN]),
]

# The expected paths, worked out by hand (path[t] = v[0] + ... + v[t]).
EXPECTED = [
    ("a", "train", [[0.5, 0.25], [1.5, 0.5], [1.25, 1.0], [2.0, 0.0]]),
    ("z", "train", [[1.0, -0.5], [2.0, -0.5], [3.0, 0.0], [4.0, 1.0], [5.0, 2.5]]),
    ("g", "test", [[-1.0, 2.0], [-3.0, 2.0], [-2.75, 1.25]]),
]

KEY_LABELS = " ".join(LETTERS)


# --------------------------------------------------------------------------
# Writers of small test files
# --------------------------------------------------------------------------


def _fmt(value: float) -> str:
    return "?" if np.isnan(value) else repr(float(value))


def _class_line(name: str = "target") -> str:
    return f"@attribute {name} {{{','.join(str(k) for k in range(1, 21))}}}\n"


def write_dimension_file(path: Path, rows: list[tuple[int, list[float]]], dim: int) -> None:
    """Write one per-dimension ARFF file like the UEA ones."""
    lines = [f"@relation CharacterTrajectories_channel_{dim - 1}\n\n"]
    lines += [f"@attribute channel_{dim - 1}_{t} numeric\n" for t in range(STEPS)]
    lines += [_class_line(), "\n@data\n"]
    lines += [",".join(_fmt(v) for v in values) + f",{label}\n" for label, values in rows]
    path.write_text("".join(lines), encoding="utf-8")


def write_dimension_folder(folder: Path, with_force: bool = True) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for split in ("train", "test"):
        chosen = [s for s in SMALL if s[0] == split]
        for dim in (1, 2, 3) if with_force else (1, 2):
            rows = [(label, channels[dim - 1]) for _, label, *channels in chosen]
            write_dimension_file(folder / f"CharacterTrajectoriesDimension{dim}_{split.upper()}.arff", rows, dim)
    return folder


def multivariate_text(rows: list[tuple[int, list[list[float]]]], quote: str = "'", newline: str = "\\n") -> str:
    """A UEA multivariate ARFF file: one relational attribute, then the class."""
    lines = ["% a comment before the header\n", "@relation CharacterTrajectories\n\n", "@attribute relationalAtt relational\n"]
    lines += [f"  @attribute att{t} numeric\n" for t in range(STEPS)]
    lines += ["@end relationalAtt\n", _class_line("classAttribute"), "@data\n"]
    for label, channels in rows:
        body = newline.join(",".join(_fmt(v) for v in channel) for channel in channels)
        lines.append(f"{quote}{body}{quote},{label}\n")
    return "".join(lines)


def write_multivariate_folder(folder: Path, quote: str = "'", newline: str = "\\n") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for split in ("train", "test"):
        rows = [(label, channels) for s, label, *channels in SMALL if s == split]
        (folder / f"CharacterTrajectories_{split.upper()}.arff").write_text(
            multivariate_text(rows, quote, newline), encoding="utf-8"
        )
    return folder


def _cells(arrays: list[np.ndarray]) -> np.ndarray:
    cells = np.empty((1, len(arrays)), dtype=object)
    for index, array in enumerate(arrays):
        cells[0, index] = array
    return cells


def mat_series(pad_front: int = 2, pad_back: int = 3) -> list[np.ndarray]:
    """The SMALL samples as UCI-style 3×L arrays: common x/y prefix, zero padding at both ends."""
    series = []
    for _, _, x, y, force in SMALL:
        n = min(int(np.argmax(np.isnan(c))) if np.isnan(c).any() else STEPS for c in (x, y))
        body = np.array([x[:n], y[:n], force[:n]], dtype=np.float64)
        series.append(np.hstack([np.zeros((3, pad_front)), body, np.zeros((3, pad_back))]))
    return series


def write_mat(path: Path, key_as_cell: bool = True, **overrides: object) -> Path:
    """A small file laid out like mixoutALL_shifted.mat."""
    key: object = np.array(list(LETTERS), dtype=object) if key_as_cell else "".join(LETTERS)
    if key_as_cell:
        key = key.reshape(1, -1)  # type: ignore[union-attr]
    content: dict[str, object] = {
        "mixout": _cells(mat_series()),
        "consts": {
            "charlabels": np.array([[float(s[1]) for s in SMALL]]),
            "key": key,
            "dt": 0.005,
        },
    }
    content.update(overrides)
    content = {k: v for k, v in content.items() if v is not None}
    scipy.io.savemat(path, content)
    return path


def assert_small(data: CharacterTrajectories, splits: tuple[str, ...] = ("train", "train", "test")) -> None:
    assert len(data) == 3
    for sample, (letter, _, path), split in zip(data.samples, EXPECTED, splits):
        assert sample.letter == letter
        assert sample.split == split
        assert sample.path.dtype == np.float64
        assert sample.path.shape == (len(path), 2)
        np.testing.assert_array_equal(sample.path, np.array(path))


@pytest.fixture
def no_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(letters.DATA_ENV_VAR, raising=False)


# --------------------------------------------------------------------------
# Readers
# --------------------------------------------------------------------------


def test_constants() -> None:
    assert LETTERS == ("a", "b", "c", "d", "e", "g", "h", "l", "m", "n", "o", "p", "q", "r", "s", "u", "v", "w", "y", "z")
    assert "i" not in LETTERS and len(set(LETTERS)) == 20
    assert letters.UCI_URL.endswith("/character-trajectories/mixoutALL_shifted.mat")
    assert letters.UCI_SHA256 == "00ab9af03f74167b5ddee9d5f3e7ed3da8df0bc49d2e9c4078c51857fdc13ebe"
    assert letters.DATA_ENV_VAR == "FEP_BULLET_DATA"


@pytest.mark.parametrize("with_force", [True, False])
def test_dimension_folder_gives_exact_paths(tmp_path: Path, with_force: bool) -> None:
    folder = write_dimension_folder(tmp_path / "ct", with_force)
    data = read_arff_dimensions(folder)
    assert_small(data)
    assert data.source == str(folder)
    assert data.letters() == ("a", "g", "z")
    assert data.splits() == ("train", "test")
    assert [s.letter for s in data.split("train")] == ["a", "z"]
    assert [s.letter for s in data.split("test")] == ["g"]
    counts = data.counts()
    assert list(counts) == list(LETTERS)
    assert counts["a"] == counts["g"] == counts["z"] == 1 and sum(counts.values()) == 3
    assert data.by_letter("b") == []
    (z_path,) = data.by_letter("z")
    np.testing.assert_array_equal(z_path[-1], [5.0, 2.5])
    assert [len(s) for s in data] == [4, 5, 3]
    assert load(folder) == data


def test_paths_are_read_only(tmp_path: Path) -> None:
    data = read_arff_dimensions(write_dimension_folder(tmp_path))
    with pytest.raises(ValueError):
        data.samples[0].path[0, 0] = 99.0
    assert data.samples[0].path[0, 0] == 0.5


@pytest.mark.parametrize(("quote", "newline"), [("'", "\\n"), ('"', "\\n")])
def test_multivariate_matches_dimensions(tmp_path: Path, quote: str, newline: str) -> None:
    dims = read_arff_dimensions(write_dimension_folder(tmp_path / "dims"))
    folder = write_multivariate_folder(tmp_path / "multi", quote, newline)
    multi = read_arff_multivariate(folder)
    assert multi.samples == dims.samples
    assert_small(multi)
    assert load(folder).samples == dims.samples
    # One file on its own: the split comes from the name.
    test_only = load(folder / "CharacterTrajectories_TEST.arff")
    assert test_only.samples == dims.split("test").samples


def test_multivariate_example_text_is_what_the_docstring_shows(tmp_path: Path) -> None:
    path = tmp_path / "example.arff"
    path.write_text(
        "@relation CharacterTrajectories\n"
        "@attribute relationalAtt relational\n"
        "@attribute t0 numeric\n"
        "@attribute t1 numeric\n"
        "@end relationalAtt\n"
        "@attribute target {1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18,19,20}\n"
        "@data\n"
        "'0.5,0.25\\n0.75,?\\n1.0,1.0',3\n"
        "'1,2\\n3,4\\n5,6',19\n",
        encoding="utf-8",
    )
    data = read_arff_multivariate(path)
    assert [s.letter for s in data] == ["c", "y"]
    assert [s.split for s in data] == ["all", "all"]
    np.testing.assert_array_equal(data.samples[0].path, [[0.5, 0.75]])
    np.testing.assert_array_equal(data.samples[1].path, [[1.0, 3.0], [3.0, 7.0]])


@pytest.mark.parametrize("key_as_cell", [True, False])
def test_mat_matches_arff(tmp_path: Path, key_as_cell: bool) -> None:
    dims = read_arff_dimensions(write_dimension_folder(tmp_path / "dims"))
    path = write_mat(tmp_path / "mixoutALL_shifted.mat", key_as_cell)
    mat = read_uci_mat(path)
    assert_small(mat, splits=("all", "all", "all"))
    assert [s.letter for s in mat] == [s.letter for s in dims]
    for a, b in zip(mat, dims):
        np.testing.assert_array_equal(a.path, b.path)
    assert mat.splits() == ("all",)
    assert load(path) == mat
    assert load(tmp_path).samples == mat.samples  # a folder holding only the .mat


def test_mat_trims_only_the_zero_padding(tmp_path: Path) -> None:
    # A zero column inside the series (force zero too) must stay: only the ends are trimmed.
    inner = np.array([[0.0, 1.0, 0.0, 2.0, 0.0], [0.0, 1.0, 0.0, 0.5, 0.0], [0.0, 1.0, 0.0, 1.0, 0.0]])
    write_mat(tmp_path / "m.mat", mixout=_cells([inner]), consts={"charlabels": np.array([[2.0]]), "key": "".join(LETTERS)})
    (sample,) = read_uci_mat(tmp_path / "m.mat")
    assert sample.letter == "b"
    np.testing.assert_array_equal(sample.path, [[1.0, 1.0], [1.0, 1.0], [3.0, 1.5]])


def test_load_prefers_the_env_var_then_the_cache(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = write_dimension_folder(tmp_path / "by-env")
    monkeypatch.setenv(letters.DATA_ENV_VAR, str(folder))
    assert load().source == str(folder)
    monkeypatch.delenv(letters.DATA_ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    write_multivariate_folder(tmp_path / "cache" / "fep-bullet")
    assert letters.cache_folder() == tmp_path / "cache" / "fep-bullet"
    assert load().source == str(tmp_path / "cache" / "fep-bullet")
    assert_small(load())
    # A relative XDG_CACHE_HOME is ignored, as the XDG spec says.
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")
    assert letters.cache_folder() == Path.home() / ".cache" / "fep-bullet"


def test_load_of_one_dimension_file_reads_its_split(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    data = load(folder / "CharacterTrajectoriesDimension2_TRAIN.arff")
    assert [s.letter for s in data] == ["a", "z"]
    assert data.splits() == ("train",)


# --------------------------------------------------------------------------
# The letters installed with the package
# --------------------------------------------------------------------------

#: CharacterTrajectories.digest() of read_arff_dimensions on UEA's six per-dimension ARFF files (sha256 of
#: CharacterTrajectoriesDimension1_TRAIN.arff 09d6a3c6...), as `fep-bullet data info --data FOLDER` printed it
#: before the bundled copy existed: the bundled copy must give these paths, bit for bit.
UEA_PATHS_SHA256 = "4b50733f819e8c85069f7792dfeb6655ea975d8e37134c568cc4a26052471fc7"
REAL_COUNTS = [171, 141, 142, 157, 186, 138, 127, 174, 125, 130, 141, 131, 124, 119, 133, 131, 155, 125, 137, 171]


def test_bundled_data_counts(letters_data: CharacterTrajectories) -> None:
    data = letters_data
    assert len(data) == 2858
    assert len(data.split("train")) == 1422
    assert len(data.split("test")) == 1436
    assert data.letters() == LETTERS
    assert list(data.counts().values()) == REAL_COUNTS
    assert [len(data.by_letter(letter)) for letter in LETTERS] == REAL_COUNTS
    lengths = [len(sample) for sample in data]
    assert min(lengths) == 60 and max(lengths) == 182 and sum(lengths) == 342267


def test_bundled_paths_are_the_uea_arff_paths_bit_for_bit(letters_data: CharacterTrajectories) -> None:
    assert letters_data.digest() == UEA_PATHS_SHA256
    first = letters_data.samples[0]
    assert first.letter == "a" and first.split == "train"
    # Row 1 of Dimension1/2_TRAIN starts -0.13015, -0.183121 (x) and 0.071323, 0.083973 (y).
    np.testing.assert_array_equal(first.path[:2], [[-0.13015, 0.071323], [-0.13015 + -0.183121, 0.071323 + 0.083973]])


def test_bundled_file_is_checksummed_and_credited() -> None:
    raw = letters.bundled_file().read_bytes()
    assert hashlib.sha256(raw).hexdigest() == letters.PACKED_SHA256
    assert len(raw) == 1117889  # README.md and pyproject.toml state this size
    with np.load(letters.bundled_file(), allow_pickle=False) as npz:
        credit = str(npz["attribution"])
    assert credit == letters.PACKED_ATTRIBUTION
    for words in ("Ben H. Williams", "UCI Machine Learning Repository", "10.24432/C58G7V", "CC BY 4.0", "UEA"):
        assert words in credit
    readme = (letters.bundled_file().parent / "README.md").read_text(encoding="utf-8")
    assert "1117889 bytes" in readme and UEA_PATHS_SHA256 in readme


def test_a_damaged_bundled_copy_is_one_sentence(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, new_user) -> None:
    raw = bytearray(letters.bundled_file().read_bytes())
    raw[len(raw) // 2] ^= 0x01
    copy = tmp_path / letters.PACKED_NAME
    copy.write_bytes(bytes(raw))
    monkeypatch.setattr(letters, "bundled_file", lambda: copy)
    digest = hashlib.sha256(bytes(raw)).hexdigest()
    with pytest.raises(DataError) as info:
        load()
    assert str(info.value) == (f"{copy} is damaged: its sha256 is {digest}, expected {letters.PACKED_SHA256}; "
                               "reinstall fep-bullet to restore it.")


def test_the_default_is_the_bundled_copy_unless_the_cache_holds_data(tmp_path: Path, new_user: Path) -> None:
    location, origin = letters.data_location()
    assert location == letters.bundled_file() and origin.startswith("the copy installed with fep-bullet")
    new_user.joinpath("fep-bullet").mkdir(parents=True)  # a cache folder without data files changes nothing
    assert letters.data_location()[0] == letters.bundled_file()
    assert load().source == str(letters.bundled_file())
    write_multivariate_folder(new_user / "fep-bullet")
    assert letters.data_location() == (new_user / "fep-bullet", "the user cache folder")
    assert_small(load())


def test_pack_gives_back_the_arff_paths_and_the_same_bytes(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path / "uea")
    sha = letters.pack(folder, tmp_path / "a.npz")
    assert sha == hashlib.sha256((tmp_path / "a.npz").read_bytes()).hexdigest()
    packed = letters.read_packed(tmp_path / "a.npz", sha256=sha)
    assert packed.samples == read_arff_dimensions(folder).samples
    assert_small(packed)  # the hand-worked paths, the UEA quirk (x and y of unequal lengths) included
    assert load(tmp_path / "a.npz").samples == packed.samples
    assert letters.pack(folder, tmp_path / "b.npz") == sha  # the same files give the same bytes
    assert packed.digest() == read_arff_dimensions(folder).digest() != read_uci_mat(
        write_mat(tmp_path / "m.mat")).digest()  # the .mat has split "all"


def test_data_pack_and_info_commands(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = write_dimension_folder(tmp_path / "uea")
    out = tmp_path / "small.npz"
    result = run_main(capsys, "data", "pack", str(folder), "--out", str(out))
    sha = hashlib.sha256(out.read_bytes()).hexdigest()
    assert result.returncode == 0 and result.stderr == ""
    assert result.stdout == (f"packed 3 samples from {folder} into {out}: {out.stat().st_size} bytes, sha256 {sha} "
                             "(not the bundled copy's)\n")
    info = run_main(capsys, "data", "info", "--data", str(out))
    assert info.returncode == 0
    assert info.stdout.splitlines() == [
        f"3 samples from {out} (the given location)",
        "per letter: " + " ".join(f"{L}={int(L in 'agz')}" for L in LETTERS),
        "per split: train=2 test=1",
        f"sha256 of the paths: {read_arff_dimensions(folder).digest()}"]


def test_pack_refuses_a_step_that_is_not_a_whole_number_of_millionths(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path / "uea")
    x = folder / "CharacterTrajectoriesDimension1_TEST.arff"
    x.write_text(x.read_text(encoding="utf-8").replace("-2.0,", "-2.0000001,"), encoding="utf-8")
    with pytest.raises(DataError) as info:
        letters.pack(folder, tmp_path / "p.npz")
    assert str(info.value) == (f"{folder}: the x step 1 of test row 1 is -2.0000001, not a whole number of "
                               "millionths, so it cannot be packed exactly.")
    assert not (tmp_path / "p.npz").exists()


def test_read_packed_refuses_damaged_files(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path / "uea")
    good = tmp_path / "good.npz"
    letters.pack(folder, good)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:-40])
    with pytest.raises(DataError, match=r"cut\.npz is not a readable packed Character Trajectories file"):
        letters.read_packed(cut)
    other = tmp_path / "other.npz"
    np.savez(other, labels=np.array([1], dtype=np.uint8))
    with pytest.raises(DataError, match=r"other\.npz has the wrong layout: it has no member 'format' of integers\."):
        load(other)
    with pytest.raises(DataError, match="is damaged: its sha256 is"):
        letters.read_packed(good, sha256="0" * 64)


def test_differences_by_hand_and_undone() -> None:
    # Two segments (1, 4, 9) and (16, 25): first differences (1, 3, 5) and (16, 9), second (1, 2, 2) and (16, -7).
    values, lengths = np.array([[1, 4, 9, 16, 25]]), np.array([3, 2])
    np.testing.assert_array_equal(letters._differences(values, lengths, 1), [[1, 3, 5, 16, 9]])
    np.testing.assert_array_equal(letters._differences(values, lengths, 2), [[1, 2, 2, 16, -7]])
    rng = np.random.default_rng(0)
    lengths = rng.integers(1, 9, size=40)
    values = rng.integers(-10**6, 10**6, size=(2, int(lengths.sum())))
    for order in range(8):
        np.testing.assert_array_equal(
            letters._undo_differences(letters._differences(values, lengths, order), lengths, order), values)


# --------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------


def test_missing_folder(tmp_path: Path, no_env: None) -> None:
    missing = tmp_path / "nowhere"
    with pytest.raises(DataError, match="fep-bullet data download") as info:
        load(missing)
    assert str(missing) in str(info.value)
    with pytest.raises(DataError, match="does not exist"):
        read_arff_dimensions(missing)


def test_a_missing_env_var_location_names_the_variable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(letters.DATA_ENV_VAR, str(tmp_path / "gone"))
    with pytest.raises(DataError) as info:
        load()
    assert str(info.value) == (f"no Character Trajectories data at {tmp_path / 'gone'} (from FEP_BULLET_DATA); run "
                               "`fep-bullet data download` to fetch it, or set FEP_BULLET_DATA to the folder or file "
                               "that holds it.")


def test_folder_without_data_files(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("nothing here", encoding="utf-8")
    with pytest.raises(DataError, match="holds no Character Trajectories files"):
        load(tmp_path)


def test_missing_y_file(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    (folder / "CharacterTrajectoriesDimension2_TEST.arff").unlink()
    with pytest.raises(DataError, match=r"CharacterTrajectoriesDimension2_TEST\.arff is missing"):
        read_arff_dimensions(folder)


def test_truncated_arff_row(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TRAIN.arff"
    text = path.read_text(encoding="utf-8")
    path.write_text(text[: len(text) - 12], encoding="utf-8")  # cut the last row short
    with pytest.raises(DataError) as info:
        read_arff_dimensions(folder)
    assert str(info.value) == f"{path} is corrupt: a data row has fewer values than its header declares."


def test_truncated_arff_header(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TEST.arff"
    path.write_text(path.read_text(encoding="utf-8").split("@data")[0], encoding="utf-8")
    with pytest.raises(DataError, match=r"Dimension1_TEST\.arff is truncated: it has no @data line\.$"):
        read_arff_dimensions(folder)


def test_arff_with_junk_bytes(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension2_TRAIN.arff"
    raw = path.read_bytes()
    cut = raw.index(b"@data") + 10
    path.write_bytes(raw[:cut] + b"\xff\xfe\x00junk" + raw[cut:])
    with pytest.raises(DataError, match=r"Dimension2_TRAIN\.arff is corrupt: byte 0xff at offset \d+ is not text"):
        read_arff_dimensions(folder)


def test_arff_with_non_numeric_value(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TRAIN.arff"
    path.write_text(path.read_text(encoding="utf-8").replace("\n1.0,1.0,1.0,", "\n1.0,1.0,x1b,"), encoding="utf-8")
    with pytest.raises(DataError) as info:
        read_arff_dimensions(folder)
    assert str(info.value) == f"{path} is not a readable ARFF file (could not convert string to float: 'x1b')."


def test_arff_with_literal_nan_or_inf(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TRAIN.arff"
    path.write_text(path.read_text(encoding="utf-8").replace("\n1.0,1.0,", "\n1.0,inf,"), encoding="utf-8")
    with pytest.raises(DataError, match=r"is corrupt: row 2, step 1 is inf, which is not a finite value\.$"):
        read_arff_dimensions(folder)


def test_arff_with_gap_inside_a_series(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TRAIN.arff"
    path.write_text(path.read_text(encoding="utf-8").replace("\n1.0,1.0,", "\n1.0,?,"), encoding="utf-8")
    with pytest.raises(DataError, match=r"row 2 has a missing value at step 1 followed by numbers"):
        read_arff_dimensions(folder)


def test_arff_label_outside_range(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TEST.arff"
    path.write_text(path.read_text(encoding="utf-8").replace(",6\n", ",21\n"), encoding="utf-8")
    with pytest.raises(DataError) as info:
        read_arff_dimensions(folder)
    assert str(info.value).startswith(f"{path} is not a readable ARFF file (21 value not in ('1', '2', ")
    path.write_text(path.read_text(encoding="utf-8").replace(",21\n", ",?\n"), encoding="utf-8")
    with pytest.raises(DataError) as info:
        read_arff_dimensions(folder)
    assert str(info.value) == f"{path} is corrupt: row 1 has label '?', expected one of 1..20."


def test_arff_with_wrong_attributes(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TRAIN.arff"
    text = path.read_text(encoding="utf-8")
    path.write_text(text.replace("@attribute channel_0_3 numeric", "@attribute name string"), encoding="utf-8")
    with pytest.raises(DataError) as info:
        read_arff_dimensions(folder)
    assert str(info.value) == f"{path} is not a readable ARFF file (String attributes not supported yet, sorry)."
    path.write_text(text.replace(_class_line(), "@attribute target numeric\n"), encoding="utf-8")
    with pytest.raises(DataError, match=r"attribute 7 'target' is numeric, expected the nominal class \{1,...,20\}\.$"):
        read_arff_dimensions(folder)
    path.write_text(text.replace(_class_line(), "@attribute target {1,20,x}\n"), encoding="utf-8")
    with pytest.raises(DataError, match="class value 'x' of attribute 'target' is not a label 1..20"):
        read_arff_dimensions(folder)


def test_multivariate_file_where_a_dimension_file_belongs(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path / "dims")
    multi = write_multivariate_folder(tmp_path / "multi")
    target = folder / "CharacterTrajectoriesDimension1_TEST.arff"
    target.write_bytes((multi / "CharacterTrajectories_TEST.arff").read_bytes())
    with pytest.raises(DataError, match="attribute 1 'relationalAtt' is relational, expected a numeric time step"):
        read_arff_dimensions(folder)
    with pytest.raises(DataError, match="expected one relational attribute followed by the class"):
        read_arff_multivariate(folder / "CharacterTrajectoriesDimension1_TRAIN.arff")


def test_dimension_files_with_different_row_counts(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension2_TRAIN.arff"
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    path.write_text("".join(lines[:-1]), encoding="utf-8")  # drop the last whole row
    with pytest.raises(DataError) as info:
        read_arff_dimensions(folder)
    assert str(info.value) == f"{path} has 1 rows but CharacterTrajectoriesDimension1_TRAIN.arff has 2."


def test_dimension_files_with_different_labels(tmp_path: Path) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension3_TRAIN.arff"
    path.write_text(path.read_text(encoding="utf-8").replace(",20\n", ",19\n"), encoding="utf-8")
    with pytest.raises(DataError, match="gives row 2 label 19 but CharacterTrajectoriesDimension1_TRAIN.arff gives it label 20"):
        read_arff_dimensions(folder)


def test_multivariate_errors(tmp_path: Path) -> None:
    folder = write_multivariate_folder(tmp_path)
    path = folder / "CharacterTrajectories_TRAIN.arff"
    text = path.read_text(encoding="utf-8")
    short = f"{path} is corrupt: a data row has fewer values than its header declares."
    for damaged, message in [
        (text[: len(text) - 30], short),  # a quoted value that never closes
        (text.replace("0.5,0.5,0.5,0.5,0.5,0.5',20", "0.5,0.5,0.5,0.5',20"), short),  # a short channel
        (text.replace("'0.5,1.0", "0.5,1.0"), short),  # an unquoted relational value
        (text.replace("\\n0.5,0.5,0.5,0.5,0.5,0.5',20", "',20"),
         f"{path} has the wrong layout: its rows have [2, 3] channels, expected 3 (x velocity, y velocity, force) "
         "or 2 in every row."),
    ]:
        path.write_text(damaged, encoding="utf-8")
        with pytest.raises(DataError) as info:
            read_arff_multivariate(folder)
        assert str(info.value) == message
    (folder / "CharacterTrajectories_TEST.arff").unlink()
    path.write_text(text, encoding="utf-8")
    with pytest.raises(DataError, match=r"CharacterTrajectories_TEST\.arff is missing"):
        read_arff_multivariate(folder)


def test_mat_without_variables(tmp_path: Path) -> None:
    path = write_mat(tmp_path / "a.mat", mixout=None)
    with pytest.raises(DataError) as info:
        read_uci_mat(path)
    assert str(info.value) == f"{path} has the wrong layout: it has no variable 'mixout'."
    path = write_mat(tmp_path / "b.mat", consts=None)
    with pytest.raises(DataError, match="it has no variable 'consts'"):
        read_uci_mat(path)
    path = write_mat(tmp_path / "c.mat", consts={"key": "".join(LETTERS)})
    with pytest.raises(DataError, match="the struct consts has no field 'charlabels'"):
        read_uci_mat(path)


def test_mat_with_wrong_shapes(tmp_path: Path) -> None:
    path = write_mat(tmp_path / "a.mat", mixout=np.zeros((3, 10)))
    with pytest.raises(DataError, match=r"mixout has shape \(3, 10\), expected a 1×N cell array"):
        read_uci_mat(path)
    series = mat_series()
    series[1] = np.ones((4, 7))
    path = write_mat(tmp_path / "b.mat", mixout=_cells(series))
    with pytest.raises(DataError, match=r"mixout\{2\} is a float64 array of shape \(4, 7\), expected 3×L numbers"):
        read_uci_mat(path)
    path = write_mat(tmp_path / "c.mat", consts={"charlabels": np.array([[1.0, 2.0]]), "key": "".join(LETTERS)})
    with pytest.raises(DataError, match="consts.charlabels has 2 float64 values, expected 3 numbers"):
        read_uci_mat(path)
    path = write_mat(tmp_path / "d.mat", consts={"charlabels": np.array([[1.0, 21.0, 2.0]]), "key": "".join(LETTERS)})
    with pytest.raises(DataError, match=r"consts.charlabels\(2\) is 21, expected an index 1..20 into consts.key"):
        read_uci_mat(path)
    path = write_mat(tmp_path / "e.mat", consts={"charlabels": np.array([[1.0, 2.0, 3.0]]), "key": "abi"})
    with pytest.raises(DataError, match="consts.key entry 3 is 'i', not one of the letters"):
        read_uci_mat(path)


def test_mat_with_junk_bytes(tmp_path: Path) -> None:
    path = tmp_path / "mixoutALL_shifted.mat"
    path.write_bytes(b"MATLAB 5.0 MAT-file" + bytes(range(256)) * 3)
    with pytest.raises(DataError, match=r"mixoutALL_shifted\.mat is not a readable MATLAB file \("):
        load(path)
    good = write_mat(tmp_path / "good.mat").read_bytes()
    path.write_bytes(good[: len(good) // 2])
    with pytest.raises(DataError, match=r"mixoutALL_shifted\.mat is not a readable MATLAB file"):
        read_uci_mat(path)


def test_mat_file_that_crashes_scipys_reader_raises_data_error(tmp_path: Path) -> None:
    """One damaged type byte makes scipy's MATLAB v5 reader index past a table and crash the interpreter
    (scipy 1.17 does, on this file); the loader must refuse the file instead of dying with it."""
    cells = _cells([np.ones((3, 4))])
    path = tmp_path / "m.mat"
    scipy.io.savemat(path, {"mixout": cells})
    raw = path.read_bytes()
    tag = next(i for i in range(128, len(raw), 4) if raw[i:i + 4] == (9).to_bytes(4, "little"))  # the miDOUBLE data
    path.write_bytes(raw[:tag] + b"\xeb" + raw[tag + 1:])
    with pytest.raises(DataError, match=r"m\.mat is (a corrupt|not a readable) MATLAB file"):
        load(path)


def test_files_larger_than_max_bytes_are_refused_unread(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = write_dimension_folder(tmp_path)
    path = folder / "CharacterTrajectoriesDimension1_TRAIN.arff"
    monkeypatch.setattr(letters, "MAX_BYTES", 100)
    with pytest.raises(DataError) as info:
        read_arff_dimensions(folder)
    assert str(info.value) == f"{path} has {path.stat().st_size} bytes, more than the 100 a data file may have."


def test_unknown_letter(tmp_path: Path) -> None:
    data = read_arff_dimensions(write_dimension_folder(tmp_path))
    with pytest.raises(DataError) as info:
        data.by_letter("i")
    assert str(info.value) == "unknown letter 'i'; the data set has: a b c d e g h l m n o p q r s u v w y z."
    with pytest.raises(DataError, match="unknown letter 'A'"):
        data.by_letter("A")
    with pytest.raises(DataError, match="unknown letter 'f'"):
        LetterSample("f", np.zeros((1, 2)), "train")


def test_split_that_is_not_there(tmp_path: Path) -> None:
    mat = read_uci_mat(write_mat(tmp_path / "m.mat"))
    with pytest.raises(DataError, match=r"has no split 'train'; it has: all\.$"):
        mat.split("train")


# --------------------------------------------------------------------------
# Download
# --------------------------------------------------------------------------

PAYLOAD = b"not really a MATLAB file\n" * 5000  # 125 kB: several read chunks
PAYLOAD_SHA = hashlib.sha256(PAYLOAD).hexdigest()


class _Handler(http.server.BaseHTTPRequestHandler):
    def do_GET(self) -> None:  # noqa: N802 - the http.server name
        if self.path == "/mixoutALL_shifted.mat":
            self.send_response(200)
            self.send_header("Content-Length", str(len(PAYLOAD)))
            self.end_headers()
            self.wfile.write(PAYLOAD)
        elif self.path == "/short.mat":  # promises more than it sends, then hangs up
            self.send_response(200)
            self.send_header("Content-Length", str(len(PAYLOAD) + 1000))
            self.end_headers()
            self.wfile.write(PAYLOAD)
            self.close_connection = True
        else:
            self.send_error(404, "Not Found")

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def server() -> Iterator[str]:
    """A local HTTP server on 127.0.0.1 for the duration of one test."""
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=5)
    assert not thread.is_alive()


def test_download_checksum_mismatch_leaves_nothing(tmp_path: Path) -> None:
    source = tmp_path / "src" / "mixoutALL_shifted.mat"
    source.parent.mkdir()
    source.write_bytes(PAYLOAD)
    dest = tmp_path / "dest"
    with pytest.raises(ChecksumError) as info:
        download(dest, url=source.as_uri(), sha256=letters.UCI_SHA256, progress=False)
    message = str(info.value)
    assert str(dest / "mixoutALL_shifted.mat") in message
    assert PAYLOAD_SHA in message and letters.UCI_SHA256 in message
    assert list(dest.iterdir()) == []


def test_download_of_a_local_file(tmp_path: Path) -> None:
    source = tmp_path / "mixoutALL_shifted.mat"
    source.write_bytes(PAYLOAD)
    dest = tmp_path / "dest"
    result = download(dest, url=source.as_uri(), sha256=PAYLOAD_SHA.upper(), progress=False)
    assert result == dest / "mixoutALL_shifted.mat"
    assert result.read_bytes() == PAYLOAD
    assert sorted(p.name for p in dest.iterdir()) == ["mixoutALL_shifted.mat"]


def test_download_over_http(tmp_path: Path, server: str) -> None:
    result = download(tmp_path, url=f"{server}/mixoutALL_shifted.mat", sha256=PAYLOAD_SHA, progress=True, timeout=10)
    assert result.read_bytes() == PAYLOAD
    assert [p.name for p in tmp_path.iterdir()] == ["mixoutALL_shifted.mat"]
    # Present with the right hash: not fetched again (this URL would fail).
    again = download(tmp_path, url=f"{server}/gone/mixoutALL_shifted.mat", sha256=PAYLOAD_SHA, progress=False, timeout=10)
    assert again == result


def test_download_http_errors_leave_nothing(tmp_path: Path, server: str) -> None:
    with pytest.raises(DataError) as info:
        download(tmp_path, url=f"{server}/missing.mat", sha256=PAYLOAD_SHA, progress=False, timeout=10)
    assert str(info.value) == f"could not download {server}/missing.mat: the server answered HTTP 404 Not Found."
    with pytest.raises(DataError, match=rf"the download of .*/short\.mat stopped after {len(PAYLOAD)} of {len(PAYLOAD) + 1000} bytes"):
        download(tmp_path, url=f"{server}/short.mat", sha256=PAYLOAD_SHA, progress=False, timeout=10)
    assert list(tmp_path.iterdir()) == []


def test_download_connection_refused(tmp_path: Path) -> None:
    with socket.socket() as probe:  # a port that nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    url = f"http://127.0.0.1:{port}/mixoutALL_shifted.mat"
    with pytest.raises(DataError, match=rf"could not download {url} \(.*refused"):
        download(tmp_path / "d", url=url, progress=False, timeout=5)
    assert list((tmp_path / "d").iterdir()) == []


def test_download_missing_local_file(tmp_path: Path) -> None:
    url = (tmp_path / "absent.mat").as_uri()
    with pytest.raises(DataError, match="could not download .*absent.mat"):
        download(tmp_path / "d", url=url, progress=False)
    assert list((tmp_path / "d").iterdir()) == []


def test_download_default_folder_is_where_load_looks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "src").mkdir()
    mat = write_mat(tmp_path / "src" / "mixoutALL_shifted.mat")
    sha = hashlib.sha256(mat.read_bytes()).hexdigest()
    monkeypatch.setenv(letters.DATA_ENV_VAR, str(tmp_path / "data"))
    result = download(url=mat.as_uri(), sha256=sha, progress=False)
    assert result == tmp_path / "data" / "mixoutALL_shifted.mat"
    assert_small(load(), splits=("all", "all", "all"))
    # Without the variable: the user cache folder, which load() then reads before the bundled copy.
    monkeypatch.delenv(letters.DATA_ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert letters.data_location()[0] == letters.bundled_file()
    result = download(url=mat.as_uri(), sha256=sha, progress=False)
    assert result == tmp_path / "cache" / "fep-bullet" / "mixoutALL_shifted.mat"
    assert letters.data_location()[0] == tmp_path / "cache" / "fep-bullet"
    assert_small(load(), splits=("all", "all", "all"))
