"""Fuzzing the file readers: whatever bytes a file holds, a reader returns valid data or refuses it with a
CGDAError naming the file (the CLI's one line, exit 2); never another exception (exit 1, "a bug in cgda").

Bounded in time: a few hundred examples in all, no per-example deadline (the machine is shared), so that the
file takes well under 20 s.
"""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from cgda._io import read_json_object
from cgda.demonstrations import (
    Demonstration,
    DemonstrationSet,
    feature_name_problem,
    load_demonstrations,
    name_problem,
    save_archive,
)
from cgda.errors import CGDAError

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Cells as people and programs write them, and as they should not.
CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**400), 10**400).map(str),
    st.sampled_from(["time", "id", "Time", "", " ", "nan", "1e400", "0x10", "1_000", "true", "-", "..", "/x"]),
    st.text(max_size=6),
)


def valid(demonstrations: DemonstrationSet) -> None:
    """What every reader promises of what it returns."""
    assert len(demonstrations) >= 1
    for demonstration in demonstrations:
        assert name_problem(demonstration.name) is None
        assert all(feature_name_problem(name) is None for name in demonstration.feature_names)
        assert demonstration.values.ndim == 2 and demonstration.values.shape[0] >= 2
        assert np.isfinite(demonstration.values).all() and np.isfinite(demonstration.times).all()
        assert (np.diff(demonstration.times) >= 0).all()
        assert demonstration.feature_names == demonstrations[0].feature_names


def read(name: str, content: bytes, **options) -> None:
    """Write ``content`` as ``name`` in a fresh folder and read it: valid data or a CGDAError."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(content)
        try:
            demonstrations = load_demonstrations(path, **options)
        except CGDAError:
            return
        valid(demonstrations)


@FUZZ
@given(
    rows=st.lists(st.lists(CELLS, min_size=1, max_size=4), min_size=0, max_size=6),
    separator=st.sampled_from([",", " ", "\t", ";"]),
)
def test_text_tables(rows, separator):
    text = "\n".join(separator.join(row) for row in rows)
    read("demo-1.csv", text.encode("utf-8", "surrogatepass"))
    read("demo-1.dat", text.encode("utf-8", "surrogatepass"), time_column=0, first_feature_column=1)


@FUZZ
@given(content=st.binary(max_size=300))
def test_any_bytes_as_a_table_or_an_archive(content):
    read("demo-1.csv", content)
    read("demo-1.npz", content)
    read("set.npz", b"PK\x03\x04" + content)


ARRAYS = st.one_of(
    hnp.arrays(hnp.floating_dtypes() | hnp.integer_dtypes() | hnp.boolean_dtypes(), hnp.array_shapes(max_dims=3)),
    st.lists(st.text(max_size=5), max_size=4).map(np.array),
)
KEYS = st.sampled_from(["names", "feature_names", "times_0", "values_0", "times_1", "values_1", "metadata"])


@FUZZ
@given(arrays=st.dictionaries(KEYS, ARRAYS, max_size=7), single=st.booleans())
def test_archives_of_any_arrays(arrays, single):
    if single:  # one demonstration's archive: times, values and feature names
        arrays = {key.replace("_0", ""): value for key, value in arrays.items()}
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    read("set.npz", buffer.getvalue())


def a_valid_archive() -> bytes:
    t = np.linspace(0, 1, 8)
    demonstrations = DemonstrationSet(
        (
            Demonstration("demo-1", t, np.column_stack([t, t * t]), ("a", "b")),
            Demonstration("demo-2", t, np.column_stack([t, -t]), ("a", "b")),
        )
    )
    with tempfile.TemporaryDirectory() as folder:
        return save_archive(demonstrations, Path(folder) / "set.npz").read_bytes()


VALID_ARCHIVE = a_valid_archive()


@FUZZ
@given(
    edits=st.lists(st.tuples(st.integers(0, len(VALID_ARCHIVE) - 1), st.integers(0, 255)), min_size=1, max_size=8),
    cut=st.integers(1, len(VALID_ARCHIVE)),
)
def test_damaged_archives(edits, cut):
    damaged = bytearray(VALID_ARCHIVE)
    for position, value in edits:
        damaged[position] = value
    read("set.npz", bytes(damaged))
    read("set.npz", bytes(damaged[:cut]))


@FUZZ
@given(names=st.lists(st.text(max_size=8), min_size=1, max_size=3), features=st.lists(st.text(max_size=5)))
def test_names_in_an_archive(names, features):
    t = np.linspace(0, 1, 5)
    arrays = {"names": np.array(names), "feature_names": np.array(features or ["a"])}
    for k in range(len(names)):
        arrays[f"times_{k}"], arrays[f"values_{k}"] = t, np.zeros((5, max(len(features), 1)))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for key, value in arrays.items():
            member = io.BytesIO()
            np.save(member, value)
            archive.writestr(f"{key}.npy", member.getvalue())
    read("set.npz", buffer.getvalue())


JSON = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=10,
)


@FUZZ
@given(
    document=st.one_of(
        JSON.map(json.dumps),
        st.text(max_size=40),
        st.integers(1, 200_000).map(lambda depth: "[" * depth + "]" * depth),
    )
)
def test_json_files_and_the_metadata_beside_a_set(document):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "demonstrations.json"
        path.write_text(document, encoding="utf-8", errors="surrogatepass")
        try:
            assert isinstance(read_json_object(path), dict)
        except CGDAError:
            pass
        (Path(folder) / "demo-1.csv").write_text("time,a\n0,1\n1,2\n")
        try:
            valid(load_demonstrations(folder))
        except CGDAError:
            pass
