"""The code's shape, read with the standard library's ``ast``: no function in cgda/ or robots/ longer than about
60 lines of code (docstrings, comments and blank lines aside), as the style asks; numba kernels aside, whose
loops are written out for speed. (Import cycles: tests/test_import_graph.py.)

``python tests/test_structure.py`` lists every function with its lines of code, longest first."""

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


def is_numba_kernel(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """Decorated ``@numba.njit(...)``, ``@njit`` or the like."""
    names = {ast.unparse(d.func if isinstance(d, ast.Call) else d) for d in node.decorator_list}
    return any(name.split(".")[-1] in {"njit", "jit", "vectorize", "guvectorize"} for name in names)


def long_functions(package: str, limit: int = LIMIT) -> list[tuple[str, int]]:
    """(module:function, lines of code) for every function of ``package`` (numba kernels aside) over ``limit``."""
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not is_numba_kernel(node):
                count = code_lines(source, node)
                if count > limit:
                    found.append((f"{path.relative_to(ROOT)}:{node.name}", count))
    return found


def test_the_counter_counts_code_only():
    source = 'def f():\n    """Doc\n    string."""\n    # a comment\n\n    x = 1\n    return x  # why\n'
    (node,) = ast.parse(source).body
    assert isinstance(node, ast.FunctionDef) and code_lines(source, node) == 3


def test_numba_kernels_are_told_apart():
    source = "@numba.njit(cache=True)\ndef k(x):\n    return x\n\n@staticmethod\ndef f(x):\n    return x\n"
    kernel, plain = ast.parse(source).body
    assert isinstance(kernel, ast.FunctionDef) and is_numba_kernel(kernel)
    assert isinstance(plain, ast.FunctionDef) and not is_numba_kernel(plain)


def test_no_function_is_over_60_lines_of_code():
    assert long_functions("cgda") + long_functions("robots") == []


if __name__ == "__main__":
    every = long_functions("cgda", limit=0) + long_functions("robots", limit=0)
    for name, count in sorted(every, key=lambda found: -found[1])[:30]:
        print(f"{count:4d}  {name}")
