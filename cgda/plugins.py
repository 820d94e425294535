"""Plugins: modules imported for what they register (stages of one's own, with :func:`cgda.stages.register`).

The command line imports them before it reads its options (``--plugin MODULE`` or ``--plugin PATH.py``), a
sweep in every worker process before any step runs (``plugins = [...]`` in its ``[sweep]`` table).

The command line never puts the working folder on the import path: a module named ``numba.py`` or
``json.py`` lying there is not run in place of the real one. A plugin there is named by its path
(``--plugin ./my_stages.py``), an installed one by its module name.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

from cgda.errors import CGDAError


class PluginError(CGDAError):
    """A plugin module that does not import; the message names it and says why."""

    def __init__(self, module: str, problem: str, where: str = "plugin"):
        super().__init__(f"{where} {module!r} does not import: {problem}")
        self.module = module


def load_plugins(modules: Iterable[str], search: Iterable[str | Path] = ()) -> None:
    """Import each module by name (once: Python caches them); a name that a ``search`` folder holds (a config
    file's own folder: ``NAME.py`` or ``NAME/__init__.py``) from that file.

    ``sys.path`` is left alone, so that a ``numba.py`` lying in that folder is never imported in place of the
    real module by anything else; a plugin file that shares its name with an installed module is refused.

    Raises
    ------
    PluginError
        For a module that is missing or that fails while it is imported.
    """
    folders = [Path(folder) for folder in search]
    for module in modules:
        beside = _plugin_file(module, folders)
        if beside is not None:
            _import_file(beside, module)
            continue
        with _reported(module):
            importlib.import_module(module)


def _plugin_file(module: str, folders: Iterable[Path]) -> Path | None:
    """The file in the first of ``folders`` that defines the top-level ``module``, or None."""
    if "." in module or not module.isidentifier():
        return None
    for folder in folders:
        for candidate in (folder / f"{module}.py", folder / module / "__init__.py"):
            if candidate.is_file():
                return candidate
    return None


@contextlib.contextmanager
def _reported(plugin: str) -> Iterator[None]:
    """Whatever a plugin raises while it is imported becomes a PluginError naming it, not a traceback; also
    ``sys.exit()``, which would end cgda with the plugin's status before it did anything."""
    try:
        yield
    except CGDAError as error:
        raise PluginError(plugin, str(error)) from None
    except SystemExit as error:
        raise PluginError(plugin, f"it called sys.exit({error.code!r}) while imported") from None
    except Exception as error:
        raise PluginError(plugin, f"{type(error).__name__}: {error}") from None


def load_command_plugins(plugins: Iterable[str]) -> None:
    """Import the command line's ``--plugin`` values: a path to a ``.py`` file (one with a ``/`` or that
    ends in ``.py``) from that file, anything else as an installed module; ``sys.path`` is left alone.

    Raises
    ------
    PluginError
        For a file that is missing or a module that is missing, or either failing while it is imported.
    """
    for plugin in plugins:
        if plugin.endswith(".py") or "/" in plugin:
            _import_file(Path(plugin))
        elif not _installed(plugin) and Path(f"{plugin}.py").is_file():
            raise PluginError(
                plugin, f"no installed module; the file here is named by its path: --plugin ./{plugin}.py"
            )
        else:
            load_plugins([plugin])


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module.partition(".")[0]) is not None
    except (ImportError, ValueError):
        return False


def _import_file(path: Path, name: str | None = None) -> None:
    """Import the file ``path`` (a module, or a package's ``__init__.py``) as the module ``name``."""
    package = path.name == "__init__.py"
    name = name or (path.parent.name if package else path.stem)
    where = str(path.resolve())
    if not path.is_file():
        raise PluginError(str(path), "no such file")
    if not name.isidentifier():
        raise PluginError(str(path), f"{name!r} is not a module name")
    existing = sys.modules.get(name)
    if existing is not None and getattr(existing, "__file__", None) == where:
        return  # imported already: once, as Python imports a module
    if existing is not None or _installed(name):
        raise PluginError(str(path), f"{name!r} is the name of an installed module; rename the file")
    locations = [str(Path(where).parent)] if package else None
    spec = importlib.util.spec_from_file_location(name, where, submodule_search_locations=locations)
    assert spec is not None and spec.loader is not None  # a .py file always has a source loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        with _reported(str(path)):
            spec.loader.exec_module(module)
    except PluginError:
        del sys.modules[name]
        raise
