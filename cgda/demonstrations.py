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
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cgda._io import atomic_write, read_json_object, read_only
from cgda.errors import InputError, SettingsError

DEMONSTRATION_SUFFIXES = (".csv", ".tsv", ".dat", ".npz")
METADATA_FILE = "demonstrations.json"
FORMATS = ("lab", "csv", "npz")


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
        columns = [_feature_index(self.feature_names, name) for name in names]
        return Demonstration(self.name, self.times, self.values[:, columns], tuple(names))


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
        if file.stem in seen:
            raise InputError(file, f"a second demonstration named {file.stem!r} (also {seen[file.stem].name})")
        seen[file.stem] = file
    return files


def _read_metadata(path: Path) -> dict:
    if not path.exists() and not path.is_symlink():
        return {}
    _check_regular(path)
    metadata = read_json_object(path)
    features = metadata.get("features")
    if features is not None:
        if not (isinstance(features, list) and all(isinstance(f, str) for f in features)):
            raise InputError(path, '"features" must be a list of names')
        _check_unique(path, features, "feature name")
    return metadata


def _check_unique(path: object, names: Sequence[str], kind: str) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise InputError(path, f"{kind} {name!r} appears twice")
        seen.add(name)


def _load_file(path: Path, metadata: dict, time_column: int, first_feature_column: int) -> tuple[Demonstration, str]:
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
        _check_unique(f"{path}:1", [name.strip() for name in header], "column")
        time_index = lowered.index("time")
        feature_columns = [c for c, name in enumerate(lowered) if name not in ("time", "id")]
        names = [header[c].strip() for c in feature_columns]
        times, file_format = rows[:, time_index], "csv"
    if not feature_columns:
        raise InputError(path, "no feature columns")
    _check_times(path, times, lines)
    return Demonstration(path.stem, times, rows[:, feature_columns], tuple(names)), file_format


def _read_table(path: Path) -> tuple[list[str] | None, np.ndarray, list[int]]:
    """Parse a text table: its header (or None), rows ``(n_rows, n_columns)`` and each row's line number."""
    try:
        # utf-8-sig: a byte order mark (as Excel writes) is not part of the first column's name.
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(path, "not a text file (not UTF-8)") from None
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None
    numbered = [(number, line.strip()) for number, line in enumerate(text.splitlines(), 1)]
    numbered = [(number, line) for number, line in numbered if line and not line.startswith("#")]
    if not numbered:
        raise InputError(path, "empty file")
    delimiter = "," if "," in numbered[0][1] else None
    split = [(number, [cell.strip() for cell in line.split(delimiter)]) for number, line in numbered]
    header = None
    if any(not _is_number(cell) for cell in split[0][1]):
        header = split[0][1]
        split = split[1:]
    if len(split) < 2:
        raise InputError(path, f"{len(split)} data row(s); a demonstration needs at least 2")
    n_columns = len(header) if header is not None else len(split[0][1])
    for number, cells in split:
        if len(cells) != n_columns:
            raise InputError(path, f"ragged row: {len(cells)} columns, expected {n_columns}", number)
    try:
        # All cells at once (numpy parses as float() does); the cell-by-cell pass below only names a bad one.
        rows = np.array([cells for _, cells in split], dtype=float)
    except ValueError:
        _raise_first_bad_cell(path, split)
    finite = np.isfinite(rows)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        raise InputError(path, f"column {c}: not a finite number: {split[r][1][c]!r}", split[r][0])
    return header, rows, [number for number, _ in split]


def _raise_first_bad_cell(path: Path, split: Sequence[tuple[int, list[str]]]) -> None:
    for number, cells in split:
        for c, cell in enumerate(cells):
            if not _is_number(cell):
                raise InputError(path, f"column {c}: not a number: {cell!r}", number)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _check_times(path: Path, times: np.ndarray, lines: Sequence[int] | None = None) -> None:
    """Times never decrease; ``lines`` are the rows' line numbers in a text file (None: rows of an array)."""
    backwards = np.flatnonzero(np.diff(times) < 0)
    if backwards.size:
        k = int(backwards[0]) + 1
        problem = f"time goes backwards ({float(times[k])!r} after {float(times[k - 1])!r})"
        if lines is None:
            raise InputError(path, f"row {k}: {problem}")
        raise InputError(path, problem, lines[k])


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


def _open_npz(path: Path) -> dict:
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
    _check_unique(path, names, kind)
    return names


def _load_npz(path: Path) -> Demonstration:
    content = _open_npz(path)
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
    return "names" in _open_npz(path)


def _load_archive(path: Path) -> DemonstrationSet:
    content = _open_npz(path)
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
