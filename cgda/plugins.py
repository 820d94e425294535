"""Plugins: modules imported for what they register (stages of one's own, with :func:`cgda.stages.register`).

The command line imports them before it reads its options (``--plugin MODULE``), a sweep in every worker
process before any step runs (``plugins = [...]`` in its ``[sweep]`` table).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterable
from pathlib import Path

from cgda.errors import CGDAError


class PluginError(CGDAError):
    """A plugin module that does not import; the message names it and says why."""

    def __init__(self, module: str, problem: str, where: str = "plugin"):
        super().__init__(f"{where} {module!r} does not import: {problem}")
        self.module = module


def load_plugins(modules: Iterable[str], search: Iterable[str | Path] = ()) -> None:
    """Import each module by name (once: Python caches them), the ``search`` folders first on the path.

    Raises
    ------
    PluginError
        For a module that is missing or that fails while it is imported.
    """
    for folder in search:
        folder = str(Path(folder).resolve())
        if folder not in sys.path:
            sys.path.insert(0, folder)
    for module in modules:
        try:
            importlib.import_module(module)
        except CGDAError as error:
            raise PluginError(module, str(error)) from None
        except Exception as error:  # whatever a user's module raises is reported, not a traceback
            raise PluginError(module, f"{type(error).__name__}: {error}") from None
