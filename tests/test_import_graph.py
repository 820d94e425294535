"""No module of ``cgda`` or ``robots`` imports another in a circle.

The graph is read from the source with the standard library's ``ast``, without importing anything. An edge runs
from a module to every module of the two packages it imports, wherever the import statement is: at module level,
inside a function, under ``if TYPE_CHECKING`` or in a ``try``. A function's import is counted because it is where
a circle hides: it defers the import to the first call, so the package imports cleanly and the two modules still
depend on each other (``robots.environments`` and ``robots.online`` did so). ``from package import name`` is an
edge to ``package.name`` where that is a module, else to ``package``. Importing ``a.b.c`` also runs the
``__init__`` of the packages ``a`` and ``a.b`` first, unless the importing module is inside them (then they are
already running): those are edges too, for a package's ``__init__`` that imports its own modules closes a
circle with any module outside it that its modules import back.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cgda", "robots")


def module_files(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    """Every module of ``packages`` (folders in ``root``) by its dotted name (a package by its own name)."""
    modules = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _with_packages(target: str, importer: str, modules: dict[str, Path]) -> set[str]:
    """``target`` and the packages above it whose ``__init__`` importing it runs (those not above ``importer``)."""
    parts = target.split(".")
    above = {".".join(parts[:k]) for k in range(1, len(parts))}
    own = {".".join(importer.split(".")[:k]) for k in range(1, importer.count(".") + 2)}
    return {target} | {package for package in above - own if package in modules}


def imported(name: str, path: Path, node: ast.Import | ast.ImportFrom, modules: dict[str, Path]) -> set[str]:
    """The modules of ``modules`` that one import statement of module ``name`` (in ``path``) runs."""
    if isinstance(node, ast.Import):
        targets = {alias.name for alias in node.names if alias.name in modules}
    else:
        base = node.module or ""
        if node.level:  # relative: from the module's package, up level - 1 more
            package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
            base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
        targets = set()
        for alias in node.names:
            if f"{base}.{alias.name}" in modules:
                targets.add(f"{base}.{alias.name}")
            elif base in modules:
                targets.add(base)
    return set().union(*(_with_packages(target, name, modules) for target in targets))


def import_graph(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, set[str]]:
    """Module -> the modules of ``packages`` it imports (itself left out)."""
    modules = module_files(root, packages)
    graph = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        edges: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                edges |= imported(name, path, node, modules)
        graph[name] = edges - {name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as the modules along it (the first again at the end), or None."""
    state: dict[str, str] = {}  # "open" while on the path being explored, "done" once all its imports are
    path: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = "open"
        path.append(module)
        for target in sorted(graph[module]):
            if state.get(target) == "open":
                return path[path.index(target) :] + [target]
            if target not in state and (cycle := visit(target)):
                return cycle
        path.pop()
        state[module] = "done"
        return None

    for module in sorted(graph):
        if module not in state and (cycle := visit(module)):
            return cycle
    return None


def check_no_cycle(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> None:
    """Fail, naming the modules along it, if the packages' import graph has a cycle."""
    cycle = find_cycle(import_graph(root, packages))
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_packages_import_each_other_without_a_cycle():
    assert {"cgda", "robots", "robots.tasks.base", "robots.world", "robots.tasks.block_moving.task"} <= set(
        import_graph()
    )
    check_no_cycle()


@pytest.mark.parametrize(
    "graph, cycle",
    [
        ({"a": {"b"}, "b": {"c"}, "c": set()}, None),
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, ["a", "b", "c", "a"]),
        ({"a": {"b", "c"}, "b": {"c"}, "c": {"b"}}, ["b", "c", "b"]),
    ],
)
def test_a_cycle_is_found_and_named(graph, cycle):
    assert find_cycle(graph) == cycle


def _package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text, encoding="utf-8")
    return root


@pytest.mark.parametrize(
    "files, cycle",
    [
        # a function's import closes the circle (as robots.environments and robots.online once did)
        (
            {
                "pkg/__init__.py": "",
                "pkg/a.py": "from pkg.b import f\n",
                "pkg/b.py": "def f():\n    from pkg import a\n",
            },
            ["pkg.a", "pkg.b", "pkg.a"],
        ),
        # relative imports, one of them under TYPE_CHECKING
        (
            {
                "pkg/__init__.py": "",
                "pkg/a.py": "from . import b\n",
                "pkg/b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import A\n",
            },
            ["pkg.a", "pkg.b", "pkg.a"],
        ),
        # a package's __init__ imports its own module, which imports one outside it that imports the package's
        (
            {
                "pkg/__init__.py": "",
                "pkg/shared.py": "from pkg.task.features import NAMES\n",
                "pkg/task/__init__.py": "from pkg.task.task import Task\n",
                "pkg/task/features.py": "NAMES = ()\n",
                "pkg/task/task.py": "import pkg.shared\n",
            },
            ["pkg.shared", "pkg.task", "pkg.task.task", "pkg.shared"],
        ),
        # the same without the __init__'s import: no cycle
        (
            {
                "pkg/__init__.py": "",
                "pkg/shared.py": "from pkg.task.features import NAMES\n",
                "pkg/task/__init__.py": "",
                "pkg/task/features.py": "NAMES = ()\n",
                "pkg/task/task.py": "import pkg.shared\nfrom pkg.task import features\n",
            },
            None,
        ),
    ],
)
def test_a_planted_cycle_in_a_temporary_package_is_found(tmp_path, files, cycle):
    assert find_cycle(import_graph(_package(tmp_path, files), ("pkg",))) == cycle


def test_the_check_fails_on_a_cycle_planted_in_a_copy_of_the_packages(tmp_path):
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    check_no_cycle(tmp_path)  # the copy as it is
    # The circle the issue found: the shared machinery reaching up into a task.
    kinematic = tmp_path / "robots" / "kinematic.py"
    planted = (
        "\n\ndef _planted():\n    from robots.tasks.paint.features import PAINT_FEATURES\n\n    return PAINT_FEATURES\n"
    )
    kinematic.write_text(kinematic.read_text(encoding="utf-8") + planted, encoding="utf-8")
    with pytest.raises(AssertionError, match=r"import cycle: .*robots\.kinematic"):
        check_no_cycle(tmp_path)
