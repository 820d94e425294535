"""The code's shape, read with the standard library's ``ast``: no function in cgda/ longer than about 60 lines
of code (docstrings, comments and blank lines aside), as the style asks, and no module of cgda importing
another in a circle."""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 60  # lines of code in one function


def code_lines(source: str, node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """The lines of ``node`` that hold code: not blank, not only a comment, not its docstring."""
    lines = source.splitlines()[node.lineno - 1 : node.end_lineno]
    docstring = set()
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        docstring = set(range(first.lineno, (first.end_lineno or first.lineno) + 1))
    comments = {
        token.start[0]
        for token in tokenize.generate_tokens(io.StringIO(source).readline)
        if token.type == tokenize.COMMENT and token.line.strip().startswith("#")
    }
    return sum(
        1
        for number, line in enumerate(lines, node.lineno)
        if line.strip() and number not in docstring and number not in comments
    )


def long_functions(package: str = "cgda", limit: int = LIMIT) -> list[tuple[str, int]]:
    """(module:function, lines of code) for every function of ``package`` over ``limit``."""
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                count = code_lines(source, node)
                if count > limit:
                    found.append((f"{path.relative_to(ROOT)}:{node.name}", count))
    return found


def test_the_counter_counts_code_only():
    source = 'def f():\n    """Doc\n    string."""\n    # a comment\n\n    x = 1\n    return x  # why\n'
    (node,) = ast.parse(source).body
    assert isinstance(node, ast.FunctionDef) and code_lines(source, node) == 3


def test_no_function_in_cgda_is_over_60_lines_of_code():
    assert long_functions() == []


if __name__ == "__main__":
    for name, count in long_functions(limit=0):
        print(f"{count:4d}  {name}")


def imports(package: str = "cgda") -> dict[str, set[str]]:
    """Each module of ``package`` -> the modules of ``package`` it imports (anywhere in it, at its top or in a
    function: a circle through a function's import is a circle still)."""
    modules = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module)
                found.update(f"{node.module}.{alias.name}" for alias in node.names)
        graph[name] = {module for module in found if module in modules and module != name}
    return graph


def cycle(graph: dict[str, set[str]]) -> list[str]:
    """A circle of imports in ``graph`` (its modules, the first repeated at the end), or [] if there is none."""
    state: dict[str, int] = {}  # 1: on the path being walked, 2: done

    def walk(module: str, path: list[str]) -> list[str]:
        state[module] = 1
        for imported in sorted(graph[module]):
            if state.get(imported) == 1:
                return path[path.index(imported) :] + [imported]
            if imported not in state:
                found = walk(imported, path + [imported])
                if found:
                    return found
        state[module] = 2
        return []

    for module in sorted(graph):
        if module not in state:
            found = walk(module, [module])
            if found:
                return found
    return []


def test_the_cycle_finder_finds_a_circle():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": set()}) == []


def test_no_module_of_cgda_imports_another_in_a_circle():
    assert cycle(imports()) == []
