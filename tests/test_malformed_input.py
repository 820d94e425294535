"""Property: whatever files a folder holds, `cgda select` ends with exit 0 and valid strict JSON, or exit 2
and one line; never a traceback (an exception out of main, or its exit 1 for a bug), never a changed input."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from cgda.cli import main

CELLS = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=64).map(repr),
    st.integers(-(10**6), 10**6).map(str),
    st.sampled_from(
        [
            "nan",
            "inf",
            "-inf",
            "1e308",
            "-1.7e308",
            "1e999",
            "",
            "a",
            "1+2j",
            "0x10",
            "1_0",
            "\u0663",
            "time",
            "id",
            "\x00",
            "\ufeff1",
            " ",
            '"1"',
            "1e-320",
        ]
    ),
)
DELIMITERS = st.sampled_from([",", " ", "\t", ";", ", "])
HEADERS = st.lists(
    st.sampled_from(["time", "Time", "id", "a", "b", "a", "\ufefftime", "", "x y", "1"]), min_size=1, max_size=5
)


@st.composite
def tables(draw) -> bytes:
    """A text table: an optional header, rows of cells (ragged or not), odd encodings and comments."""
    n_columns = draw(st.integers(1, 5))
    lines = []
    if draw(st.booleans()):
        lines.append(draw(HEADERS))
    for k in range(draw(st.integers(0, 8))):
        if draw(st.integers(0, 9)) == 0:
            row = draw(st.lists(CELLS, min_size=0, max_size=6))
        else:
            row = [repr(float(k) / 4)] + [
                draw(CELLS) if draw(st.integers(0, 5)) == 0 else repr(draw(st.floats(-1e3, 1e3)))
                for _ in range(n_columns - 1)
            ]
        lines.append(row)
    delimiter = draw(DELIMITERS)
    text = "".join(delimiter.join(row) + draw(st.sampled_from(["\n", "\r\n", " \n", "\n#c\n"])) for row in lines)
    data = text.encode("utf-8", "surrogatepass")
    prefix = draw(st.sampled_from([b"", b"\xef\xbb\xbf", b"\xff\xfe", b"\x80"]))
    return prefix + data


@st.composite
def archives(draw) -> bytes:
    """An .npz of one demonstration with arrays of odd shapes and kinds, possibly cut or with flipped bytes."""
    n = draw(st.integers(0, 6))
    width = draw(st.integers(0, 3))
    kind = draw(st.sampled_from([float, int, complex, bool, str, np.float32]))
    arrays = {}
    if draw(st.integers(0, 5)):
        arrays["times"] = np.arange(n, dtype=float) * draw(st.sampled_from([1.0, -1.0, 0.0]))
    if draw(st.integers(0, 5)):
        shape = draw(st.sampled_from([(n, width), (n,), (), (n, width, 1), (max(n - 1, 0), width)]))
        scale = draw(st.sampled_from([1.0, 1e308, np.nan]))
        with np.errstate(all="ignore"):
            arrays["values"] = (np.ones(shape) * scale).astype(kind)
    if draw(st.integers(0, 5)):
        arrays["feature_names"] = draw(
            st.sampled_from(
                [np.array([f"f{k}" for k in range(width)]), np.array(["a"] * width), np.array("a"), np.arange(width)]
            )
        )
    if draw(st.integers(0, 9)) == 0:
        arrays["names"] = draw(st.sampled_from([np.array(["x", "x"]), np.array("x"), np.arange(2)]))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    data = bytearray(buffer.getvalue())
    damage = draw(st.sampled_from(["none", "cut", "flip"]))
    if damage == "cut" and data:
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif damage == "flip" and data:
        at = draw(st.integers(0, len(data) - 1))
        data[at] ^= 0xFF
    return bytes(data)


GOOD = "0 0.0 1.0 2.0\n1 0.5 1.5 2.5\n2 1.0 1.25 2.0\n"


@st.composite
def nearly_good(draw) -> bytes:
    """A valid lab file written oddly: a byte order mark, CRLF, tabs, comments, huge or tiny values."""
    rows = []
    for k in range(draw(st.integers(2, 8))):
        values = draw(
            st.lists(
                st.one_of(st.floats(-1e3, 1e3), st.sampled_from([1e300, -1e300, 5e-324, 0.0])), min_size=2, max_size=2
            )
        )
        rows.append(" ".join([str(k), repr(k / 10), *map(repr, values)]))
    text = "".join(row + draw(st.sampled_from(["\n", "\r\n", "\n# note\n"])) for row in rows)
    if draw(st.booleans()):
        text = text.replace(" ", "\t")
    return draw(st.sampled_from([b"", b"\xef\xbb\xbf"])) + text.encode()


SUFFIXES = st.sampled_from([".csv", ".tsv", ".dat", ".npz", ".CSV"])
FILES = st.lists(
    st.one_of(
        st.tuples(st.just(".csv"), nearly_good()),
        st.tuples(SUFFIXES, st.one_of(tables(), archives(), st.binary(max_size=64))),
    ),
    min_size=0,
    max_size=4,
)
METADATA = st.one_of(
    st.none(),
    st.sampled_from(
        [b"{}", b"[]", b"{", b'{"features": ["a", "a"]}', b'{"features": ["p", "q"]}', b'{"features": 3}', b"\xff"]
    ),
)


def digest(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    files=FILES,
    metadata=METADATA,
    good=st.integers(0, 2),
    archive_input=st.booleans(),
    options=st.sampled_from(
        [
            [],
            ["--reduction", "none"],
            ["--normalization", "minmax"],
            ["--no-demonstration-selection"],
            ["--mapping", "mds", "--no-feature-selection"],
            ["--filter", "dbscan"],
            ["--time-column", "0", "--first-feature-column", "1"],
        ]
    ),
)
def test_select_on_malformed_files(files, metadata, good, archive_input, options):
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        folder = scratch / "in"
        folder.mkdir()
        for k in range(good):
            (folder / f"good-{k}.csv").write_text(GOOD)
        for k, (suffix, data) in enumerate(files):
            (folder / f"demo-{k}{suffix}").write_bytes(data)
        if metadata is not None:
            (folder / "demonstrations.json").write_bytes(metadata)
        target = folder
        if archive_input and files:
            target = folder / f"demo-0{files[0][0]}"
        before = digest(folder)
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                status = main(["select", str(target), "--json", "-", "--out", str(scratch / "out"), *options])
            except SystemExit as exit_info:
                status = exit_info.code
        error = stderr.getvalue()
        event(f"exit {status}")
        assert digest(folder) == before
        if status == 0:
            report = json.loads(
                stdout.getvalue(),
                parse_constant=lambda name: (_ for _ in ()).throw(AssertionError(f"{name} in the JSON")),
            )
            # Identical good files give degenerate selections: a warning line each, nothing else.
            assert "settings" in report
            assert all(line.startswith("cgda select: warning: ") for line in error.splitlines()), error
        else:
            assert status == 2, error
            assert error.count("\n") == 1 and error.startswith("cgda select: error: "), error
            assert "Traceback" not in error and stdout.getvalue() == ""
            assert not (scratch / "out").exists()
