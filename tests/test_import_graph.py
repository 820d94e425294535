"""No module of ``cgda`` or ``robots`` imports another in a circle.

The graph is read from the source with the standard library's ``ast``, without importing anything: an edge runs
from a module to every module of the two packages it imports, at module level or inside a function (a function's
import is a dependency too, only a later one). ``from package import name`` is an edge to ``package.name`` where
that is a module, else to ``package``. A package's ``__init__`` that Python runs on the way to a submodule is not
an edge: only what a module names.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cgda", "robots")


def module_files() -> dict[str, Path]:
    """Every module of the packages by its dotted name (a package by its own name), to its file."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def imported(name: str, path: Path, node: ast.Import | ast.ImportFrom, modules: dict[str, Path]) -> set[str]:
    """The modules of ``modules`` that one import statement of module ``name`` (in ``path``) names."""
    if isinstance(node, ast.Import):
        targets = [alias.name for alias in node.names]
        return {target for target in targets if target in modules}
    base = node.module or ""
    if node.level:  # relative: from the module's package, up level - 1 more
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
    found = set()
    for alias in node.names:
        if f"{base}.{alias.name}" in modules:
            found.add(f"{base}.{alias.name}")
        elif base in modules:
            found.add(base)
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of the packages it imports (itself left out)."""
    modules = module_files()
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


def test_the_packages_import_each_other_without_a_cycle():
    graph = import_graph()
    assert {"cgda", "robots", "robots.tasks.base", "robots.world"} <= set(graph)
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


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


def test_function_level_and_relative_imports_are_edges(tmp_path):
    tree = ast.parse("def f():\n    from robots.sensed import SensedEnvironment\nfrom . import camera\n")
    modules = {"robots": tmp_path / "__init__.py", "robots.sensed": tmp_path, "robots.camera": tmp_path}
    edges = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            edges |= imported("robots.kinematic", tmp_path / "kinematic.py", node, modules)
    assert edges == {"robots.sensed", "robots.camera"}
