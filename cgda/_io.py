"""Small shared helpers for files and frozen arrays: atomic writes, read-only copies, JSON objects."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from cgda.errors import InputError

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def read_only(array: np.ndarray, dtype: type | None = float) -> np.ndarray:
    """A copy that cannot be written to, for the arrays of frozen results (None keeps the dtype)."""
    array = np.array(array, dtype=dtype)
    array.setflags(write=False)
    return array


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write a file so that it is either whole or absent: a crash never leaves half of it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(descriptor, "wb") as stream:
            stream.write(data.encode("utf-8") if isinstance(data, str) else data)
        # mkstemp makes the file private; give it the permissions an ordinary new file would have.
        os.chmod(temporary, 0o666 & ~_UMASK)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def read_json_object(path: Path, shape: str = "a JSON object") -> dict:
    """A JSON object from a file, or an InputError naming the file (``shape`` says what was expected)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(path, f"not valid JSON ({error})") from None
    if not isinstance(data, dict):
        raise InputError(path, f"expected {shape}")
    return data
