"""A goal trajectory as files: ``.json`` (everything) and ``.csv`` (its points), written and read back exactly.

The runner's I/O for :class:`cgda.generalization.GoalTrajectory` (the generalization itself reads and writes
no file): ``cgda generalize`` writes a goal, ``cgda execute`` reads one, the generalize step stores its goal.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from cgda._io import atomic_write, parse_json
from cgda.demonstrations import check_names, load_demonstrations
from cgda.errors import InputError, SettingsError
from cgda.generalization import GoalTrajectory

GOAL_FORMAT = "cgda-goal-trajectory"
GOAL_SUFFIXES = (".json", ".csv")


def goal_json(goal: GoalTrajectory) -> str:
    """The goal as the text of a ``.json`` goal file: everything it holds."""
    document = {
        "format": GOAL_FORMAT,
        "method": goal.method,
        "feature_names": list(goal.feature_names),
        "source_demonstrations": list(goal.source_demonstrations),
        "details": goal.details,
        "times": goal.times.tolist(),
        "values": goal.values.tolist(),
    }
    return json.dumps(document, indent=1) + "\n"


def goal_csv(goal: GoalTrajectory) -> str:
    """The goal as the text of a ``.csv`` goal file: a header ``time,<features>``, then its points (exactly)."""
    header = ",".join(("time",) + goal.feature_names) + "\n"
    rows = (",".join(map(repr, [t, *row])) + "\n" for t, row in zip(goal.times.tolist(), goal.values.tolist()))
    return header + "".join(rows)


def save_goal(goal: GoalTrajectory, path: str | os.PathLike) -> Path:
    """Write the goal whole or not at all; the suffix chooses the format (:func:`goal_json`, :func:`goal_csv`:
    a CSV goal reads back with the method ``"csv"``)."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        atomic_write(path, goal_json(goal))
    elif path.suffix.lower() == ".csv":
        atomic_write(path, goal_csv(goal))
    else:
        raise SettingsError(f"cannot write a goal to {path.name!r}; valid suffixes: {', '.join(GOAL_SUFFIXES)}")
    return path


def load_goal(path: str | os.PathLike) -> GoalTrajectory:
    """Read a goal written by :func:`save_goal` (or a CSV with a ``time`` column of normalized times).

    Raises
    ------
    InputError
        Naming the file (and the line, for CSV) when it is missing, unreadable or not a valid goal.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    if path.suffix.lower() == ".csv":
        return _load_csv_goal(path)
    if path.suffix.lower() == ".json":
        return goal_from_json(path, path.read_bytes())
    raise InputError(path, f"not a goal file; valid suffixes: {', '.join(GOAL_SUFFIXES)}")


def goal_from_json(where: object, content: bytes) -> GoalTrajectory:
    """The goal of a ``.json`` goal file's ``content``; errors name ``where``."""
    document = parse_json(where, content)
    if not isinstance(document, dict) or document.get("format") != GOAL_FORMAT:
        raise InputError(where, f'not a goal trajectory (expected a JSON object with "format": "{GOAL_FORMAT}")')
    missing = {"method", "feature_names", "times", "values"} - document.keys()
    if missing:
        raise InputError(where, f"missing entries: {', '.join(sorted(missing))}")
    names, sources = document["feature_names"], document.get("source_demonstrations", [])
    for key, entry in (("feature_names", names), ("source_demonstrations", sources)):
        if not (isinstance(entry, list) and all(isinstance(n, str) for n in entry)):
            raise InputError(where, f'"{key}" must be a list of names')
    # The names become columns of files cgda writes (motion, report), so they are held to the readers' rules.
    check_names(where, names, "feature name")
    check_names(where, sources, "demonstration name")
    details = document.get("details", {})
    if not isinstance(document["method"], str) or not isinstance(details, dict):
        raise InputError(where, '"method" must be a string and "details" an object')
    try:
        # Numbers only: numpy would also make floats of "1.0" and true.
        if not all(map(_numbers_only, (document["times"], document["values"]))):
            raise TypeError
        times = np.array(document["times"], dtype=float)
        values = np.array(document["values"], dtype=float)
    except (TypeError, ValueError, RecursionError):
        raise InputError(where, '"times" and "values" must be a list and a table of numbers') from None
    except OverflowError:  # an integer such as 10**400, beyond any float
        raise InputError(where, '"times" and "values" hold a number too large for a float (above 1.8e308)') from None
    try:
        return GoalTrajectory(tuple(names), times, values, document["method"], tuple(sources), details)
    except ValueError as error:
        raise InputError(where, str(error)) from None


def _numbers_only(value: object) -> bool:
    """Whether a JSON value is a number (not a bool), or a list of such values (nested as deep as it is)."""
    if isinstance(value, list):
        return all(map(_numbers_only, value))
    return isinstance(value, int | float) and not isinstance(value, bool)


def _load_csv_goal(path: Path) -> GoalTrajectory:
    table = load_demonstrations(path)
    if table.file_format != "csv":
        raise InputError(path, "a goal CSV needs a header row: time, then the feature names")
    demonstration = table[0]
    try:
        return GoalTrajectory(demonstration.feature_names, demonstration.times, demonstration.values, "csv")
    except ValueError as error:
        raise InputError(path, str(error)) from None
