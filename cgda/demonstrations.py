"""Demonstrations: feature trajectories recorded while a person shows an action, and their files.

One data convention holds everywhere inside cgda: a demonstration is its times ``(n_steps,)``, its values
``(n_steps, n_features)`` and the names of its features; a set is several demonstrations with the same
features. Files are validated once, here, on the way in.

File formats (one file per demonstration, in a folder whose names are sorted naturally):

- ``lab``: the lab's headerless, whitespace-separated text (``.csv``): column 0 an id, column 1 the time in
  seconds, the features from column 2 (``time_column`` / ``first_feature_column`` change that; the 2015
  recordings had the time in column 0). Feature names come from ``demonstrations.json`` beside the files,
  else they are ``f1 .. fM``.
- ``csv``: comma-separated with a header row: a ``time`` column, an optional ``id`` column, named features.
- ``npz``: numpy archive with ``times``, ``values`` and ``feature_names``.

A whole set can also live in one ``.npz`` archive (:func:`save_archive`).

Names that come from data (a file's stem, an archive's ``names``, a header, ``features``) become file names
when a set is written, so each is checked here (:func:`check_names`). A file larger than
:func:`max_file_bytes` (``CGDA_MAX_FILE_MB``, 64 MB by default) is refused before it is read, an archive from
the sizes its members declare.
"""

from __future__ import annotations

import array
import itertools
import json
import math
import os
import re
import unicodedata
import warnings
import zipfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, NoReturn

import numpy as np
from numpy.lib import format as npy_format

from cgda._io import atomic_write, read_json_object, read_only
from cgda.errors import InputError, SettingsError

DEMONSTRATION_SUFFIXES = (".csv", ".tsv", ".dat", ".npz")
METADATA_FILE = "demonstrations.json"
FORMATS = ("lab", "csv", "npz")

MAX_FILE_MB_VARIABLE = "CGDA_MAX_FILE_MB"
DEFAULT_MAX_FILE_MB = 64
# A name becomes ``<name>.csv`` (or .npz) inside an output folder: at most 200 of the 255 bytes a name may have.
MAX_NAME_BYTES = 200


def max_file_bytes() -> int:
    """The largest demonstration file read (an archive: its members' declared sizes together), in bytes.

    ``CGDA_MAX_FILE_MB`` sets it in megabytes (64 by default): the text parser needs about 20 times a
    file's size in memory, so the default keeps a whole read under about 1.5 GB.
    """
    given = os.environ.get(MAX_FILE_MB_VARIABLE, str(DEFAULT_MAX_FILE_MB))
    try:
        megabytes = float(given)
    except ValueError:
        megabytes = float("nan")
    if not 0 < megabytes < 1e6:
        raise SettingsError(f"{MAX_FILE_MB_VARIABLE}={given!r}: expected a number of megabytes > 0")
    return int(megabytes * 1e6)


# Names that some systems give a device, whatever the suffix ("NUL.csv" is the null device on Windows): a set
# copied there would lose those files.
_DEVICE_NAMES = frozenset(
    ["con", "prn", "aux", "nul"] + [f"{port}{k}" for port in ("com", "lpt") for k in range(1, 10)]
)
# A feature name becomes a column of a CSV header beside these two, separated by commas.
_COLUMN_NAMES = ("time", "id")


def name_problem(name: object) -> str | None:
    """Why ``name`` cannot be the name of a file inside a folder, or None when it can.

    Not empty, not ``.`` or ``..`` nor a device name (``NUL``, ``COM1``), no path separator, no control
    character (NUL included), no leading or trailing space, at most :data:`MAX_NAME_BYTES` bytes in UTF-8.
    """
    if not isinstance(name, str) or not name:
        return "is empty" if name == "" else "is not a text"
    if name in (".", "..") or name.partition(".")[0].lower() in _DEVICE_NAMES:
        return "is reserved"
    if "/" in name or "\\" in name:
        return "holds a path separator"
    if any(unicodedata.category(c) in ("Cc", "Cs") for c in name):
        return "holds a control character"
    if name != name.strip():
        return "starts or ends with a space"
    if len(name.encode("utf-8")) > MAX_NAME_BYTES:
        return f"is longer than {MAX_NAME_BYTES} bytes"
    return None


