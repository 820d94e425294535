"""Fuzzing the experiment schema: whatever tables a TOML file holds, the loader gives a valid experiment or
refuses it with one CGDAError naming the file (the CLI's one line, exit 2); never another exception.

Bounded in time: 150 examples, no per-example deadline (the machine is shared); well under 20 s.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from cgda.errors import CGDAError
from cgda.runner.config import DEFAULTS, Experiment, load_config

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Values near the valid ones (the defaults, registered names) and far from them: TOML's every type.
NAMES = st.sampled_from(["fte", "iet", "oet", "zscore", "dtw", "sum", "lab", "paint", "block-moving", "talos", ""])
TEXT = st.text(st.characters(exclude_categories=("Cs",)), max_size=8)
SCALARS = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.integers(-3, 20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(0.0, 2.0),
    st.booleans(),
    NAMES,
    TEXT,
    st.datetimes(),
    st.sampled_from([value for section in DEFAULTS.values() for value in section.values() if value is not None]),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(TEXT, inner, max_size=2),
    max_leaves=6,
)
# Keys of the schema and others; [experiment] plugins is left out: a random name would import any module.
KEYS = sorted({key for section in DEFAULTS.values() for key in section} - {"plugins"})


@st.composite
def tables(draw) -> dict:
    # Mostly the schema's own names (three draws in four), so that the values are checked, not only the names.
    known = st.sampled_from(sorted(DEFAULTS))
    sections = draw(st.lists(st.one_of(known, known, known, TEXT), max_size=4, unique=True))
    config = {}
    for section in sections:
        keys = draw(st.lists(st.one_of(*[st.sampled_from(KEYS)] * 3, TEXT), max_size=4, unique=True))
        config[section] = {key: draw(VALUES) for key in keys if key != "plugins"}
    if draw(st.booleans()) and isinstance(config.get("experiment"), dict):
        config["experiment"]["plugins"] = []
    return config


def toml(config: dict) -> str:
    """The tables as TOML text (a small writer for these values: quoted keys, inline tables, arrays)."""
    return "".join(
        f"[{_string(section)}]\n" + "".join(f"{_string(key)} = {_value(v)}\n" for key, v in values.items())
        for section, values in config.items()
    )


def _string(text: str) -> str:
    """A TOML basic string: control characters, quotes and backslashes escaped, the rest as it is."""
    escaped = (f"\\u{ord(c):04x}" if c < " " or c == "\x7f" or c in '"\\' else c for c in text)
    return '"' + "".join(escaped) + '"'


def _value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list):
        return "[" + ", ".join(map(_value, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_string(k)} = {_value(v)}" for k, v in value.items()) + "}"
    return value.isoformat()  # a datetime


@FUZZ
@given(tables())
@example({"\n": {}})  # a section named by a line break: the error quotes it, to stay one line
@example({"execute": {"sigma0": "0.3"}, "teach": {"demos": True}})  # a string and a bool for numbers
def test_any_tables_give_an_experiment_or_one_line_naming_the_file(config):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.toml"
        path.write_text(toml(config), encoding="utf-8")
        try:
            checked = load_config(path)
        except CGDAError as error:
            assert str(error).startswith(str(path)) and "\n" not in str(error), error
            event(f"refused: {str(error)[len(str(path)) + 2 :].split(':')[0][:24]}")
            return
    event("valid")
    assert Experiment.model_validate(checked).model_dump() == checked
