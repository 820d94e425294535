"""A content-addressed store of step results: each under a key made from everything that decides it.

A step's key hashes its name, its version (raised when the step's code changes what it computes), the
settings that matter to it and the keys of the results it reads; so the same work, asked for by any number
of cells, runs once. A result is a folder of files, written whole or not at all::

    ROOT/<step>/<key[:2]>/<key>/...
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from hashlib import sha256
from pathlib import Path

Files = Mapping[str, bytes]


def canonical(value: object) -> str:
    """``value`` as JSON with sorted keys and no spaces: equal values, equal text (floats by their repr)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def step_key(step: str, version: int, **material: object) -> str:
    """The key of one step's result: a SHA-256 hex digest of the step, its version and its material."""
    return sha256(canonical({"step": step, "version": version, **material}).encode("utf-8")).hexdigest()


class Cache:
    """Step results under ``root``, found by (step, key)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def path(self, step: str, key: str) -> Path:
        return self.root / step / key[:2] / key

    def has(self, step: str, key: str) -> bool:
        return self.path(step, key).is_dir()

    def put(self, step: str, key: str, files: Files) -> Path:
        """Store ``files`` ({relative path: content}) as the result of (step, key); return its folder.

        The files are written into a scratch folder that is then renamed into place, so a result is never
        seen half-written; where another process stored the same key first, its (identical) result stays.
        """
        final = self.path(step, key)
        if final.is_dir():
            return final
        final.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{key[:8]}.", suffix=".part"))
        try:
            write_files(scratch, files)
            scratch.chmod(0o755)
            os.rename(scratch, final)
        except OSError:
            shutil.rmtree(scratch, ignore_errors=True)
            if not final.is_dir():
                raise
        return final

    def files(self, step: str, key: str) -> dict[str, bytes]:
        """The stored files of (step, key), by relative path."""
        return folder_files(self.path(step, key))

    def read(self, step: str, key: str, name: str) -> bytes:
        return (self.path(step, key) / name).read_bytes()


def folder_files(folder: str | os.PathLike) -> dict[str, bytes]:
    """Every file under ``folder``, by path relative to it."""
    folder = Path(folder)
    return {
        path.relative_to(folder).as_posix(): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()
    }


def write_files(folder: str | os.PathLike, files: Files) -> None:
    """Write ``files`` ({path relative to ``folder``: content}) under ``folder``: :func:`folder_files` undone."""
    for name, content in files.items():
        target = Path(folder) / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content)
