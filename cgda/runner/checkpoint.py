"""The execution's checkpoint as a file: what ``cgda run --resume`` continues an interrupted search from.

A :class:`~cgda.execution.settings.Checkpointer` the runner hands to the search. Pickling the optimizer costs
about as much as a generation, so the file is rewritten (atomically) at most every ``interval`` seconds, or
when the search forces it at a stage's end: an interruption loses at most ``interval`` seconds of search,
and resuming from any saved state gives the uninterrupted run's result. The file is a pickle: resume only
from your own files.
"""

from __future__ import annotations

import math
import os
import pickle
import time
from pathlib import Path

from cgda._io import atomic_write
from cgda.errors import InputError


class FileCheckpoint:
    """The search's state in the file ``path``; ``resume``: :meth:`load` gives what it holds (else None)."""

    def __init__(self, path: str | os.PathLike, resume: bool = False, interval: float = 1.0):
        self.path, self.resume, self.interval = Path(path), resume, interval
        self.where = str(self.path)
        self.saved = -math.inf

    def save(self, content: dict, force: bool) -> None:
        now = time.monotonic()
        if force or now - self.saved >= self.interval:
            atomic_write(self.path, pickle.dumps(content))
            self.saved = now

    def load(self) -> dict | None:
        """The content saved last, if resuming and the file exists (checkpoints are trusted local files)."""
        if not (self.resume and self.path.exists()):
            return None
        try:
            content = pickle.loads(self.path.read_bytes())
        except Exception as error:  # a truncated or foreign file fails in many ways inside pickle
            raise InputError(self.path, f"not a readable execution checkpoint ({type(error).__name__})") from None
        if not isinstance(content, dict):
            raise InputError(self.path, "not an execution checkpoint of this version")
        return content
