"""The one exception hierarchy of cgda; the CLI turns any of these into one line and exit status 2."""

from __future__ import annotations

from collections.abc import Iterable


class CGDAError(Exception):
    """Root of every error cgda raises on purpose."""


class InputError(CGDAError):
    """Bad input data: the message names the file and, where there is one, the line."""

    def __init__(self, path: object, problem: str, line: int | None = None):
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {problem}")
        self.path = path
        self.line = line


class UnknownChoiceError(CGDAError, ValueError):
    """A stage or option name that is not registered; the message lists the valid ones."""

    def __init__(self, kind: str, name: object, valid: Iterable[str]):
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(sorted(valid))}")


class SettingsError(CGDAError, ValueError):
    """Settings that cannot work together (for example limits with hi <= lo)."""


class BadInputLine(str):
    """The one line of a :class:`CGDAError` raised in a worker process (an exception need not survive pickling):
    a job's result says so, and the command that ran it ends with that line and exit status 2, as for its own
    bad input, where any other failure of a job is its failure (exit 1)."""


class StageError(CGDAError):
    """A registered stage (often a plugin's) that raised or broke its kind's contract; the message names it."""

    def __init__(self, kind: str, name: str, module: str, problem: str):
        super().__init__(f"{kind} {name!r} (from {module}) {problem}")
        self.kind, self.name, self.module = kind, name, module
