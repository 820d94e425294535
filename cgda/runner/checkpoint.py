"""The execution's checkpoint as a file: what ``cgda run --resume`` continues an interrupted search from.

A :class:`~cgda.execution.settings.Checkpointer` the runner hands to the search. The file holds data only,
never code: one ``.npz`` archive (read with ``allow_pickle=False``) of the content's arrays and a JSON text
(its member ``content``) of the rest, where each array is a reference to its member. The search's state is
data too (the optimizer is rebuilt by replaying its generations: :class:`cgda.execution.search.StageSearch`),
so a planted or corrupt file is refused with one line, and nothing in it is ever run.

The content is a *data tree*: dicts, lists, tuples, str, int, float (also inf and NaN), bool, None, bytes and
numpy arrays of numbers, booleans or text (no objects). Writing it costs a little, so the file is rewritten
(atomically) at most every ``interval`` seconds, or when the search forces it at a stage's end: an interruption
loses at most ``interval`` seconds of search, and resuming from any saved state gives the uninterrupted run's
result.
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from cgda._io import atomic_write
from cgda.demonstrations import open_npz
from cgda.errors import InputError

_CONTENT = "content"  # the archive's member that holds the JSON text
_NOT_OURS = "not an execution checkpoint of this version"


class FileCheckpoint:
    """The search's state in the file ``path`` (an ``.npz``); ``resume``: :meth:`load` gives what it holds.

    When resuming, the file is read and checked as this object is made (before any work), so that a file that
    does not parse is refused first.
    """

    def __init__(self, path: str | os.PathLike, resume: bool = False, interval: float = 1.0):
        self.path, self.resume, self.interval = Path(path), resume, interval
        self.where = str(self.path)
        self.saved = -math.inf
        self.content = read_checkpoint(self.path) if resume and self.path.exists() else None

    def save(self, content: dict, force: bool) -> None:
        now = time.monotonic()
        if force or now - self.saved >= self.interval:
            atomic_write(self.path, checkpoint_bytes(content))
            self.saved = now

    def load(self) -> dict | None:
        """The content saved last, if resuming and the file existed."""
        return self.content


def checkpoint_bytes(content: dict) -> bytes:
    """The ``.npz`` file's bytes for a data tree (the module's description); TypeError for anything else."""
    arrays: dict[str, np.ndarray] = {}
    text = json.dumps(_encoded(content, arrays), separators=(",", ":"))
    members: dict[str, Any] = {_CONTENT: np.array(text), **arrays}
    buffer = io.BytesIO()
    np.savez(buffer, **members)
    return buffer.getvalue()


def read_checkpoint(path: Path) -> dict:
    """The data tree a checkpoint file holds; an InputError naming the file for any file that does not parse."""
    members = open_npz(path)
    text = members.pop(_CONTENT, None)
    if text is None or text.dtype.kind != "U" or text.ndim != 0:
        raise InputError(path, _NOT_OURS)
    try:
        content = _decoded(json.loads(str(text)), members)
    except RecursionError:
        raise InputError(path, f"{_NOT_OURS} (nested too deeply)") from None
    except (ValueError, TypeError, KeyError) as error:  # JSONDecodeError is a ValueError
        raise InputError(path, f"{_NOT_OURS} ({error})") from None
    if not isinstance(content, dict):
        raise InputError(path, _NOT_OURS)
    return content


def _encoded(value: object, arrays: dict[str, np.ndarray]) -> object:
    """``value`` as JSON values, its arrays (and bytes) moved to ``arrays`` under the names it refers to."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, bytes | np.ndarray | np.generic):
        array = np.frombuffer(value, np.uint8) if isinstance(value, bytes) else np.asarray(value)
        if array.dtype.kind not in "biufU":
            raise TypeError(f"a checkpoint holds no {array.dtype} arrays")
        name = f"a{len(arrays)}"
        arrays[name] = array
        kind = "bytes" if isinstance(value, bytes) else "scalar" if isinstance(value, np.generic) else "array"
        return {"$" + kind: name}
    if isinstance(value, list | tuple):
        items = [_encoded(item, arrays) for item in value]
        return items if isinstance(value, list) else {"$tuple": items}
    if isinstance(value, dict):
        if all(isinstance(key, str) and not key.startswith("$") for key in value):
            return {key: _encoded(item, arrays) for key, item in value.items()}
        return {"$items": [[_encoded(key, arrays), _encoded(item, arrays)] for key, item in value.items()]}
    raise TypeError(f"a checkpoint holds data only, not {type(value).__name__}")


def _decoded(value: object, arrays: dict[str, np.ndarray]) -> object:
    """The data tree :func:`_encoded` made ``value`` of (ValueError, TypeError, KeyError for anything else)."""
    if isinstance(value, list):
        return [_decoded(item, arrays) for item in value]
    if not isinstance(value, dict):
        return value
    if len(value) != 1 or not next(iter(value)).startswith("$"):
        return {key: _decoded(item, arrays) for key, item in value.items()}
    ((kind, item),) = value.items()
    if kind == "$tuple":
        return tuple(_decoded(entry, arrays) for entry in _listed(item))
    if kind == "$items":
        return {_hashable(_decoded(key, arrays)): _decoded(entry, arrays) for key, entry in _listed(item)}
    array = arrays[item]
    if kind == "$bytes":
        return array.tobytes()
    if kind == "$scalar":
        return array[()]
    if kind == "$array":
        return array
    raise ValueError(f"unknown entry {kind!r}")


def _listed(value: object) -> list:
    if not isinstance(value, list):
        raise ValueError("a tuple or items entry that is not a list")
    return value


def _hashable(key: object) -> object:
    hash(key)  # a TypeError (refused) for a key such as a list
    return key