def feature_name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a feature, or None: :func:`name_problem`'s rules, and neither a comma nor
    ``time`` or ``id`` (the header of the CSV it is written to would read back as other columns)."""
    problem = name_problem(name)
    if problem is not None:
        return problem
    assert isinstance(name, str)  # name_problem refused anything else
    if "," in name:
        return "holds a comma (a CSV column separator)"
    if name.lower() in _COLUMN_NAMES:
        return "is reserved (a CSV column of its own)"
    return None


def check_names(where: object, names: Sequence[str], kind: str) -> None:
    """Every name safe as a file name (:func:`name_problem`; a ``kind`` of features also as a column,
    :func:`feature_name_problem`) and none twice; an InputError naming ``where``."""
    rule = feature_name_problem if kind.startswith("feature") else name_problem
    for name in names:
        problem = rule(name)
        if problem is not None:
            raise InputError(where, f"{kind} {name!r} {problem}; it would become a file or column name")
    _check_unique(where, names, kind)


@dataclass(frozen=True)
class Demonstration:
    """One recorded demonstration.

    Attributes
    ----------
    name : str
        Its name (the file's stem), for example ``"demo-01"``.
    times : array, shape (n_steps,)
        Time stamps [s], never decreasing.
    values : array, shape (n_steps, n_features)
        The feature trajectory.
    feature_names : tuple of str, length n_features
    """

    name: str
    times: np.ndarray
    values: np.ndarray
    feature_names: tuple[str, ...]

    def __post_init__(self) -> None:
        times, values = read_only(self.times), read_only(self.values)
        if values.ndim != 2 or times.shape != (values.shape[0],):
            raise ValueError(f"{self.name}: times {times.shape} and values {values.shape} do not match")
        if len(self.feature_names) != values.shape[1]:
            raise ValueError(f"{self.name}: {len(self.feature_names)} names for {values.shape[1]} features")
        if len(set(self.feature_names)) != len(self.feature_names):
            raise ValueError(f"{self.name}: feature names repeat: {', '.join(self.feature_names)}")
        problems = [(name, name_problem(name)) for name in [self.name]]
        problems += [(name, feature_name_problem(name)) for name in self.feature_names]
        for name, problem in problems:
            if problem is not None:
                raise ValueError(f"the name {name!r} {problem}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "feature_names", tuple(self.feature_names))

    @property
    def n_steps(self) -> int:
        return self.values.shape[0]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.times[-1] - self.times[0])

    def select_features(self, names: Sequence[str]) -> Demonstration:
        """The same demonstration with only the named features, in that order."""
        repeated = sorted({name for name in names if list(names).count(name) > 1})
        if repeated:
            raise SettingsError(f"features named twice: {', '.join(repeated)}")
        columns = [_feature_index(self.feature_names, name) for name in names]
        return Demonstration(self.name, self.times, self.values[:, columns], tuple(names))


def check_point_count(demonstrations: Iterable[Demonstration], count: int, option: str) -> None:
    """Refuse more points (a goal's, an interval count) than the demonstrations hold samples, before any work:
    an interval needs a sample, and a goal resampled to more points than all the samples adds only memory.

    Raises
    ------
    SettingsError
        Naming ``option`` and the limit.
    """
    samples = sum(d.n_steps for d in demonstrations)
    if count > samples:
        raise SettingsError(
            f"{option} {count}: more than the {samples} samples of the demonstrations (an interval then holds no "
            f"sample, a point adds only memory); use at most {samples}"
        )


def _feature_index(feature_names: Sequence[str], name: str) -> int:
    try:
        return list(feature_names).index(name)
    except ValueError:
        raise SettingsError(f"unknown feature {name!r}; features: {', '.join(feature_names)}") from None


@dataclass(frozen=True)
class DemonstrationSet:
    """Several demonstrations of one action, with the same features.

    Attributes
    ----------
    demonstrations : tuple of Demonstration
    metadata : dict
        What ``demonstrations.json`` said beside the files (task, units, rate, ...), passed through.
    file_format : str
        The format the set was read from, so that copies are written the same way.
    """

    demonstrations: tuple[Demonstration, ...]
    metadata: dict = field(default_factory=dict)
    file_format: str = "lab"

    def __post_init__(self) -> None:
        demonstrations = tuple(self.demonstrations)
        if not demonstrations:
            raise ValueError("a demonstration set needs at least one demonstration")
        if len({d.name for d in demonstrations}) != len(demonstrations):
            raise ValueError(f"demonstration names repeat: {', '.join(d.name for d in demonstrations)}")
        names = demonstrations[0].feature_names
        for demonstration in demonstrations[1:]:
            if demonstration.feature_names != names:
                raise ValueError(f"{demonstration.name}: features differ from {demonstrations[0].name}'s")
        object.__setattr__(self, "demonstrations", demonstrations)

    def __len__(self) -> int:
        return len(self.demonstrations)

    def __iter__(self) -> Iterator[Demonstration]:
        return iter(self.demonstrations)

    def __getitem__(self, index: int) -> Demonstration:
        return self.demonstrations[index]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.demonstrations)

    @property
    def feature_names(self) -> tuple[str, ...]:
        return self.demonstrations[0].feature_names

    @property
    def values(self) -> list[np.ndarray]:
        """Each demonstration's values, shapes (n_steps_i, n_features)."""
        return [d.values for d in self.demonstrations]

    def subset(self, indices: Iterable[int]) -> DemonstrationSet:
        """The demonstrations at these indices, in that order."""
        return DemonstrationSet(tuple(self.demonstrations[i] for i in indices), self.metadata, self.file_format)

    def select_features(self, names: Sequence[str]) -> DemonstrationSet:
        return DemonstrationSet(tuple(d.select_features(names) for d in self), self.metadata, self.file_format)


# ---------------------------------------------------------------------------------------------- reading


def natural_key(name: str) -> list:
    """Sort key under which ``demo-2`` comes before ``demo-10``."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def load_demonstrations(
    path: str | os.PathLike, *, time_column: int = 1, first_feature_column: int = 2
) -> DemonstrationSet:
    """Read a folder of demonstration files (or one ``.npz`` archive of a set) and validate it.

    Parameters
    ----------
    path : folder or file
    time_column, first_feature_column : int
        Where the time and the first feature are in headerless (lab) files; ignored for the others.

    Raises
    ------
    InputError
        With the file and line of the first problem found.
    """
    path = Path(path)
    if time_column < 0 or first_feature_column < 0:
        raise SettingsError("--time-column and --first-feature-column must be >= 0")
    if path.is_dir():
        folder, files = path, _demonstration_files(path)
    else:
        _check_regular(path)
        _check_size(path)  # before even the archive's directory is read
        if path.suffix.lower() == ".npz" and _is_archive(path):
            return _load_archive(path)
        files, folder = [path], path.parent
    metadata = _read_metadata(folder / METADATA_FILE)
    demonstrations: list[Demonstration] = []
    formats: set[str] = set()
    for file in files:
        demonstration, file_format = _load_file(file, metadata, time_column, first_feature_column)
        if demonstrations and demonstration.values.shape[1] != demonstrations[0].values.shape[1]:
            raise InputError(
                file,
                f"{demonstration.values.shape[1]} features, but {files[0].name} has "
                f"{demonstrations[0].values.shape[1]}",
            )
        if demonstrations and demonstration.feature_names != demonstrations[0].feature_names:
            raise InputError(file, f"feature names differ from those of {files[0].name}")
        demonstrations.append(demonstration)
        formats.add(file_format)
    return DemonstrationSet(tuple(demonstrations), metadata, formats.pop() if len(formats) == 1 else "csv")


def _check_regular(path: Path) -> None:
    """A file to read must be a regular file (a FIFO would block, a dangling or looping link is nothing)."""
    if path.is_symlink() and not path.exists():
        raise InputError(path, "a link that leads nowhere (dangling or looping)")
    if not path.exists():
        raise InputError(path, "no such file or folder")
    if not path.is_file():
        raise InputError(path, "not a regular file or folder")


def _check_size(path: Path) -> None:
    """Refuse a file too large to read (before reading it): see :func:`max_file_bytes`."""
    size, limit = path.stat().st_size, max_file_bytes()
    if size > limit:
        raise InputError(path, f"{_megabytes(size)} is more than the {_megabytes(limit)} a file may have{_HOW}")


_HOW = f" (set {MAX_FILE_MB_VARIABLE} to change the limit)"


def _megabytes(size: int) -> str:
    return f"{size / 1e6:.6g} MB"


def _demonstration_files(folder: Path) -> list[Path]:
    """The folder's demonstration files, sorted naturally; every one must be readable and named once."""
    try:
        entries = list(folder.iterdir())
    except OSError as error:
        raise InputError(folder, error.strerror or str(error)) from None
    files = sorted(
        (p for p in entries if p.suffix.lower() in DEMONSTRATION_SUFFIXES), key=lambda p: natural_key(p.name)
    )
    if not files:
        raise InputError(folder, f"no demonstration files ({', '.join(DEMONSTRATION_SUFFIXES)}) in this folder")
    seen: dict[str, Path] = {}
    for file in files:
        _check_regular(file)
        check_names(file, [file.stem], "demonstration name")
        if file.stem in seen:
            raise InputError(file, f"a second demonstration named {file.stem!r} (also {seen[file.stem].name})")
        seen[file.stem] = file
    return files


def _read_metadata(path: Path) -> dict:
    if not path.exists() and not path.is_symlink():
        return {}
    _check_regular(path)
    _check_size(path)
    metadata = read_json_object(path)
    features = metadata.get("features")
    if features is not None:
        if not (isinstance(features, list) and all(isinstance(f, str) for f in features)):
            raise InputError(path, '"features" must be a list of names')
        check_names(path, features, "feature name")
    return metadata


def _check_unique(path: object, names: Sequence[str], kind: str) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise InputError(path, f"{kind} {name!r} appears twice")
        seen.add(name)


def _load_file(path: Path, metadata: dict, time_column: int, first_feature_column: int) -> tuple[Demonstration, str]:
    check_names(path, [path.stem], "demonstration name")
    _check_size(path)
    if path.suffix.lower() == ".npz":
        return _load_npz(path), "npz"
    header, rows, lines = _read_table(path)
    if header is None:
        n_columns = rows.shape[1]
        if max(time_column, first_feature_column) >= n_columns:
            raise InputError(
                path,
                f"{n_columns} columns: no time column {time_column} or feature column {first_feature_column}",
                lines[0],
            )
        feature_columns = [c for c in range(first_feature_column, n_columns) if c != time_column]
        names = metadata.get("features") or [f"f{k + 1}" for k in range(len(feature_columns))]
        if len(names) != len(feature_columns):
            raise InputError(path, f"{len(feature_columns)} features, but {METADATA_FILE} names {len(names)}")
        times, file_format = rows[:, time_column], "lab"
    else:
        lowered = [name.strip().lower() for name in header]
        if "time" not in lowered:
            raise InputError(path, "the header has no 'time' column", 1)
        for special in ("time", "id"):
            if lowered.count(special) > 1:
                raise InputError(path, f"the header has {lowered.count(special)} {special!r} columns", 1)
        check_names(f"{path}:1", [name.strip() for name in header], "column")
        time_index = lowered.index("time")
        feature_columns = [c for c, name in enumerate(lowered) if name not in ("time", "id")]
        names = [header[c].strip() for c in feature_columns]
        times, file_format = rows[:, time_index], "csv"
    if not feature_columns:
        raise InputError(path, "no feature columns")
    _check_times(path, times, lines)
    return Demonstration(path.stem, times, rows[:, feature_columns], tuple(names)), file_format


def _read_table(path: Path) -> tuple[list[str] | None, np.ndarray, Sequence[int]]:
    """Parse a text table: its header (or None), rows ``(n_rows, n_columns)`` and each row's line number.

    In one pass over the lines, numpy's parser reading them as they come (as ``float`` reads a number): the
    memory is the text and the rows' array, not a Python object per cell (a 46 MB file of short cells took
    1.1 GB that way). Only a file found bad is read again, cell by cell, to name the first bad cell.
    """
    try:
        # utf-8-sig: a byte order mark (as Excel writes) is not part of the first column's name.
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(path, "not a text file (not UTF-8)") from None
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None
    numbered = _content_lines(text)
    first = next(numbered, None)
    if first is None:
        raise InputError(path, "empty file")
    delimiter = "," if "," in first[1] else None
    cells = [cell.strip() for cell in first[1].split(delimiter)]
    header = None if all(map(_is_number, cells)) else cells
    lines = array.array("q")  # each data row's line number, as the parser takes it
    data = _data_lines(path, itertools.chain([] if header is not None else [first], numbered), delimiter, len(cells))
    try:
        with warnings.catch_warnings():  # numpy warns of a table with no rows; the count below says it
            warnings.simplefilter("ignore", UserWarning)
            rows = np.loadtxt(_recorded(data, lines), delimiter=delimiter, comments=None, dtype=float, ndmin=2)
    except ValueError:  # a cell that is not a number (or a line _data_lines stopped at)
        _raise_first_bad_row(path, text, header is not None, delimiter)
    if rows.shape[0] < 2:
        raise InputError(path, f"{rows.shape[0]} data row(s); a demonstration needs at least 2")
    finite = np.isfinite(rows)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        cell = _cells(text, lines[r], delimiter)[c]
        raise InputError(path, f"column {c}: not a finite number: {cell!r}", lines[r])
    return header, rows, lines


# Line breaks of str.splitlines but "\n" (and "\r\n"): seldom in a table, they take the slower way.
_OTHER_BREAKS = re.compile("\r(?!\n)|[\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def _content_lines(text: str) -> Iterator[tuple[int, str]]:
    """(line number, stripped line) of every line (as ``str.splitlines`` splits them) that is not empty or a
    comment (``#`` first); one line at a time, not a list of them all (nor io.StringIO's copy, 4 bytes a
    character)."""
    if _OTHER_BREAKS.search(text):
        lines: Iterable[str] = text.splitlines()
    else:
        lines = _split_at_newlines(text)
    for number, line in enumerate(lines, 1):
        line = line.strip()
        if line and not line.startswith("#"):
            yield number, line


def _split_at_newlines(text: str) -> Iterator[str]:
    start = 0
    while start < len(text):
        end = text.find("\n", start)
        end = len(text) if end < 0 else end
        yield text[start:end]
        start = end + 1


def _data_lines(path: Path, numbered: Iterable[tuple[int, str]], delimiter: str | None, n_columns: int) -> Iterator:
    """The data lines, each checked for its number of cells and for what ``float`` takes and a file does not write
    (``1_000``, other scripts' digits): such a line ends the parse (a ValueError), to be named by the slow pass."""
    for number, line in numbered:
        count = line.count(delimiter) + 1 if delimiter else len(line.split())
        if count != n_columns:
            raise InputError(path, f"ragged row: {count} columns, expected {n_columns}", number)
        if "_" in line or not line.isascii():
            raise ValueError(number)
        yield number, line


def _recorded(data: Iterator[tuple[int, str]], lines: array.array) -> Iterator[str]:
    for number, line in data:
        lines.append(number)
        yield line


def _cells(text: str, number: int, delimiter: str | None) -> list[str]:
    """The cells of line ``number`` of ``text``."""
    line = next(line for at, line in _content_lines(text) if at == number)
    return [cell.strip() for cell in line.split(delimiter)]


def _raise_first_bad_row(path: Path, text: str, header: bool, delimiter: str | None) -> NoReturn:
    """Name the first cell that is not a number."""
    numbered = _content_lines(text)
    if header:
        next(numbered)
    for number, line in numbered:
        cells = [cell.strip() for cell in line.split(delimiter)]
        for c, cell in enumerate(cells):
            if not _is_number(cell):
                raise InputError(path, f"column {c}: not a number: {cell!r}", number)
    raise InputError(path, "not a table of numbers")


def _is_number(cell: str) -> bool:
    """Whether a cell is a number as a file writes one: what ``float`` reads, in ASCII, without ``_``
    (``float`` also takes ``1_000`` and other scripts' digits)."""
    try:
        float(cell)
    except ValueError:
        return False
    return cell.isascii() and "_" not in cell


def _check_times(path: Path, times: np.ndarray, lines: Sequence[int] | None = None) -> None:
    """Times never decrease; ``lines`` are the rows' line numbers in a text file (None: rows of an array)."""
    backwards = np.flatnonzero(np.diff(times) < 0)
    if backwards.size:
        k = int(backwards[0]) + 1
        problem = f"time goes backwards ({float(times[k])!r} after {float(times[k - 1])!r})"
        if lines is None:
            raise InputError(path, f"row {k}: {problem}")
        raise InputError(path, problem, lines[k])
    with np.errstate(over="ignore"):
        span = times[-1] - times[0] if times.size else 0.0
    if not np.isfinite(span):
        # Finite times whose span overflows: rescaled to [0, 1], every one would become NaN.
        raise InputError(path, f"times from {float(times[0])!r} to {float(times[-1])!r}: their span overflows")


def _check_values(path: Path, times: np.ndarray, values: np.ndarray) -> None:
    if values.ndim != 2 or times.ndim != 1 or values.shape[0] != times.shape[0]:
        raise InputError(path, f"times {times.shape} and values {values.shape} do not match")
    if values.shape[0] < 2:
        raise InputError(path, f"{values.shape[0]} row(s); a demonstration needs at least 2")
    if values.shape[1] == 0:
        raise InputError(path, "no feature columns")
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1) | ~np.isfinite(times))
    if bad.size:
        raise InputError(path, f"row {bad[0]}: not a finite number")
    _check_times(path, times)


def _check_declared_sizes(path: Path) -> None:
    """Refuse an archive whose members declare more bytes than a file may have (a "zip bomb"), or whose arrays
    declare more than their members hold, from the zip directory and the arrays' headers: nothing is unpacked."""
    limit = max_file_bytes()
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            declared = sum(member.file_size for member in members)
            if declared > limit:
                raise InputError(
                    path, f"its arrays declare {_megabytes(declared)}, more than the {_megabytes(limit)} allowed{_HOW}"
                )
            for member in members:
                with archive.open(member) as stream:
                    shape, dtype = _npy_header(stream)
                if dtype.hasobject or int(np.prod(shape, dtype=object)) * dtype.itemsize > member.file_size:
                    raise InputError(path, f"{member.filename}: its header declares more than the member holds")
    except InputError:
        raise
    except Exception as error:  # noqa: BLE001 - any failure to parse these bytes means a bad file
        detail = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise InputError(path, f"not a readable .npz archive ({detail})") from None


def _npy_header(stream: IO[bytes]) -> tuple[tuple[int, ...], np.dtype]:
    """The shape and dtype an array file's header declares (versions 1 and 2; 3 holds no real numbers)."""
    version = npy_format.read_magic(stream)
    if version == (1, 0):
        shape, _, dtype = npy_format.read_array_header_1_0(stream)
    elif version == (2, 0):
        shape, _, dtype = npy_format.read_array_header_2_0(stream)
    else:
        raise ValueError(f"array format version {version[0]}.{version[1]}")
    return shape, dtype


def open_npz(path: Path) -> dict:
    """The arrays of an ``.npz`` file by name, read without unpickling anything, after checking the sizes its
    members declare (:func:`max_file_bytes`); an InputError naming the file for anything else."""
    _check_declared_sizes(path)
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {key: archive[key] for key in archive.files}
    except Exception as error:  # noqa: BLE001 - any failure to parse these bytes means a bad file
        if isinstance(error, OSError) and error.errno is not None:
            raise InputError(path, error.strerror or str(error)) from None
        detail = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise InputError(path, f"not a readable .npz archive ({detail})") from None


def _real(path: object, content: dict, key: str, ndim: int | None = None) -> np.ndarray:
    """``content[key]`` as floats, refused unless it holds real numbers (booleans, complex, text are not)."""
    array = content[key]
    if array.dtype.kind not in "iuf":
        raise InputError(path, f"{key!r} holds {array.dtype} values, not real numbers")
    if ndim is not None and array.ndim != ndim:
        raise InputError(path, f"{key!r} has {array.ndim} dimensions, expected {ndim}")
    return np.asarray(array, float)


def _names(path: object, content: dict, key: str, kind: str) -> tuple[str, ...]:
    """``content[key]``, a 1-D array of distinct names."""
    array = content[key]
    if array.ndim != 1 or array.dtype.kind not in "US":
        raise InputError(path, f"{key!r} must be a list of names, not {array.ndim}-D {array.dtype} values")
    names = tuple(str(n) for n in array)
    check_names(path, names, kind)
    return names


def _load_npz(path: Path) -> Demonstration:
    content = open_npz(path)
    missing = {"times", "values", "feature_names"} - content.keys()
    if missing:
        raise InputError(path, f"missing arrays: {', '.join(sorted(missing))}")
    times, values = _real(path, content, "times", 1), _real(path, content, "values", 2)
    _check_values(path, times, values)
    names = _names(path, content, "feature_names", "feature name")
    if len(names) != values.shape[1]:
        raise InputError(path, f"{values.shape[1]} features but {len(names)} feature names")
    return Demonstration(path.stem, times, values, names)


def _is_archive(path: Path) -> bool:
    """An archive of a whole set holds ``names``; one demonstration's holds ``times`` and ``values``."""
    try:
        with zipfile.ZipFile(path) as archive:
            return "names.npy" in archive.namelist()
    except (zipfile.BadZipFile, OSError, ValueError, NotImplementedError):
        # NotImplementedError: a damaged header that declares a zip version Python cannot read.
        return False  # read as one demonstration's archive, whose reader says what is wrong


def _load_archive(path: Path) -> DemonstrationSet:
    content = open_npz(path)
    names = _names(path, content, "names", "demonstration name")
    features = _names(path, content, "feature_names", "feature name") if "feature_names" in content else ()
    demonstrations = []
    for k, name in enumerate(names):
        if f"times_{k}" not in content or f"values_{k}" not in content:
            raise InputError(path, f"demonstration {name!r}: missing times_{k} or values_{k}")
        where = Path(f"{path}[{name}]")
        times, values = _real(where, content, f"times_{k}", 1), _real(where, content, f"values_{k}", 2)
        _check_values(where, times, values)
        if values.shape[1] != len(features):
            raise InputError(path, f"demonstration {name!r}: {values.shape[1]} features, expected {len(features)}")
        demonstrations.append(Demonstration(name, times, values, features))
    if not demonstrations:
        raise InputError(path, "the archive holds no demonstrations")
    metadata = _archive_metadata(path, content["metadata"]) if "metadata" in content else {}
    return DemonstrationSet(tuple(demonstrations), metadata, "npz")


def _archive_metadata(path: Path, array: np.ndarray) -> dict:
    try:
        metadata = json.loads(str(array.item()) if array.ndim == 0 else "")
    except (ValueError, RecursionError):
        raise InputError(path, "'metadata' is not a JSON text") from None
    if not isinstance(metadata, dict):
        raise InputError(path, "'metadata' must be a JSON object")
    return metadata


# ---------------------------------------------------------------------------------------------- writing


def _number(value: float) -> str:
    return repr(float(value))


def demonstration_text(demonstration: Demonstration, file_format: str) -> str:
    """A demonstration as the text of a ``lab`` or ``csv`` file (numbers round-trip exactly)."""
    rows = zip(demonstration.times.tolist(), demonstration.values.tolist())
    if file_format == "lab":
        return "".join(f"{k} {_number(t)} {' '.join(map(_number, row))}\n" for k, (t, row) in enumerate(rows))
    if file_format == "csv":
        header = ",".join(("time",) + demonstration.feature_names) + "\n"
        return header + "".join(f"{_number(t)},{','.join(map(_number, row))}\n" for t, row in rows)
    raise SettingsError(f"no text form for format {file_format!r}; valid: lab, csv")


def _npz_bytes(arrays: dict) -> bytes:
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def save_demonstrations(
    demonstrations: DemonstrationSet,
    folder: str | os.PathLike,
    *,
    file_format: str | None = None,
    metadata: dict | None = None,
) -> list[Path]:
    """Write one file per demonstration into ``folder``, plus ``demonstrations.json``.

    Parameters
    ----------
    file_format : {"lab", "csv", "npz"}, optional
        Defaults to the format the set was read from.
    metadata : dict, optional
        Written to ``demonstrations.json`` (the set's own metadata if None); its ``features`` entry is
        always set to the set's feature names.

    Returns
    -------
    The paths written.
    """
    file_format = file_format or demonstrations.file_format
    if file_format not in FORMATS:
        raise SettingsError(f"unknown format {file_format!r}; valid: {', '.join(FORMATS)}")
    folder = Path(folder)
    written = []
    for demonstration in demonstrations:
        if file_format == "npz":
            path = folder / f"{demonstration.name}.npz"
            atomic_write(
                path,
                _npz_bytes(
                    {
                        "times": demonstration.times,
                        "values": demonstration.values,
                        "feature_names": np.array(demonstration.feature_names),
                    }
                ),
            )
        else:
            path = folder / f"{demonstration.name}.csv"
            atomic_write(path, demonstration_text(demonstration, file_format))
        written.append(path)
    metadata = dict(demonstrations.metadata if metadata is None else metadata)
    metadata["features"] = list(demonstrations.feature_names)
    described = metadata.get("demonstrations")
    if isinstance(described, list):
        kept = set(demonstrations.names)
        metadata["demonstrations"] = [d for d in described if not isinstance(d, dict) or d.get("name") in kept]
    path = folder / METADATA_FILE
    atomic_write(path, json.dumps(metadata, indent=2) + "\n")
    return written + [path]


def save_archive(demonstrations: DemonstrationSet, path: str | os.PathLike) -> Path:
    """Write a whole set into one ``.npz`` archive that :func:`load_demonstrations` reads back."""
    arrays = {
        "names": np.array(demonstrations.names),
        "feature_names": np.array(demonstrations.feature_names),
        "metadata": np.array(json.dumps(demonstrations.metadata)),
    }
    for k, demonstration in enumerate(demonstrations):
        arrays[f"times_{k}"] = demonstration.times
        arrays[f"values_{k}"] = demonstration.values
    path = Path(path)
    atomic_write(path, _npz_bytes(arrays))
    return path


# ---------------------------------------------------------------------------------------------- joining sensors

# Durations of one demonstration seen by two sensors that differ by more than this fraction get a warning: a
# clock that ran at another rate, or recordings that were started or stopped apart.
DURATION_TOLERANCE = 0.05


@dataclass(frozen=True)
class JoinedSet:
    """Demonstrations joined from several sensors' folders (:func:`join_demonstrations`).

    Attributes
    ----------
    demonstrations : DemonstrationSet
        One demonstration per name, on the first folder's time base, its features the folders' in order.
    offsets : dict of str to tuple of float
        Per demonstration, per folder after the first: how far that folder's clock reads ahead of the first's
        [s], as found from the starts or as given.
    warnings : tuple of str
        One per pair of files whose durations differ by more than :data:`DURATION_TOLERANCE`.
    """

    demonstrations: DemonstrationSet
    offsets: dict[str, tuple[float, ...]]
    warnings: tuple[str, ...]


def join_demonstrations(
    sets: Sequence[DemonstrationSet],
    *,
    offsets: Sequence[float | Mapping[str, float] | None] | None = None,
    sources: Sequence[object] | None = None,
    files: Sequence[dict[str, object]] | None = None,
) -> JoinedSet:
    """Join the same demonstrations seen by several sensors, matched by name, into one set.

    Each later set's demonstration is put on the first one's clock, by its start (the two starts made equal)
    or by the given offset, then interpolated linearly at the first one's times: the first set's samples and
    times are kept exactly, so anything computed from its features alone (the lab's interval means) is
    unchanged by the join. A sample of the first set that lies beyond a later sensor's recording is kept
    within one of that sensor's sample periods (it holds its last reading for that long) and dropped beyond.

    Parameters
    ----------
    sets : sequence of DemonstrationSet
        At least two, with the same demonstration names and different feature names.
    offsets : sequence, optional
        Per set after the first: how far its clock reads ahead of the first's [s], for all its demonstrations or
        per demonstration name (a mapping; the names it leaves out, and a None, are aligned by their starts).
        None: every one aligned by its start.
    sources : sequence, optional
        Per set, where it was read from (its folder), to name it in errors; by default ``set 1``, ``set 2`` ...
    files : sequence of dict, optional
        Per set, the file each demonstration was read from, to name it in errors and warnings.

    Raises
    ------
    InputError
        Sets whose demonstrations differ, features named twice, or recordings that do not overlap.
    """
    if len(sets) < 2:
        raise SettingsError(f"a join needs at least 2 sets of demonstrations, not {len(sets)}")
    if offsets is not None and len(offsets) != len(sets) - 1:
        raise SettingsError(f"{len(offsets)} offset(s) for {len(sets) - 1} folder(s) after the first: give one each")
    sources = list(sources) if sources is not None else [f"set {k + 1}" for k in range(len(sets))]
    where: list[dict[str, object]] = (
        list(files) if files is not None else [{d.name: f"{src}[{d.name}]" for d in s} for s, src in zip(sets, sources)]
    )
    _check_same_names(sets, sources)
    names = _joined_feature_names(sets, sources)
    joined, found, warnings = [], {}, []
    for base in sets[0]:
        pieces = [(s[s.names.index(base.name)], w[base.name]) for s, w in zip(sets[1:], where[1:])]
        demonstration, found[base.name], found_warnings = _join_one(base, where[0][base.name], pieces, offsets, names)
        joined.append(demonstration)
        warnings += found_warnings
    metadata = {k: v for k, v in sets[0].metadata.items() if k not in ("features", OFFSET_KEY)}
    metadata["clock_offsets"] = {name: list(shifts) for name, shifts in found.items()}
    return JoinedSet(DemonstrationSet(tuple(joined), metadata, "csv"), found, tuple(warnings))


def _join_one(
    base: Demonstration,
    base_file: object,
    pieces: Sequence[tuple[Demonstration, object]],
    offsets: Sequence[float | Mapping[str, float] | None] | None,
    names: tuple[str, ...],
) -> tuple[Demonstration, tuple[float, ...], list[str]]:
    """One demonstration joined: ``base`` and the later sensors' (demonstration, file) ``pieces`` on its times;
    the offsets found (or given) and the warnings."""
    keep = np.ones(base.n_steps, dtype=bool)
    columns, shifts, warnings = [base.values], [], []
    for k, (other, file) in enumerate(pieces):
        given = None if offsets is None else offsets[k]
        if isinstance(given, Mapping):
            given = given.get(base.name)
        shift = float(other.times[0] - base.times[0]) if given is None else float(given)
        values, inside = _on_times(other, base.times + shift)
        if inside.sum() < 2:
            raise InputError(
                file, f"overlaps {base_file} in {int(inside.sum())} sample(s) at offset {shift:g} s; a join needs 2"
            )
        columns.append(values)
        keep &= inside
        shifts.append(shift)
        warning = _duration_warning(base, base_file, other, file)
        if warning:
            warnings.append(warning)
    if keep.sum() < 2:
        raise InputError(base_file, f"the folders' recordings overlap in {int(keep.sum())} sample(s); a join needs 2")
    return Demonstration(base.name, base.times[keep], np.hstack(columns)[keep], names), tuple(shifts), warnings


def _check_same_names(sets: Sequence[DemonstrationSet], sources: Sequence[object]) -> None:
    """Every set holds the demonstrations of the first, no more and no fewer (files are matched by name)."""
    first = set(sets[0].names)
    for s, source in zip(sets[1:], sources[1:]):
        missing = sorted(first - set(s.names), key=natural_key)
        extra = sorted(set(s.names) - first, key=natural_key)
        if missing or extra:
            detail = [f"missing {', '.join(missing)}"] if missing else []
            detail += [f"{', '.join(extra)} not in {sources[0]}"] if extra else []
            raise InputError(
                source,
                f"{len(s)} demonstrations where {sources[0]} has {len(sets[0])} ({'; '.join(detail)}): the folders "
                "of a join must hold the same demonstrations, matched by name",
            )


def _joined_feature_names(sets: Sequence[DemonstrationSet], sources: Sequence[object]) -> tuple[str, ...]:
    """The folders' feature names in order; a name in two folders would make two columns of one name."""
    owner: dict[str, object] = {}
    for s, source in zip(sets, sources):
        for name in s.feature_names:
            if name in owner:
                raise InputError(
                    source,
                    f"feature {name!r} is also a feature of {owner[name]}: name each folder's features apart "
                    f'({METADATA_FILE} "features", or a CSV header)',
                )
            owner[name] = source
    return tuple(owner)


def _on_times(demonstration: Demonstration, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A demonstration's values interpolated linearly at ``times`` (n,) of its own clock: values (n, F), and
    which times lie within its recording, one sample period beyond its ends included (n,) bools."""
    period = float(np.median(np.diff(demonstration.times)))
    inside = (times >= demonstration.times[0] - period) & (times <= demonstration.times[-1] + period)
    values = np.column_stack([np.interp(times, demonstration.times, column) for column in demonstration.values.T])
    return values, inside


def _duration_warning(base: Demonstration, base_file: object, other: Demonstration, other_file: object) -> str:
    longer = max(base.duration, other.duration)
    difference = abs(base.duration - other.duration) / longer if longer > 0 else 0.0
    if difference <= DURATION_TOLERANCE:
        return ""
    return (
        f"{base_file} lasts {base.duration:.3f} s and {other_file} {other.duration:.3f} s: their durations differ by "
        f"{100 * difference:.1f} % (more than {100 * DURATION_TOLERANCE:.0f} %); check that they record the same "
        "demonstration"
    )


def load_joined(
    paths: Sequence[str | os.PathLike],
    *,
    offsets: Sequence[float] | None = None,
    time_column: int = 1,
    first_feature_column: int = 2,
) -> JoinedSet:
    """Read several folders that hold the same demonstrations seen by different sensors, and join them
    (:func:`join_demonstrations`).

    A headerless folder of the lab's shipped recordings without names of its own takes its sensor's
    (:func:`cgda.datasets.sensor_features`: ``Fx .. Tz`` for ``icra2018/iron/jr3``). Without ``offsets``, a
    later folder's ``demonstrations.json`` may give its own: ``"clock_offset_s"``, how far its clock reads ahead
    of the first folder's [s], a number or ``{"demonstration name": number, ...}``.
    """
    sets, files = [], []
    for path in paths:
        demonstrations = load_demonstrations(path, time_column=time_column, first_feature_column=first_feature_column)
        sets.append(_sensor_named(Path(path), demonstrations))
        files.append(_files_of(Path(path), demonstrations))
    if offsets is None:
        found = [_offset_of(Path(path), s) for path, s in zip(paths[1:], sets[1:])]
        return join_demonstrations(sets, offsets=found, sources=list(paths), files=files)
    return join_demonstrations(sets, offsets=offsets, sources=list(paths), files=files)


# The key of demonstrations.json by which a folder gives its clock's offset from the first folder's of a join.
OFFSET_KEY = "clock_offset_s"


def _offset_of(path: Path, demonstrations: DemonstrationSet) -> float | dict[str, float] | None:
    """The clock offset a folder's ``demonstrations.json`` gives (:func:`load_joined`), checked; None if none."""
    given = demonstrations.metadata.get(OFFSET_KEY)
    where = (path if path.is_dir() else path.parent) / METADATA_FILE
    expected = f'"{OFFSET_KEY}" must be a number of seconds or {{"demonstration name": seconds, ...}}'
    if given is None:
        return None
    if isinstance(given, dict):
        unknown = sorted(set(given) - set(demonstrations.names), key=natural_key)
        if unknown:
            raise InputError(where, f'"{OFFSET_KEY}" names {", ".join(unknown)}, not demonstrations of this folder')
        if not all(_is_finite_number(value) for value in given.values()):
            raise InputError(where, expected)
        return {name: float(value) for name, value in given.items()}
    if not _is_finite_number(given):
        raise InputError(where, expected)
    return float(given)


def _is_finite_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _sensor_named(path: Path, demonstrations: DemonstrationSet) -> DemonstrationSet:
    from cgda.datasets import sensor_features

    names = sensor_features(path) if "features" not in demonstrations.metadata else None
    if names is None or demonstrations.file_format != "lab" or len(names) != len(demonstrations.feature_names):
        return demonstrations
    renamed = tuple(Demonstration(d.name, d.times, d.values, names) for d in demonstrations)
    return DemonstrationSet(renamed, demonstrations.metadata, demonstrations.file_format)


def _files_of(path: Path, demonstrations: DemonstrationSet) -> dict[str, object]:
    """Each demonstration's file: in a folder, the file of that name; in an archive, ``archive[name]``."""
    if path.is_dir():
        return {file.stem: file for file in _demonstration_files(path)}
    if len(demonstrations) == 1 and not _is_archive(path):
        return {demonstrations[0].name: path}
    return {name: f"{path}[{name}]" for name in demonstrations.names}


def read_demonstrations(
    source: str | os.PathLike | Sequence[str | os.PathLike],
    *,
    offsets: Sequence[float] | None = None,
    time_column: int = 1,
    first_feature_column: int = 2,
) -> JoinedSet:
    """One folder (or archive) as :func:`load_demonstrations` reads it, or several joined (:func:`load_joined`);
    the ``[demonstrations] from`` of an experiment and the commands' inputs take either."""
    columns = {"time_column": time_column, "first_feature_column": first_feature_column}
    sources = [source] if isinstance(source, (str, os.PathLike)) else list(source)
    if len(sources) == 1:
        if offsets:
            raise SettingsError("an offset is for a join of several folders; one folder was given")
        return JoinedSet(load_demonstrations(sources[0], **columns), {}, ())
    return load_joined(sources, offsets=offsets, **columns)
